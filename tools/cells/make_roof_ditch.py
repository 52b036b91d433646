"""Example cell ``roof_ditch``: seam along the bottom of a roof ditch.

Body frame (mm, z up), origin = middle of the seam (ditch bottom centreline at
the highest point of the longitudinal arc):
  y: along the car / along the ditch (1800 mm long, arc R6000 in the y-z plane,
     convex upward like a roof line)
  x: across the ditch; x < 0 = side frame (outboard, toward the robot),
     x > 0 = roof panel (inboard)
  z: up

Cross-section (one 0.8 mm sheet, top face = visible face, material below):
  side-frame outer skin (sloping down-outboard) -> R6 round-over -> 22 mm wide
  side-frame flange -> R2.5 -> ditch wall (down) -> R4 -> flat bottom (14 mm)
  -> R4 -> wall up -> R5 round-over -> roof panel strip (300 mm, rising with a
  R1500 cross crown).  Ditch inner width 22 mm, depth 15 mm (roof side) /
  14 mm (side-frame flange).
Seam: ditch bottom centreline (x = 0 on the top face), 1700 mm, normals =
surface normal of the ditch bottom (+z tilted along the arc).

Run:  python tools/cells/make_roof_ditch.py [OUT_DIR]   (default: cells/roof_ditch)
"""
import math
import os
import sys

import numpy as np

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
import sheetmetal as sm  # noqa: E402

# the folder written: the first argument, else cells/<name> of the repository
HERE = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.dirname(TOOLS)), "cells", "roof_ditch")

T = 0.8
R_LONG = 6000.0          # longitudinal arc radius of the ditch bottom
LENGTH = 1800.0          # body length along the ditch bottom
SEAM_LEN = 1700.0
PATH_STEP, SEAM_STEP = 15.0, 10.0

CORNERS = [(-48.0, -80.0), (-42.0, -30.0), (-33.0, 12.0), (-11.0, 14.0), (-11.0, 0.0),
           (0.0, 0.0), (11.0, 0.0), (11.0, 15.0), (131.0, 40.0), (311.0, 52.0)]
RADII = [40.0, 6.0, 2.5, 4.0, 0.0, 4.0, 5.0, 1500.0]


def path_frames(phi):
    o = np.column_stack([np.zeros_like(phi), R_LONG * np.sin(phi), R_LONG * (np.cos(phi) - 1.0)])
    up = np.column_stack([np.zeros_like(phi), np.sin(phi), np.cos(phi)])
    return o, up


def build_body():
    prof = sm.fillet_polyline(CORNERS, RADII, max_seg=10.0, max_angle_deg=10.0)
    assert np.any(np.all(np.abs(prof) < 1e-9, axis=1)), "need a profile vertex at (0, 0)"
    half = LENGTH / 2.0 / R_LONG
    n = int(math.ceil(LENGTH / PATH_STEP))
    phi = np.linspace(-half, half, n + 1)
    o, up = path_frames(phi)
    grid = sm.sweep_profile(prof, o, [1.0, 0.0, 0.0], up)
    # grid normal = d/dpath x d/dprofile = -up on the ditch bottom; material below
    # the visible (top) face -> material on the +n side
    return sm.thicken(grid, T, side=+1), prof


def build_seam():
    half = SEAM_LEN / 2.0 / R_LONG
    n = int(math.ceil(SEAM_LEN / SEAM_STEP))
    phi = np.linspace(-half, half, n + 1)
    return path_frames(phi)


def main():
    body, prof = build_body()
    P, N = build_seam()
    sm.write_cell_files(
        HERE, "roof_ditch", body, P, N,
        description="roof ditch U-channel (inner width 22, depth 15, bottom R4) between a 300 mm roof "
                    "panel strip and the side-frame flange, 1800 mm long, longitudinal arc R6000; 0.8 mm sheet",
        body_frame="origin = seam midpoint (ditch bottom, top of the arc); y along the ditch, x across "
                   "(x<0 side frame / robot side, x>0 roof), z up",
        comments=["roof_ditch: ditch bottom centreline, body frame, mm",
                  "normal = ditch bottom surface normal (up)"],
        seam_extra={"profile_points": int(len(prof))})


if __name__ == "__main__":
    main()
