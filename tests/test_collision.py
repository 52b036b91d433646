"""CollisionScene against shapes with known distances (KUKA KR 16 + default sealing gun)."""

from __future__ import annotations

import itertools

import fcl
import numpy as np
import pytest
import trimesh

from seamgen.cell.models import Tool
from seamgen.collision.scene import Clearance, CollisionScene
from seamgen.collision.shapes import covering_spheres, surface_samples, tool_meshes
from seamgen.robots.kinematics import Chain
from seamgen.robots.library import load_robot

D = np.radians
HOME = D([0, -90, 90, 0, 45, 0])
DOWN = D([0, 20, 60, 0, 10, 0])  # arm reaching below its base, nozzle pointing straight down


@pytest.fixture(scope="module")
def chain():
    tool = Tool()
    return Chain(load_robot("kr16"), tcp=tool.tcp_matrix())


def far_box():
    return trimesh.creation.box((0.1, 0.1, 0.1), transform=trimesh.transformations.translation_matrix([9, 9, 9]))


def plate(top_z: float, size=4.0, centre_xy=(0.5, 0.0), thick=0.02) -> trimesh.Trimesh:
    return trimesh.creation.box((size, size, thick), transform=trimesh.transformations.translation_matrix(
        [centre_xy[0], centre_xy[1], top_z - thick / 2]))


def sheet(n=50, size=(1.0, 1.0), centre=(1.2, 0.0, 0.2)) -> trimesh.Trimesh:
    gx = np.linspace(-size[0] / 2, size[0] / 2, n + 1)
    gy = np.linspace(-size[1] / 2, size[1] / 2, n + 1)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    Z = 0.08 * np.cos(2.5 * X) * np.cos(2.0 * Y) - 0.05 * X
    V = np.c_[X.ravel() + centre[0], Y.ravel() + centre[1], Z.ravel() + centre[2]]
    idx = np.arange(V.shape[0]).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return trimesh.Trimesh(V, np.r_[np.c_[a, b, c], np.c_[a, c, d]], process=False)


def world_hull(scene, part, q):
    P = scene.chain.link_poses(q)
    return part.hull.copy().apply_transform(P[part.parent])


@pytest.fixture(scope="module")
def far_scene(chain):
    return CollisionScene(chain, far_box(), Tool())


# -- tool geometry ------------------------------------------------------------------------
def test_tool_meshes_default_tool():
    tool = Tool()
    m = tool_meshes(tool, tool.tcp_matrix())
    assert set(m) == {"nozzle", "gun"}
    nz, gun = m["nozzle"], m["gun"]
    assert nz.is_watertight and nz.is_convex
    assert np.allclose(nz.bounds[:, 2], [0.19, 0.25])
    assert np.allclose(gun.bounds[:, 2], [0.0, 0.19])
    # circumscribed prisms: the true cylinders are inside
    assert 0.006 <= np.abs(nz.vertices[:, 0]).max() < 0.0062
    assert 0.030 <= np.abs(gun.vertices[:, :2]).max() < 0.031


def test_tool_meshes_tilted_and_short():
    tool = Tool(tcp_mm=(0, 0, 65), nozzle_length_mm=60)
    assert set(tool_meshes(tool, tool.tcp_matrix())) == {"nozzle"}  # 5 mm gun: left out
    tool = Tool(tcp_mm=(50, 0, 200), tcp_rpy_deg=(0, 30, 0))
    T = tool.tcp_matrix()
    nz = tool_meshes(tool, T)["nozzle"]
    z = T[:3, 2]
    s = (nz.vertices - T[:3, 3]) @ z
    assert np.isclose(s.max(), 0.0, atol=1e-12) and np.isclose(s.min(), -0.06, atol=1e-12)


# -- bounds machinery ---------------------------------------------------------------------
def test_surface_samples_cover_the_surface():
    body = sheet(n=8)  # large triangles: many samples per triangle
    h = 0.01
    S = surface_samples(body, h)
    pts, _ = trimesh.sample.sample_surface(body, 5000, seed=3)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(S).query(pts)
    assert d.max() <= h


