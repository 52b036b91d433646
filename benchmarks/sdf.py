"""Clearance features at batch speed (issue 11): the body distance field (`BodyField`) and
the batched group clearances (`BatchClearance`) against the FCL features (`SceneClearance`),
side by side in one run. Writes benchmarks/results/sdf.json and prints tables.

    .venv/bin/python benchmarks/sdf.py [--quick] [--baseline REV]

1. Point-to-body distance candidates on the door_inner body (46,632 triangles), points up
   to 60 mm from the surface: libigl (exact), the compiled query's AABB tree (exact,
   `nearkernels.point_distances`), trimesh.proximity (exact), a cKDTree on dense surface
   samples (approximate), the grid lookup; open3d / pysdf are not installed.
2. Voxel size: build time, memory and trilinear error of door_inner's field per voxel.
3. Per example cell: field build (cold) and cache load, memory, BatchClearance set-up,
   per-configuration query time at N = 8 / 16 / 32 / 64 vs SceneClearance on seam-following
   states (medians of repeats, CPU time, interleaved), fallbacks and exact refinements per
   configuration, and the error vs FCL by FCL distance band on 1,500 configurations with
   joint noise 0 / 0.02 / 0.05 / 0.1 rad. Then the states the batched env visits under
   random actions (64 envs, steps 10-210, the N = 64 queries): CPU time per configuration
   and the counters; with `--baseline REV` the BatchClearance of git revision REV
   (seamgen/collision/sdf.py and its kernel modules as of REV) on the same states, interleaved.
4. A synthetic 50k-triangle door-scale panel: build time and memory.
5. The numba kernels' compile time: the first query in a fresh interpreter with an empty
   numba cache (cold, as in a fresh clone) and with the cache written (warm).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import igl
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from seamgen.collision.groups import SceneClearance
from seamgen.collision.sdf import BatchClearance, BodyField
from seamgen.collision.shapes import surface_samples
from seamgen.plan.stage import make_scene
from seamgen.rl.env import clearance_groups, start_configs
from seamgen.workcell import load_workcell

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "sdf.json"
CELLS = ("door_inner", "wheel_arch", "roof_ditch")
BANDS_MM = ((-1e9, 0.0), (0.0, 5.0), (5.0, 20.0), (20.0, 50.0))


def seam_configs(wc, scene) -> np.ndarray:
    """IK along every seam leg (frames turned by the start's spin), warm-started."""
    out = []
    for leg, st in zip(wc.legs, start_configs(wc, scene)):
        Rz = np.eye(4)
        c, s = np.cos(st.spin), np.sin(st.spin)
        Rz[:2, :2] = [[c, -s], [s, c]]
        q = st.q
        for F in leg.frames:
            r = wc.chain.ik(F @ Rz, q)
            if np.all(np.isfinite(r.q)):
                q = r.q
            out.append(q)
    return np.array(out)


def feature_groups(wc) -> dict:
    """The learning environment's groups (seamgen.rl.env.clearance_groups): features capped
    at 50 mm, the rest links at the penalty margin (clearance + 5 mm)."""
    return clearance_groups(wc, 0.05, (wc.cell.process.clearance_mm + 5.0) * 1e-3)


def curved_panel(faces: int = 50_000, size=(1.2, 1.0)) -> trimesh.Trimesh:
    """A doubly curved door-scale sheet of about `faces` triangles (metres)."""
    nx = int(np.sqrt(faces / 2 * size[0] / size[1]))
    ny = int(faces / 2 / nx)
    X, Y = np.meshgrid(np.linspace(0, size[0], nx + 1), np.linspace(0, size[1], ny + 1), indexing="ij")
    Z = 0.06 * np.cos(2.5 * X) * np.cos(2.0 * Y) + 0.15 * (X / size[0]) ** 2
    V = np.c_[X.ravel() + 1.0, Y.ravel() - 0.5, Z.ravel() + 0.5]
    i = np.arange(V.shape[0]).reshape(nx + 1, ny + 1)
    a, b, c, d = i[:-1, :-1].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel(), i[:-1, 1:].ravel()
    return trimesh.Trimesh(V, np.r_[np.c_[a, b, c], np.c_[a, c, d]], process=False)


def near_points(mesh, m: int, seed: int = 0) -> np.ndarray:
    """m points within 60 mm of the surface (random directions from surface samples)."""
    rng = np.random.default_rng(seed)
    s, _ = trimesh.sample.sample_surface(mesh, m, seed=seed)
    u = rng.normal(size=(m, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return s + u * rng.uniform(0.0, 0.06, (m, 1))


def exact(mesh, P) -> np.ndarray:
    d2, _, _ = igl.point_mesh_squared_distance(P, np.asarray(mesh.vertices, float), np.asarray(mesh.faces))
    return np.sqrt(d2)


def err_by_band(err: np.ndarray, ref: np.ndarray, bands=((0, 5), (5, 20), (20, 50))) -> dict:
    out = {}
    for a, b in bands:
        m = (ref >= a * 1e-3) & (ref < b * 1e-3)
        if m.any():
            e = np.abs(err[m])
            out[f"{a}-{b}mm"] = {"n": int(m.sum()), "max_mm": round(float(e.max()) * 1e3, 4),
                                 "p99_mm": round(float(np.percentile(e, 99)) * 1e3, 4)}
    return out


def cpu_median(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts))


# -- 1. candidates --------------------------------------------------------------------------
def candidates(mesh, m: int) -> dict:
    P = near_points(mesh, m)
    ref = exact(mesh, P)
    V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces)
    out = {"points": m, "triangles": len(F)}
    t0 = time.perf_counter()
    igl.point_mesh_squared_distance(P, V, F)
    out["libigl_point_mesh_squared_distance"] = {"exact": True, "pts_per_s": round(m / (time.perf_counter() - t0))}
    from seamgen.collision.nearkernels import build_bvh, point_distances

    t0 = time.perf_counter()
    tree = build_bvh(np.ascontiguousarray(V[F[:, 0]]), np.ascontiguousarray(V[F[:, 1]]), np.ascontiguousarray(V[F[:, 2]]), 4)
    tri = np.ascontiguousarray(np.concatenate([V[F[tree[4], 0]], V[F[tree[4], 1]], V[F[tree[4], 2]]], axis=1))
    build = time.perf_counter() - t0  # includes the first call's compile when the numba cache is cold
    point_distances(P[:10], *tree[:4], tri)
    t0 = time.perf_counter()
    d, _ = point_distances(P, *tree[:4], tri)
    out["kernel_aabb_tree_point_distances"] = {"exact": True, "pts_per_s": round(m / (time.perf_counter() - t0)),
                                               "build_s": round(build, 2),
                                               "max_diff_vs_libigl_m": float(np.abs(d - ref).max())}
    k = min(m, 5000)
    t0 = time.perf_counter()
    trimesh.proximity.closest_point(mesh, P[:k])
    out["trimesh_proximity_closest_point"] = {"exact": True, "pts_per_s": round(k / (time.perf_counter() - t0))}
    for h in (0.002, 0.001):
        t0 = time.perf_counter()
        S = surface_samples(mesh, h)
        tree = cKDTree(S)
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        d, _ = tree.query(P)
        rate = m / (time.perf_counter() - t0)
        out[f"ckdtree_surface_samples_{h * 1e3:g}mm"] = {
            "exact": False, "samples": len(S), "build_s": round(build, 2), "pts_per_s": round(rate),
            "memory_mb": round(S.nbytes * 2 / 1e6, 1), "error": err_by_band(d - ref, ref)}
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["SEAMGEN_CACHE"] = tmp
        t0 = time.perf_counter()
        f = BodyField.build(mesh)
        build = time.perf_counter() - t0
    f.query(P[:1000])
    t0 = time.perf_counter()
    d, _ = f.query(P)
    rate = m / (time.perf_counter() - t0)
    inb = ref < f.band
    out["grid_lookup"] = {"exact": False, "voxel_mm": f.voxel * 1e3, "build_s": round(build, 2), "pts_per_s": round(rate),
                          "memory_mb": round(f.nbytes / 1e6, 1), "error": err_by_band((d - ref)[inb], ref[inb])}
    out["not_installed"] = [n for n in ("open3d", "pysdf") if importlib.util.find_spec(n) is None]
    return out


# -- 2. voxel size ----------------------------------------------------------------------------
def voxel_sizes(mesh, voxels) -> list:
    P = near_points(mesh, 40000, seed=1)
    ref = exact(mesh, P)
    rows = []
    for h in voxels:
        t0 = time.perf_counter()
        f = BodyField.build(mesh, voxel=h, cache=False)
        build = time.perf_counter() - t0
        d, _ = f.query(P)
        inb = ref < f.band - 0.002
        rows.append({"voxel_mm": h * 1e3, "build_s": round(build, 2), "memory_mb": round(f.nbytes / 1e6, 2),
                     "bricks": f.bricks, "error": err_by_band((d - ref)[inb], ref[inb], ((0, 5), (5, 20), (20, 50)))})
        print(f"  voxel {h * 1e3:.0f} mm: build {build:.1f} s, {f.nbytes / 1e6:.1f} MB, "
              + ", ".join(f"{k} max {v['max_mm']:.2f}" for k, v in rows[-1]["error"].items()))
    return rows


# -- 3. cells ---------------------------------------------------------------------------------
def cell_row(name: str, repeats: int, noisy: int) -> dict:
    wc = load_workcell(None, None, ROOT / "cells" / name / "cell.yaml")
    scene = make_scene(wc)
    groups = feature_groups(wc)
    row: dict = {"cell": name, "triangles": len(wc.body.faces)}
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["SEAMGEN_CACHE"] = tmp
        t0 = time.perf_counter()
        field = BodyField.build(wc.body)
        row["field_build_s"] = round(time.perf_counter() - t0, 2)
        t0 = time.perf_counter()
        again = BodyField.build(wc.body)
        row["field_load_s"] = round(time.perf_counter() - t0, 3)
        assert again.loaded
    row["field_mb"] = round(field.nbytes / 1e6, 2)
    row["bricks"] = field.bricks
    t0 = time.perf_counter()
    batch = BatchClearance(scene, groups, field)
    row["batch_setup_s"] = round(time.perf_counter() - t0, 2)
    row["part_samples"] = batch.n_points
    row["parts"] = {p.name: {"spacing_mm": round(float(s) * 1e3, 2), "near_mm": round(float(n) * 1e3, 2)}
                    for p, s, n in zip(batch._parts, batch._spacing, batch._near)}
    ref = SceneClearance(scene, groups)
    # seam-following states: timing side by side
    Q = seam_configs(wc, scene)
    P = wc.chain.link_poses(Q)
    n = len(Q)

    def run_scene():
        for q, p in zip(Q, P):
            ref.set_state(q, link_poses=p)
            ref.query()

    def run_batch(N):
        def go():
            for s in range(0, n, N):
                batch.query(P[s:s + N])
        return go

    t_scene, t_batch = [], {8: [], 16: [], 32: [], 64: []}
    for _ in range(repeats):
        t_scene.append(cpu_median(run_scene, 1))
        for N, ts in t_batch.items():
            ts.append(cpu_median(run_batch(N), 1))
    row["seam_states"] = n
    row["scene_us_per_config"] = round(float(np.median(t_scene)) / n * 1e6, 1)
    for N, ts in t_batch.items():
        row[f"batch_N{N}_us_per_config"] = round(float(np.median(ts)) / n * 1e6, 1)
    batch.stats = dict.fromkeys(batch.stats, 0)
    run_batch(16)()
    row["seam_fallbacks_per_config"] = round(batch.stats["fallbacks"] / n, 3)
    row["seam_nozzle_collides_per_config"] = round(batch.stats["collides"] / n, 3)
    row["seam_refined_parts_per_config"] = round(batch.stats["refined"] / n, 3)
    row["seam_gjk_parts_per_config"] = round(batch.stats["gjk"] / n, 3)
    row["seam_nozzles_proven_free_per_config"] = round(batch.stats["proven_free"] / n, 3)
    # accuracy on noisy states
    rng = np.random.default_rng(5)
    sig = rng.choice([0.0, 0.02, 0.05, 0.1], noisy)[:, None]
    Qn = np.clip(Q[rng.integers(0, n, noisy)] + sig * rng.normal(size=(noisy, wc.chain.n)), wc.chain.lower, wc.chain.upper)
    Pn = wc.chain.link_poses(Qn)
    D = []
    for q, p in zip(Qn, Pn):
        ref.set_state(q, link_poses=p)
        D.append(ref.query().distance)
    D = np.array(D)
    batch.stats = dict.fromkeys(batch.stats, 0)
    B = np.concatenate([batch.query(Pn[s:s + 16]).distance for s in range(0, noisy, 16)])
    row["noisy_fallbacks_per_config"] = round(batch.stats["fallbacks"] / noisy, 3)
    row["noisy_nozzle_collides_per_config"] = round(batch.stats["collides"] / noisy, 3)
    cap = np.broadcast_to(batch._cap, D.shape)
    live = D < cap
    err = {}
    for a, b in BANDS_MM:
        m = live & (D > a * 1e-3) & (D <= b * 1e-3) if a >= 0 else live & (D <= 0)
        e = np.abs(B - D)[m]
        err["contact" if a < 0 else f"{a:g}-{b:g}mm"] = {
            "n": int(m.sum()), "max_mm": round(float(e.max()) * 1e3, 4) if e.size else None,
            "p99_mm": round(float(np.percentile(e, 99)) * 1e3, 4) if e.size else None}
    capped = ~live
    err["capped_by_fcl"] = {"n": int(capped.sum()), "batch_below_cap": int((B[capped] < cap[capped]).sum()),
                            "max_mm": round(float(np.abs(B - D)[capped].max()) * 1e3, 4)}
    row["noisy_configs"] = noisy
    row["error_vs_fcl"] = err
    row["contact_mismatches"] = int(((B <= 0) != (D <= 0)).sum())
    return row


def env_states(wc, scene, steps=(10, 210), n_envs: int = 64) -> list:
    """The link poses of the N = n_envs clearance queries of a BatchSeamEnv under random
    actions (seed 0), steps[0] to steps[1] (resets query fewer configurations: left out)."""
    from seamgen.rl.batch import BatchSeamEnv
    from seamgen.rl.config import TrainConfig

    cfg = TrainConfig()
    env = BatchSeamEnv(wc, start_configs(wc, scene, cfg.env), n_envs, cfg.env, scene=scene)
    env.seed(0)
    env.reset()
    A = np.random.default_rng(0).uniform(-1, 1, (steps[1], n_envs, 6)).astype(np.float32)
    for a in A[:steps[0]]:
        env.step(a)
    rec, query = [], env.clearance.query

    def spy(P):
        if len(P) == n_envs:
            rec.append(np.array(P))
        return query(P)

    env.clearance.query = spy
    for a in A[steps[0]:]:
        env.step(a)
    env.clearance.query = query
    return rec


def baseline_class(rev: str):
    """BatchClearance as of git revision `rev` (its sdf.py and kernel modules in a temporary
    package, importing its kernels from there)."""
    import subprocess
    import sys

    tmp = Path(tempfile.mkdtemp(prefix="sdf-baseline-"))
    pkg = tmp / "sdf_baseline"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    names = ("sdf", "sdfkernels", "nearkernels")
    for name in names:
        got = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:seamgen/collision/{name}.py"],
                             capture_output=True, text=True)
        if got.returncode != 0:  # a revision before the kernels were split
            continue
        src = got.stdout
        for n in names[1:]:
            src = src.replace(f"seamgen.collision.{n}", f"sdf_baseline.{n}")
        (pkg / f"{name}.py").write_text(src)
    sys.path.insert(0, str(tmp))
    return importlib.import_module("sdf_baseline.sdf").BatchClearance


