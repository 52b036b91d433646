"""Example cell ``wheel_arch``: corner seam between wheelhouse tub and inner panel.

Body frame (mm, z up), origin = wheel centre (centre of the arch circle):
  x: fore/aft (the arch spans x = -380 .. 380)
  y: across the car; the inner panel face is the plane y = 0 (its material is at
     y < 0), the wheel space is 0 < y < 250, outside the car is y > 250
  z: up
  angle theta around the y axis: theta = atan2(z, x), 0 deg = +x, 90 deg = top

Geometry (all sheets 0.8 mm):
  * inner panel: vertical sheet, face at y = 0, x = -650..650, z = -200..560,
    top edge flanged 35 mm toward -y (R5 bend), horizontal stiffening bead
    (40 mm wide, 5 mm deep) at z = 475.
  * tub + fender lip, one sheet revolved about the y axis over -5..185 deg:
    flange lying on the inner panel (r 380.5..405, tight R1.3 bend) ->
    tub ceiling r = 379.2 (wheel side face; 0.8 mm -> r 380.0) from y ~1 to 241 ->
    R3 bend down toward the arch centre -> lip flange to r ~ 360 (~19 mm below
    the tub surface) -> 180 deg rolled fold (R3) -> outer fender skin in the
    plane y = 250 from r 363 to ~485, curving slightly inward (R60).
Seam: inside corner tub / inner panel, on the tub surface r = 379.2 at y = 2.0,
theta 25..155 deg (~860 mm).  CSV normals = normalised bisector of the tub
normal (toward the arch centre) and the inner panel normal (+y).

Run:  python tools/cells/make_wheel_arch.py [OUT_DIR]   (default: cells/wheel_arch)
"""
import math
import os
import sys

import numpy as np
import trimesh

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
import sheetmetal as sm  # noqa: E402

# the folder written: the first argument, else cells/<name> of the repository
HERE = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.dirname(TOOLS)), "cells", "wheel_arch")

T = 0.8
R_TUB = 379.2                # wheel-side (exposed) face of the tub
TH0, TH1, TH_STEP = -5.0, 185.0, 2.0     # revolve range / step (deg)
SEAM_Y, SEAM_TH = 2.0, (25.0, 155.0)
SEAM_STEP = 10.0
PANEL_X, PANEL_Z0, PANEL_Z1, FLANGE = (-650.0, 650.0), -200.0, 560.0, 35.0
BEAD_Z, BEAD_HW, BEAD_D, BEAD_X = 475.0, 20.0, 5.0, (-560.0, 560.0)
# suggested placement: translation only; the robot stands outside the car
# (body +y side) and looks into the arch along world/body -y


def smooth_step(s):
    s = np.clip(s, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def build_inner_panel():
    zs = sm.graded([(PANEL_Z0, BEAD_Z - BEAD_HW, 25), (BEAD_Z - BEAD_HW, BEAD_Z + BEAD_HW, 3),
                    (BEAD_Z + BEAD_HW, PANEL_Z1 - 5.0, 20)])
    top = sm.fillet_polyline([(0.0, PANEL_Z1 - 5.0), (0.0, PANEL_Z1), (-FLANGE, PANEL_Z1)], [5.0],
                             max_seg=8.0, max_angle_deg=15.0)
    prof = np.concatenate([np.column_stack([np.zeros_like(zs), zs]), top[1:]])  # (y, z)
    xs = sm.graded([(PANEL_X[0], BEAD_X[0], 25), (BEAD_X[0], BEAD_X[0] + 30, 5),
                    (BEAD_X[0] + 30, BEAD_X[1] - 30, 25), (BEAD_X[1] - 30, BEAD_X[1], 5),
                    (BEAD_X[1], PANEL_X[1], 25)])
    X, Pz = np.meshgrid(xs, prof[:, 1], indexing="ij")
    _, Py = np.meshgrid(xs, prof[:, 0], indexing="ij")
    fade = smooth_step((X - BEAD_X[0]) / 30.0) * smooth_step((BEAD_X[1] - X) / 30.0)
    across = np.clip(np.abs(Pz - BEAD_Z) / BEAD_HW, 0, 1)
    flat = Py == 0.0
    Py = Py - np.where(flat, BEAD_D * np.cos(0.5 * np.pi * across) ** 2 * fade, 0.0)
    grid = np.stack([X, Py, Pz], axis=-1)
    # grid normal = x_hat x z_hat = -y; material (y < 0) is on the +n side
    return sm.thicken(grid, T, side=+1)


def tub_profile():
    """(r, y) profile of the wheel-side face, from the panel flange to the skin."""
    corners = [(405.0, -0.1), (R_TUB, -0.1), (R_TUB, 244.0), (360.0, 244.0),
               (360.0, 250.0), (430.0, 250.0), (485.0, 246.0)]
    radii = [1.3, 3.0, 3.0, 3.0, 60.0]
    return sm.fillet_polyline(corners, radii, max_seg=20.0, max_angle_deg=15.0)


def build_tub():
    prof = tub_profile()
    th = np.radians(sm.graded([(TH0, TH1, TH_STEP)]))
    radial = np.column_stack([np.cos(th), np.zeros_like(th), np.sin(th)])
    grid = sm.sweep_profile(prof, np.zeros((len(th), 3)), radial, [0.0, 1.0, 0.0])
    # grid normal = d/dtheta x d/dprofile -> toward the arch centre on the tub
    # ceiling = the wheel side face; material on the -n side
    return sm.thicken(grid, T, side=-1)


def build_seam():
    a0, a1 = np.radians(SEAM_TH)
    n = int(math.ceil(R_TUB * (a1 - a0) / SEAM_STEP))
    th = np.linspace(a0, a1, n + 1)
    P = np.column_stack([R_TUB * np.cos(th), np.full_like(th, SEAM_Y), R_TUB * np.sin(th)])
    N = np.column_stack([-np.cos(th), np.ones_like(th), -np.sin(th)]) / math.sqrt(2.0)
    return P, N


def main():
    P, N = build_seam()
    sm.write_cell_files(
        HERE, "wheel_arch", trimesh.util.concatenate([build_inner_panel(), build_tub()]), P, N,
        description="wheelhouse: vertical inner panel (y=0, top flange, bead) + revolved tub R379.2 "
                    "(y 0..250) with rolled fender lip (~19 mm toward the arch centre) and a strip of "
                    "outer fender skin at y=250",
        body_frame="origin = wheel centre; x fore/aft, y across car (inner panel face y=0, wheel space "
                   "0<y<250, outside y>250), z up; theta=atan2(z,x)",
        comments=["wheel_arch: tub / inner panel corner seam, body frame, mm",
                  "normal = bisector of tub normal (to arch centre) and +y"],
        seam_extra={"radius_mm": R_TUB, "y_mm": SEAM_Y, "theta_deg": list(SEAM_TH)})


if __name__ == "__main__":
    main()
