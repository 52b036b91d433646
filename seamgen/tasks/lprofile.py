"""Family `lprofile`: an L-profile (a sill or a rocker: a vertical wall, a floor flange
towards the robot, a top return and an edge flange) with an inside fillet of R5-12; the
seam runs in the middle of the fillet (its 45 deg point) over 0, 1 or 2 steps, where the
profile climbs or drops 10-30 mm over a ramp between two bends (cells/sill_step, its sizes
and steps drawn from the seed).

Body frame (mm) as cells/sill_step: x along the profile, y across (the wall is the plane
y = 0, its material at y < 0; the floor flange towards +y, the robot side), z up; z = 0 is
the floor flange's top face where the profile starts. The section keeps its y-z shape over
a step (a sheared sweep)."""

from __future__ import annotations

import math

import numpy as np

from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import SeamSpec, Task, family_rng, uniform
from seamgen.tasks.shapes import centre_at, fillet_vertex, path_length, planar_path, rot, rpy_deg, steps

SEAM_STEP, PATH_STEP, BEND_STEP, RAMP_STEP = 10.0, 20.0, 2.0, 5.0
MARGIN = 100.0  # body beyond the seam's ends
RANGES = {"seam_mm": (400, 1500), "wall_mm": (80, 150), "floor_mm": (80, 130), "fillet_radius_mm": (5, 12),
          "sheet_mm": (1.0, 1.5), "steps": "0 (25 %), 1 (50 %), 2 (25 %)", "rise_mm": "+-(10, 30)",
          "ramp_deg": (15, 30)}


def step_segments(rng, seam_len: float, n_steps: int):
    """The path pieces (planar_path) of the profile's run: flats, and per step a bend, a
    ramp and a bend back; the steps lie in the seam's middle 20-80 %. Also their facts."""
    at = np.sort(rng.uniform(0.2, 0.8, n_steps)) * seam_len + MARGIN
    segs, facts, s = [], [], 0.0
    for a in at:
        rise = uniform(rng, 10, 30, 1) * (1.0 if rng.random() < 0.6 else -1.0)
        ang = math.radians(uniform(rng, 15, 30, 1))
        r_max = 0.9 * abs(rise) / (2.0 * (1.0 - math.cos(ang)))
        r = round(uniform(rng, 0.4, 0.9, 2) * min(r_max, 150.0), 1)
        ramp = (abs(rise) - 2.0 * r * (1.0 - math.cos(ang))) / math.sin(ang)
        start = max(a, s + 30.0)
        sg = 1.0 if rise > 0 else -1.0
        segs += [("line", start - s), ("arc", r, sg * ang), ("line", ramp), ("arc", r, -sg * ang)]
        s = start + 2 * r * ang + ramp
        facts.append({"rise_mm": rise, "bend_radius_mm": r, "ramp_deg": round(math.degrees(ang), 1),
                      "starts_at_s_mm": round(float(start - MARGIN), 1)})
    total = seam_len + 2 * MARGIN
    segs.append(("line", max(total - s, MARGIN)))
    return segs, facts


def lprofile(seed: int) -> Task:
    rng = family_rng("lprofile", seed)
    seam_len = uniform(rng, 400, 1500, 0)
    wall_h, floor_w = uniform(rng, 80, 150, 0), uniform(rng, 80, 130, 0)
    top_w, edge_h = uniform(rng, 15, 30, 0), uniform(rng, 10, 20, 0)
    r_fillet, r_bend = uniform(rng, 5, 12, 1), uniform(rng, 2.5, 4, 1)
    sheet = uniform(rng, 1.0, 1.5, 1)
    n_steps = int(rng.choice([0, 1, 1, 2]))
    segs, facts = step_segments(rng, seam_len, n_steps)
    yaw = uniform(rng, 82, 98, 1)
    target = (uniform(rng, 900, 980, 0), uniform(rng, -50, 50, 0), uniform(rng, 900, 1030, 0))
    corners = [(-top_w, wall_h), (0.0, wall_h), (0.0, 0.0), (floor_w, 0.0), (floor_w, -edge_h)]
    prof = sm.fillet_polyline(corners, [r_bend, r_fillet, r_bend], max_seg=10.0, max_angle_deg=15.0)
    k = fillet_vertex(prof, np.array([r_fillet, r_fillet]) * (1.0 - math.sqrt(0.5)))  # the fillet's 45 deg point
    # body stations: flats every PATH_STEP, bends every BEND_STEP, ramps every RAMP_STEP
    bounds, s = [], 0.0
    for seg in segs:
        ln = seg[1] if seg[0] == "line" else abs(seg[1] * seg[2])
        step = PATH_STEP if seg[0] == "line" and ln > 2 * PATH_STEP else (BEND_STEP if seg[0] == "arc" else RAMP_STEP)
        bounds.append((s, s + ln, step))
        s += ln
    st = sm.graded(bounds)
    x, z, _ = planar_path(segs, st)
    grid = sm.sweep_profile(prof, np.column_stack([x, np.zeros_like(x), z]), [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    # grid normal = d/dpath x d/dprofile = +y on the wall, +z on the floor: the inside face
    body = sm.thicken(grid, sheet, side=-1)
    s_seam = MARGIN + steps(0.0, seam_len, SEAM_STEP)
    xs, zs, th = planar_path(segs, s_seam)
    pts = np.column_stack([xs, np.full_like(xs, prof[k, 0]), zs + prof[k, 1]])
    t_path = np.column_stack([np.cos(th), np.zeros_like(th), np.sin(th)])
    nrm = np.cross(t_path, np.array([0.0, math.sqrt(0.5), -math.sqrt(0.5)]))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    rpy = rpy_deg(rot((0.0, 0.0, yaw)))
    xyz = centre_at(rot(rpy), pts, target)
    params = {"seam_mm": seam_len, "wall_mm": wall_h, "floor_mm": floor_w, "top_return_mm": top_w,
              "edge_flange_mm": edge_h, "fillet_radius_mm": r_fillet, "bend_radius_mm": r_bend, "sheet_mm": sheet,
              "steps": facts, "body_length_mm": round(path_length(segs), 1), "yaw_deg": yaw,
              "seam_centre_world_mm": list(target)}
    seam = SeamSpec("fillet", pts, nrm, f"middle of the R{r_fillet:g} inside fillet; normal = the fillet's normal "
                                        "(wall / floor bisector, tilted on the ramps)")
    return Task("lprofile", seed, body, (seam,), params, xyz, rpy,
                description=f"L-profile ({wall_h:g} mm wall, {floor_w:g} mm floor, R{r_fillet:g} fillet) with "
                            f"{n_steps} step(s); {seam_len:.0f} mm seam in the fillet",
                body_frame="x along the profile, y across (wall plane y = 0, floor towards +y = the robot), z up")
