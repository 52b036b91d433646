"""Sheet-metal geometry in millimetres: the building blocks of the example cells
(tools/cells/make_*.py) and of the task families (seamgen/tasks/).

Everything here is deterministic (no randomness), pure (no files, no printing) and works
in millimetres.

Pieces: 1D/2D helpers (graded, fillet_polyline, resample_polyline), surfaces and solids
(sweep_profile, thicken, thicken_surface, loft_closed), panels lying flat (smooth_step,
bow_z/bow_normal, rounded_rect_inset, round_rect_corners, corner_edge_path, hem_section +
loft_hem), sweeps along an arc and profile helpers (arc_frames, coarsen_profile,
offset_profile, interp_profile), the seam CSV text (docs/seam-csv.md) and the surface checks
of a body + seam (closest_point without rtree, check_cell).

Convention for :func:`thicken`: the surface normal of a grid is
``n = normalize(dP/du x dP/dv)`` (u = axis 0, v = axis 1).  The given grid is one
face of the sheet; the material lies on the ``side * n`` side of it
(``side=-1``: the grid is the face whose normal points away from the material).
The returned solid always has outward-pointing normals (volume > 0).

(Moved here from tools/cells/sheetmetal.py, which keeps the example cells' file writers.)
"""
from __future__ import annotations

import csv
import io
import math

import numpy as np
import trimesh
import trimesh.triangles as _tri

__all__ = [
    "graded", "fillet_polyline", "polyline_length", "resample_polyline",
    "grid_faces", "sweep_profile", "thicken", "thicken_surface", "loft_closed",
    "closest_point", "seam_csv_text", "check_cell", "r3",
    "smooth_step", "bow_z", "bow_normal", "rounded_rect_inset", "round_rect_corners",
    "corner_edge_path", "hem_section", "loft_hem",
    "arc_frames", "coarsen_profile", "offset_profile", "interp_profile",
]


# ----------------------------------------------------------------------------
# 1D / 2D helpers
# ----------------------------------------------------------------------------
def graded(segments, extra=()):
    """Sorted unique coordinates from ``[(start, end, max_step), ...]``.

    Each segment is split into equal steps no longer than ``max_step``;
    ``extra`` coordinates are inserted as-is.  Values closer than 1e-6 merge.
    """
    vals = []
    for a, b, step in segments:
        n = max(1, int(math.ceil(abs(b - a) / step - 1e-9)))
        vals.extend(np.linspace(a, b, n + 1))
    vals.extend(extra)
    vals = np.sort(np.asarray(vals, float))
    keep = np.concatenate([[True], np.diff(vals) > 1e-6])
    return vals[keep]


def polyline_length(pts):
    pts = np.asarray(pts, float)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def resample_polyline(pts, spacing):
    """Resample a polyline (N, D) at (nearly) uniform arc-length spacing.

    The end points are kept; the step is ``length / ceil(length / spacing)``.
    """
    pts = np.asarray(pts, float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, int(math.ceil(s[-1] / spacing - 1e-9)))
    st = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(st, s, pts[:, k]) for k in range(pts.shape[1])], axis=1)


def _split_segment(p, q, max_seg):
    n = max(1, int(math.ceil(np.linalg.norm(q - p) / max_seg - 1e-9)))
    t = np.linspace(0.0, 1.0, n + 1)[1:]
    return [p + (q - p) * ti for ti in t]


