"""The only place where file/program units (mm, degrees, ms) meet internal units (m, rad, s)."""

from __future__ import annotations

import math

import numpy as np

MM = 1e-3  # metres per millimetre
DEG = np.pi / 180.0  # radians per degree


# The conversions of the robot programs (seamgen.program). A program's numbers must not
# change in the last bit, so these keep the arithmetic the writers and readers always used:
# x * 1000.0 and x / 1000.0 (not x / MM, x * MM: 0.001 is not exact in binary), degrees as
# math.degrees / np.degrees (x * (180 / pi), not x / DEG). Scalars stay scalars.
DEG_PER_RAD = 180.0 / math.pi  # the factor math.degrees and np.degrees multiply by


def to_mm(x_m):
    """Metres -> millimetres (x * 1000.0)."""
    return x_m * 1000.0


def from_mm(x_mm):
    """Millimetres -> metres (x / 1000.0)."""
    return x_mm / 1000.0


def to_deg(x_rad):
    """Radians -> degrees, bit for bit math.degrees / np.degrees."""
    return x_rad * DEG_PER_RAD


def from_deg(x_deg):
    """Degrees -> radians (an array), bit for bit np.radians."""
    return np.radians(x_deg)


def to_ms(x_s):
    """Seconds -> milliseconds (x * 1000.0)."""
    return x_s * 1000.0


def from_ms(x_ms):
    """Milliseconds -> seconds (x / 1000.0)."""
    return x_ms / 1000.0