def test_covering_spheres_contain_the_hull(chain):
    rng = np.random.default_rng(0)
    for m in chain.robot.link_meshes[1:4]:
        V = m.convex_hull.vertices
        C, r = covering_spheres(V, 0.08)
        w = rng.dirichlet(np.ones(4) * 0.3, size=4000)
        P = np.einsum("pk,pkd->pd", w, V[rng.integers(0, len(V), size=(4000, 4))])
        P = np.r_[P, V]
        inside = (np.linalg.norm(P[:, None] - C[None], axis=-1) <= r[None]).any(axis=1)
        assert inside.all()
        assert r.max() < 0.08  # the grid makes small spheres


# -- distances against analytic answers ---------------------------------------------------
@pytest.mark.parametrize("q456", [(0, 10, 0), (40, 25, 90), (-70, 35, -150)])
def test_plate_below_arm_exact_for_every_part(chain, q456):
    q = DOWN.copy()
    q[3:] = D(q456)
    top = -0.70
    scene = CollisionScene(chain, plate(top), Tool(), sample_spacing=0.03)  # a 4 m plate: coarser samples
    P = chain.link_poses(q)
    analytic = {p.name: (p.hull.vertices @ P[p.parent][:3, :3].T + P[p.parent][:3, 3])[:, 2].min() - top
                for p in scene.parts}
    exact = scene.exact_distances(q)
    assert set(exact) == set(analytic)
    for name in analytic:
        assert analytic[name] > 0.03
        assert exact[name] == pytest.approx(analytic[name], abs=1e-9), name
    c = scene.clearance(q, cutoff=np.inf)
    arm = {k: v for k, v in analytic.items() if k != "nozzle"}
    assert c.link == min(arm, key=arm.get)
    assert c.distance == pytest.approx(min(arm.values()), abs=1e-9)
    assert c.nozzle_distance == pytest.approx(analytic["nozzle"], abs=1e-9)
    assert c.point_body[2] == pytest.approx(top, abs=1e-9)
    assert c.point_robot[2] - top == pytest.approx(c.distance, abs=1e-9)
    # the robot point lies on the closest part's hull (the point order FCL returns is checked)
    hull = world_hull(scene, next(p for p in scene.parts if p.name == c.link), q)
    assert abs(trimesh.proximity.signed_distance(hull, c.point_robot[None])[0]) < 1e-6
    # with the default cutoff (0.1 m) everything farther is reported as the cutoff
    c2 = scene.clearance(q)
    if min(arm.values()) >= 0.1:
        assert c2.distance == 0.1 and c2.link is None and c2.point_robot is None
    assert c2.nozzle_distance == pytest.approx(min(analytic["nozzle"], 0.1), abs=1e-9)


def test_curved_body_against_trimesh(chain):
    """Two-sided check on a curved body with trimesh's exact point-to-mesh distances: points
    on the part's hull give an upper bound; the hull surface subdivided to edges ≤ e covers
    every hull point within e/√3, which gives the lower bound."""
    body = sheet(n=40, centre=(1.0, 0.0, -0.74))  # crest ≈ 2.6 cm below the nozzle tip
    scene = CollisionScene(chain, body, Tool())
    exact = scene.exact_distances(DOWN)
    e = 0.008
    for p in scene.parts:
        if p.name not in ("nozzle", "gun", "link_6"):
            continue
        hull = world_hull(scene, p, DOWN)
        V, _ = trimesh.remesh.subdivide_to_size(hull.vertices, hull.faces, max_edge=e)
        _, dist, _ = trimesh.proximity.closest_point(body, V)
        ub = dist.min()
        assert 0 < exact[p.name] <= ub + 1e-9, p.name
        assert exact[p.name] >= ub - e / np.sqrt(3) - 1e-9, p.name


