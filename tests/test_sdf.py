"""The body distance field (`BodyField`) and the batched clearance features
(`BatchClearance`) against the exact FCL features (`SceneClearance`) on the three example
cells, the field's disk cache and its memory on a 50k-triangle door-scale body."""

from __future__ import annotations

import time
from pathlib import Path

import igl
import numpy as np
import pytest
import trimesh

from seamgen.collision.groups import SceneClearance
from seamgen.collision.sdf import BatchClearance, BodyField, cache_dir, field_key

ROOT = Path(__file__).resolve().parents[1]
CELLS = ("door_inner", "wheel_arch", "roof_ditch")
CONFIGS = 1000  # random configurations near each body
NEAR_TOL = 0.5e-3  # m: |batch - FCL| where FCL is below 20 mm (the brief's tolerance)
NEAR_ZONE = 0.020  # m
# m: beyond 20 mm: measured ≤ 0.7 mm with the best sample's distance to the triangles nearest
# its voxel's corners (the default, benchmarks/results/sdf.json) and ≤ 0.80 mm with the
# field's own estimate (`far="field"`), over the three cells; asserted with margin
FAR_TOL = 1.5e-3
BODY_POINT_TOL = 2.5e-3  # m: a reported body point lies this close to the body (field zone)


def _bench():
    """benchmarks/sdf.py, whose configurations, groups and synthetic panel the test shares."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("seamgen_bench_sdf", ROOT / "benchmarks" / "sdf.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


BENCH = _bench()
seam_configs, feature_groups, curved_panel = BENCH.seam_configs, BENCH.feature_groups, BENCH.curved_panel


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """$SEAMGEN_CACHE pointing at a fresh folder for the whole module."""
    path = tmp_path_factory.mktemp("seamgen-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SEAMGEN_CACHE", str(path))
        yield path


@pytest.fixture(scope="module")
def comparisons(cache):
    """Per cell: FCL and batch features of CONFIGS configurations near the body (seam
    following + joint noise of 0, 0.02, 0.05 or 0.1 rad)."""
    from seamgen.plan.stage import make_scene
    from seamgen.workcell import load_workcell

    out = {}
    rng = np.random.default_rng(11)
    for name in CELLS:
        wc = load_workcell(None, None, ROOT / "cells" / name / "cell.yaml")
        scene = make_scene(wc)
        groups = feature_groups(wc)
        field = BodyField.build(wc.body)
        assert not field.loaded  # a fresh cache
        batch = BatchClearance(scene, groups, field)
        exact = SceneClearance(scene, groups)
        Q0 = seam_configs(wc, scene)
        noise = rng.choice([0.0, 0.02, 0.05, 0.1], CONFIGS)[:, None]
        Q = np.clip(Q0[rng.integers(0, len(Q0), CONFIGS)] + noise * rng.normal(size=(CONFIGS, wc.chain.n)),
                    wc.chain.lower, wc.chain.upper)
        P = wc.chain.link_poses(Q)
        ref = []
        for q, p in zip(Q, P):
            exact.set_state(q, link_poses=p)
            ref.append(exact.query())
        got = [batch.query(P[s:s + 16]) for s in range(0, CONFIGS, 16)]
        out[name] = {
            "wc": wc, "batch": batch, "scene": scene, "groups": groups, "field": field, "P": P,
            "D": np.array([r.distance for r in ref]),
            "B": np.concatenate([g.distance for g in got]),
            "rp": np.concatenate([g.robot_point for g in got]),
            "bp": np.concatenate([g.body_point for g in got]),
            "cap": np.broadcast_to(batch._cap, (CONFIGS, len(batch.names))),
        }
    return out


@pytest.mark.parametrize("name", CELLS)
def test_near_contact_features_agree_with_fcl(comparisons, name):
    c = comparisons[name]
    D, B, cap = c["D"], c["B"], c["cap"]
    near = (D < NEAR_ZONE) & (D < cap)  # FCL below 20 mm and below the group's cap
    assert near.sum() >= 150, "too few groups near contact to say anything"
    assert (D <= 0).sum() >= 100, "too few contacts"
    err = np.abs(B - D)[near]
    assert err.max() <= NEAR_TOL, f"max |batch - fcl| {err.max() * 1e3:.3f} mm near contact"
    np.testing.assert_array_equal(B <= 0, D <= 0)  # contact: never missed, never invented


@pytest.mark.parametrize("name", CELLS)
def test_far_features_are_capped_consistently(comparisons, name):
    c = comparisons[name]
    D, B, cap = c["D"], c["B"], c["cap"]
    far = D >= NEAR_ZONE
    assert far.sum() > 0
    assert np.abs(np.minimum(B, cap) - np.minimum(D, cap))[far].max() <= FAR_TOL
    assert (B <= cap).all()  # never above the cap
    capped = B == cap  # "nothing nearer than the cap": exactly the cap and no points
    assert np.isnan(c["rp"][capped]).all() and np.isnan(c["bp"][capped]).all()
    measured = ~capped  # points everywhere else but on the contact-only nozzle (a boolean test)
    measured[:, c["batch"].names.index("nozzle")] = False
    assert np.isfinite(c["rp"][measured]).all() and np.isfinite(c["bp"][measured]).all()
    # where FCL says nothing is nearer than the cap, so does the batch (within the tolerance)
    assert (B[D >= cap] >= cap[D >= cap] - FAR_TOL).all()


@pytest.mark.parametrize("name", CELLS)
def test_nearest_points_are_on_the_body_and_that_far_apart(comparisons, name):
    c = comparisons[name]
    B, cap, rp, bp = c["B"], c["cap"], c["rp"], c["bp"]
    free = (B > 0) & (B < cap)
    assert free.sum() > 100
    gap = np.linalg.norm(rp - bp, axis=-1)[free]
    np.testing.assert_allclose(gap, B[free], atol=1e-6)
    body = c["wc"].body
    d2, _, _ = igl.point_mesh_squared_distance(bp[free], np.asarray(body.vertices, float), np.asarray(body.faces))
    on_body = np.sqrt(d2)
    assert on_body.max() <= BODY_POINT_TOL
    exact_zone = (B[free] < NEAR_ZONE)  # FCL or libigl points there
    assert on_body[exact_zone].max() <= 1e-5


def test_the_field_alone_answers_beyond_refine_within_the_far_tolerance(comparisons):
    """With the field's own estimate from 20 mm on (`far="field"`), the features from 20 mm
    to the cap are the trilinear estimate: within FAR_TOL of FCL, the body point near the
    body."""
    c = comparisons["wheel_arch"]
    batch = BatchClearance(c["scene"], c["groups"], c["field"], refine=NEAR_ZONE, far="field")
    P, D, cap = c["P"], c["D"], c["cap"]
    got = [batch.query(P[s:s + 16]) for s in range(0, len(P), 16)]
    B = np.concatenate([g.distance for g in got])
    bp = np.concatenate([g.body_point for g in got])
    near = (D < NEAR_ZONE) & (D < cap)
    assert np.abs(B - D)[near].max() <= NEAR_TOL
    grid = (B >= NEAR_ZONE + 0.005) & (B < cap)  # answered by the field
    assert grid.sum() > 50
    assert np.abs(np.minimum(B, cap) - np.minimum(D, cap))[D >= NEAR_ZONE].max() <= FAR_TOL
    body = c["wc"].body
    d2, _, _ = igl.point_mesh_squared_distance(bp[grid], np.asarray(body.vertices, float), np.asarray(body.faces))
    assert np.sqrt(d2).max() <= BODY_POINT_TOL


@pytest.mark.parametrize("name", CELLS)
def test_a_batch_answers_what_its_configurations_answer_one_by_one(comparisons, name):
    """Every owner's answer depends on its pose alone (the batched env against the scalar
    one relies on it), and the nozzle proven free in the kernel is what FCL says."""
    c = comparisons[name]
    P = c["P"][:48]
    whole = c["batch"].query(P)
    for i in range(0, 48, 7):
        one = c["batch"].query(P[i:i + 1])
        np.testing.assert_array_equal(one.distance[0], whole.distance[i])
        np.testing.assert_array_equal(one.robot_point[0], whole.robot_point[i])
        np.testing.assert_array_equal(one.body_point[0], whole.body_point[i])
    fcl_nozzle = BatchClearance(c["scene"], c["groups"], c["field"], prove_free=0).query(P)
    np.testing.assert_array_equal(fcl_nozzle.distance, whole.distance)


def test_the_kernels_tree_distances_are_libigls(comparisons):
    """The AABB tree of the compiled query (`nearkernels.build_bvh`) gives libigl's exact
    point distances and closest points; the triangles nearest a point's voxel corners never
    give less than that (they are real triangles), and nearly always the same."""
    from seamgen.collision.sdfkernels import _corner_nearest

    c = comparisons["wheel_arch"]
    batch, body, field = c["batch"], c["wc"].body, c["field"]
    X = BENCH.near_points(body, 5000, seed=3)
    d, C = batch.point_distances(X)
    d2, _, C2 = igl.point_mesh_squared_distance(X, np.asarray(body.vertices, float), np.asarray(body.faces))
    np.testing.assert_allclose(d, np.sqrt(d2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(C, C2, rtol=0, atol=1e-9)
    fc = (*batch._kff[:4], *batch._kfi)
    inside = d < field.band - 0.01
    dc = np.array([np.sqrt(_corner_nearest(*((x - field.origin) / field.voxel), fc, field._base,
                                           field.nearest.ravel(), batch._tri0, *x)[0]) for x in X[inside]])
    assert (dc >= d[inside] - 1e-12).all()
    assert np.mean(dc <= d[inside] + 1e-9) > 0.95


def test_gjk_gives_fcls_hull_to_triangle_distance(comparisons):
    """`nearkernels.gjk` (the hull against one body triangle, below near) against FCL's exact
    distance of the hull's surface triangles and that triangle (as `CollisionScene._exact`),
    for the gun and link_5 placed at random 1-15 mm from random body triangles: the same
    distance (1e-9 m), realised by the witness points."""
    import fcl

    from seamgen.collision.nearkernels import gjk
    from seamgen.collision.shapes import fcl_bvh

    c = comparisons["wheel_arch"]
    batch, body = c["batch"], c["wc"].body
    V, F = np.asarray(body.vertices, float), np.asarray(body.faces)
    rng = np.random.default_rng(4)
    req = fcl.DistanceRequest(enable_nearest_points=True)
    sW, sA, sB, lam, v, tl, bl, out = (np.empty((4, 3)), np.empty((4, 3)), np.empty((4, 3)), np.empty(4),
                                       np.empty(3), np.empty(4), np.empty(3), np.empty(7))
    idx, hint = np.empty(4, np.int64), np.zeros(1, np.int64)
    checked = 0
    for name in ("gun", "link_5"):
        u = [p.name for p in batch._parts].index(name)
        part = batch._parts[u]
        k0, k1 = batch._hull_off[u], batch._hull_off[u + 1]
        Kv = batch._hullv[k0:k1]
        surface = fcl_bvh(part.hull)  # FCL's exact hull distance: its surface triangles (CollisionScene._exact)
        for _ in range(60):
            t = F[rng.integers(len(F))]
            T = V[t]
            # the hull's nearest vertex toward the triangle 1-15 mm away from it, turned at random
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            Kw = Kv @ q.T
            n = np.cross(T[1] - T[0], T[2] - T[0])
            n /= np.linalg.norm(n)
            shift = T.mean(axis=0) + n * rng.uniform(0.001, 0.015) - Kw[np.argmin(Kw @ n)]
            Tl = (T - shift) @ q  # the triangle in the hull's frame
            hint[0] = k0
            r = gjk(batch._hullv, k0, k1, Tl, np.inf, out, n @ q, sW, sA, sB, lam, v, idx, tl, bl, *batch._nbr, hint)
            tri = fcl.BVHModel()
            tri.beginModel(1, 3)
            tri.addSubModel(T, np.array([[0, 1, 2]]))
            tri.endModel()
            res = fcl.DistanceResult()
            ref = fcl.distance(fcl.CollisionObject(surface, fcl.Transform(q, shift)),
                               fcl.CollisionObject(tri), req, res)
            if ref <= 0:
                continue
            assert r == 0
            assert abs(out[0] - ref) <= 1e-9
            pa, pb = out[1:4] @ q.T + shift, out[4:7] @ q.T + shift
            assert abs(np.linalg.norm(pa - pb) - out[0]) <= 1e-12
            checked += 1
    assert checked >= 100


def test_the_nozzle_is_contact_only(comparisons):
    c = comparisons["door_inner"]
    g = c["batch"].names.index("nozzle")
    assert set(np.unique(c["B"][:, g])) <= {0.0, 0.05}
    assert (c["B"][:, g] == 0).sum() > 10


def test_field_query_matches_libigl_and_is_band_outside():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    f = BodyField.build(mesh, cache=False)
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    P = dirs * rng.uniform(0.11, 0.30, (4000, 1))
    d2, _, _ = igl.point_mesh_squared_distance(P, np.asarray(mesh.vertices, float), np.asarray(mesh.faces))
    exact = np.sqrt(d2)
    d, g = f.query(P)
    inside = exact < f.band - 0.01
    assert np.abs(d - exact)[inside].max() < 0.5 * f.voxel  # trilinear of exact corner values
    far = exact > f.band + f.voxel * np.sqrt(3)  # all eight corners beyond the band
    assert (d[far] == f.band).all() and (g[far] == 0).all()
    away = inside & (exact > 0.01)  # the gradient points away from the sphere there
    assert (np.einsum("ij,ij->i", g[away], dirs[away]) > 0.95).all()
    assert (f.estimate(P[far]) <= exact[far] + 1e-9).all()  # a lower bound beyond the band


def test_the_cache_loads_the_same_field_and_keys_by_mesh(cache):
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.15)
    t0 = time.perf_counter()
    a = BodyField.build(mesh)
    cold = time.perf_counter() - t0
    assert not a.loaded and (cache_dir() / f"{a.key}.npz").exists()
    assert not [p for p in cache_dir().iterdir() if p.name.endswith(".tmp")]  # written atomically
    t0 = time.perf_counter()
    b = BodyField.build(mesh)
    warm = time.perf_counter() - t0
    assert b.loaded and warm < cold
    for k in ("index", "centre", "values", "nearest", "origin"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    P = np.random.default_rng(0).uniform(-0.2, 0.2, (500, 3))
    np.testing.assert_array_equal(a.query(P)[0], b.query(P)[0])
    moved = mesh.copy()
    moved.vertices[0] += 1e-4
    assert field_key(moved.vertices, moved.faces, voxel=a.voxel, band=a.band, brick=a.brick, reach=a.reach) != a.key
    assert field_key(mesh.vertices, mesh.faces, voxel=a.voxel / 2, band=a.band, brick=a.brick, reach=a.reach) != a.key
    c = BodyField.build(moved)
    assert not c.loaded and c.key != a.key


def test_a_50k_triangle_door_fits_in_200_mb():
    mesh = curved_panel(50_000)
    assert 49_000 <= len(mesh.faces) <= 51_000
    f = BodyField.build(mesh, cache=False)
    assert f.nbytes <= 200e6
    assert f.bricks > 1000  # the band really is covered
