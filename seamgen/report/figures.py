"""The report's plotly figures (the only module of seamgen that imports plotly) and their
HTML fragments. Inputs are `seamgen.report.data.ReportData` values in report units."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from seamgen.report.data import ReportData, subsample

MAX_TIME_POINTS = 5000  # samples per time-series trace
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
LIMIT_LINE = dict(color="#d62728", dash="dash", width=1)
GUN_FILL = "rgba(44,160,44,0.10)"
PLOT_CONFIG = {"displaylogo": False, "responsive": True}
LAYOUT = dict(template="plotly_white", margin=dict(l=60, r=20, t=50, b=40), font=dict(size=12))


def compact(fig: go.Figure) -> go.Figure:
    """Numeric arrays go into the page as float32 / int32 (base64 typed arrays): half the
    bytes of float64, far below what the plots resolve."""
    for tr in fig.data:
        for key in ("x", "y", "z", "i", "j", "k"):
            if key in tr and isinstance(tr[key], np.ndarray) and tr[key].dtype.kind in "fiu":
                tr[key] = tr[key].astype(np.int32 if tr[key].dtype.kind in "iu" else np.float32)
    return fig


def plotly_js() -> str:
    """plotly.js, to be embedded once in the page (the report works offline)."""
    return get_plotlyjs()


def fragment(fig: go.Figure, div_id: str) -> str:
    """A figure as a <div> + <script> without plotly.js (the page carries it once)."""
    return pio.to_html(compact(fig), full_html=False, include_plotlyjs=False, div_id=div_id, config=PLOT_CONFIG)


def _seam_masks(d: ReportData):
    """(leg id, mask of the gun-on samples of that seam leg) in program order."""
    traj = d.traj
    seams = np.asarray(traj.leg_seams)[traj.leg]
    order = []
    for k in np.nonzero(traj.gun)[0]:
        if seams[k] not in order:
            order.append(seams[k])
    return [(sid, traj.gun & (seams == sid)) for sid in order]


def _gun_rects(fig: go.Figure, d: ReportData, **where) -> None:
    for a, b in zip(d.traj.gun_on_t, d.traj.gun_off_t):
        fig.add_vrect(x0=float(a), x1=float(b), fillcolor=GUN_FILL, line_width=0, layer="below", **where)


# -- along the seam ---------------------------------------------------------------------
def along_seam(d: ReportData) -> go.Figure:
    s, p = d.series, d.process
    titles = ("tracking error (mm)", "nozzle-axis error (deg)", "TCP speed (mm/s)",
              f"bead (% of nominal, {p['dosing'].replace('_', '-')} dosing, lag {p['dosing_lag_ms']:g} ms)",
              f"clearance to the body (mm, capped at {p['cutoff_mm']:g})")
    fig = make_subplots(rows=5, cols=1, shared_xaxes=True, vertical_spacing=0.05, subplot_titles=titles)
    cidx = s.clear_idx
    for n, (sid, m) in enumerate(_seam_masks(d)):
        c = COLORS[n % len(COLORS)]
        x = s.seam_s_mm[m]
        kw = dict(legendgroup=sid, line=dict(color=c, width=1.5), mode="lines")
        fig.add_trace(go.Scatter(x=x, y=s.tracking_mm[m], name=f"{sid} tracking", **kw), row=1, col=1)
        fig.add_trace(go.Scatter(x=x, y=s.axis_deg[m], name=f"{sid} axis", **kw), row=2, col=1)
        fig.add_trace(go.Scatter(x=x, y=s.speed_mm_s[m], name=f"{sid} TCP speed", **kw), row=3, col=1)
        fig.add_trace(go.Scatter(x=x, y=s.v_ref_mm_s[m], name=f"{sid} target v_ref", legendgroup=sid, mode="lines",
                                 line=dict(color="black", dash="dot", width=1)), row=3, col=1)
        fig.add_trace(go.Scatter(x=x, y=s.bead_pct[m], name=f"{sid} bead", **kw), row=4, col=1)
        cm = m[cidx]
        xc = s.seam_s_mm[cidx][cm]
        fig.add_trace(go.Scatter(x=xc, y=s.clearance_mm[cm], name=f"{sid} arm + gun clearance",
                                 text=np.asarray(s.clearance_link, dtype=object)[cm],
                                 hovertemplate="s %{x:.0f} mm: %{y:.2f} mm (%{text})<extra></extra>", **kw), row=5, col=1)
        fig.add_trace(go.Scatter(x=xc, y=s.nozzle_clearance_mm[cm], name=f"{sid} nozzle clearance", legendgroup=sid,
                                 mode="lines", line=dict(color=c, width=1, dash="dot")), row=5, col=1)
    fig.add_hline(y=p["position_tolerance_mm"], line=LIMIT_LINE, row=1, col=1,
                  annotation_text=f"tolerance {p['position_tolerance_mm']:g} mm", annotation_position="top left")
    fig.add_hline(y=p["axis_tolerance_deg"], line=LIMIT_LINE, row=2, col=1,
                  annotation_text=f"tolerance {p['axis_tolerance_deg']:g} deg", annotation_position="top left")
    if p["dosing"] == "speed_proportional":
        fig.add_hline(y=p["speed_mm_s"] * p["min_speed_pct"] / 100, line=LIMIT_LINE, row=3, col=1,
                      annotation_text=f"min speed {p['min_speed_pct']:g} %", annotation_position="bottom left")
    for sign in (1, -1):
        fig.add_hline(y=100 + sign * p["bead_tolerance_pct"], line=LIMIT_LINE, row=4, col=1,
                      annotation_text=f"{'+' if sign > 0 else '-'}{p['bead_tolerance_pct']:g} %",
                      annotation_position="top left")
    fig.add_hline(y=p["clearance_mm"], line=LIMIT_LINE, row=5, col=1,
                  annotation_text=f"clearance margin {p['clearance_mm']:g} mm", annotation_position="top left")
    fig.update_xaxes(title_text="arc length along the seam leg (mm)", row=5, col=1)
    fig.update_yaxes(rangemode="tozero")
    fig.update_yaxes(rangemode="normal", row=4, col=1)
    fig.update_layout(height=1100, title="Along the seams (gun-on samples)", **LAYOUT)
    return fig


# -- over time --------------------------------------------------------------------------
def _axis_refs(fig: go.Figure, row: int, col: int) -> tuple[str, str]:
    """('x3', 'y3') of a make_subplots cell."""
    sp = fig.get_subplot(row, col)
    return sp.xaxis.plotly_name.replace("axis", ""), sp.yaxis.plotly_name.replace("axis", "")


def joints(d: ReportData) -> go.Figure:
    s, lim = d.series, d.limits
    names = lim["names"]
    n = len(names)
    idx = subsample(len(s.t), MAX_TIME_POINTS)
    t = s.t[idx]
    titles = [x for j in names for x in (f"{j} position (deg)", f"{j} velocity (deg/s)")]
    fig = make_subplots(rows=n, cols=2, shared_xaxes=True, vertical_spacing=0.025, horizontal_spacing=0.08,
                        subplot_titles=titles)
    vel = lim["velocity_deg_s"]
    shapes = []  # built at once: add_hline / add_vrect per subplot are slow on 12 subplots
    for j in range(n):
        c = COLORS[j % len(COLORS)]
        fig.add_trace(go.Scatter(x=t, y=s.q_deg[idx, j], name=names[j], mode="lines", line=dict(color=c, width=1.5),
                                 legendgroup=names[j]), row=j + 1, col=1)
        fig.add_trace(go.Scatter(x=t, y=s.qd_deg_s[idx, j], name=f"{names[j]} velocity", mode="lines", showlegend=False,
                                 line=dict(color=c, width=1.5), legendgroup=names[j]), row=j + 1, col=2)
        for col, ys in ((1, (lim["lower_deg"][j], lim["upper_deg"][j])), (2, (-vel[j], vel[j]) if vel else ())):
            xr, yr = _axis_refs(fig, j + 1, col)
            shapes += [dict(type="line", xref=f"{xr} domain", yref=yr, x0=0, x1=1, y0=y, y1=y, line=LIMIT_LINE) for y in ys]
            shapes += [dict(type="rect", xref=xr, yref=f"{yr} domain", x0=float(a), x1=float(b), y0=0, y1=1,
                            fillcolor=GUN_FILL, line_width=0, layer="below")
                       for a, b in zip(d.traj.gun_on_t, d.traj.gun_off_t)]
    fig.update_layout(shapes=shapes)
    fig.update_xaxes(title_text="t (s)", row=n, col=1)
    fig.update_xaxes(title_text="t (s)", row=n, col=2)
    fig.update_layout(height=180 * n + 120, showlegend=False,
                      title="Joints over time against their limits (dashed; green: gun on)", **LAYOUT)
    return fig


def clearance_time(d: ReportData) -> go.Figure:
    s, p, m = d.series, d.process, d.metrics
    t = s.t[s.clear_idx]
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=t, y=s.clearance_mm, name="arm + gun", mode="lines", text=s.clearance_link,
                             hovertemplate="t %{x:.3f} s: %{y:.2f} mm (%{text})<extra></extra>"))
    fig.add_trace(go.Scatter(x=t, y=s.nozzle_clearance_mm, name="nozzle", mode="lines", line=dict(dash="dot")))
    c = m.get("check") or {}
    if c.get("min_clearance_t_s") is not None and m.get("min_clearance_mm") is not None:
        fig.add_trace(go.Scatter(x=[c["min_clearance_t_s"]], y=[m["min_clearance_mm"]], mode="markers+text",
                                 name="certified minimum", marker=dict(size=10, color="#d62728", symbol="x"),
                                 text=[f"min {m['min_clearance_mm']:g} mm"], textposition="top center"))
    fig.add_hline(y=p["clearance_mm"], line=LIMIT_LINE, annotation_text=f"clearance margin {p['clearance_mm']:g} mm",
                  annotation_position="top left")
    for leg in c.get("legs") or []:
        fig.add_vline(x=leg["t0_s"], line=dict(color="#aaaaaa", width=1, dash="dot"))
    _gun_rects(fig, d)
    fig.update_xaxes(title_text="t (s)")
    fig.update_yaxes(title_text=f"mm (capped at {p['cutoff_mm']:g})", rangemode="tozero")
    fig.update_layout(height=350, title="Clearance over the whole program (dotted: leg starts; green: gun on)", **LAYOUT)
    return fig


# -- 3D ---------------------------------------------------------------------------------
def view_3d(d: ReportData) -> go.Figure:
    sc, s = d.scene, d.series
    fig = go.Figure()
    V, F = sc.body_vertices_mm, sc.body_faces
    note = "" if len(F) == sc.body_faces_original else f" (decimated from {sc.body_faces_original})"
    fig.add_trace(go.Mesh3d(x=V[:, 0], y=V[:, 1], z=V[:, 2], i=F[:, 0], j=F[:, 1], k=F[:, 2], color="#b8c4d0",
                            lighting=dict(ambient=0.55, diffuse=0.9, specular=0.05, roughness=0.8), hoverinfo="skip",
                            name=f"body, {len(F)} triangles{note}", showlegend=True))
    for sid, P in sc.seams:
        fig.add_trace(go.Scatter3d(x=P[:, 0], y=P[:, 1], z=P[:, 2], mode="lines", name=f"seam {sid}",
                                   line=dict(color="black", width=5)))
    tcp = s.tcp_mm
    idx = subsample(len(tcp), MAX_TIME_POINTS)
    fig.add_trace(go.Scatter3d(x=tcp[idx, 0], y=tcp[idx, 1], z=tcp[idx, 2], mode="lines", name="TCP path (whole program)",
                               line=dict(color="#888888", width=2)))
    tr = s.tracking_mm
    top = float(np.nanmax(tr)) if np.isfinite(tr).any() else 1.0
    for n, (sid, m) in enumerate(_seam_masks(d)):
        P = tcp[m]
        fig.add_trace(go.Scatter3d(
            x=P[:, 0], y=P[:, 1], z=P[:, 2], mode="lines", name=f"TCP on {sid}, colour: tracking error",
            line=dict(color=tr[m], colorscale="Viridis", cmin=0.0, cmax=max(top, 1e-6), width=7,
                      showscale=n == 0, colorbar=dict(title="tracking mm", len=0.5, x=1.0) if n == 0 else None),
            text=[f"s {a:.0f} mm, tracking {b:.4f} mm" for a, b in zip(s.seam_s_mm[m], tr[m])], hoverinfo="text"))
    if d.reach_map is not None:
        P, v, text = d.reach_map
        fig.add_trace(go.Scatter3d(
            x=P[:, 0], y=P[:, 1], z=P[:, 2], mode="markers", name="reach map of the placement (red: not reached)",
            marker=dict(size=5, color=[c if c >= 0 else 0.0 for c in v], colorscale="RdYlGn", cmin=0.0, cmax=1.0,
                        line=dict(color=["red" if c < 0 else "black" for c in v], width=2)),
            text=text, hoverinfo="text", visible="legendonly"))
    shown = _meshes_shown(sc.instants)
    for n, inst in enumerate(sc.instants):
        c = COLORS[(n + 1) % len(COLORS)]
        label = f"robot at t = {inst.t:.2f} s ({inst.label})"
        if len(inst.faces):
            Vr, Fr = inst.vertices_mm, inst.faces
            fig.add_trace(go.Mesh3d(x=Vr[:, 0], y=Vr[:, 1], z=Vr[:, 2], i=Fr[:, 0], j=Fr[:, 1], k=Fr[:, 2], color=c,
                                    opacity=0.3, flatshading=True, hoverinfo="skip", name=label, showlegend=True,
                                    visible=True if n in shown else "legendonly"))
        O = inst.origins_mm
        fig.add_trace(go.Scatter3d(x=O[:, 0], y=O[:, 1], z=O[:, 2], mode="lines+markers", legendgroup="skeleton",
                                   name="robot skeletons (link origins, flange, TCP)", showlegend=n == 0,
                                   line=dict(color=c, width=6), marker=dict(size=3, color=c), hovertext=label,
                                   hoverinfo="text"))
    fig.update_layout(height=750, title="Cell: body, seams, TCP path, robot at selected instants (mm)",
                      scene=dict(aspectmode="data", xaxis_title="x (mm)", yaxis_title="y (mm)", zaxis_title="z (mm)",
                                 camera=dict(eye=dict(x=1.25, y=-1.25, z=1.0))),
                      legend=dict(x=0.0, y=1.0, bgcolor="rgba(255,255,255,0.7)"),
                      **{**LAYOUT, "margin": dict(l=0, r=0, t=50, b=0)})
    return fig


def _meshes_shown(instants) -> set[int]:
    """Which robot poses are drawn with their meshes at first (the rest are a click on the
    legend away; the skeletons are all shown): the minimum clearance and the gun on."""
    want = [n for n, i in enumerate(instants) if i.label.startswith("min clearance")]
    want += [n for n, i in enumerate(instants) if i.label == "gun on"]
    return set(want[:2]) or {0}


# -- training -----------------------------------------------------------------------------
def training(d: ReportData) -> go.Figure | None:
    tr = d.training
    curve = (tr or {}).get("curve") or []
    if not curve:
        return None
    terms = (tr or {}).get("eval_terms") or []
    rows = 4 if terms else 3
    titles = ["evaluation return", "tracking mean (mm)", "min clearance (mm)"] + (
        ["reward terms summed per evaluation (without the alive bonus)"] if terms else [])
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.07, subplot_titles=titles)
    c = np.asarray(curve, float)
    for r, col in ((1, 1), (2, 2), (3, 3)):
        fig.add_trace(go.Scatter(x=c[:, 0], y=c[:, col], mode="lines+markers", name=titles[r - 1], showlegend=False,
                                 line=dict(color=COLORS[0])), row=r, col=1)
    fig.add_hline(y=d.process["clearance_mm"], line=LIMIT_LINE, row=3, col=1)
    if terms:
        keys = sorted({k for _, t in terms for k in t} - {"alive"})
        steps = [s for s, _ in terms]
        for n, k in enumerate(keys):
            fig.add_trace(go.Scatter(x=steps, y=[t.get(k) for _, t in terms], mode="lines+markers", name=k,
                                     line=dict(color=COLORS[n % len(COLORS)])), row=4, col=1)
    if tr.get("best_step") is not None:
        fig.add_vline(x=tr["best_step"], line=dict(color="#2ca02c", dash="dot"), annotation_text="best (shipped)",
                      row="all", col=1)
    fig.update_xaxes(title_text="training step", row=rows, col=1)
    fig.update_layout(height=230 * rows + 80, title="Training: evaluations of the deterministic policy", **LAYOUT)
    return fig
