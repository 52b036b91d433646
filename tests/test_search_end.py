"""`search` looks past the seam's ends (seamgen.plan.search `_runup_clear`, RUNUP_SHARES):
the approach / retreat curves of the pass continue the seam's tangent and curvature over
motion.runup_mm (seamgen.motion.assembly), so a seam end planned into a pose from which
that continuation runs into the body leaves only hard-bent curves, and the check slows the
seam end down (path-shape jerk). On wheel_arch moved as in the zero-shot transfer
benchmark's v6 (benchmarks/transfer.py, seed 0) the DP used to end on the nozzle rotation
-130 deg branch, link_3 closing in on the body, its run-up past the end 6, 1, -4, -8 mm from
it; the retreat then had a 2 mm run-up and the check's feasible speed was 46.5 mm/s."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from conftest import line_seam, moved_cell, write_seam
from seamgen.units import DEG, MM

V6 = {"dxyz_mm": [-0.71, 19.47, 21.7], "drpy_deg": [-0.284, 0.143, -0.891]}  # transfer.py v6 (seed 0)


def test_seam_extension_continues_the_seam_to_second_order():
    """Past the end of an arc (and before its start) the points follow the circle within
    far less than a millimetre, spaced like the seam, up to the asked length."""
    from seamgen.motion.assembly import seam_extension

    r, h = 0.2, 0.005
    a = np.arange(0, 0.3 / r, h / r)  # 300 mm of a circle of radius 200 mm, every 5 mm
    P = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
    R = np.broadcast_to(np.eye(3), (len(a), 3, 3))
    for outward, a0, sign in ((True, a[-1], 1.0), (False, a[0], -1.0)):
        E = seam_extension(P, R, 0.02, h, outward)
        assert E.shape == (4, 3)
        ang = a0 + sign * np.arange(1, 5) * h / r
        circle = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(4)], axis=1)
        assert np.max(np.linalg.norm(E - circle, axis=1)) < 0.1 * MM
    assert seam_extension(P, R, 0.0, h, True).shape == (0, 3)


def _branches(wc, scene):
    """What plan_search builds for the first leg before its DP: (Q, kidx, valid, Rz)."""
    from seamgen.geometry.rotations import rot_z
    from seamgen.plan.search import _angles, _node_validity, _track_branches

    angles = _angles(wc.cell.planner)
    Rz = np.zeros((len(angles), 4, 4))
    Rz[:, :3, :3] = rot_z(angles)
    Rz[:, 3, 3] = 1.0
    leg = wc.legs[0]
    Q, kidx = _track_branches(wc.chain, leg.frames[:, None] @ Rz[None], leg.s)
    valid, _ = _node_validity(wc, scene, Q)
    return Q, kidx, valid, Rz


def test_a_seam_ending_at_a_wall_is_still_planned(tmp_path, monkeypatch):
    """A plate seam that ends 6 mm before a 40 mm wall: no nozzle rotation has a clear
    run-up past the end (the nozzle runs into the wall), so the DP falls back to the last
    of RUNUP_SHARES (no demand) and plans the same path as a DP that never looks past the
    ends; at the free start every end node's run-up is clear."""
    from seamgen.plan import search
    from seamgen.plan.stage import make_scene, plan
    from seamgen.workcell import load_workcell

    plate = trimesh.creation.box(extents=(600.0, 400.0, 2.0))
    plate.apply_translation([0, 0, -1.0])
    wall = trimesh.creation.box(extents=(10.0, 400.0, 42.0))
    wall.apply_translation([150.0 + 6.0 + 5.0, 0, 19.0])  # face at x = 156 mm, 40 mm above the plate
    trimesh.util.concatenate([plate, wall]).export(tmp_path / "body.stl")
    write_seam(tmp_path / "seam.csv", line_seam())
    (tmp_path / "cell.yaml").write_text(
        "robot: kr16\nbody: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500]}\n"
        "tool: {tcp_mm: [0, 0, 250]}\nseams: [{file: seam.csv}]\n")
    wc = load_workcell(None, None, tmp_path / "cell.yaml")
    scene = make_scene(wc)
    Q, kidx, valid, Rz = _branches(wc, scene)
    L = wc.cell.motion.runup_mm * MM
    start = search._runup_clear(wc, scene, wc.legs[0], Q, kidx, Rz, outward=False)
    end = search._runup_clear(wc, scene, wc.legs[0], Q, kidx, Rz, outward=True)
    assert valid[-1].any() and np.all(end[valid[-1]] < 0.5 * L)
    assert np.all(start[valid[0]] >= L - 1e-9)
    out = plan(wc, "search", scene=scene)
    assert out.ok, out.metrics["seams"]
    monkeypatch.setattr(search, "RUNUP_SHARES", (0.0,))
    blind = plan(wc, "search", scene=scene)
    np.testing.assert_array_equal(out.evals[0].q, blind.evals[0].q)


