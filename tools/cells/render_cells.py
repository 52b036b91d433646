"""Plan every example cell with the `search` planner and draw it in the world frame (mm).

    python tools/cells/render_cells.py                     # every cells/<name>/ with a cell.yaml
    python tools/cells/render_cells.py wheel_arch          # one cell
    python tools/cells/render_cells.py --cache /tmp/rc     # reuse / keep planned paths there

Writes docs/img/<name>.png and docs/img/<name>.json (the planner's metrics dict, as
`seamgen plan` reports it). Left: the body, the seam (red, green dot = start), the planned
TCP and flange paths, the robot's collision link meshes + gun + nozzle at the middle seam
sample (pale: at the first sample) and a riser under a robot whose base is above the floor.
Right: a section across the seam at the middle sample (body cut to a thin slab) with the
tool, and a scale bar. The drawing uses tools/cells/render_previews.py (mesh_layer, clip_box, render_scene).
Each cell plans for 10-30 s (search); drawing takes a few seconds.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

TOOLS = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(TOOLS))
HERE = os.path.join(ROOT, "cells")  # the example cells
sys.path.insert(0, TOOLS)
import render_previews as render  # noqa: E402

from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

OUT = os.path.join(ROOT, "docs", "img")
M2MM = 1000.0

ROBOT_RGB = (0.96, 0.55, 0.05)      # KUKA orange
BASE_RGB = (0.45, 0.46, 0.48)       # base link (foot), dark grey
GUN_RGB = (0.10, 0.50, 0.62)       # tool: teal gun, black nozzle (stands out on grey)
NOZZLE_RGB = (0.08, 0.08, 0.08)
RISER_RGB = (0.55, 0.57, 0.60)
GHOST_ALPHA = 0.22

# per cell: main camera (elev, azim) in the world and its zoom; close-up camera (elev, azim) in
# the section frame (x along the seam, z up, see section_frame), close-up half size and slab
# half width (mm)
VIEWS = {
    "door_inner": {"elev": 24, "azim": -48, "zoom": 0.9, "close": (12, 25), "half": 90, "slab": 15},
    "wheel_arch": {"elev": 12, "azim": -115, "zoom": 1.08, "close": (12, 25), "half": 300, "slab": 30},
    "roof_ditch": {"elev": 20, "azim": -125, "zoom": 0.95, "close": (12, 25), "half": 120, "slab": 12},
}


def _robot_name(name):
    """'KUKA KR 16-2' for a built-in robot, else the name as given."""
    from seamgen.robots.library import BUILTINS

    return BUILTINS[name][0].split(" (")[0] if name in BUILTINS else name


def cells_with_yaml():
    return sorted(n for n in os.listdir(HERE) if os.path.isfile(os.path.join(HERE, n, "cell.yaml")))


def plan_cell(name, cache=None):
    """(workcell, q (M, n), tcp (M, 4, 4), metrics) of the `search` plan, cached if asked."""
    from seamgen.plan.stage import plan
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, os.path.join(HERE, name, "cell.yaml"))
    path = os.path.join(cache, f"{name}.npz") if cache else None
    if path and os.path.exists(path):
        d = np.load(path, allow_pickle=False)
        return wc, d["q"], d["tcp"], json.loads(str(d["metrics"]))
    out = plan(wc, "search")
    q, tcp = out.trajectory["q"], out.trajectory.get("tcp", np.zeros((0, 4, 4)))
    metrics = json.loads(json.dumps(out.metrics, default=_jsonable))
    if path:
        os.makedirs(cache, exist_ok=True)
        np.savez(path, q=q, tcp=tcp, metrics=json.dumps(metrics))
    return wc, q, tcp, metrics


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def robot_meshes(wc, q):
    """[(name, trimesh in world mm)] of the chain links' collision meshes and the tool."""
    from seamgen.collision.scene import tool_meshes

    chain, robot = wc.chain, wc.robot
    P = chain.link_poses(np.asarray(q, float))
    out = []
    for name, m, T in zip(robot.link_names, robot.link_meshes, P):
        if m is None or not len(m.faces):
            continue
        mm = m.copy()
        mm.apply_transform(T)
        mm.apply_scale(M2MM)
        out.append((name, mm))
    flange = P[-1] @ robot.tip
    for name, m in tool_meshes(wc.cell.tool, chain.tcp).items():
        mm = m.copy()
        mm.apply_transform(flange)
        mm.apply_scale(M2MM)
        out.append((name, mm))
    return out


