"""Example cell ``sill_step``: seam in the fillet of an L-profile sill that steps up 20 mm.

Body frame (mm, z up):
  x: along the sill (rocker panel), x = -600 .. 600
  y: across the sill; the vertical wall is the plane y = 0 (its material at y < 0),
     the floor flange runs from the wall toward +y (the robot side)
  z: up; z = 0 is the floor flange's top face before the step (x < the step)

Cross-section (one 1.2 mm sheet, the inside face of the L described, material behind it):
  top return flange 25 mm toward -y -> R3 -> vertical wall 130 mm -> R8 inside fillet
  -> floor flange 110 mm (+y) -> R3 -> edge flange 15 mm down.
Along x the section follows a step path in the x-z plane: flat at z = 0, an R90 bend
up, a 20 deg ramp (26.7 mm), an R90 bend back to flat at z = +20 mm (the step), flat
again; the step spans x = -20 .. 66.7 (87 mm).  The section keeps its y-z shape over the
step (a sheared sweep): the wall stays the plane y = 0, the floor flange, the fillet and
the wall's top climb 20 mm.
Seam: the middle of the R8 inside fillet (the profile vertex at 45 deg, 2.343 mm from both the
wall and the floor), from x = -500 over 1000 mm of arc length at 10 mm (101 points,
every one a mesh vertex), crossing the step at s = 480 .. 570 mm.  CSV normals = the
surface normal of the fillet there: the wall/floor bisector (0, 1, 1)/sqrt 2 on the flats,
tilted back toward -x by up to 14.4 deg on the ramp.

Run:  python tools/cells/make_sill_step.py [OUT_DIR]   (default: cells/sill_step)
"""
import math
import os
import sys

import numpy as np

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
import sheetmetal as sm  # noqa: E402

# the folder written: the first argument, else cells/<name> of the repository
HERE = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.dirname(TOOLS)), "cells", "sill_step")

# ---------------------------------------------------------------- parameters
T = 1.2                               # sheet thickness (a sill is heavier than a door skin)
X0, X1 = -600.0, 600.0                # body extent along the sill
WALL_H, FLOOR_W = 130.0, 110.0        # wall height above the floor, floor flange width
TOP_W, EDGE_H = 25.0, 15.0            # top return flange (toward -y), edge flange (down)
R_FILLET, R_BEND = 8.0, 3.0           # inside fillet of the L (seam), the two edge bends
STEP_H, STEP_R, STEP_DEG = 20.0, 90.0, 20.0   # the step: rise, bend radius, ramp angle
STEP_X0 = -20.0                       # where the first step bend starts
SEAM_X0, SEAM_LEN, SEAM_STEP = -500.0, 1000.0, 10.0
PATH_STEP, BEND_STEP = 20.0, 1.0      # body stations: flats / step bends (arc length)

CORNERS = [(-TOP_W, WALL_H), (0.0, WALL_H), (0.0, 0.0), (FLOOR_W, 0.0), (FLOOR_W, -EDGE_H)]
RADII = [R_BEND, R_FILLET, R_BEND]


# ---------------------------------------------------------------- the step path (x-z plane)
A = math.radians(STEP_DEG)
L_BEND = STEP_R * A                                               # arc length of one bend
L_RAMP = (STEP_H - 2.0 * STEP_R * (1.0 - math.cos(A))) / math.sin(A)
assert L_RAMP > 0, "the step bends do not fit the rise"
S_STEP = STEP_X0 - X0                                             # arc length where the step starts
BREAKS = np.array([S_STEP, S_STEP + L_BEND, S_STEP + L_BEND + L_RAMP, S_STEP + 2 * L_BEND + L_RAMP])
STEP_DX = 2.0 * STEP_R * math.sin(A) + L_RAMP * math.cos(A)      # length of the step along x


