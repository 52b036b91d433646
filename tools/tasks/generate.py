"""Seeded generator of sealing tasks: a body mesh + a seam CSV (+ a JSON sidecar) each,
for the placement benchmark (benchmarks/placement.py) and anyone who wants bodies
without a cell file.

    python tools/tasks/generate.py OUT_DIR [--n 24] [--seed 0]

OUT_DIR/<task>/ receives body.stl|body.ply|body.obj (mm, or m where the sidecar says so),
seam.csv (always mm, body frame; docs/seam-csv.md) and task.json (kind, seed, units, up
axis, normals in the CSV or not, expected: reachable or unreachable, the checks), and
OUT_DIR/tasks.json lists them all. The same (n, seed) writes the same files; task i
depends only on (seed, i) and on its place in the balanced variant lists (units, up axis,
normals), so the first k tasks of --n 24 are the tasks of --n k only where those lists agree.

Kinds (cycled, so every kind is present from n = 5 on):
  flat        a panel lying flat with an upturned flange (L profile, bend radius 3-6 mm);
              seam on the panel 3 mm outside the bend; normals +z
  door        a door skin standing vertical (bow along its length) with a 12 x 2.4 mm hem
              strip along the bottom edge; seam 1 mm from the hem step; normals
              horizontal, to one side (-y of the model)
  tilted      the flat flange panel or the door hem panel tilted 20-60 deg about its length
  box         a closed solid (rounded box: vertical edges R 50-80, top edges R 20-35);
              seam along the top-edge fillet (around one corner) or on a face (side or top)
  arch        a wheel-arch-like curved seam: an L profile (tub band + inward lip) swept along
              an arc of R 300-450 mm in a vertical plane; seam on the band 3 mm from the bend;
              normals towards the arch centre
  long        deliberately unreachable for a KR 16: a 4 m seam (flat flange or door hem)

Arch seams are kept to 0.3-0.9 m (planning a concave arch costs `search` most).

Variants (balanced over the tasks, shuffled with the seed): about a quarter of the meshes
written in metres, a quarter modelled y up (the same body turned so that its up is +y),
half with normals in the CSV. Seam lengths 0.3-1.2 m (long: 4 m). Meshes <= 30k triangles.
Every seam is checked to lie on the written mesh within 0.5 mm (sheetmetal.check_cell)
and, where the intended normal is known, against the mesh's face normals.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "cells"))
import sheetmetal as sm

KINDS = ("flat", "door", "tilted", "box", "arch")
LONG_AT = (5, 17)  # indices of the deliberately unreachable tasks (when n is larger)
MAX_TRIANGLES = 30_000
SEAM_STEP_MM = 5.0  # seam CSV point spacing (seamgen resamples at process.spacing_mm anyway)
ARCH_MAX_MM = 900.0  # arch seams 0.3-0.9 m (the others 0.3-1.2 m): `search` on a 1 m arch takes ~100 s
ARCH_STATION_MM = 8.0  # arch sweep stations (the arch seam points sit on them: exactly on the mesh)
FORMATS = ("stl", "stl", "stl", "ply", "obj")  # mostly STL, the other two readers once in a while


# ----------------------------------------------------------------------------- helpers
def rot_x(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def steps(a: float, b: float, step: float) -> np.ndarray:
    n = max(1, math.ceil(abs(b - a) / step - 1e-9))
    return np.linspace(a, b, n + 1)


def l_profile(a_len: float, b_len: float, rb: float, seam_off: float, step_a: float, step_b: float):
    """An L sheet profile in (p0, p1): leg A from (0, a_len) down to the bend, a bend of
    radius rb (centre (-rb, rb), concave on the p0 < 0, p1 > 0 side), leg B from the bend
    to (-b_len, 0). A vertex sits exactly on leg A at p1 = rb + seam_off (the seam).
    Returns (profile (M, 2), index of the seam vertex)."""
    ys = np.unique(np.concatenate([steps(a_len, rb + seam_off, step_a), steps(rb + seam_off, rb, 1.5)]))[::-1]
    leg_a = np.column_stack([np.zeros_like(ys), ys])
    ang = np.radians(np.linspace(0.0, -90.0, 9))[1:]
    arc = np.column_stack([-rb + rb * np.cos(ang), rb + rb * np.sin(ang)])
    xs = np.unique(np.concatenate([steps(-rb, -min(b_len, rb + 10.0), 2.0), steps(-min(b_len, rb + 10.0), -b_len, step_b)]))[::-1]
    leg_b = np.column_stack([xs[1:], np.zeros(len(xs) - 1)])
    prof = np.vstack([leg_a, arc, leg_b])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(prof, axis=0), axis=1) > 1e-6])
    prof = prof[keep]
    i = int(np.argmin(np.abs(prof[:, 1] - (rb + seam_off)) + np.abs(prof[:, 0]) * 10))
    return prof, i


def sweep_solid(prof, origins, axis0, axis1, thickness):
    """Thin solid of the profile swept along the path (material away from the concave side
    for a right-handed (path, axis0, axis1)); returns (mesh, grid)."""
    grid = sm.sweep_profile(prof, origins, axis0, axis1)
    return sm.thicken(grid, thickness, side=+1), grid


def heightfield_solid(us, vs, w_of, thickness):
    """Sheet over the (u, v) grid at height w(u, v) (local frame), material below (-w)."""
    U, V = np.meshgrid(us, vs, indexing="ij")
    grid = np.stack([U, V, w_of(U, V)], axis=-1)
    return sm.thicken(grid, thickness, side=-1), grid


def transform(mesh: trimesh.Trimesh, R: np.ndarray, t=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    m = mesh.copy()
    m.apply_transform(T)
    return m


# ----------------------------------------------------------------------------- kinds
def flat_flange(rng, seam_len: float):
    """A panel lying flat (top face z = 0) with a flange up along y = 0 (model z up)."""
    rb = float(rng.uniform(3.0, 6.0))
    flange_h = float(rng.uniform(20.0, 40.0))
    width = float(rng.uniform(250.0, 500.0))
    thick = float(rng.choice([0.7, 0.8, 1.0]))
    margin = float(rng.uniform(30.0, 80.0))
    length = seam_len + 2 * margin
    off = 3.0
    # leg A = the panel (along +y), leg B = the flange (along +z): axis1 = y, axis0 = -z
    prof, _ = l_profile(width, flange_h, rb, off, 20.0, 8.0)
    st = max(20.0, length / 80.0)
    xs = steps(0.0, length, st)
    origins = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    body, _ = sweep_solid(prof, origins, np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]), thick)
    y_seam = rb + off
    x = steps(margin, length - margin, SEAM_STEP_MM)
    pts = np.column_stack([x, np.full_like(x, y_seam), np.zeros_like(x)])
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    info = {"panel_mm": [round(length, 1), round(width, 1)], "flange_mm": round(flange_h, 1),
            "bend_radius_mm": round(rb, 2), "sheet_mm": thick, "seam": f"on the panel {off:g} mm outside the bend"}
    return body, pts, nrm, info


def door_hem(rng, seam_len: float, standing: bool = True):
    """A door skin with a hem strip along its bottom edge. Local frame: u along the door,
    v up the door from the bottom edge, w out of the inner face (bow along u). Standing:
    u -> x, v -> z, w -> -y (normals horizontal, towards -y); else lying (w -> z)."""
    height = float(rng.uniform(350.0, 650.0))
    bow_r = max(float(rng.uniform(2000.0, 5000.0)), 1.5 * seam_len)  # a 4 m door stays a gentle bow
    hem_w, hem_h, thick = 12.0, 2.4, 0.8
    margin = float(rng.uniform(30.0, 80.0))
    length = seam_len + 2 * margin
    v_seam = hem_w + 1.0

    def w_of(U, V):
        return bow_r - np.sqrt(bow_r ** 2 - (U - length / 2) ** 2)  # bow along u; V unused

    st = max(12.0, length / 120.0)
    us = steps(0.0, length, st)
    vs = sm.graded([(0.0, hem_w, 4.0), (hem_w, v_seam, 1.0), (v_seam, 60.0, 6.0), (60.0, height, 30.0)])
    panel, _ = heightfield_solid(us, vs, w_of, thick)
    # hem strip: its top face hem_h above the panel, its bottom 0.3 mm inside the sheet
    hu = steps(0.0, length, st)
    hv = steps(0.0, hem_w, 3.0)
    hem, _ = heightfield_solid(hu, hv, lambda U, V: w_of(U, V) + hem_h, hem_h + 0.3)
    body = trimesh.util.concatenate([panel, hem])
    u = steps(margin, length - margin, SEAM_STEP_MM)
    w = w_of(u, 0.0)
    pts_l = np.column_stack([u, np.full_like(u, v_seam), w])
    dw = (u - length / 2) / np.sqrt(bow_r ** 2 - (u - length / 2) ** 2)
    nrm_l = unit(np.column_stack([-dw, np.zeros_like(u), np.ones_like(u)]))
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]) if standing else np.eye(3)
    body = transform(body, R)
    info = {"panel_mm": [round(length, 1), round(height, 1)], "bow_radius_mm": round(bow_r, 0),
            "hem_mm": [hem_w, hem_h], "sheet_mm": thick, "seam": "1 mm from the hem step",
            "standing": standing}
    return body, pts_l @ R.T, nrm_l @ R.T, info


def tilted(rng, seam_len: float, occurrence: int = 0):
    tilt = float(rng.uniform(20.0, 60.0))
    base = ("flat", "door")[occurrence % 2]
    if base == "flat":
        body, pts, nrm, info = flat_flange(rng, seam_len)
    else:
        body, pts, nrm, info = door_hem(rng, seam_len, standing=False)
    R = rot_x(tilt)
    info = {**info, "tilt_deg": round(tilt, 1), "tilted_panel": base}
    return transform(body, R), pts @ R.T, nrm @ R.T, info


def rounded_rect(a: float, b: float, r: float, n_long: int, n_short: int, n_arc: int) -> np.ndarray:
    """Closed rounded rectangle (half sizes a, b, corner radius r), counter-clockwise from
    the middle of the -y side, a fixed number of points for any (a, b, r)."""
    pts = []
    corners = [(a - r, -(b - r), -90.0), (a - r, b - r, 0.0), (-(a - r), b - r, 90.0), (-(a - r), -(b - r), 180.0)]
    # -y side from x = 0 to the (+x, -y) corner, then around
    pts += [(x, -b) for x in np.linspace(0.0, a - r, n_long // 2 + 1)[:-1]]
    for k, (cx, cy, a0) in enumerate(corners):
        for t in np.radians(np.linspace(a0, a0 + 90.0, n_arc + 1)):
            pts.append((cx + r * math.cos(t), cy + r * math.sin(t)))
        if k == 0:
            pts += [(a, y) for y in np.linspace(-(b - r), b - r, n_short + 1)[1:-1]]
        elif k == 1:
            pts += [(x, b) for x in np.linspace(a - r, -(a - r), n_long + 1)[1:-1]]
        elif k == 2:
            pts += [(-a, y) for y in np.linspace(b - r, -(b - r), n_short + 1)[1:-1]]
        else:
            pts += [(x, -b) for x in np.linspace(-(a - r), 0.0, n_long // 2 + 1)[1:-1]]
    P = np.asarray(pts)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-9])
    P = P[keep]
    if np.linalg.norm(P[-1] - P[0]) < 1e-9:
        P = P[:-1]
    return P


def box_solid(rng, seam_len: float, occurrence: int = 0):
    """A closed rounded box (bottom at z = 0) with the seam along the top-edge fillet
    (along the -y side, around the (+x, -y) corner, along the +x side) or on a face."""
    rv = float(rng.uniform(50.0, 80.0))
    rt = float(rng.uniform(20.0, 35.0))
    b = float(rng.uniform(150.0, 300.0))
    h = float(rng.uniform(200.0, 450.0))
    where = ("fillet", "side", "top")[occurrence % 3]
    arc_45 = (math.pi / 2) * (rv - rt * (1 - math.cos(math.pi / 4)))
    if where == "fillet":
        l3 = min(0.25 * seam_len, 2 * (b - rv) - 40.0)
        l1 = max(seam_len - arc_45 - l3, 50.0)
        a = rv + l1 / 2 + 60.0
    else:
        a = seam_len / 2 + rv + 60.0
        if where == "top":
            b = max(b, rt + 60.0)
    n_long = max(8, math.ceil(2 * (a - rv) / 25.0))
    n_short = max(4, math.ceil(2 * (b - rv) / 25.0))
    n_arc = 10
    ts = np.radians(np.arange(0.0, 90.0 + 1e-9, 7.5))  # 45 deg is one of them
    zs = [0.0, 0.5 * (h - rt), h - rt] + [h - rt + rt * math.sin(t) for t in ts[1:]]
    ds = [0.0, 0.0, 0.0] + [rt * (1 - math.cos(t)) for t in ts[1:]]
    sections = []
    for z, d in zip(zs, ds):
        P = rounded_rect(a - d, b - d, rv - d, n_long, n_short, n_arc)
        sections.append(np.column_stack([P, np.full(len(P), z)]))
    body = sm.loft_closed(np.asarray(sections))
    if where == "fillet":
        d45, z45 = rt * (1 - math.cos(math.pi / 4)), h - rt + rt * math.sin(math.pi / 4)
        A, B, r = a - d45, b - d45, rv - d45
        x0 = (a - rv) - l1
        line1 = np.column_stack([steps(x0, a - rv, 5.0), np.full(len(steps(x0, a - rv, 5.0)), -B)])
        ang = np.radians(np.linspace(-90.0, 0.0, n_arc + 1))
        arc = np.column_stack([(a - rv) + r * np.cos(ang), -(b - rv) + r * np.sin(ang)])
        y1 = -(b - rv) + l3
        line3 = np.column_stack([np.full(len(steps(-(b - rv), y1, 5.0)), A), steps(-(b - rv), y1, 5.0)])
        poly = np.vstack([line1[:-1], arc, line3[1:]])
        xy = sm.resample_polyline(poly, SEAM_STEP_MM)
        # horizontal outward normal: from the core rectangle (+-(a - rv), +-(b - rv))
        core = np.column_stack([np.clip(xy[:, 0], -(a - rv), a - rv), np.clip(xy[:, 1], -(b - rv), b - rv)])
        hz = unit(xy - core)
        pts = np.column_stack([xy, np.full(len(xy), z45)])
        nrm = unit(np.column_stack([hz * math.cos(math.pi / 4), np.full(len(xy), math.sin(math.pi / 4))]))
        desc = "along the top-edge fillet (45 deg point), around one vertical corner"
    elif where == "side":
        x = steps(-seam_len / 2, seam_len / 2, SEAM_STEP_MM)
        pts = np.column_stack([x, np.full_like(x, -b), np.full_like(x, 0.5 * h)])
        nrm = np.tile([0.0, -1.0, 0.0], (len(x), 1))
        desc = "on the -y side face at mid height"
    else:
        x = steps(-seam_len / 2, seam_len / 2, SEAM_STEP_MM)
        y = float(rng.uniform(-0.3, 0.3)) * (b - rt)
        pts = np.column_stack([x, np.full_like(x, y), np.full_like(x, h)])
        nrm = np.tile([0.0, 0.0, 1.0], (len(x), 1))
        desc = "on the top face"
    info = {"box_mm": [round(2 * a, 1), round(2 * b, 1), round(h, 1)], "edge_radii_mm": [round(rv, 1), round(rt, 1)],
            "seam_on": where, "seam": desc}
    return body, pts, nrm, info


def arch(rng, seam_len: float):
    """An L profile (tub band of depth 80-150 mm + an inward lip of 25-40 mm) swept along an
    arc of radius R in the x-z plane (centre at the origin); the seam on the band 3 mm from
    the bend at the station angles. Normals point at the arch centre."""
    R = float(rng.uniform(300.0, 450.0))
    depth = float(rng.uniform(80.0, 150.0))
    lip = float(rng.uniform(25.0, 40.0))
    rb = float(rng.uniform(3.0, 6.0))
    span = min(seam_len / R, math.radians(170.0))
    pad = math.radians(8.0)
    a0 = math.pi / 2 - span / 2
    n_st = max(20, math.ceil((span + 2 * pad) * R / ARCH_STATION_MM))
    ang = np.linspace(a0 - pad, a0 + span + pad, n_st + 1)
    radial = np.column_stack([np.cos(ang), np.zeros_like(ang), np.sin(ang)])
    prof, k = l_profile(depth, lip, rb, 3.0, 20.0, 8.0)
    body, grid = sweep_solid(prof, R * radial, radial, np.array([0.0, 1.0, 0.0]), 0.8)
    inside = (ang >= a0 - 1e-9) & (ang <= a0 + span + 1e-9)
    pts = grid[inside, k]
    nrm = -radial[inside]
    info = {"arch_radius_mm": round(R, 1), "span_deg": round(math.degrees(span), 1), "band_depth_mm": round(depth, 1),
            "lip_mm": round(lip, 1), "bend_radius_mm": round(rb, 2), "seam": "on the band 3 mm from the bend"}
    return body, pts, nrm, info


def build(kind: str, rng, seam_len: float, occurrence: int = 0):
    """(body mesh in mm, seam points (N, 3) mm, intended normals (N, 3), geometry facts);
    occurrence: how many tasks of this kind came before (cycles the sub-variants)."""
    if kind == "flat":
        return flat_flange(rng, seam_len)
    if kind == "door":
        return door_hem(rng, seam_len, standing=True)
    if kind == "tilted":
        return tilted(rng, seam_len, occurrence)
    if kind == "box":
        return box_solid(rng, seam_len, occurrence)
    if kind == "arch":
        return arch(rng, seam_len)
    raise ValueError(kind)


# ----------------------------------------------------------------------------- tasks
def plan_tasks(n: int, seed: int) -> list[dict]:
    """The task list (no files): id, kind, variants and the per-task seed."""
    master = np.random.default_rng(seed)
    units = np.array(["m"] * max(1, n // 4) + ["mm"] * (n - max(1, n // 4)))
    up = np.array(["y"] * max(1, n // 4) + ["z"] * (n - max(1, n // 4)))
    normals = np.array([True] * (n // 2) + [False] * (n - n // 2))
    master.shuffle(units)
    master.shuffle(up)
    master.shuffle(normals)
    fmt = master.choice(FORMATS, size=n)
    out, k = [], 0
    for i in range(n):
        if i in LONG_AT:
            kind, long = "long", True
        else:
            kind, long = KINDS[k % len(KINDS)], False
            k += 1
        occurrence = sum(1 for t in out if t["kind"] == kind)
        out.append({"index": i, "kind": kind, "occurrence": occurrence, "units": str(units[i]), "up": str(up[i]), "normals_in_csv": bool(normals[i]),
                    "format": str(fmt[i]), "task_seed": [seed, i], "long": long})
    return out


def make_task(spec: dict, out_dir: Path) -> dict:
    rng = np.random.default_rng(spec["task_seed"])
    if spec["long"]:
        seam_len = 4000.0
        base = "flat" if spec["index"] == LONG_AT[0] else "door"
        body, pts, nrm, info = build(base, rng, seam_len)
        info = {**info, "long_of": base}
    else:
        hi = ARCH_MAX_MM if spec["kind"] == "arch" else 1200.0
        seam_len = float(np.round(rng.uniform(300.0, hi), 0))
        body, pts, nrm, info = build(spec["kind"], rng, seam_len, spec["occurrence"])
    if spec["up"] == "y":  # the same body modelled y up: the model's up (+z) becomes +y
        R = rot_x(-90.0)
        body, pts, nrm = transform(body, R), pts @ R.T, nrm @ R.T
    name = f"t{spec['index']:02d}_{spec['kind']}"
    folder = out_dir / name
    folder.mkdir(parents=True, exist_ok=True)
    P = np.round(np.asarray(pts, float), 3)
    N = unit(nrm)
    ext = spec["format"]
    mesh_file = f"body.{ext}"
    scale = 1e-3 if spec["units"] == "m" else 1.0
    written = body.copy()
    written.apply_scale(scale)
    written.export(folder / mesh_file, file_type=ext)
    sm.write_seam_csv(folder / "seam.csv", P, np.round(N, 4) if spec["normals_in_csv"] else None,
                      seam_id="seam1" if spec["normals_in_csv"] else None,
                      comments=[f"{name}: {spec['kind']} task (tools/tasks/generate.py, seed {spec['task_seed']})",
                                "x,y,z in mm, body frame" + (", normals out of the material" if spec["normals_in_csv"] else
                                                             "; no normals (estimated from the mesh)")])
    loaded = trimesh.load(folder / mesh_file, force="mesh")
    loaded.apply_scale(1.0 / scale)
    chk = sm.check_cell(loaded, P, N, max_dist=0.5, max_tris=MAX_TRIANGLES)
    ok = bool(chk["seam_dist_ok"] and chk["triangles_ok"] and chk["normals_ok"] and chk["seam_no_duplicates"])
    length = sm.polyline_length(P)
    meta = {
        "task": name, "kind": spec["kind"], "variant": info.get("seam_on") or info.get("tilted_panel") or info.get("long_of"),
        "seed": spec["task_seed"], "units": spec["units"], "up_axis": spec["up"],
        "normals_in_csv": spec["normals_in_csv"], "files": {"body": mesh_file, "seam": "seam.csv"},
        "robot": "kr16", "expected": "unreachable" if spec["long"] else "reachable",
        "expected_why": ("a 4 m seam is longer than a KR 16 (reach ~1.6 m) can cover from one place" if spec["long"] else
                         "a 0.3-1.2 m seam on an open side of the body"),
        "seam_length_mm": round(length, 1), "seam_points": len(P),
        "mean_normal_model": [round(float(v), 3) for v in N.mean(0)],
        "bbox_mm": [round(float(v), 1) for v in loaded.extents], "triangles": len(loaded.faces),
        "geometry": info, "checks": chk, "checks_ok": ok,
    }
    (folder / "task.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def generate(out_dir, n: int = 24, seed: int = 0, quiet: bool = False) -> list[dict]:
    """Write n tasks into out_dir; returns their sidecars (with 'dir' added)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metas = []
    for spec in plan_tasks(n, seed):
        m = make_task(spec, out_dir)
        metas.append({**m, "dir": str(out_dir / m["task"])})
        if not quiet:
            c = m["checks"]
            print(f"{m['task']:12s} {m['units']:2s} up {m['up_axis']} normals {'yes' if m['normals_in_csv'] else 'no ':3s} "
                  f"{m['files']['body']:8s} {m['triangles']:6d} tris seam {m['seam_length_mm']:7.1f} mm  "
                  f"off-surface max {c['seam_max_dist_mm']:.4f} mm  normal dot min {c['normal_dot_min']:.3f}  "
                  f"{'ok' if m['checks_ok'] else 'CHECK FAILED'}", flush=True)
    index = {"generator": "tools/tasks/generate.py", "n": n, "seed": seed,
             "tasks": [{k: m[k] for k in ("task", "kind", "units", "up_axis", "normals_in_csv", "expected",
                                         "seam_length_mm", "triangles", "checks_ok")} for m in metas]}
    (out_dir / "tasks.json").write_text(json.dumps(index, indent=2) + "\n")
    bad = [m["task"] for m in metas if not m["checks_ok"]]
    if bad:
        raise RuntimeError(f"generated tasks fail their checks: {', '.join(bad)}")
    return metas


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--n", type=int, default=24, help="number of tasks (>= 20 covers every kind and variant)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    generate(args.out_dir, args.n, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