def test_nozzle_tip_5mm_above_plate(chain):
    T = chain.fk(HOME)
    z = T[:3, 2]
    # a 10 x 10 cm plate perpendicular to the nozzle axis, its face 5 mm in front of the tip
    M = np.eye(4)
    M[:3, 2] = -z
    M[:3, 0] = np.cross([0, 1.0, 0], -z) / np.linalg.norm(np.cross([0, 1.0, 0], -z))
    M[:3, 1] = np.cross(M[:3, 2], M[:3, 0])
    M[:3, 3] = T[:3, 3] + (0.005 + 0.0025) * z
    body = trimesh.creation.box((0.1, 0.1, 0.005), transform=M)
    scene = CollisionScene(chain, body, Tool())
    c = scene.clearance(HOME)
    assert c.nozzle_distance == pytest.approx(0.005, abs=1e-4)
    assert c.distance > 0.06  # the gun's end face is 65 mm away, the arm farther
    assert c.link == "gun"
    cb = scene.clearance_batch(np.stack([HOME, HOME]))
    assert np.allclose(cb.nozzle_distance, c.nozzle_distance) and np.allclose(cb.distance, c.distance)
    # arm beyond a 5 cm cutoff: reported as the cutoff, no link; the nozzle still exact
    c = scene.clearance(HOME, cutoff=0.05)
    assert c.distance == 0.05 and c.link is None and c.point_body is None
    assert c.nozzle_distance == pytest.approx(0.005, abs=1e-4)
    # the planners' boolean test: the nozzle 5 mm away keeps a 3 mm margin, not a 7 mm one
    # (the PTP free-space test asks the nozzle for PTP_MARGIN_M, so it cannot graze the body
    # between two checked points)
    assert scene.within(HOME[None], 0.05)[0] and scene.within(HOME[None], 0.05, nozzle_margin=0.003)[0]
    assert not scene.within(HOME[None], 0.05, nozzle_margin=0.007)[0]


def test_penetration_names_the_link(chain):
    scene0 = CollisionScene(chain, far_box(), Tool())
    p3 = next(p for p in scene0.parts if p.name == "link_3")
    centre = world_hull(scene0, p3, HOME).centroid
    # a 4 cm cube entirely inside link 3's hull: no triangle crosses the hull surface,
    # the convex (volume) test must still see it
    body = trimesh.creation.box((0.04, 0.04, 0.04), transform=trimesh.transformations.translation_matrix(centre))
    scene = CollisionScene(chain, body, Tool())
    c = scene.clearance(HOME)
    assert c.distance <= 0 and c.link == "link_3" and c.in_contact
    assert c.point_robot is not None and np.linalg.norm(c.point_robot - centre) < 0.05
    cb = scene.clearance_batch(HOME[None])
    assert cb.distance[0] <= 0 and scene.link_names[cb.link[0]] == "link_3"
    assert scene.exact_distances(HOME)["link_3"] <= 0


def test_nozzle_penetration(chain):
    T = chain.fk(DOWN)
    body = plate(T[2, 3] + 0.02, size=0.3, centre_xy=T[:2, 3])  # tip 2 cm deep in a plate
    scene = CollisionScene(chain, body, Tool())
    c = scene.clearance(DOWN)
    assert c.nozzle_distance <= 0 and c.in_contact
    assert c.distance > 0  # the gun starts 60 mm behind the tip
    assert c.link == "gun" and c.distance == pytest.approx(0.04, abs=1e-6)


# -- culling never lies -------------------------------------------------------------------
def random_configs(n, seed):
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-0.5, 0.5, n), rng.uniform(-1.2, -0.2, n), rng.uniform(0.6, 1.9, n),
                 rng.uniform(-1.5, 1.5, n), rng.uniform(-1.8, 1.8, n), rng.uniform(-3, 3, n)]


@pytest.fixture(scope="module")
def sheet_case(chain):
    scene = CollisionScene(chain, sheet(), Tool())
    qs = random_configs(200, seed=1)
    ex = np.array([list(scene.exact_distances(q).values()) for q in qs])
    return scene, qs, ex


def test_lower_bounds_below_exact(sheet_case):
    scene, qs, ex = sheet_case
    LB = scene._lower_bounds(scene.chain.link_poses(qs), np.inf)
    assert np.isfinite(LB).all()
    assert (LB <= np.maximum(ex, 0.0) + 1e-12).all()