def fillet_polyline(corners, radii, max_seg=5.0, max_angle_deg=10.0):
    """Sheet profile from corner points with circular bends.

    corners : (N, 2) polyline through the (virtual) sharp corners.
    radii   : N-2 bend radii for the interior corners (0 = keep sharp corner).
              The radius is the radius of the profile line itself, i.e. of the
              face that the profile describes.
    Straight parts are split into pieces <= ``max_seg``; arcs into steps
    <= ``max_angle_deg`` and <= ``max_seg`` (arc length).  Returns an (M, 2) array without duplicate points.
    """
    P = np.asarray(corners, float)
    if len(radii) != len(P) - 2:
        raise ValueError("need one radius per interior corner")
    # tangent points per interior corner
    arcs = []  # (t_in, t_out, centre, r, ang0, dang) or None
    used = np.zeros(len(P) - 1)  # tangent length consumed at each segment end
    for i in range(1, len(P) - 1):
        r = float(radii[i - 1])
        d1 = P[i] - P[i - 1]
        d2 = P[i + 1] - P[i]
        l1, l2 = np.linalg.norm(d1), np.linalg.norm(d2)
        d1, d2 = d1 / l1, d2 / l2
        cr = d1[0] * d2[1] - d1[1] * d2[0]
        turn = math.atan2(cr, float(np.dot(d1, d2)))  # signed, + = left
        if r <= 0 or abs(turn) < 1e-9:
            arcs.append(None)
            continue
        L = r * math.tan(abs(turn) / 2.0)
        used[i - 1] += L
        used[i] += L
        if used[i - 1] > l1 + 1e-6 or used[i] > l2 + 1e-6:
            raise ValueError(f"bend radius {r} does not fit at corner {i}")
        t_in = P[i] - d1 * L
        t_out = P[i] + d2 * L
        nrm = np.array([-d1[1], d1[0]]) * (1.0 if turn > 0 else -1.0)  # toward centre
        c = t_in + nrm * r
        a0 = math.atan2(t_in[1] - c[1], t_in[0] - c[0])
        arcs.append((t_in, t_out, c, r, a0, turn))
    out = [P[0]]
    for i in range(1, len(P) - 1):
        arc = arcs[i - 1]
        if arc is None:
            out.extend(_split_segment(out[-1], P[i], max_seg))
            continue
        t_in, t_out, c, r, a0, turn = arc
        if np.linalg.norm(t_in - out[-1]) > 1e-9:
            out.extend(_split_segment(out[-1], t_in, max_seg))
        n = max(2, int(math.ceil(abs(math.degrees(turn)) / max_angle_deg)),
                int(math.ceil(r * abs(turn) / max_seg)))
        for k in range(1, n + 1):
            a = a0 + turn * k / n
            out.append(c + r * np.array([math.cos(a), math.sin(a)]))
    if np.linalg.norm(P[-1] - out[-1]) > 1e-9:
        out.extend(_split_segment(out[-1], P[-1], max_seg))
    out = np.asarray(out)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-7])
    return out[keep]