def _color(name):
    return {"gun": GUN_RGB, "nozzle": NOZZLE_RGB, "base_link": BASE_RGB}.get(name, ROBOT_RGB)


def _leg_at(wc, i):
    """(leg, index in the leg) of trajectory sample i (samples run leg after leg)."""
    for leg in wc.legs:
        if i < len(leg.s):
            return leg, i
        i -= len(leg.s)
    return wc.legs[-1], len(wc.legs[-1].s) - 1


def riser_mesh(wc):
    """A box from the floor to the robot base under its foot (None if the base is at z <= 0)."""
    import trimesh

    base = wc.chain.base
    z = base[2, 3] * M2MM
    if z <= 1.0:
        return None
    foot = wc.robot.link_meshes[0]
    if foot is not None:
        lo, hi = foot.bounds[0, :2] * M2MM - 60.0, foot.bounds[1, :2] * M2MM + 60.0
    else:
        lo, hi = np.array([-400.0, -400.0]), np.array([400.0, 400.0])
    box = trimesh.creation.box(bounds=[[lo[0], lo[1], -z], [hi[0], hi[1], 0.0]])
    box.apply_transform(_mm(base))  # base frame -> world: the box spans floor .. base
    return box


def _mm(T):
    T = np.array(T, float)
    T[:3, 3] *= M2MM
    return T


