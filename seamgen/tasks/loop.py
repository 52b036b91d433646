"""Family `loop`: a closed seam around an opening (a window, a tailgate or hatch aperture):
a flat or gently bowed panel with a rounded-rectangle opening whose edge is turned down
into a flange; the seam runs all the way round on the panel top, a few mm outside the
flange bend, and ends where it started (it starts anywhere on the loop and runs either way).

Body frame (mm): origin = centre of the opening, x along its long side, y along its short
side, z up out of the sealed face (z = 0 at the opening's centre before the bow). The panel
lies flat (a hatch on a fixture, normals up) or stands (a side-panel window, normals
horizontal towards the robot), tilted by a few degrees."""

from __future__ import annotations

import math

import numpy as np

from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import SeamSpec, Task, family_rng, uniform
from seamgen.tasks.shapes import (centre_at, fillet_vertex, grad_normal, ring_surface, rot, rounded_rect_outline,
                                  rpy_deg)

SEAM_STEP = 10.0
STAND = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # as panel: normal -> world -x
RANGES = {"perimeter_mm": (1000, 3000), "aspect": (1.2, 2.4), "corner_radius_mm": (30, 130),
          "flange_mm": (12, 25), "margin_mm": (60, 140), "bow_mm": (2500, 8000), "standing": "40 %"}


def loop(seed: int) -> Task:
    rng = family_rng("loop", seed)
    perimeter = uniform(rng, 1000, 3000, 0)
    aspect = uniform(rng, 1.2, 2.4, 2)
    rc = uniform(rng, 30, 130, 0)
    flange_h = uniform(rng, 12, 25, 1)
    rb = uniform(rng, 2.5, 5.0, 1)
    gap = uniform(rng, 6, 15, 1)  # seam from the flange bend's end
    margin = uniform(rng, 60, 140, 0)
    sheet = float(rng.choice([0.7, 0.8, 1.0]))
    r_bow = uniform(rng, 2500, 8000, 0) if rng.random() < 0.5 else 0.0
    standing = bool(rng.random() < 0.4)
    tilt = uniform(rng, -10, 10, 1)
    yaw = uniform(rng, -10, 10, 1)
    clockwise = bool(rng.random() < 0.5)  # seen from the sealed side
    start = uniform(rng, 0.0, 1.0, 3)  # where on the loop it starts, a share of the stations from the -y side
    if standing:
        target = [uniform(rng, 1150, 1330, 0), uniform(rng, -50, 50, 0), uniform(rng, 350, 650, 0)]
    else:
        target = [uniform(rng, 850, 980, 0), uniform(rng, -50, 50, 0), uniform(rng, 450, 670, 0)]
    # the seam is the outline offset by rho_s = rb + gap; its perimeter fixes the opening:
    # perimeter = 4 (A + B) - (8 - 2 pi) rs with A = aspect B (A, B: the seam's half sizes,
    # rs = rc + rho_s its corner radius); a corner radius beyond the opening's half size shrinks
    rho_s = rb + gap
    for _ in range(2):
        B = (perimeter + (8 - 2 * math.pi) * (rc + rho_s)) / (4 * (1 + aspect))
        b = B - rho_s
        rc = min(rc, round(b - 10.0, 0))
    a, b = round(aspect * B - rho_s, 1), round(b, 1)  # the opening's half sizes
    # (offset from the opening's edge, height): the panel inward to the edge, the bend, the
    # flange down; a vertex at the seam's offset
    prof = sm.fillet_polyline([(rho_s + margin, 0.0), (rho_s, 0.0), (0.0, 0.0), (0.0, -flange_h)], [0.0, rb],
                              max_seg=8.0, max_angle_deg=15.0)
    fillet_vertex(prof, (rho_s, 0.0))  # the seam lies on a profile vertex: exactly on the mesh

    def z_of(x, y):
        return sm.bow_z(y, r_bow, 0.0) if r_bow else np.zeros(np.broadcast(x, y).shape)

    # stations: the seam spaced SEAM_STEP along the sides and round the corners
    out, nout = rounded_rect_outline(a, b, rc, SEAM_STEP, SEAM_STEP * rc / (rc + rho_s))
    V, F = ring_surface(out, nout, prof, z_of)
    body = sm.thicken_surface(V, F, sheet, side=-1)
    xy = np.roll(out + rho_s * nout, -int(start * len(out)), axis=0)
    if clockwise:
        xy = np.vstack([xy[:1], xy[:0:-1]])
    pts = np.column_stack([xy, z_of(xy[:, 0], xy[:, 1])])
    pts = np.vstack([pts, pts[:1]])  # closed: ends where it starts
    nrm = grad_normal(z_of, pts[:, 0], pts[:, 1])
    R = rot((tilt, 0.0, 0.0))
    R = rot((0.0, 0.0, yaw)) @ STAND @ R if standing else rot((0.0, 0.0, -90.0 + yaw)) @ R
    rpy = rpy_deg(R)
    if standing:  # the panel's lower edge 150 mm above the floor at least
        target[2] = max(target[2], round(b + rho_s + margin + 150.0, 0))
    xyz = centre_at(rot(rpy), pts, target)
    params = {"perimeter_mm": perimeter, "opening_mm": [round(2 * a, 1), round(2 * b, 1)], "corner_radius_mm": rc,
              "flange_mm": flange_h, "bend_radius_mm": rb, "seam_from_bend_mm": gap, "margin_mm": margin,
              "sheet_mm": sheet, "bow_mm": r_bow or None, "standing": standing, "tilt_deg": tilt, "yaw_deg": yaw,
              "clockwise": clockwise, "start_share": start, "seam_centre_world_mm": list(target)}
    seam = SeamSpec("loop", pts, nrm, f"closed loop {rho_s:g} mm outside the opening's edge, "
                                      + ("clockwise" if clockwise else "counter-clockwise") + " seen from above it")
    kind = ("bowed" if r_bow else "flat") + (", standing" if standing else ", lying")
    return Task("loop", seed, body, (seam,), params, xyz, rpy,
                description=f"{kind} panel round a {2 * a:.0f} x {2 * b:.0f} mm opening (corners R{rc:g}, "
                            f"{flange_h:g} mm flange turned down); closed {perimeter:.0f} mm seam round it",
                body_frame="origin = opening centre, x along its long side, y along its short side, z up out "
                           "of the sealed face")
