"""Quick matplotlib (Agg) preview of a cell: body mesh + seam (+ optional robot lines).

    python tools/cells/render_previews.py                      # renders all cells/<name>/preview.png
    python tools/cells/render_previews.py door_inner           # one cell

API: render_cell(body_stl, seam_csv, out_png, body_xyz_mm=(0, 0, 0), extra_segments=None)
     render_scene(out_png, layers, lines, markers, ...), layers from mesh_layer(mesh, view):
     the general scene (tools/cells/render_cells.py draws robot + tool + body in the world with it)
"""
from __future__ import annotations

import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

HERE = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "cells")

# per-cell default view (elev, azim) used by the command line entry point
VIEWS = {"door_inner": (38, -62), "wheel_arch": (-18, 65), "roof_ditch": (22, -28)}
# close-up crops (body frame, mm) + view for preview_detail.png
DETAILS = {
    "door_inner": (((850, -10, -10), (1010, 150, 80)), (42, -125)),
    "wheel_arch": (((-260, -20, 220), (260, 270, 520)), (-35, 70)),
    "roof_ditch": (((-60, -120, -100), (320, 120, 80)), (30, -60)),
}


def read_seam_csv(path):
    """Return (points (N,3), normals (N,3) or None) from a seam CSV."""
    with open(path) as fh:
        rows = [r for r in fh if r.strip() and not r.lstrip().startswith("#")]
    rd = csv.DictReader(rows)
    data = list(rd)
    P = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in data])
    N = None
    if data and "nx" in data[0]:
        N = np.array([[float(r["nx"]), float(r["ny"]), float(r["nz"])] for r in data])
    return P, N


