"""Family `arch`: the wheelhouse of cells/wheel_arch with its sizes drawn from the seed: a
vertical inner panel and a revolved tub whose fender lip rolls in towards the arch centre;
the seam runs in the inside corner of tub and inner panel, behind the lip, where only the
cranked lance of the wheel_arch cell reaches (a straight gun's body meets the lip).

Body frame (mm) as cells/wheel_arch: origin = wheel centre (the arch circle's centre); x
fore/aft; y across the car, the inner panel face the plane y = 0 (its material at y < 0),
the wheel space 0 < y < tub width, outside beyond it; z up; theta = atan2(z, x)."""

from __future__ import annotations

import math

import numpy as np
import trimesh

from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import CRANKED_LANCE, PROCESS, SeamSpec, Task, family_rng, uniform
from seamgen.tasks.shapes import centre_at, rot, rpy_deg

T = 0.8
SEAM_STEP = 10.0
TH0, TH1, TH_STEP = -5.0, 185.0, 2.0  # revolve range / step (deg)
RANGES = {"tub_radius_mm": (340, 420), "tub_width_mm": (200, 260), "lip_depth_mm": (12, 25),
          "seam_mm": (300, 1000), "seam_centre_deg": (75, 105), "seam_y_mm": (1.5, 3.0)}


def inner_panel(x_half: float, z0: float, z1: float, flange: float, bead_z: float):
    """The vertical inner panel (face y = 0, material y < 0) with a top flange (R5 bend)
    towards -y and a horizontal stiffening bead (40 mm wide, 5 mm deep)."""
    bead_hw, bead_d, bead_x = 20.0, 5.0, x_half - 90.0
    zs = sm.graded([(z0, bead_z - bead_hw, 25), (bead_z - bead_hw, bead_z + bead_hw, 3),
                    (bead_z + bead_hw, z1 - 5.0, 20)])
    top = sm.fillet_polyline([(0.0, z1 - 5.0), (0.0, z1), (-flange, z1)], [5.0], max_seg=8.0, max_angle_deg=15.0)
    prof = np.concatenate([np.column_stack([np.zeros_like(zs), zs]), top[1:]])  # (y, z)
    xs = sm.graded([(-x_half, -bead_x, 25), (-bead_x, -bead_x + 30, 5), (-bead_x + 30, bead_x - 30, 25),
                    (bead_x - 30, bead_x, 5), (bead_x, x_half, 25)])
    X, Pz = np.meshgrid(xs, prof[:, 1], indexing="ij")
    _, Py = np.meshgrid(xs, prof[:, 0], indexing="ij")
    fade = sm.smooth_step((X + bead_x) / 30.0) * sm.smooth_step((bead_x - X) / 30.0)
    across = np.clip(np.abs(Pz - bead_z) / bead_hw, 0, 1)
    Py = Py - np.where(Py == 0.0, bead_d * np.cos(0.5 * np.pi * across) ** 2 * fade, 0.0)
    return sm.thicken(np.stack([X, Py, Pz], axis=-1), T, side=+1)


def tub(r_tub: float, width: float, lip: float):
    """The tub + fender lip, revolved about y: a flange on the inner panel, the tub ceiling
    (wheel-side face at r_tub) across the wheel space, a bend down to the lip (lip mm towards
    the centre), a rolled fold and a strip of outer skin curving slightly inward."""
    r_lip = r_tub - lip
    corners = [(r_tub + 25.8, -0.1), (r_tub, -0.1), (r_tub, width), (r_lip, width), (r_lip, width + 6.0),
               (r_tub + 50.8, width + 6.0), (r_tub + 105.8, width + 2.0)]
    prof = sm.fillet_polyline(corners, [1.3, 3.0, 3.0, 3.0, 60.0], max_seg=20.0, max_angle_deg=15.0)
    th = np.radians(sm.graded([(TH0, TH1, TH_STEP)]))
    radial = np.column_stack([np.cos(th), np.zeros_like(th), np.sin(th)])
    grid = sm.sweep_profile(prof, np.zeros((len(th), 3)), radial, [0.0, 1.0, 0.0])
    return sm.thicken(grid, T, side=-1)


def arch(seed: int) -> Task:
    rng = family_rng("arch", seed)
    r_tub = uniform(rng, 340, 420, 1)
    width = uniform(rng, 200, 260, 0)
    lip = uniform(rng, 12, 25, 1)
    seam_len = uniform(rng, 300, 1000, 0)
    centre = uniform(rng, 75, 105, 1)
    seam_y = uniform(rng, 1.5, 3.0, 2)
    span = min(math.degrees(seam_len / r_tub), 150.0)
    th0, th1 = max(centre - span / 2, 10.0), min(centre + span / 2, 170.0)
    x_half, z1 = round(r_tub + 270.0, 0), round(r_tub + 180.0, 0)
    target = (uniform(rng, 800, 900, 0), uniform(rng, -50, 50, 0), uniform(rng, 880, 1000, 0))
    yaw = uniform(rng, 84, 96, 1)
    body = trimesh.util.concatenate([inner_panel(x_half, -200.0, z1, 35.0, z1 - 85.0), tub(r_tub, width, lip)])
    n = math.ceil(r_tub * math.radians(th1 - th0) / SEAM_STEP)
    th = np.radians(np.linspace(th0, th1, n + 1))
    pts = np.column_stack([r_tub * np.cos(th), np.full_like(th, seam_y), r_tub * np.sin(th)])
    nrm = np.column_stack([-np.cos(th), np.ones_like(th), -np.sin(th)]) / math.sqrt(2.0)
    rpy = rpy_deg(rot((0.0, 0.0, yaw)))
    xyz = centre_at(rot(rpy), pts, target)
    params = {"tub_radius_mm": r_tub, "tub_width_mm": width, "lip_depth_mm": lip, "seam_mm": seam_len,
              "seam_theta_deg": [round(th0, 2), round(th1, 2)], "seam_y_mm": seam_y,
              "inner_panel_mm": {"x": [-x_half, x_half], "z": [-200.0, z1]}, "yaw_deg": yaw,
              "seam_centre_world_mm": list(target)}
    seam = SeamSpec("arch", pts, nrm, f"tub / inner panel corner at y = {seam_y:g} mm behind the {lip:g} mm lip; "
                                      "normal = bisector of the tub normal and +y")
    return Task("arch", seed, body, (seam,), params, xyz, rpy,
                description=f"wheelhouse: inner panel + tub R{r_tub:g} ({width:g} mm wide) with a {lip:g} mm "
                            f"rolled lip; {seam_len:.0f} mm seam in the tub / panel corner",
                body_frame="origin = wheel centre; x fore/aft, y across the car (inner panel face y = 0), z up",
                tool=dict(CRANKED_LANCE), process={**PROCESS, "standoff_mm": 8.0})
