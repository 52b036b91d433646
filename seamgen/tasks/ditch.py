"""Family `ditch`: roof ditches and channels. A U-channel (inner width 22-32 mm, 10-18 mm
deep, bottom radius 3-5 mm) swept straight or along a gentle longitudinal arc (convex
upward, like a roof line); the seam runs along the channel bottom. Two variants: a roof
ditch (cells/roof_ditch: a side-frame flange on one side, a rising roof strip on the other)
and a channel pressed into a flat sheet, one or two parallel channels (two seams).

Body frame (mm): x along the channel (origin at its middle, the top of the arc), y across
(the robot side y < 0; the roof strip, or the second channel, towards +y), z up; z = 0 is
the first channel's bottom at the middle."""

from __future__ import annotations

import numpy as np

from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import SeamSpec, Task, family_rng, uniform
from seamgen.tasks.shapes import centre_at, fillet_vertex, rot, rpy_deg, steps

T = 0.8
SEAM_STEP, PATH_STEP = 10.0, 15.0
RANGES = {"seam_mm": (400, 1600), "inner_width_mm": (22, 32), "depth_mm": (10, 18), "bottom_radius_mm": (3, 5),
          "arc_radius_mm": (3000, 12000), "variant": "ditch 50 % / channel 50 % (a third of them with two channels)",
          "channel_pitch_mm": (150, 280)}


def ditch_profile(hw, d1, d2, fw, rb, xs):
    """Side-frame skin -> round-over -> flange -> wall down -> bottom (a vertex at xs) -> wall
    up -> round-over -> roof strip with a cross crown (cells/roof_ditch's section)."""
    corners = [(-hw - fw - 15.0, -80.0), (-hw - fw - 9.0, -30.0), (-hw - fw, d1 - 2.0), (-hw, d1), (-hw, 0.0),
               (xs, 0.0), (hw, 0.0), (hw, d2), (hw + 120.0, d2 + 25.0), (hw + 300.0, d2 + 37.0)]
    return sm.fillet_polyline(corners, [40.0, 6.0, 2.5, rb, 0.0, rb, 5.0, 1500.0], max_seg=12.0, max_angle_deg=12.0)


def channel_profile(hw, d, rb, rt, xs, side, pitch, n):
    """A flat sheet at height d with n U-channels `pitch` apart (bottom vertices at xs, xs +
    pitch), `side` mm of sheet beyond the outer channels."""
    corners = [(-hw - side, d)]
    radii = []
    for i in range(n):
        o = i * pitch
        corners += [(o - hw, d), (o - hw, 0.0), (o + xs, 0.0), (o + hw, 0.0), (o + hw, d)]
        radii += [rt, rb, 0.0, rb, rt]
    corners.append(((n - 1) * pitch + hw + side, d))
    return sm.fillet_polyline(corners, radii, max_seg=12.0, max_angle_deg=12.0)


def ditch(seed: int) -> Task:
    rng = family_rng("ditch", seed)
    variant = "ditch" if rng.random() < 0.5 else "channel"
    n = 2 if variant == "channel" and rng.random() < 1 / 3 else 1
    seam_len = uniform(rng, 400, 1600 if n == 1 else 1000, 0)
    hw = uniform(rng, 11, 16, 1)
    depth = uniform(rng, 10, 18, 1)
    rb = uniform(rng, 3, 5, 1)
    xs = round(uniform(rng, -0.6, 0.6, 2) * (hw - 8.0), 2)  # the nozzle (R6) keeps >= 2 mm from the walls
    r_arc = uniform(rng, 3000, 12000, 0) if rng.random() < 0.6 else 0.0
    roll = uniform(rng, -8, 8, 1)
    yaw = uniform(rng, 82, 98, 1)
    target = (uniform(rng, 780, 950, 0), uniform(rng, -50, 50, 0), uniform(rng, 500, 670, 0))
    pitch = uniform(rng, 150, 280, 0) if n == 2 else 0.0
    if variant == "ditch":
        fw, d2 = uniform(rng, 18, 28, 1), round(depth + uniform(rng, 0, 3, 1), 1)
        prof = ditch_profile(hw, depth, d2, fw, rb, xs)
        shape = {"flange_mm": fw, "depth_roof_side_mm": d2}
    else:
        side, rt = uniform(rng, 60, 150, 0), uniform(rng, 3, 6, 1)
        prof = channel_profile(hw, depth, rb, rt, xs, side, pitch, n)
        shape = {"sheet_beyond_mm": side, "top_radius_mm": rt, "channels": n, "pitch_mm": pitch or None}
    ks = [fillet_vertex(prof, (xs + i * pitch, 0.0)) for i in range(n)]
    margin = 50.0
    half = seam_len / 2 + margin
    s_body = sm.graded([(-half, half, PATH_STEP)])
    s_seam = steps(-seam_len / 2, seam_len / 2, SEAM_STEP)
    if r_arc:
        o, _, up = sm.arc_frames(s_body, r_arc)
        os_, _, ups = sm.arc_frames(s_seam, r_arc)
    else:
        o = np.column_stack([s_body, np.zeros_like(s_body), np.zeros_like(s_body)])
        up = np.tile([0.0, 0.0, 1.0], (len(s_body), 1))
        os_ = np.column_stack([s_seam, np.zeros_like(s_seam), np.zeros_like(s_seam)])
        ups = np.tile([0.0, 0.0, 1.0], (len(s_seam), 1))
    grid = sm.sweep_profile(prof, o, [0.0, 1.0, 0.0], up)
    body = sm.thicken(grid, T, side=-1)  # grid normal +z on the top face, the material below
    seams = []
    for i, k in enumerate(ks):
        pts = os_ + prof[k, 0] * np.array([0.0, 1.0, 0.0]) + prof[k, 1] * ups
        sid = "ditch" if n == 1 else f"ditch{i + 1}"
        seams.append(SeamSpec(sid, pts, ups.copy(), f"{variant} bottom, {xs:+g} mm off the centreline; normal = up"))
    allp = np.vstack([s.points for s in seams])
    rpy = rpy_deg(rot((0.0, 0.0, yaw)) @ rot((roll, 0.0, 0.0)))
    xyz = centre_at(rot(rpy), allp, target)
    params = {"variant": variant, "seam_mm": seam_len, "inner_width_mm": round(2 * hw, 1), "depth_mm": depth,
              "bottom_radius_mm": rb, "seam_off_centre_mm": xs, "arc_radius_mm": r_arc or None, **shape,
              "roll_deg": roll, "yaw_deg": yaw, "seam_centre_world_mm": list(target), "profile_points": len(prof)}
    what = "roof ditch" if variant == "ditch" else ("channel" if n == 1 else "two channels")
    return Task("ditch", seed, body, tuple(seams), params, xyz, rpy,
                description=f"{what} {2 * hw:.0f} mm wide, {depth:g} mm deep, "
                            + (f"along an R{r_arc:.0f} arc" if r_arc else "straight")
                            + f"; {seam_len:.0f} mm seam along the bottom" + (" of each" if n == 2 else ""),
                body_frame="x along the channel (origin at its middle), y across (robot side y < 0), z up")