def env_row(name: str, repeats: int, baseline=None) -> dict:
    """CPU µs per configuration on the batched env's random-action states (N = 64), the
    counters per configuration, and the baseline's time on the same states, interleaved."""
    wc = load_workcell(None, None, ROOT / "cells" / name / "cell.yaml")
    scene = make_scene(wc)
    Ps = env_states(wc, scene)
    groups = feature_groups(wc)
    runs = {"batch": BatchClearance(scene, groups)}
    if baseline is not None:
        runs["baseline"] = baseline(scene, groups, runs["batch"].field)
    for b in runs.values():
        b.query(Ps[0])
    ts = {k: [] for k in runs}
    for _ in range(repeats):
        for k, b in runs.items():
            ts[k].append(cpu_median(lambda: [b.query(P) for P in Ps], 1))
    row = {"cell": name, "queries": len(Ps), "configs": 64 * len(Ps)}
    for k, v in ts.items():
        row[f"{k}_us_per_config"] = round(float(np.median(v)) / (64 * len(Ps)) * 1e6, 1)
    b = runs["batch"]
    b.stats = dict.fromkeys(b.stats, 0)
    for P in Ps:
        b.query(P)
    row["per_config"] = {k: round(v / b.stats["configs"], 4) for k, v in b.stats.items() if k not in ("configs",)}
    return row