def _view_dir(elev, azim):
    e, a = np.radians(elev), np.radians(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


BODY_RGB = (0.72, 0.76, 0.82)
_LIGHT = np.array([0.35, -0.45, 0.82]) / np.linalg.norm([0.35, -0.45, 0.82])


def shade(fn, view, base=BODY_RGB):
    """Face colours (T, 3): headlight (view direction) + key light, so every visible face
    gets some shading."""
    s = 0.25 + 0.45 * np.clip(fn @ view, 0.0, 1.0) + 0.35 * np.clip(fn @ _LIGHT, 0.0, 1.0)
    return np.clip(s[:, None] * np.asarray(base, float)[None, :], 0, 1)


def cull_faces(V, F, fn, view, crop=None, max_faces=None):
    """Drop back faces (thin shells!), faces outside `crop` and, if more than `max_faces`
    remain, every k-th face only (deterministic decimation). Returns (F, fn)."""
    vis = fn @ view > 0.0
    if crop is not None:
        c = V[F].mean(axis=1)
        vis &= np.all((c >= np.asarray(crop[0])) & (c <= np.asarray(crop[1])), axis=1)
    F, fn = F[vis], fn[vis]
    if max_faces and len(F) > max_faces:
        k = int(np.ceil(len(F) / max_faces))
        F, fn = F[::k], fn[::k]
    return F, fn


def cluster_decimate(V, F, cell):
    """Vertex-clustering decimation (grid `cell`, same units as V) for closed robot/tool
    meshes: vertices in one grid cell merge to their mean, collapsed faces go.
    Returns (V, F, face normals)."""
    V = np.asarray(V, float)
    key = np.floor(V / cell).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    cnt = np.bincount(inv)
    Vn = np.zeros((len(cnt), 3))
    np.add.at(Vn, inv, V)
    Vn /= cnt[:, None]
    Fn = inv[np.asarray(F)]
    keep = (Fn[:, 0] != Fn[:, 1]) & (Fn[:, 1] != Fn[:, 2]) & (Fn[:, 0] != Fn[:, 2])
    Fn = Fn[keep]
    Fn = Fn[np.unique(np.sort(Fn, axis=1), axis=0, return_index=True)[1]]
    n = np.cross(Vn[Fn[:, 1]] - Vn[Fn[:, 0]], Vn[Fn[:, 2]] - Vn[Fn[:, 0]])
    ln = np.linalg.norm(n, axis=1)
    ok = ln > 1e-12
    return Vn, Fn[ok], n[ok] / ln[ok, None]


def _clip_tris(tri, n, d):
    """Keep the part of triangles (T, 3, 3) with n . p >= d; winding kept, cut polygons
    fanned back into triangles."""
    side = tri @ n - d                                   # (T, 3)
    inside = side >= 0
    keep = [tri[inside.all(axis=1)]]
    for t, sd in zip(tri[inside.any(axis=1) & ~inside.all(axis=1)],
                     side[inside.any(axis=1) & ~inside.all(axis=1)]):
        poly = []
        for i in range(3):                               # Sutherland-Hodgman, one plane
            j = (i + 1) % 3
            if sd[i] >= 0:
                poly.append(t[i])
            if (sd[i] >= 0) != (sd[j] >= 0):
                poly.append(t[i] + (t[j] - t[i]) * (sd[i] / (sd[i] - sd[j])))
        keep += [np.array([[poly[0], poly[k], poly[k + 1]]]) for k in range(1, len(poly) - 1)]
    return np.concatenate(keep)


def clip_box(mesh, lo, hi):
    """The part of a triangle mesh inside the axis-aligned box lo..hi, cut exactly at the box
    faces (open cuts, no caps): section views. None if nothing is inside."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    tri = np.asarray(mesh.triangles, float)
    tri = tri[np.all((tri.max(axis=1) >= lo) & (tri.min(axis=1) <= hi), axis=1)]
    for k in range(3):
        for sign, bound in ((1.0, lo[k]), (-1.0, hi[k])):
            if not len(tri):
                return None
            n = np.zeros(3)
            n[k] = sign
            tri = _clip_tris(tri, n, sign * bound)
    if not len(tri):
        return None
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    tri = tri[area > 1e-12]
    return trimesh.Trimesh(tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3), process=False)


def mesh_layer(mesh, view, rgb=BODY_RGB, alpha=1.0, crop=None, max_faces=None, cluster=None,
               max_edge=None):
    """Visible, shaded triangles of a trimesh (world, mm): dict(tris (T,3,3), rgba (T,4)).
    alpha < 1 makes a "ghost": colour faded toward white by alpha, drawn behind the
    opaque layers (painter's-algorithm translucency shows every triangle edge).
    cluster : optional vertex-clustering cell (mm) applied first (robot links)
    max_edge: split longer triangle edges first (mm): big flat triangles next to small ones
              are depth-sorted wrongly by matplotlib (one depth per triangle)"""
    V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces)
    if cluster:
        V, F, fn = cluster_decimate(V, F, cluster)
    else:
        fn = np.asarray(mesh.face_normals, float)
    if max_edge:
        F, fn = cull_faces(V, F, fn, view)          # cull first: fewer faces to split
        fid = np.arange(len(F))
        V, F, idx = trimesh.remesh.subdivide_to_size(V, F, max_edge, max_iter=20, return_index=True)
        fn = fn[fid[idx]]
    F, fn = cull_faces(V, F, fn, view, crop, max_faces)
    rgba = np.concatenate([shade(fn, view, rgb), np.full((len(F), 1), float(alpha))], axis=1)
    if alpha < 1.0:  # "ghost": pale and opaque, drawn behind everything (no depth sorting)
        rgba[:, :3] = 1.0 - alpha * (1.0 - rgba[:, :3])
        rgba[:, 3] = 1.0
        return {"tris": V[F], "rgba": rgba, "ghost": True}
    return {"tris": V[F], "rgba": rgba}


def draw_scene(ax, layers, lines=(), markers=(), elev=30.0, azim=-60.0, floor_z=None,
               limits=None, focal_length=None, zoom=1.0, labels=True, axis_off=False, texts=()):
    """Draw into one 3D axes (see render_scene); axis_off hides panes, ticks and labels;
    texts: list of ((3,) point, string, ax.text kwargs)."""
    ax.computed_zorder = False
    pts_all = [np.zeros((0, 3))]
    for zorder, group in ((0.5, [l for l in layers if l.get("ghost")]),
                          (1, [l for l in layers if not l.get("ghost")])):
        if not group:
            continue
        tris = np.concatenate([l["tris"] for l in group])
        rgba = np.concatenate([l["rgba"] for l in group])
        pc = Poly3DCollection(tris, facecolors=rgba, edgecolors=rgba, linewidths=0.25,
                              antialiased=False)
        pc.set_zorder(zorder)
        ax.add_collection3d(pc)
        pts_all.append(tris.reshape(-1, 3))
    for pts, kw in lines:
        pts = np.asarray(pts, float)
        kw = {"zorder": 5, **kw}
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], **kw)
        pts_all.append(pts)
    for p, kw in markers:
        kw = {"zorder": 6, "depthshade": False, "s": 25, **kw}
        ax.scatter(*np.asarray(p, float), **kw)
    for p, txt, kw in texts:
        ax.text(*np.asarray(p, float), txt, **{"fontsize": 8, "zorder": 7, **kw})
    if limits is not None:
        lo, hi = np.array(limits[0], float), np.array(limits[1], float)
    else:
        allp = np.concatenate(pts_all)
        lo, hi = allp.min(0), allp.max(0)
    if floor_z is not None:
        lo[2] = min(lo[2], floor_z)
    # equal scaling on all axes; very flat axes are padded to 25 % of the largest
    rng = np.maximum(hi - lo, 0.25 * (hi - lo).max()) * 1.04
    ctr = 0.5 * (lo + hi)
    if floor_z is not None:
        ctr[2] = floor_z + rng[2] / 2
    ax.set_xlim(ctr[0] - rng[0] / 2, ctr[0] + rng[0] / 2)
    ax.set_ylim(ctr[1] - rng[1] / 2, ctr[1] + rng[1] / 2)
    ax.set_zlim(ctr[2] - rng[2] / 2, ctr[2] + rng[2] / 2)
    ax.set_box_aspect(tuple(rng / rng.max()), zoom=zoom)
    if focal_length:
        ax.set_proj_type("persp", focal_length=focal_length)
    ax.view_init(elev=elev, azim=azim)
    if labels:
        ax.set_xlabel("x [mm]"); ax.set_ylabel("y [mm]"); ax.set_zlabel("z [mm]")
    ax.tick_params(labelsize=7)
    if axis_off:
        ax.set_axis_off()


def render_scene(out_png, layers, lines=(), markers=(), elev=30.0, azim=-60.0, title=None,
                 size_px=(900, 700), floor_z=None, legend=None, max_kb=None, limits=None,
                 focal_length=None, zoom=1.0, inset=None, main_rect=None, legend_ncol=None):
    """Draw triangle layers (from `mesh_layer`, depth-sorted together in one collection so
    robot and body occlude each other; "ghost" layers pale, behind everything), then
    polylines on top.

    lines  : list of ((N, 3) points, matplotlib plot kwargs)
    markers: list of ((3,) point, scatter kwargs)
    floor_z: put the bottom of the view box (the floor pane) at this z
    legend : list of matplotlib artists (proxies with labels); inside the main view, or
             with legend_ncol a figure legend in that many columns along the bottom edge
    max_kb : if the PNG is larger, re-save it with a 256-colour palette
    limits : ((lo), (hi)) box the view must contain (default: everything drawn)
    focal_length: perspective projection with this focal length (default orthographic)
    zoom   : scale of the axes box in the figure (< 1 leaves room for tick labels)
    inset  : optional second view, a dict of draw_scene arguments (layers, lines, markers,
             elev, azim, limits, ...) plus "rect" (figure fraction) and "title"
    main_rect: figure rectangle of the main view (default: the whole figure)
    """
    w, h = size_px
    fig = plt.figure(figsize=(w / 100.0, h / 100.0), dpi=100)
    ax = fig.add_axes(main_rect or (0.0, 0.0, 1.0, 0.95), projection="3d")
    draw_scene(ax, layers, lines, markers, elev=elev, azim=azim, floor_z=floor_z, limits=limits,
               focal_length=focal_length, zoom=zoom)
    if title:
        fig.suptitle(title, fontsize=10, y=0.985)
    if legend and legend_ncol:
        fig.legend(handles=legend, loc="lower center", ncol=legend_ncol, fontsize=8,
                   frameon=False, bbox_to_anchor=(0.5, 0.005))
    elif legend:
        ax.legend(handles=legend, loc="upper left", fontsize=8, framealpha=0.85)
    if inset:
        kw = dict(inset)
        rect, ititle = kw.pop("rect"), kw.pop("title", None)
        ax2 = fig.add_axes(rect, projection="3d")
        draw_scene(ax2, **kw)
        if ititle:
            ax2.set_title(ititle, fontsize=9)
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    if max_kb and os.path.getsize(out_png) > max_kb * 1024:
        from PIL import Image

        with Image.open(out_png) as im:
            q = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
        q.save(out_png, optimize=True)
    return out_png


def render_cell(body_stl, seam_csv, out_png, body_xyz_mm=(0, 0, 0), extra_segments=None,
                elev=30.0, azim=-60.0, max_faces=40000, title=None, normal_len=None,
                size_px=(900, 700), crop=None):
    """Draw body (light shading, back faces culled), seam (red) and extra polylines.

    body_xyz_mm   : translation applied to body and seam (body frame -> world, mm)
    extra_segments: list of (N, 3) polylines in world mm (e.g. a robot skeleton)
    normal_len    : if given and the CSV has normals, draw them as short ticks (mm)
    crop          : optional ((xmin,ymin,zmin),(xmax,ymax,zmax)) world box; only faces
                    (and seam points) inside it are drawn (close-up views)
    """
    off = np.asarray(body_xyz_mm, float)
    mesh = trimesh.load(body_stl, force="mesh")
    mesh.apply_translation(off)
    view = _view_dir(elev, azim)
    layers = [mesh_layer(mesh, view, crop=crop, max_faces=max_faces)]
    lines, markers = [], []
    if seam_csv is not None and os.path.exists(seam_csv):
        P, N = read_seam_csv(seam_csv)
        P = P + off
        keep = slice(None)
        if crop is not None:
            keep = np.all((P >= np.asarray(crop[0])) & (P <= np.asarray(crop[1])), axis=1)
        if N is not None:
            N = N[keep]
        P = P[keep]
        lines.append((P, {"color": "red", "lw": 2.2, "zorder": 5}))
        markers += [(P[0], {"color": "lime"}), (P[-1], {"color": "black"})]
        if normal_len and N is not None:
            for p, n in zip(P[::4], N[::4]):
                q = p + normal_len * n
                lines.append((np.array([p, q]), {"color": "darkred", "lw": 0.8, "zorder": 5}))
    for seg in extra_segments or []:
        lines.append((np.asarray(seg, float), {"color": "tab:orange", "lw": 3, "zorder": 4}))
    return render_scene(out_png, layers, lines, markers, elev=elev, azim=azim, title=title,
                        size_px=size_px)


def render_named(name, detail=False, **kw):
    """Render cells/<name>/preview.png (or preview_detail.png with the close-up crop)."""
    d = os.path.join(HERE, name)
    if detail:
        crop, (elev, azim) = DETAILS[name]
        kw.setdefault("crop", crop)
        out, title = "preview_detail.png", f"{name} detail (body frame, mm)"
    else:
        elev, azim = VIEWS.get(name, (30, -60))
        out, title = "preview.png", f"{name} (body frame, mm)"
    kw.setdefault("elev", elev)
    kw.setdefault("azim", azim)
    return render_cell(os.path.join(d, "body.stl"), os.path.join(d, "seam.csv"),
                       os.path.join(d, out), title=title, **kw)


if __name__ == "__main__":
    names = sys.argv[1:] or [n for n in sorted(VIEWS) if os.path.isdir(os.path.join(HERE, n))]
    for n in names:
        print(render_named(n))
        if n in DETAILS:
            print(render_named(n, detail=True, normal_len=15.0))