def section_frame(point, tangent, normal):
    """World <- section frame (4x4, mm): origin at `point`, x = seam tangent, z = world up
    made orthogonal to x (the surface normal if the seam runs vertically)."""
    x = tangent / np.linalg.norm(tangent)
    up = np.array([0.0, 0.0, 1.0])
    if abs(up @ x) > 0.9:
        up = normal
    z = up - (up @ x) * x
    z /= np.linalg.norm(z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, point
    return T


def _nice(x):
    """Largest of 1, 2, 5 x 10^k not above x (scale bars)."""
    e = 10.0 ** np.floor(np.log10(x))
    return float(max(m * e for m in (1, 2, 5) if m * e <= x))


def _to(T_inv, P):
    return P @ T_inv[:3, :3].T + T_inv[:3, 3]


def render_one(name, cache=None):
    wc, q, tcp, metrics = plan_cell(name, cache)
    cam = VIEWS.get(name, {"elev": 25, "azim": -125, "close": (12, 25), "half": 150, "slab": 20})
    view = render._view_dir(cam["elev"], cam["azim"])
    cview = render._view_dir(*cam["close"])

    body = wc.body.copy()
    body.apply_scale(M2MM)
    seam = np.concatenate([leg.surface for leg in wc.legs]) * M2MM
    ends = [(seam[0], {"color": "lime", "edgecolors": "k", "s": 30}),
            (seam[-1], {"color": "black", "s": 30})]
    seam_line = (seam, {"color": "red", "lw": 2.6, "zorder": 5})
    layers = [render.mesh_layer(body, view, max_faces=40000, max_edge=80.0)]
    lines, markers = [seam_line], list(ends)
    inset = None
    mid = len(q) // 2 if len(q) else None
    if mid is not None:
        for nm, m in robot_meshes(wc, q[0]):          # faint: first sample
            layers.append(render.mesh_layer(m, view, _color(nm), alpha=GHOST_ALPHA, cluster=8.0))
        at_mid = robot_meshes(wc, q[mid])
        for nm, m in at_mid:                           # solid: middle sample
            layers.append(render.mesh_layer(m, view, _color(nm), max_edge=60.0,
                                            cluster=None if nm in ("gun", "nozzle") else 6.0))
        path = tcp[:, :3, 3] * M2MM
        fl = wc.chain.flange(q)[:, :3, 3] * M2MM
        tcp_line = (path, {"color": "tab:blue", "lw": 1.0, "zorder": 6})
        fl_line = (fl, {"color": "purple", "lw": 1.0, "ls": "--", "zorder": 6})
        lines += [tcp_line, fl_line]
        markers.append((path[mid], {"color": "tab:blue", "s": 18}))
        # close-up: section across the seam at the middle sample, in the section frame
        leg, k = _leg_at(wc, mid)
        S = section_frame(leg.surface[k] * M2MM, leg.tangent[k], leg.normal[k])
        Si = np.linalg.inv(S)
        hs, sl = float(cam["half"]), float(cam["slab"])
        slab = (np.array([-sl, -hs, -hs]), np.array([sl, hs, hs]))
        box = (np.array([-hs, -hs, -hs]), np.array([hs, hs, hs]))
        b_loc = body.copy()
        b_loc.apply_transform(Si)
        ilayers = []
        for nm, m, bx, edge in [("body", b_loc, slab, hs / 15)] + [
                (nm, m, box, hs / 15) for nm, m in at_mid]:
            if nm != "body":
                m = m.copy()
                m.apply_transform(Si)
            cut = render.clip_box(m, *bx)
            if cut is not None:
                rgb = render.BODY_RGB if nm == "body" else _color(nm)
                ilayers.append(render.mesh_layer(cut, cview, rgb, max_edge=edge))
        inside = lambda P, bx: P[np.all((P >= bx[0]) & (P <= bx[1]), axis=1)]  # noqa: E731
        ilines = [(inside(_to(Si, seam), slab), seam_line[1]),
                  (inside(_to(Si, path), slab), {**tcp_line[1], "lw": 1.4})]
        bar = _nice(hs / 2)
        p0 = np.array([0.0, -0.9 * hs, -0.9 * hs])
        ilines.append((np.array([p0, p0 + [0, bar, 0]]), {"color": "k", "lw": 2.0, "zorder": 7}))
        inset = {"layers": ilayers, "lines": [l for l in ilines if len(l[0]) > 1],
                 "markers": [(np.zeros(3), {"color": "red", "s": 22})],
                 "texts": [(p0 + [0, 0, 0.04 * hs], f"{bar:g} mm", {})],
                 "limits": box, "elev": cam["close"][0], "azim": cam["close"][1],
                 "zoom": cam.get("close_zoom", 1.7), "axis_off": True, "rect": (0.62, 0.10, 0.38, 0.78),
                 "title": (f"section across the seam at s = {leg.s[k] * M2MM:.0f} mm\n"
                           f"(body cut to a {2 * sl:.0f} mm slab, robot at the middle sample)")}
    riser = riser_mesh(wc)
    if riser is not None:
        layers.append(render.mesh_layer(riser, view, RISER_RGB, max_edge=150.0))

    tool = wc.cell.tool
    robot = _robot_name(str(wc.cell.robot))
    length = sum(leg.length for leg in wc.legs) * M2MM
    ok = "ok" if all(metrics.get("gates", {}).values()) else "FAIL"
    title = (f"{name}: {robot}, search plan {ok}, min clearance {metrics.get('min_clearance_mm')} mm"
             f" (world frame, mm)")
    legend = [
        Patch(color=render.shade(np.array([[0, 0, 1.0]]), np.array([0, 0, 1.0]))[0], label="body"),
        Line2D([], [], color="red", lw=2.6, label=f"seam ({length:.0f} mm)"),
        Line2D([], [], color="tab:blue", lw=1.0, label="planned TCP path"),
        Line2D([], [], color="purple", lw=1.0, ls="--", label="flange path"),
        Patch(color=ROBOT_RGB, label="robot at the middle sample"),
        Patch(color=1.0 - GHOST_ALPHA * (1.0 - np.array(ROBOT_RGB)), label="robot at the seam start"),
        Patch(color=GUN_RGB, label=f"gun + nozzle ({tool.nozzle_length_mm:g} mm)"),
    ]
    if riser is not None:
        legend.append(Patch(color=RISER_RGB, label=f"riser ({wc.chain.base[2, 3] * M2MM:.0f} mm)"))
    os.makedirs(OUT, exist_ok=True)
    png = os.path.join(OUT, f"{name}.png")
    render.render_scene(png, layers, lines, markers, elev=cam["elev"], azim=cam["azim"], title=title,
                        size_px=(1000, 750), floor_z=0.0, legend=legend, max_kb=390,
                        focal_length=cam.get("focal_length"), zoom=cam.get("zoom", 1.0),
                        inset=inset, main_rect=(0.0, 0.08, 0.62, 0.87), legend_ncol=4)
    with open(os.path.join(OUT, f"{name}.json"), "w") as fh:
        json.dump(metrics, fh, indent=2)
        fh.write("\n")
    return png, metrics


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cells", nargs="*", help="cell folder names (default: all with a cell.yaml)")
    ap.add_argument("--cache", help="folder to keep planned paths in and reuse them from")
    a = ap.parse_args(argv)
    for name in a.cells or cells_with_yaml():
        png, m = render_one(name, a.cache)
        print(f"{png}: {os.path.getsize(png) // 1024} kB, min clearance {m.get('min_clearance_mm')} mm, "
              f"collisions {m.get('collisions')}, wall {m.get('wall_s')} s")


if __name__ == "__main__":
    main()