@pytest.fixture(scope="module")
def v6(tmp_path_factory):
    """(workcell, scene, FreeSpace) of wheel_arch v6."""
    from seamgen.collision.freespace import FreeSpace
    from seamgen.plan.stage import make_scene
    from seamgen.workcell import load_workcell

    d = tmp_path_factory.mktemp("wheel_arch_v6")
    wc = load_workcell(None, None, moved_cell("wheel_arch", d, V6["dxyz_mm"], V6["drpy_deg"]))
    scene = make_scene(wc)
    return wc, scene, FreeSpace(wc, scene, scene.checked_pairs())


def _end_figures(wc, scene, space, q):
    """(arm clearance at the run-up points past the planned end (m), the retreat curve
    build_pass takes, the timed pass's feasible constant speed on the seam (mm/s))."""
    from seamgen.motion.assembly import build_pass, end_search, seam_extension
    from seamgen.motion.timing import Limits, time_pass

    leg, chain = wc.legs[0], wc.chain
    pts = seam_extension(leg.frames[:, :3, 3], leg.frames[:, :3, :3], wc.cell.motion.runup_mm * MM,
                         wc.cell.process.spacing_mm * MM, True)
    T, qe = chain.fk(q[-1]), [q[-1]]
    for p in pts:
        G = T.copy()
        G[:3, 3] = p
        r = chain.ik(G, qe[-1], iters=60, tol_pos=1e-7, tol_rot=1e-7)
        assert bool(r.ok)
        qe.append(r.q)
    runup = np.asarray(scene.clearance_batch(np.array(qe[1:])).distance)
    clear = lambda Q: space.free(Q, wc.cell.process.clearance_mm * MM, nozzle=0.0)  # as build_program
    pas = build_pass(chain, leg, q, wc.cell.motion, wc.cell.process.spacing_mm * MM,
                     wc.cell.process.axis_tolerance_deg * DEG, clear, end_search(wc, space))
    lim = Limits.from_cell(wc.robot, wc.cell.motion)
    feas = time_pass(chain, pas, lim, wc.cell.motion.ipo_cycle_ms / 1000.0).info["feasible_speed"]
    return runup, pas.conditioning["retreat"], feas["speed_mm_s"]


def test_search_ends_where_the_retreat_can_leave_along_the_seam(v6, monkeypatch):
    """The DP blind past the seam end (RUNUP_SHARES = (0,), as before) ends on a branch whose
    run-up comes within clearance_mm of the body: the retreat is a short run-up of the wider
    search and the seam end cannot be run at the process speed. Looking past the end, the
    run-up is clear, the retreat is the first (full run-up) curve and the whole seam holds
    the process speed."""
    from seamgen.plan import search

    wc, scene, space = v6
    need, speed = wc.cell.process.clearance_mm * MM, wc.cell.process.speed_mm_s
    q = search.plan_search(wc, scene)[0].q
    runup, retreat, feas = _end_figures(wc, scene, space, q)
    assert runup.min() >= need and "runup_mm" not in retreat and feas >= speed

    monkeypatch.setattr(search, "RUNUP_SHARES", (0.0,))
    q0 = search.plan_search(wc, scene)[0].q
    runup0, retreat0, feas0 = _end_figures(wc, scene, space, q0)
    assert runup0.min() < need
    assert retreat0.get("runup_mm", wc.cell.motion.runup_mm) < wc.cell.motion.runup_mm
    assert feas0 < 0.5 * speed
