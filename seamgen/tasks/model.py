"""What a task family returns: the task description (body mesh, seams with normals, the
generator's parameters, the nominal placement, tool and process), and the seeded random
stream of a family (independent per family and seed)."""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np
import trimesh

from seamgen.errors import CellError

# the sealing gun of the example cells (cells/door_inner): a straight nozzle on the A6 axis
DEFAULT_GUN = {"tcp_mm": [0.0, 0.0, 250.0], "tcp_rpy_deg": [0.0, 0.0, 0.0], "nozzle_radius_mm": 6.0,
               "nozzle_length_mm": 60.0, "body_radius_mm": 30.0}
# the cranked lance of cells/wheel_arch: 150 mm, bent 60 deg off the flange axis
CRANKED_LANCE = {"tcp_mm": [0.0, 130.0, 300.0], "tcp_rpy_deg": [-60.0, 0.0, 0.0], "nozzle_radius_mm": 4.0,
                 "nozzle_length_mm": 150.0, "body_radius_mm": 30.0}
PROCESS = {"speed_mm_s": 100.0, "standoff_mm": 5.0, "tilt_deg": 0.0, "axis_tolerance_deg": 2.0,
           "position_tolerance_mm": 0.5, "clearance_mm": 10.0, "spacing_mm": 5.0}
PLANNER = {"axis_rotation_deg": [-180.0, 180.0], "axis_rotation_step_deg": 10.0, "wrist_min_deg": 10.0}
ROBOT = "kr16"


@dataclass(frozen=True, eq=False)
class SeamSpec:
    """One seam: points on the body surface and unit normals out of the material, both
    (N, 3) in the body frame (mm), written as `file` (seam id `id`)."""

    id: str
    points: np.ndarray
    normals: np.ndarray
    comment: str = ""

    @property
    def file(self) -> str:
        return f"{self.id}.csv"

    @property
    def length_mm(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass(frozen=True, eq=False)
class Task:
    """A sealing task before it is written: what a family makes of a seed.

    body_xyz_mm / body_rpy_deg: the family's nominal placement of the body in front of a
    robot standing at the world origin (the writer checks it and falls back to the
    placement search of `seamgen place` where it does not reach every seam sample)."""

    family: str
    seed: int
    mesh: trimesh.Trimesh  # body frame, mm
    seams: tuple[SeamSpec, ...]
    params: dict  # the generator's parameters (JSON-able), geometry.json -> generator
    body_xyz_mm: tuple[float, float, float]
    body_rpy_deg: tuple[float, float, float]
    description: str
    body_frame: str
    tool: dict = field(default_factory=lambda: dict(DEFAULT_GUN))
    process: dict = field(default_factory=lambda: dict(PROCESS))
    planner: dict = field(default_factory=lambda: dict(PLANNER))
    robot: str = ROBOT

    @property
    def seam_length_mm(self) -> float:
        return sum(s.length_mm for s in self.seams)


def family_rng(family: str, seed: int) -> np.random.Generator:
    """The random stream of (family, seed): the same seed gives other numbers in another
    family, and the stream does not depend on numpy's global state."""
    return np.random.default_rng(np.random.SeedSequence([zlib.crc32(family.encode("utf-8")), int(seed)]))


def check_seed(seed) -> int:
    """A seed is an integer >= 0 (bad input otherwise: exit 2)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise CellError(f"seed {seed!r} is not an integer", "--seed")
    if seed < 0:
        raise CellError(f"seed {seed} is negative (seeds are integers >= 0)", "--seed")
    return int(seed)


def uniform(rng: np.random.Generator, lo: float, hi: float, nd: int = 1) -> float:
    """A uniform draw rounded to nd decimals (the parameters geometry.json lists are the
    ones the geometry was built with)."""
    return float(round(rng.uniform(lo, hi), nd))
