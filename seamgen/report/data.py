"""Everything the report shows, gathered from a run folder as plain data (no plotting here).

Units: the arrays of `Series` and `Scene3D` are in the report's units (mm, deg, mm/s, deg/s,
s), converted once here from the run's SI values."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from seamgen import runfolder
from seamgen.errors import RunFolderError
from seamgen.motion.trajectory import Trajectory
from seamgen.units import DEG, MM

MAX_CLEARANCE_SAMPLES = 2000  # clearance is computed exactly (FCL) on at most this many samples
MAX_BODY_FACES = 30_000  # the 3D view's body mesh is decimated to at most this many triangles
MAX_LINK_FACES = 1200  # per robot link mesh in the 3D view (the KR 120's hulls have up to 9k)
MAX_INSTANTS = 5  # robot poses drawn in the 3D view
MIN_INSTANT_GAP_S = 0.25  # two candidate instants closer than this are one
MAX_SIBLINGS = 30  # newest comparable runs listed in the comparison table
SEAM_LIFT_MM = 1.0  # the seam polylines are drawn this far above the surface (no z-fighting)


@dataclass
class Series:
    """Per-sample values of the timed trajectory, report units."""

    t: np.ndarray  # (K,) s
    q_deg: np.ndarray  # (K, n)
    qd_deg_s: np.ndarray  # (K, n)
    gun: np.ndarray  # (K,) bool
    leg: np.ndarray  # (K,) leg index
    seam_s_mm: np.ndarray  # (K,) NaN off the seam
    tracking_mm: np.ndarray  # (K,) NaN off the seam
    axis_deg: np.ndarray  # (K,) NaN off the seam
    speed_mm_s: np.ndarray  # (K,) TCP speed
    bead_pct: np.ndarray  # (K,) bead in % of the nominal (seamgen.bead), NaN off the seam
    v_ref_mm_s: np.ndarray  # (K,) NaN off the seam
    tcp_mm: np.ndarray  # (K, 3)
    clear_idx: np.ndarray  # (C,) sample indices where the clearance was computed (C <= MAX_CLEARANCE_SAMPLES)
    clearance_mm: np.ndarray  # (C,) arm + gun vs body, capped at the scene cutoff
    nozzle_clearance_mm: np.ndarray  # (C,)
    clearance_link: list[str]  # (C,) closest part ('' when beyond the cutoff)


@dataclass
class Instant:
    t: float
    label: str
    origins_mm: np.ndarray  # (n+3, 3) link origins, the flange, the TCP
    vertices_mm: np.ndarray  # (V, 3) the link and tool meshes, world
    faces: np.ndarray  # (F, 3)


@dataclass
class Scene3D:
    body_vertices_mm: np.ndarray
    body_faces: np.ndarray
    body_faces_original: int
    seams: list[tuple[str, np.ndarray]]  # (leg id, (M, 3) mm)
    instants: list[Instant]


@dataclass
class ReportData:
    run: Path
    metrics: dict
    cell: dict  # RUN/cell.yaml as written
    traj: Trajectory
    series: Series
    scene: Scene3D
    limits: dict  # lower_deg, upper_deg, velocity_deg_s (per joint), joint names
    process: dict  # clearance_mm, position_tolerance_mm, axis_tolerance_deg, speed_mm_s
    training: dict | None
    programs: list[dict] = field(default_factory=list)  # one per RUN/programs/<fmt>
    siblings: list[dict] = field(default_factory=list)  # runs of the same cell (this one included)
    policy_inputs: dict | None = None
    reach_map: tuple | None = None  # (points mm (K, 3), mean rating or -1 where not reached, hover texts)


def cell_key(cell: dict) -> tuple | None:
    """What makes two runs comparable: the same body mesh and seam files (sha256)."""
    body = (cell.get("body") or {}).get("sha256")
    seams = tuple(sorted(str(s.get("sha256")) for s in cell.get("seams") or [] if isinstance(s, dict)))
    return (body, seams) if body and seams else None


# -- per-sample values ----------------------------------------------------------------
def subsample(n: int, limit: int, keep: np.ndarray | None = None) -> np.ndarray:
    """At most `limit` sorted indices of range(n), evenly spread with the first and last,
    plus up to limit // 10 indices of `keep` (e.g. the gun switches)."""
    if n <= limit:
        return np.arange(n)
    keep = np.unique(np.clip(np.asarray([] if keep is None else keep, int), 0, n - 1))[: limit // 10]
    base = np.round(np.linspace(0, n - 1, limit - len(keep))).astype(int)
    return np.unique(np.concatenate([base, keep]))


def sample_series(wc, traj: Trajectory, scene) -> Series:
    from seamgen.check import CUTOFF_M, bead_profile, reference_errors, speed_profile

    track, axis = reference_errors(wc, traj)
    speed = speed_profile(traj, wc.chain)
    bead = bead_profile(wc, traj, speed)
    switches = np.nonzero(np.diff(traj.gun.astype(int)))[0]
    idx = subsample(len(traj.t), MAX_CLEARANCE_SAMPLES, np.concatenate([switches, switches + 1]))
    d, link, nd = scene.clearance_batch(traj.q[idx], cutoff=CUTOFF_M)
    names = scene.link_names
    return Series(
        t=traj.t.copy(), q_deg=traj.q / DEG, qd_deg_s=traj.qd / DEG, gun=traj.gun.copy(), leg=traj.leg.copy(),
        seam_s_mm=traj.seam_s / MM, tracking_mm=track / MM, axis_deg=axis / DEG, speed_mm_s=speed / MM,
        bead_pct=np.where(traj.gun, bead.ratio * 100, np.nan),
        v_ref_mm_s=traj.v_ref / MM, tcp_mm=traj.tcp[:, :3, 3] / MM, clear_idx=idx,
        clearance_mm=np.asarray(d) / MM, nozzle_clearance_mm=np.asarray(nd) / MM,
        clearance_link=[names[k] if k >= 0 else "" for k in np.asarray(link)])


# -- 3D scene -------------------------------------------------------------------------
def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices snapped to a grid and merged (the mean of each cell),
    collapsed and repeated triangles dropped; the grid grows until at most max_faces remain.
    Coarse but robust (no manifold needed); for display only."""
    V, F = np.asarray(vertices, float), np.asarray(faces, int)
    if len(F) <= max_faces:
        return V, F
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    cell = np.sqrt(2.0 * area / max_faces) * 0.5
    lo = V.min(axis=0)
    for _ in range(60):
        key = np.floor((V - lo) / cell).astype(np.int64)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        counts = np.bincount(inv)
        W = np.stack([np.bincount(inv, V[:, c]) for c in range(3)], axis=1) / counts[:, None]
        G = inv[F]
        good = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
        G = G[good]
        _, first = np.unique(np.sort(G, axis=1), axis=0, return_index=True)
        G = G[np.sort(first)]
        if len(G) <= max_faces:
            used, G = np.unique(G, return_inverse=True)
            return W[used], G.reshape(-1, 3)
        cell *= 1.25
    raise AssertionError("decimation did not converge")  # unreachable: one grid cell has no faces


def robot_instants(traj: Trajectory, metrics: dict) -> list[tuple[float, str]]:
    """Up to MAX_INSTANTS (time, label): home, gun on, mid-seam, the certified minimum
    clearance, gun off."""
    cands: list[tuple[float, str]] = []
    c = metrics.get("check") or {}
    if c.get("min_clearance_t_s") is not None:
        cands.append((float(c["min_clearance_t_s"]),
                      f"min clearance {metrics.get('min_clearance_mm')} mm ({c.get('min_clearance_link', '')})"))
    if len(traj.gun_on_t):
        cands.append((float(traj.gun_on_t[0]), "gun on"))
        cands.append((float(traj.gun_off_t[-1]), "gun off"))
        on = np.nonzero(traj.gun)[0]
        cands.append((float(traj.t[on[len(on) // 2]]), "mid seam"))
    cands.append((float(traj.t[0]), "start (home)"))
    out: list[tuple[float, str]] = []
    for t, label in cands:
        if all(abs(t - u) >= MIN_INSTANT_GAP_S for u, _ in out) and len(out) < MAX_INSTANTS:
            out.append((t, label))
    return sorted(out)


def _robot_meshes(wc) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(link index, vertices in that link's frame, faces): the link collision meshes and the
    gun and nozzle cylinders."""
    from seamgen.collision.scene import tool_meshes

    robot = wc.robot
    out = [(i, *decimate(m.vertices, m.faces, MAX_LINK_FACES))
           for i, m in enumerate(robot.link_meshes) if m is not None and len(m.faces)]
    for name, m in tool_meshes(wc.cell.tool, wc.chain.tcp).items():
        V = np.c_[np.asarray(m.vertices, float), np.ones(len(m.vertices))] @ robot.tip.T
        out.append((len(robot.link_names) - 1, V[:, :3], np.asarray(m.faces, int)))
    return out


def scene_3d(wc, traj: Trajectory, metrics: dict) -> Scene3D:
    body = wc.body
    V, F = decimate(np.asarray(body.vertices) / MM, np.asarray(body.faces), MAX_BODY_FACES)
    seams = [(leg.id, (leg.surface + SEAM_LIFT_MM * MM * leg.normal) / MM) for leg in wc.legs]
    meshes = _robot_meshes(wc)
    instants = []
    for t, label in robot_instants(traj, metrics):
        k = int(np.argmin(np.abs(traj.t - t)))
        q = traj.q[k]
        P = wc.chain.link_poses(q[None])[0]
        tcp = wc.chain.fk(q[None])[0]
        verts, faces, off = [], [], 0
        for link, Vl, Fl in meshes:
            verts.append(Vl @ P[link, :3, :3].T + P[link, :3, 3])
            faces.append(Fl + off)
            off += len(Vl)
        flange = P[-1] @ wc.robot.tip
        origins = np.vstack([P[:, :3, 3], flange[None, :3, 3], tcp[None, :3, 3]]) / MM
        instants.append(Instant(float(traj.t[k]), label, origins,
                                np.vstack(verts) / MM if verts else np.zeros((0, 3)),
                                np.vstack(faces) if faces else np.zeros((0, 3), int)))
    return Scene3D(V, F, len(body.faces), seams, instants)


def reach_points(wc, rows: list[dict]) -> tuple | None:
    """A placement's reach map rows (metrics.json setup.placement.map, `seamgen place --map`)
    on the seams in the world: points (mm), the mean rating of each sample's best solution
    (-1: not reached), hover texts; None without rows."""
    legs = {leg.id: leg for leg in wc.legs}
    P, v, text = [], [], []
    for r in rows:
        leg = legs.get(r.get("leg"))
        if leg is None:
            continue
        i = int(np.argmin(np.abs(leg.s / MM - float(r.get("s_mm", 0.0)))))
        rated = [r[k] for k in ("limits", "wrist", "dexterity", "clearance") if r.get(k) is not None]
        P.append(leg.surface[i] / MM)
        v.append(float(np.mean(rated)) if r.get("reachable") and rated else -1.0)
        text.append(f"{leg.id} s {r.get('s_mm')} mm: " + ("rating " + ", ".join(
            f"{k} {r[k]:.2f}" for k in ("limits", "wrist", "dexterity", "clearance") if r.get(k) is not None)
            if r.get("reachable") else f"not reached ({r.get('reason')})"))
    return (np.array(P), np.array(v), text) if P else None


# -- other artefacts of the run ---------------------------------------------------------
def training(run: Path, metrics: dict) -> dict | None:
    """The `train` block of metrics.json (or of policy/meta.json) when the run trained or
    loaded a policy, with the requested budget from the policy's settings."""
    tr = metrics.get("train")
    meta = runfolder.policy_meta(run)
    if not tr and meta:
        tr = meta.get("train")
    if not isinstance(tr, dict):
        return None
    out = dict(tr)
    cfg = (meta or {}).get("config") or {}
    if cfg:
        out["requested_timesteps"] = cfg.get("timesteps")
        out["n_envs"] = (cfg.get("ppo") or {}).get("n_envs")
        out["action"] = (cfg.get("env") or {}).get("action")
    if meta:
        out["seed"] = meta.get("seed")
    return out


def _summary(path: Path, metrics: dict, cell: dict, this: bool, mtime: float) -> dict:
    tr = metrics.get("train") or {}
    gates = metrics.get("gates") or {}
    return {"run": path.name, "path": str(path), "this": this, "planner": metrics.get("planner"),
            "robot": cell.get("robot"), "checked": metrics.get("cycle_time_s") is not None,
            "gates_ok": bool(gates) and all(gates.values()), "failed": [k for k, v in gates.items() if not v],
            "cycle_time_s": metrics.get("cycle_time_s"),
            "tracking_mean_mm": (metrics.get("tracking_error_mm") or {}).get("mean"),
            "tracking_max_mm": (metrics.get("tracking_error_mm") or {}).get("max"),
            "axis_max_deg": (metrics.get("axis_error_deg") or {}).get("max"),
            "speed_dev_max_pct": (metrics.get("speed_deviation_pct") or {}).get("max"),
            "min_clearance_mm": metrics.get("min_clearance_mm"), "collisions": metrics.get("collisions"),
            "wall_s": metrics.get("wall_s"), "train_timesteps": tr.get("timesteps"), "train_wall_s": tr.get("wall_s"),
            "mtime": mtime}


def sibling_runs(run: Path, cell: dict, metrics: dict) -> list[dict]:
    """Runs of the same cell (same body and seam sha256 in cell.yaml) in the run's parent
    folder, this run first, then the newest others (at most MAX_SIBLINGS)."""
    key = cell_key(cell)
    here = run.resolve()
    this = _summary(here, metrics, cell, True, runfolder.metrics_mtime(here))
    if key is None:
        return [this]
    others = [_summary(p, m, c, False, t) for p, c, m, t in runfolder.neighbour_runs(here) if cell_key(c) == key]
    others.sort(key=lambda s: -s["mtime"])
    return [this] + others[:MAX_SIBLINGS]


# -- all of it --------------------------------------------------------------------------
def load(run: Path) -> ReportData:
    """Read and compute everything for the report of a checked run folder."""
    from seamgen.check import CUTOFF_M
    from seamgen.collision.scene import CollisionScene

    metrics = runfolder.read_metrics(run)
    cell = runfolder.read_cell_dict(run)
    traj = runfolder.load_trajectory(run)
    if not runfolder.is_checked(metrics):
        raise RunFolderError("metrics.json has no check results: run `seamgen check` on the run first", run / runfolder.METRICS)
    wc = runfolder.load_workcell(run)
    scene = CollisionScene(wc.chain, wc.body, wc.cell.tool, cutoff=CUTOFF_M)
    series = sample_series(wc, traj, scene)
    vel = (metrics["check"].get("limits") or {}).get("velocity_deg_s")
    p = wc.cell.process
    meta = runfolder.policy_meta(run)
    return ReportData(
        run=run, metrics=metrics, cell=cell, traj=traj, series=series, scene=scene_3d(wc, traj, metrics),
        limits={"names": list(wc.robot.joint_names), "lower_deg": (wc.chain.lower / DEG).tolist(),
                "upper_deg": (wc.chain.upper / DEG).tolist(),
                "velocity_deg_s": list(vel) if vel else None},
        process={"clearance_mm": p.clearance_mm, "position_tolerance_mm": p.position_tolerance_mm,
                 "axis_tolerance_deg": p.axis_tolerance_deg, "speed_mm_s": p.speed_mm_s, "cutoff_mm": CUTOFF_M / MM,
                 "speed_tolerance_pct": wc.cell.motion.speed_tolerance_pct, "dosing": p.dosing,
                 "bead_tolerance_pct": p.bead_tolerance_pct, "min_speed_pct": p.min_speed_pct,
                 "dosing_lag_ms": p.dosing_lag_ms},
        training=training(run, metrics), programs=runfolder.program_entries(run), siblings=sibling_runs(run, cell, metrics),
        policy_inputs=(meta or {}).get("inputs"), reach_map=reach_points(wc, ((metrics.get("setup") or {}).get("placement") or {}).get("map") or []))