def step_path(s):
    """(x, z, tangent angle) of the path at arc lengths s (from x = X0, z = 0)."""
    s = np.asarray(s, float)
    x, z, th = np.empty_like(s), np.empty_like(s), np.empty_like(s)
    b0, b1, b2, b3 = BREAKS
    # flat before the step
    m = s <= b0
    x[m], z[m], th[m] = X0 + s[m], 0.0, 0.0
    # bend 1 up, centre above
    m = (s > b0) & (s <= b1)
    phi = (s[m] - b0) / STEP_R
    x[m], z[m], th[m] = STEP_X0 + STEP_R * np.sin(phi), STEP_R * (1.0 - np.cos(phi)), phi
    xa, za = STEP_X0 + STEP_R * math.sin(A), STEP_R * (1.0 - math.cos(A))
    # ramp
    m = (s > b1) & (s <= b2)
    d = s[m] - b1
    x[m], z[m], th[m] = xa + d * math.cos(A), za + d * math.sin(A), A
    xb, zb = xa + L_RAMP * math.cos(A), za + L_RAMP * math.sin(A)
    # bend 2 back to flat, centre below
    m = (s > b2) & (s <= b3)
    phi = A - (s[m] - b2) / STEP_R
    cx, cz = xb + STEP_R * math.sin(A), zb - STEP_R * math.cos(A)
    x[m], z[m], th[m] = cx - STEP_R * np.sin(phi), cz + STEP_R * np.cos(phi), phi
    # flat after the step
    m = s > b3
    x[m], z[m], th[m] = STEP_X0 + STEP_DX + (s[m] - b3), STEP_H, 0.0
    return x, z, th


S_END = BREAKS[3] + (X1 - STEP_X0 - STEP_DX)                     # arc length at x = X1
S_SEAM0 = SEAM_X0 - X0


def seam_s():
    return S_SEAM0 + SEAM_STEP * np.arange(int(round(SEAM_LEN / SEAM_STEP)) + 1)


def stations():
    """Arc lengths of the body's sections: flats every PATH_STEP, bends every BEND_STEP,
    and every seam point (so the seam points are mesh vertices)."""
    b0, b1, b2, b3 = BREAKS
    s = sm.graded([(0.0, b0, PATH_STEP), (b0, b1, BEND_STEP), (b1, b2, 5.0), (b2, b3, BEND_STEP),
                   (b3, S_END, PATH_STEP)], extra=list(seam_s()))
    return s


def profile():
    prof = sm.fillet_polyline(CORNERS, RADII, max_seg=10.0, max_angle_deg=15.0)
    mid = np.array([R_FILLET, R_FILLET]) * (1.0 - math.sqrt(0.5))   # the fillet's 45 deg point (y, z)
    k = int(np.argmin(np.linalg.norm(prof - mid, axis=1)))
    assert np.linalg.norm(prof[k] - mid) < 1e-9, "need a profile vertex in the middle of the fillet"
    return prof, k


def build_body():
    prof, k = profile()
    x, z, _ = step_path(stations())
    o = np.column_stack([x, np.zeros_like(x), z])
    grid = sm.sweep_profile(prof, o, [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    # grid normal = d/dpath x d/dprofile = +y on the wall, +z on the floor: the inside face
    # of the L, the material behind it -> side -1
    return sm.thicken(grid, T, side=-1), prof, k


def build_seam(prof, k):
    s = seam_s()
    x, z, th = step_path(s)
    P = np.column_stack([x, np.full_like(x, prof[k, 0]), z + prof[k, 1]])
    t_path = np.column_stack([np.cos(th), np.zeros_like(th), np.sin(th)])
    t_prof = np.array([0.0, math.sqrt(0.5), -math.sqrt(0.5)])     # along the fillet at 45 deg
    N = np.cross(t_path, t_prof)
    return P, N / np.linalg.norm(N, axis=1)[:, None]


def main():
    body, prof, k = build_body()
    P, N = build_seam(prof, k)
    s_rel = BREAKS - S_SEAM0
    sm.write_cell_files(
        HERE, "sill_step", body, P, N,
        description="L-profile sill (1.2 mm, 130 mm wall with a 25 mm top return, 110 mm floor flange with a "
                    "15 mm edge flange, R8 inside fillet), 1200 mm long, stepping up 20 mm (R90 bends, "
                    "20 deg ramp) near the middle; seam in the fillet, crossing the step",
        body_frame="x along the sill, y across (wall plane y=0, floor flange toward +y = robot side), z up; "
                   "z=0 = floor flange top face before the step",
        comments=["sill_step: middle of the R8 inside fillet, body frame, mm",
                  "normal = fillet surface normal (wall/floor bisector, tilted on the step ramp)"],
        seam_extra={"profile_points": int(len(prof)),
                    "step": {"rise_mm": STEP_H, "bend_radius_mm": STEP_R, "ramp_deg": STEP_DEG,
                             "x_mm": [STEP_X0, round(STEP_X0 + STEP_DX, 3)],
                             "seam_s_mm": [round(float(v), 2) for v in s_rel]}})


if __name__ == "__main__":
    main()