def numba_compile() -> dict:
    """Seconds of the first BatchClearance query in a fresh interpreter with an empty numba
    cache (cold: compiles `sdfkernels`, as in a fresh clone) and again (warm: cache load),
    on roof_ditch (its field taken from the disk cache)."""
    import subprocess
    import sys

    code = ("import time, numpy as np; from pathlib import Path; import sys; sys.path.insert(0, {!r})\n"
            "from sdf import seam_configs, feature_groups, ROOT\n"
            "from seamgen.collision.sdf import BatchClearance, BodyField\n"
            "from seamgen.plan.stage import make_scene\nfrom seamgen.workcell import load_workcell\n"
            "wc = load_workcell(None, None, ROOT / 'cells' / 'roof_ditch' / 'cell.yaml'); scene = make_scene(wc)\n"
            "b = BatchClearance(scene, feature_groups(wc), BodyField.build(wc.body))\n"
            "P = wc.chain.link_poses(seam_configs(wc, scene)[:16])\n"
            "t0 = time.perf_counter(); b.query(P); t1 = time.perf_counter(); b.query(P)\n"
            "print(t1 - t0, time.perf_counter() - t1)\n").format(str(ROOT / "benchmarks"))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, SEAMGEN_CACHE=os.path.join(tmp, "fields"))
        for tag in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            first, second = map(float, r.stdout.split())
            out[f"{tag}_first_query_s"] = round(first, 3)
        out["later_query_s"] = round(second, 4)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats and points")
    ap.add_argument("--baseline", metavar="REV", help="time BatchClearance as of git revision REV on the env states too")
    args = ap.parse_args()
    repeats, noisy = (2, 300) if args.quick else (5, 1500)
    out: dict = {"machine": f"{platform.machine()}, {os.cpu_count()} cores", "load_average": os.getloadavg()[0]}
    door = load_workcell(None, None, ROOT / "cells" / "door_inner" / "cell.yaml").body
    print("candidates (door_inner body)")
    out["candidates"] = candidates(door, 20000 if args.quick else 100000)
    for k, v in out["candidates"].items():
        if isinstance(v, dict):
            print(f"  {k:40s} {v['pts_per_s']:>12,} pts/s  exact={v['exact']}")
    print("voxel size (door_inner body)")
    out["voxel_sizes"] = voxel_sizes(door, (0.004, 0.005, 0.006) if args.quick else (0.003, 0.004, 0.005, 0.006))
    out["numba_compile"] = numba_compile()
    print(f"numba: {out['numba_compile']}")
    out["cells"] = []
    for name in CELLS:
        r = cell_row(name, repeats, noisy)
        out["cells"].append(r)
        print(f"{name}: build {r['field_build_s']} s, load {r['field_load_s']} s, {r['field_mb']} MB, "
              f"scene {r['scene_us_per_config']} us/config, batch N16 / N64 {r['batch_N16_us_per_config']} / "
              f"{r['batch_N64_us_per_config']} us/config, "
              f"fallbacks {r['seam_fallbacks_per_config']}/config, errors {r['error_vs_fcl']}")
    base = baseline_class(args.baseline) if args.baseline else None
    out["baseline"] = args.baseline
    out["env_states"] = []
    for name in CELLS:
        r = env_row(name, 3 if args.quick else 5, base)
        out["env_states"].append(r)
        print(f"{name} env states: {r}")
    panel = curved_panel(50_000)
    t0 = time.perf_counter()
    f = BodyField.build(panel, cache=False)
    out["synthetic_50k"] = {"triangles": len(panel.faces), "size_m": [1.2, 1.0], "build_s": round(time.perf_counter() - t0, 2),
                            "memory_mb": round(f.nbytes / 1e6, 2), "bricks": f.bricks}
    print(f"50k panel: {out['synthetic_50k']}")
    out["load_average_end"] = os.getloadavg()[0]
    OUT.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