# ----------------------------------------------------------------------------
# panels lying flat: bow, tray outline, rounded planform, hem strip
# ----------------------------------------------------------------------------
def smooth_step(s):
    """0 -> 1 cosine ramp over s in [0, 1] (clipped outside)."""
    s = np.clip(s, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def bow_z(y, r_bow, y_apex):
    """Height of a cylindrical bow of radius ``r_bow`` (axis along x), 0 at ``y = y_apex``."""
    return r_bow - np.sqrt(r_bow ** 2 - (np.asarray(y) - y_apex) ** 2)


def bow_normal(y, r_bow, y_apex):
    """Unit normal (N, 3) of the surface z = bow_z(y) (up, out of the material)."""
    dz = (np.asarray(y) - y_apex) / np.sqrt(r_bow ** 2 - (np.asarray(y) - y_apex) ** 2)
    n = np.column_stack([np.zeros_like(dz), -dz, np.ones_like(dz)])
    return n / np.linalg.norm(n, axis=1)[:, None]


def rounded_rect_inset(x, y, w, h, rc):
    """Distance inward from the outline of the rectangle [0, w] x [0, h] with corner radius
    ``rc`` (exact up to ``rc`` inside; negative outside the rounded corners)."""
    qx = np.maximum(np.maximum(rc - x, x - (w - rc)), 0.0)
    qy = np.maximum(np.maximum(rc - y, y - (h - rc)), 0.0)
    return rc - np.hypot(qx, qy)


def round_rect_corners(x, y, w, h, rc, x0=0.0, y0=0.0):
    """Map a grid on the rectangle [x0, x0 + w] x [y0, y0 + h] onto the rounded rectangle
    with corner radius ``rc`` (square rings -> arcs).

    Inside each rc x rc corner square a point at 'square radius' max(a, b) is moved
    radially onto the circle of that radius, so grid lines at a constant distance from the
    edge become the constant-distance arcs in the corners.
    """
    x = x.copy(); y = y.copy()
    for cx, sx in ((x0 + rc, -1.0), (x0 + w - rc, 1.0)):
        for cy, sy in ((y0 + rc, -1.0), (y0 + h - rc, 1.0)):
            a = sx * (x - cx)
            b = sy * (y - cy)
            msk = (a > 0) & (b > 0)
            m = np.maximum(a[msk], b[msk])
            s = m / np.hypot(a[msk], b[msk])
            x[msk] = cx + sx * a[msk] * s
            y[msk] = cy + sy * b[msk] * s
    return x, y


def corner_edge_path(w, rc, x0, y1, inset, arc_step_deg=2.5, line_step=20.0):
    """Planform path at distance ``inset`` from the edge of the rounded rectangle
    [0, w] x [0, ...] (corner radius ``rc``): the bottom edge y = inset from x = x0 -> the
    bottom-right corner arc -> the right edge x = w - inset up to y = y1.

    Returns points (N, 2) and the inward unit normals (N, 2).
    """
    r = rc - inset
    cx, cy = w - rc, rc
    pts, nrm = [], []
    n1 = max(1, int(math.ceil((cx - x0) / line_step)))
    for xv in np.linspace(x0, cx, n1 + 1)[:-1]:
        pts.append((xv, inset)); nrm.append((0.0, 1.0))
    na = int(math.ceil(90.0 / arc_step_deg))
    for a in np.radians(np.linspace(-90.0, 0.0, na + 1)):
        pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
        nrm.append((-math.cos(a), -math.sin(a)))
    n2 = max(1, int(math.ceil((y1 - cy) / line_step)))
    for yv in np.linspace(cy, y1, n2 + 1)[1:]:
        pts.append((w - inset, yv)); nrm.append((-1.0, 0.0))
    return np.asarray(pts), np.asarray(nrm)


def hem_section(width=12.0, height=2.4):
    """Closed, convex cross-section of a hem strip: (n, h) with n inward from the panel
    edge, h above the panel's top surface: the strip ``width`` wide and ``height`` high
    (0.3 mm into the panel) with a rounded fold (R1.65) wrapping the panel edge."""
    prof = [(width, -0.3), (width, height)]
    fc, fr = (0.4, 0.75), 1.65                    # fold: top at h=2.4, wraps the edge
    for a in np.radians(np.linspace(90.0, 270.0, 13)):
        prof.append((fc[0] + fr * math.cos(a), fc[1] + fr * math.sin(a)))
    return np.asarray(prof)


def loft_hem(edge_pts, inward, surface_z, prof=None):
    """The hem strip as a capped tube: ``prof`` (default :func:`hem_section`) placed at each
    edge station (N, 2) along its in-plane inward vector (N, 2), lifted onto the panel top
    ``surface_z(y)`` (the height of the flange as a function of y)."""
    prof = hem_section() if prof is None else prof
    secs = []
    for ek, mk in zip(edge_pts, inward):
        xy = ek[None, :] + prof[:, :1] * mk[None, :]
        z = surface_z(xy[:, 1]) + prof[:, 1]
        secs.append(np.column_stack([xy, z]))
    return loft_closed(np.asarray(secs))


# ----------------------------------------------------------------------------
# surfaces and solids
# ----------------------------------------------------------------------------
def grid_faces(nu, nv, offset=0):
    """Triangles (2*(nu-1)*(nv-1), 3) of a (nu, nv) vertex grid (row-major).

    Orientation: normal = dP/du x dP/dv.
    """
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel()
    b = ((i + 1) * nv + j).ravel()
    c = ((i + 1) * nv + j + 1).ravel()
    d = (i * nv + j + 1).ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return f + offset


def sweep_profile(profile_2d, origins, axis0, axis1):
    """Sweep a 2D profile along a path given by per-station frames.

    profile_2d : (M, 2) profile coordinates (p0, p1)
    origins    : (N, 3) path points
    axis0/1    : (N, 3) or (3,) unit vectors; point = origin + p0*axis0 + p1*axis1
    Returns the surface grid (N, M, 3).
    """
    prof = np.asarray(profile_2d, float)
    o = np.asarray(origins, float)
    a0 = np.broadcast_to(np.asarray(axis0, float), o.shape)
    a1 = np.broadcast_to(np.asarray(axis1, float), o.shape)
    return (o[:, None, :] + prof[None, :, 0, None] * a0[:, None, :]
            + prof[None, :, 1, None] * a1[:, None, :])


def _vertex_normals(V, F):
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])  # area weighted
    vn = np.zeros_like(V)
    for k in range(3):
        np.add.at(vn, F[:, k], fn)
    ln = np.linalg.norm(vn, axis=1)
    if np.any(ln < 1e-12):
        raise ValueError("degenerate vertex normal")
    return vn / ln[:, None]


def thicken_surface(vertices, faces, thickness_mm, side=-1):
    """Give an open, consistently oriented triangle surface a thickness.

    The second face is the surface offset by ``side * thickness`` along the
    (area weighted) vertex normals; all boundary loops are closed by side walls.
    Returns a watertight Trimesh with outward normals.
    """
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    n = len(V)
    off = V + side * thickness_mm * _vertex_normals(V, F)
    # boundary edges (directed as in their face)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    be = e[cnt[inv.ravel()] == 1]
    a, b = be[:, 0], be[:, 1]
    side_f = np.concatenate([np.stack([b, a, a + n], 1), np.stack([b, a + n, b + n], 1)])
    allF = np.concatenate([F, F[:, ::-1] + n, side_f])
    m = trimesh.Trimesh(np.concatenate([V, off]), allF, process=False)
    if m.volume < 0:
        m.invert()
    return m


