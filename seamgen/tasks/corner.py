"""Family `corner`: a hem-flange seam round a corner of a panel, sharp (the hem mitred, the
seam turning 90 deg at one vertex: cells/hem_corner) or rounded (R30-150 planform corner:
cells/door_inner). The panel is a tray (a perimeter flange, a smooth wall, a bowed top)
with a 12 x 2.4 mm hem strip along the front and the right edge; the seam runs on the
flange 1 mm in from the hem step, along the front edge, round the corner and up the right
edge.

Body frame (mm) as the two example cells: x along the front edge (0 .. W), y across the
panel (front edge y = 0 .. H), z up out of the sealed face, z = 0 at the bow's lowest line.
The panel lies flat (its front or its right edge towards the robot) or stands (the front
edge at the bottom, normals horizontal)."""

from __future__ import annotations

import numpy as np
import trimesh

from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import SeamSpec, Task, family_rng, uniform
from seamgen.tasks.shapes import centre_at, rot, rpy_deg, steps

T = 0.8
HEM_W, HEM_H = 12.0, 2.4
SEAM_IN = HEM_W + 1.0  # the seam 1 mm in from the hem step wall
SEAM_STEP, HEM_STEP = 10.0, 20.0
STAND = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # as panel: normal -> world -x
RANGES = {"legs_mm": "front 100-700, right 100-500 (seam 0.2-1.25 m)", "corner": "sharp 50 % / rounded R30-150",
          "bow_mm": (1500, 6000), "tray_height_mm": (20, 40), "facing": "front edge, right edge or standing"}


def hem_path_sharp(w, x0, y1):
    """Hem stations along the front edge from x0 to the sharp corner (w, 0) and up the right
    edge to y1, with the inward vectors; the mitre vector (-1, 1) at the corner."""
    pts, vec = [], []
    for xv in steps(x0, w, HEM_STEP)[:-1]:
        pts.append((xv, 0.0)); vec.append((0.0, 1.0))
    pts.append((w, 0.0)); vec.append((-1.0, 1.0))
    for yv in steps(0.0, y1, HEM_STEP)[1:]:
        pts.append((w, yv)); vec.append((-1.0, 0.0))
    return np.asarray(pts), np.asarray(vec)


def corner(seed: int) -> Task:
    rng = family_rng("corner", seed)
    sharp = bool(rng.random() < 0.5)
    rc = 0.0 if sharp else uniform(rng, 30, 150, 0)
    leg1, leg2 = uniform(rng, 100, 700, 0), uniform(rng, 100, 500, 0)
    r_bow = uniform(rng, 1500, 6000, 0) if rng.random() < 0.6 else 0.0
    tray_h, d0, tray_w = uniform(rng, 20, 40, 0), uniform(rng, 30, 40, 0), uniform(rng, 30, 40, 0)
    facing = str(rng.choice(["front", "front", "right", "standing"]))
    yaw = uniform(rng, -10, 10, 1)
    if facing == "standing":
        target = (uniform(rng, 1150, 1330, 0), uniform(rng, -60, 60, 0), uniform(rng, 350, 650, 0))
    else:
        target = (uniform(rng, 780, 950, 0), uniform(rng, -80, 80, 0), uniform(rng, 500, 670, 0))
    W, H = leg1 + rc + 150.0, leg2 + rc + 120.0
    x0, y1 = W - max(rc, SEAM_IN) - leg1, max(rc, SEAM_IN) + leg2  # seam start (front edge) / end (right edge)
    tray_rc = max(rc, d0 + tray_w + 10.0, 100.0)  # the tray wall's outline (exact inset up to its radius)

    def z_bow(y):
        return sm.bow_z(y, r_bow, H / 2.0) if r_bow else np.zeros(np.shape(y))

    def top_z(x, y):
        return z_bow(y) + tray_h * sm.smooth_step((sm.rounded_rect_inset(x, y, W, H, tray_rc) - d0) / tray_w)

    d1 = d0 + tray_w
    xs = sm.graded([(0, d0, 6), (d0, tray_rc, 3), (tray_rc, W - tray_rc, 25), (W - tray_rc, W - d0, 3),
                    (W - d0, W - SEAM_IN, 4), (W - SEAM_IN, W - HEM_W, 1), (W - HEM_W, W, 4)], extra=[x0])
    ys = sm.graded([(0, HEM_W, 4), (HEM_W, SEAM_IN, 1), (SEAM_IN, d0, 4), (d0, tray_rc, 3),
                    (tray_rc, H - tray_rc, 25), (H - tray_rc, H - d0, 3), (H - d0, H, 6)], extra=[y1])
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    if not sharp:
        X, Y = sm.round_rect_corners(X, Y, W, H, rc)
    panel = sm.thicken(np.stack([X, Y, top_z(X, Y)], axis=-1), T, side=-1)
    if sharp:
        e, m = hem_path_sharp(W, max(x0 - 100.0, 0.0), min(y1 + 60.0, H - d1))
        cx, cy = W - SEAM_IN, SEAM_IN
        a = sm.resample_polyline(np.array([[x0, cy], [cx, cy]]), SEAM_STEP)
        b = sm.resample_polyline(np.array([[cx, cy], [cx, y1]]), SEAM_STEP)
        xy = np.concatenate([a, b[1:]])  # the corner point once: one sharp vertex
    else:
        e, m = sm.corner_edge_path(W, rc, max(x0 - 100.0, 0.0), min(y1 + 60.0, H - d1), 0.0)
        xy, _ = sm.corner_edge_path(W, rc, x0, y1, SEAM_IN, arc_step_deg=0.25, line_step=1.0)
        xy = sm.resample_polyline(xy, SEAM_STEP)
    hem = sm.loft_hem(e, m, z_bow, sm.hem_section(HEM_W, HEM_H))
    body = trimesh.util.concatenate([panel, hem])
    pts = np.column_stack([xy, z_bow(xy[:, 1])])
    nrm = sm.bow_normal(xy[:, 1], r_bow, H / 2.0) if r_bow else np.tile([0.0, 0.0, 1.0], (len(xy), 1))
    if facing == "standing":
        R = rot((0.0, 0.0, yaw)) @ STAND
    else:
        R = rot((0.0, 0.0, (-90.0 if facing == "front" else 180.0) + yaw))
    rpy = rpy_deg(R)
    xyz = centre_at(rot(rpy), pts, target)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    params = {"corner": "sharp" if sharp else "rounded", "corner_radius_mm": rc or None, "legs_mm": [leg1, leg2],
              "panel_mm": [W, H], "bow_mm": r_bow or None, "tray_mm": {"height": tray_h, "flange": d0, "wall": tray_w},
              "hem_mm": [HEM_W, HEM_H], "facing": facing, "yaw_deg": yaw, "seam_centre_world_mm": list(target)}
    what = "sharp 90 deg corner (hem mitred)" if sharp else f"rounded R{rc:g} corner"
    seam = SeamSpec("hem", pts, nrm, f"hem flange, 1 mm in from the hem step, round a {what}")
    return Task("corner", seed, body, (seam,), params, xyz, rpy,
                description=f"tray panel {W:.0f} x {H:.0f} mm with a hem along two edges round a {what}; "
                            f"{length:.0f} mm seam",
                body_frame="x along the front edge, y across the panel from it, z up out of the sealed face")
