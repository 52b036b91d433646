"""Family `panel`: a flat or curved panel with a hem flange along one edge; the seam runs on
the panel 0.8-2 mm in from the hem step (door_inner's hem seam, straight, any length).

Body frame (mm): x along the hemmed edge (0 .. panel length), y across the panel from that
edge (0 .. width), z up out of the panel's top face (the sealed side); z = 0 at the bow's
lowest line. The panel lies flat (normals up, the gun comes from above) or stands
(normals horizontal, towards the robot), tilted about its edge."""

from __future__ import annotations

import numpy as np
import trimesh

from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import SeamSpec, Task, family_rng, uniform
from seamgen.tasks.shapes import centre_at, grad_normal, loft_hem_xy, rot, rpy_deg, steps

SEAM_STEP = 10.0
# a standing panel: body y -> world up, body z (the normal) -> world -x (at the robot)
STAND = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
RANGES = {"seam_mm": (300, 1500), "width_mm": (250, 600), "bow_across_mm": (1500, 6000),
          "bow_along_mm": (2500, 8000), "hem_width_mm": (10, 14), "hem_height_mm": (2.0, 3.0),
          "standing": "35 %", "tilt_deg": (-10, 20)}


def panel(seed: int) -> Task:
    rng = family_rng("panel", seed)
    seam_len = uniform(rng, 300, 1500, 0)
    curved = bool(rng.random() < 0.6)
    r_across = uniform(rng, 1500, 6000, 0) if curved else 0.0
    r_along = uniform(rng, 2500, 8000, 0) if curved and rng.random() < 0.5 else 0.0
    width = uniform(rng, 250, 600, 0)
    hem_w, hem_h = uniform(rng, 10, 14, 1), uniform(rng, 2.0, 3.0, 2)
    gap = uniform(rng, 0.8, 2.0, 1)
    sheet = float(rng.choice([0.7, 0.8, 1.0]))
    margin = uniform(rng, 40, 120, 0)
    standing = bool(rng.random() < 0.35)
    tilt = uniform(rng, -10, 20, 1) if not standing else uniform(rng, -15, 15, 1)
    yaw = uniform(rng, -8, 8, 1)
    if standing:
        target = (uniform(rng, 1150, 1330, 0), uniform(rng, -60, 60, 0), uniform(rng, 320, 650, 0))
    else:
        target = (uniform(rng, 720, 900, 0), uniform(rng, -60, 60, 0), uniform(rng, 450, 700, 0))
    length = seam_len + 2 * margin

    def z_of(x, y):
        z = np.zeros(np.broadcast(x, y).shape)
        if r_across:
            z = z + sm.bow_z(y, r_across, width / 2.0)
        if r_along:
            z = z + sm.bow_z(x, r_along, length / 2.0)
        return z

    y_seam = hem_w + gap
    xs_seam = steps(margin, length - margin, SEAM_STEP)
    xs = np.unique(np.concatenate([steps(0.0, margin, SEAM_STEP), xs_seam, steps(length - margin, length, SEAM_STEP)]))
    ys = sm.graded([(0.0, hem_w, 3.0), (hem_w, y_seam, 1.0), (y_seam, 60.0, 6.0), (60.0, width, 25.0)],
                   extra=[hem_w, y_seam])
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    sheet_mesh = sm.thicken(np.stack([X, Y, z_of(X, Y)], axis=-1), sheet, side=-1)
    edge = np.column_stack([steps(0.0, length, 20.0), np.zeros(len(steps(0.0, length, 20.0)))])
    hem = loft_hem_xy(edge, np.tile([0.0, 1.0], (len(edge), 1)), z_of, sm.hem_section(hem_w, hem_h))
    body = trimesh.util.concatenate([sheet_mesh, hem])
    pts = np.column_stack([xs_seam, np.full_like(xs_seam, y_seam), z_of(xs_seam, y_seam)])
    nrm = grad_normal(z_of, pts[:, 0], pts[:, 1])
    R = (STAND if standing else np.eye(3)) @ rot((tilt, 0.0, 0.0))
    R = rot((0.0, 0.0, -90.0 + yaw)) @ R if not standing else rot((0.0, 0.0, yaw)) @ R
    rpy = rpy_deg(R)
    xyz = centre_at(rot(rpy), pts, target)
    kind = ("curved" if curved else "flat") + (", standing" if standing else ", lying")
    params = {"seam_mm": seam_len, "panel_mm": [length, width], "bow_across_mm": r_across or None,
              "bow_along_mm": r_along or None, "hem_mm": [hem_w, hem_h], "seam_from_hem_step_mm": gap,
              "sheet_mm": sheet, "margin_mm": margin, "standing": standing, "tilt_deg": tilt, "yaw_deg": yaw,
              "seam_centre_world_mm": list(target)}
    seam = SeamSpec("hem", pts, nrm, f"hem seam on the panel, {gap:g} mm in from the {hem_h:g} mm hem step")
    return Task("panel", seed, body, (seam,), params, xyz, rpy,
                description=f"{kind} panel {length:.0f} x {width:.0f} mm with a {hem_w:g} x {hem_h:g} mm hem "
                            f"along one edge; {seam_len:.0f} mm seam at the foot of the hem step",
                body_frame="x along the hemmed edge, y across the panel from it, z up out of the sealed face")