def thicken(grid_xyz, thickness_mm, side=-1):
    """Thicken a parametric surface grid (nu, nv, 3) into a watertight solid.

    See the module docstring for the ``side`` convention.  The grid must not
    be periodic (no repeated first/last row) and must not fold onto itself.
    """
    g = np.asarray(grid_xyz, float)
    nu, nv, _ = g.shape
    return thicken_surface(g.reshape(-1, 3), grid_faces(nu, nv), thickness_mm, side)


def loft_closed(sections):
    """Capped tube through closed, convex cross-sections (K, J, 3).

    Each section is a closed loop (first point NOT repeated).  The end caps
    are fans from the section centroid (sections must be convex).
    Returns a watertight Trimesh with outward normals.
    """
    S = np.asarray(sections, float)
    K, J, _ = S.shape
    V = S.reshape(-1, 3)
    k, j = np.meshgrid(np.arange(K - 1), np.arange(J), indexing="ij")
    a = (k * J + j).ravel()
    b = ((k + 1) * J + j).ravel()
    c = ((k + 1) * J + (j + 1) % J).ravel()
    d = (k * J + (j + 1) % J).ravel()
    F = [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    c0 = len(V)
    c1 = c0 + 1
    V = np.concatenate([V, S[0].mean(0)[None], S[-1].mean(0)[None]])
    jj = np.arange(J)
    F.append(np.stack([np.full(J, c0), jj, (jj + 1) % J], 1))
    F.append(np.stack([np.full(J, c1), (K - 1) * J + (jj + 1) % J, (K - 1) * J + jj], 1))
    m = trimesh.Trimesh(V, np.concatenate(F), process=False)
    if m.volume < 0:
        m.invert()
    return m


# ----------------------------------------------------------------------------
# proximity / checks / output
# ----------------------------------------------------------------------------
def closest_point(mesh, points, start_radius=2.0):
    """Closest points on ``mesh`` (exact, brute force with AABB culling).

    Returns (closest (N,3), distance (N,), face_index (N,)).
    Works without rtree (unlike trimesh.proximity.closest_point).
    """
    P = np.atleast_2d(np.asarray(points, float))
    tris = mesh.triangles
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    cps, ds, fis = [], [], []
    for p in P:
        r = start_radius
        while True:
            cand = np.nonzero(np.all((lo - r <= p) & (p <= hi + r), axis=1))[0]
            if len(cand):
                cp = _tri.closest_point(tris[cand], np.repeat(p[None], len(cand), 0))
                d = np.linalg.norm(cp - p, axis=1)
                k = int(np.argmin(d))
                if d[k] <= r:
                    break
                r = float(d[k]) * 1.0001  # guaranteed to contain the optimum now
            else:
                r *= 4.0
        cps.append(cp[k]); ds.append(d[k]); fis.append(cand[k])
    return np.asarray(cps), np.asarray(ds), np.asarray(fis)


def seam_csv_text(points, normals=None, seam_id=None, comments=()) -> str:
    """Seam CSV text: header x,y,z[,nx,ny,nz][,seam]; '#' comment lines; 3 decimals."""
    P = np.asarray(points, float)
    N = None if normals is None else np.asarray(normals, float)
    header = ["x", "y", "z"]
    if N is not None:
        header += ["nx", "ny", "nz"]
    if seam_id is not None:
        header += ["seam"]
    fh = io.StringIO(newline="")
    for c in comments:
        fh.write(f"# {c}\n")
    w = csv.writer(fh, lineterminator="\n")
    w.writerow(header)
    for i, p in enumerate(P):
        row = [f"{v:.3f}" for v in p]
        if N is not None:
            row += [f"{v:.3f}" for v in N[i]]
        if seam_id is not None:
            row.append(str(seam_id))
        w.writerow(row)
    return fh.getvalue()


def check_cell(mesh, points, normals=None, max_dist=0.5, max_tris=60000):
    """Return a dict of checks for body mesh + seam; raises nothing."""
    P = np.round(np.asarray(points, float), 3)  # what the CSV contains
    shells = mesh.split(only_watertight=False)
    cp, d, fi = closest_point(mesh, P)
    step = np.linalg.norm(np.diff(P, axis=0), axis=1)
    res = {
        "triangles": int(len(mesh.faces)),
        "triangles_ok": bool(len(mesh.faces) <= max_tris),
        "watertight": bool(mesh.is_watertight),
        "winding_consistent": bool(mesh.is_winding_consistent),
        "shells": int(len(shells)),
        "shell_volumes_mm3": [round(float(s.volume), 1) for s in shells],
        "all_shells_positive": bool(all(s.volume > 0 for s in shells)),
        "seam_points": int(len(P)),
        "seam_max_dist_mm": round(float(d.max()), 4),
        "seam_dist_ok": bool(d.max() <= max_dist),
        "seam_step_min_mm": round(float(step.min()), 3),
        "seam_step_max_mm": round(float(step.max()), 3),
        "seam_no_duplicates": bool(step.min() > 1e-3),
    }
    if normals is not None:
        N = np.asarray(normals, float)
        N = N / np.linalg.norm(N, axis=1)[:, None]
        dots = np.einsum("ij,ij->i", N, mesh.face_normals[fi])
        res["normal_dot_min"] = round(float(dots.min()), 4)
        res["normals_ok"] = bool(dots.min() > 0.5)
    return res


def r3(v):
    """Round a vector to 3 decimals as a plain list (for JSON)."""
    return [round(float(x), 3) for x in np.asarray(v).ravel()]


# ----------------------------------------------------------------------------
# sweeps along a circular arc, profiles with a coarse middle (roof_full)
# ----------------------------------------------------------------------------
def arc_frames(s, r_arc):
    """Frames along a circular arc of radius ``r_arc`` in the x-z plane, convex upward, its
    top at the origin, parametrised by the arc length ``s`` (x forward): origins (N, 3),
    unit tangents (N, 3) and unit 'up' normals (N, 3).  A profile (p0 = y, p1 = height)
    swept with ``sweep_profile(prof, o, [0, 1, 0], up)`` lies in the planes normal to the
    arc; its grid normal (path x profile) is +z where the profile runs toward +y."""
    phi = np.asarray(s, float) / r_arc
    z0 = np.zeros_like(phi)
    o = np.column_stack([r_arc * np.sin(phi), z0, r_arc * (np.cos(phi) - 1.0)])
    t = np.column_stack([np.cos(phi), z0, -np.sin(phi)])
    up = np.column_stack([np.sin(phi), z0, np.cos(phi)])
    return o, t, up


def coarsen_profile(prof, lo, hi, step):
    """Replace the vertices of a 2D profile (M, 2) whose first coordinate lies strictly inside
    (lo, hi) by points at most ``step`` apart, interpolated on the profile (which must be a
    graph over the first coordinate there, increasing).  Keeps every other vertex."""
    prof = np.asarray(prof, float)
    inside = (prof[:, 0] > lo) & (prof[:, 0] < hi)
    idx = np.nonzero(inside)[0]
    if len(idx) == 0:
        return prof
    a, b = idx[0] - 1, idx[-1] + 1
    seg = prof[a:b + 1]
    if np.any(np.diff(seg[:, 0]) <= 0):
        raise ValueError("the coarsened part of the profile must increase in its first coordinate")
    n = max(1, int(math.ceil((seg[-1, 0] - seg[0, 0]) / step - 1e-9)))
    u = np.linspace(seg[0, 0], seg[-1, 0], n + 1)
    mid = np.column_stack([u, np.interp(u, seg[:, 0], seg[:, 1])])
    return np.concatenate([prof[:a], mid, prof[b + 1:]])


def offset_profile(prof, dist):
    """Offset a 2D polyline (M, 2) by ``dist`` along its left normal (the vertex normal: the
    mean of the adjacent segments' normals, +90 degrees from the direction of travel)."""
    prof = np.asarray(prof, float)
    d = np.diff(prof, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    nseg = np.column_stack([-d[:, 1], d[:, 0]])
    nv = np.zeros_like(prof)
    nv[:-1] += nseg
    nv[1:] += nseg
    nv /= np.linalg.norm(nv, axis=1)[:, None]
    return prof + dist * nv


def interp_profile(prof, u):
    """Height of a 2D profile (M, 2), a graph over its first coordinate, at ``u`` (linear,
    i.e. exactly on the swept mesh) and its unit left normal there (N, 2)."""
    prof = np.asarray(prof, float)
    u = np.asarray(u, float)
    if np.any(np.diff(prof[:, 0]) <= 0):
        raise ValueError("the profile must increase in its first coordinate")
    z = np.interp(u, prof[:, 0], prof[:, 1])
    k = np.clip(np.searchsorted(prof[:, 0], u) - 1, 0, len(prof) - 2)
    d = prof[k + 1] - prof[k]
    d /= np.linalg.norm(d, axis=1)[:, None]
    return z, np.column_stack([-d[:, 1], d[:, 0]])