@pytest.mark.parametrize("cutoff", [0.1, 0.25])
def test_culling_agrees_with_exact(sheet_case, cutoff):
    scene, qs, ex = sheet_case
    names = [p.name for p in scene.parts]
    arm_cols = [k for k, n in enumerate(names) if n != "nozzle"]
    arm, noz = ex[:, arm_cols].min(axis=1), ex[:, names.index("nozzle")]
    # the sample has contacts, near misses below the cutoff and far configurations
    assert (arm <= 0).sum() >= 10 and ((arm > 0) & (arm < cutoff)).sum() >= 10 and (arm >= cutoff).sum() >= 10
    cb = scene.clearance_batch(qs, cutoff=cutoff)
    assert (cb.distance >= np.minimum(arm, cutoff) - 1e-12).all()  # never smaller than the truth
    assert np.allclose(cb.distance, np.minimum(arm, cutoff), atol=1e-12, rtol=0)
    assert np.allclose(cb.nozzle_distance, np.minimum(noz, cutoff), atol=1e-12, rtol=0)
    below = arm < cutoff
    closest = np.array([scene.link_names.index(names[arm_cols[k]]) for k in ex[:, arm_cols].argmin(axis=1)])
    free = below & (arm > 0)  # on contact several parts may share the depth
    assert (cb.link[free] == closest[free]).all()
    assert (cb.link[~below] == -1).all() and (cb.link[below] >= 0).all()
    for i in range(0, 200, 20):  # single-config path agrees with the batch
        c = scene.clearance(qs[i], cutoff=cutoff)
        assert c.distance == pytest.approx(cb.distance[i], abs=1e-12)
        assert c.nozzle_distance == pytest.approx(cb.nozzle_distance[i], abs=1e-12)
        assert (c.link is None) == (cb.link[i] < 0)


def test_batch_shapes(sheet_case):
    scene, qs, _ = sheet_case
    cb = scene.clearance_batch(qs[:12].reshape(3, 4, 6))
    assert cb.distance.shape == cb.link.shape == cb.nozzle_distance.shape == (3, 4)
    d, link, nd = cb  # unpacks as arrays
    assert np.allclose(d.ravel(), scene.clearance_batch(qs[:12]).distance)


def test_clearance_is_frozen(far_scene):
    c = far_scene.clearance(HOME)
    assert isinstance(c, Clearance) and c.distance == far_scene.cutoff and c.link is None
    with pytest.raises(AttributeError):
        c.distance = 1.0


# -- self-collision -----------------------------------------------------------------------
def test_home_pose_is_free(far_scene):
    assert far_scene.self_collisions(HOME) == []
    adj = far_scene.self_collisions(HOME, skip_adjacent=False)
    assert ("link_2", "link_3") in adj  # adjacent hulls touch at the joints


def test_folded_arm_hits_itself(chain):
    scene = CollisionScene(chain, far_box(), Tool())
    fold = D([0, -90, 150, 0, 120, 0])  # A3 near its limit, wrist bent back: gun into link 1
    pairs = scene.self_collisions(fold)
    assert ("link_1", "gun") in pairs
    fold2 = D([0, -90, 154, 0, 90, 0])
    assert {("link_1", "link_5"), ("link_1", "gun")} <= set(scene.self_collisions(fold2))
    # an allowed-collision set taken at a reference configuration silences those pairs only
    ign = scene.ignore_pairs_at(fold)
    assert frozenset(("link_1", "gun")) in ign
    assert ("link_1", "gun") not in scene.self_collisions(fold2)
    assert ("link_1", "link_5") in scene.self_collisions(fold2)
    assert scene.self_collisions(HOME) == []
    other = CollisionScene(chain, far_box(), Tool(), ignore_pairs=[("gun", "link_1")])
    assert ("link_1", "gun") not in other.self_collisions(fold)


def test_self_collision_culling_matches_brute_force(far_scene, chain):
    rng = np.random.default_rng(5)
    qs = rng.uniform(chain.lower, chain.upper, size=(150, 6))
    qs[:50, 2] = rng.uniform(2.3, 2.68, 50)  # many folded ones
    parts = far_scene.parts
    tool_names = ("gun", "nozzle")
    last = len(chain.robot.link_names) - 1
    hits = 0
    for q in qs:
        P = chain.link_poses(q)
        for p in parts:
            p.place(P[p.parent])
        brute = []
        for a, b in itertools.combinations(parts, 2):
            if a.name in tool_names and b.name in tool_names:
                continue
            if a.name in tool_names or b.name in tool_names:
                link = b if a.name in tool_names else a
                if link.parent >= last - 1:
                    continue
            elif abs(a.parent - b.parent) <= 1:
                continue
            if fcl.collide(a.convex, b.convex):
                brute.append((a.name, b.name))
        got = far_scene.self_collisions(q)
        assert got == brute
        hits += bool(brute)
    assert hits >= 10


def test_bad_inputs(chain):
    from seamgen.errors import MeshError

    with pytest.raises(MeshError):
        CollisionScene(chain, trimesh.Trimesh(), Tool())
    with pytest.warns(UserWarning, match="tcp"):
        CollisionScene(Chain(chain.robot), far_box(), Tool())  # chain without the tool's TCP
