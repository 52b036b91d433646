"""Approach / retreat curves planned with clearance as a constraint (seamgen.motion.assembly
`_end_curve`, `_wider_curves`) and PTP moves from poses that are not clear (`_ptp_moves`), on
a real cell: wheel_arch with its body moved as in the zero-shot transfer benchmark's v3
(benchmarks/transfer.py, seed 0), the shipped policy rolled out unchanged. There every
retreat curve of CURVE_LEANS x CURVE_SCALES brings link_3 within clearance_mm of the body,
and the PTP home used to be left direct from the retreat's end, link_4 90 mm into the body."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT, moved_cell
from seamgen.units import DEG, MM

V3 = {"dxyz_mm": [-10.01, -3.87, -23.58], "drpy_deg": [-0.751, 0.341, 0.736]}  # transfer.py v3 (seed 0)


@pytest.fixture(scope="module")
def v3(tmp_path_factory):
    """(workcell, untimed path, FreeSpace) of wheel_arch v3 with the shipped policy's rollout."""
    from seamgen.collision.freespace import FreeSpace
    from seamgen.collision.scene import CUTOFF_M, CollisionScene
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.learn import learn
    from seamgen.workcell import load_workcell

    d = tmp_path_factory.mktemp("wheel_arch_v3")
    wc = load_workcell(None, None, moved_cell("wheel_arch", d, V3["dxyz_mm"], V3["drpy_deg"]))
    res = learn(wc, TrainConfig(), d / "ckpt", load=ROOT / "cells" / "wheel_arch" / "policy", force=True)
    assert all(res.gates.values())  # the seam path itself transfers
    scene = CollisionScene(wc.chain, wc.body, wc.cell.tool, cutoff=CUTOFF_M)
    return wc, res.trajectory, FreeSpace(wc, scene, scene.checked_pairs())


def _pass_args(wc, path):
    from seamgen.motion.assembly import split_path

    leg_id, q = split_path(path)[0]
    leg = {lg.id: lg for lg in wc.legs}[leg_id]
    return (wc.chain, leg, q, wc.cell.motion, wc.cell.process.spacing_mm * MM, wc.cell.process.axis_tolerance_deg * DEG)


def test_a_retreat_that_collides_is_replaced_by_a_clear_one(v3):
    """Today's first retreat curve (and every one of CURVE_LEANS x CURVE_SCALES) comes
    within clearance_mm of the body; build_program's pass takes a curve of the wider search
    whose every point is clear, whose end is free for the PTP, and the move home then goes
    through via points that are all free: no PTP is left direct."""
    from seamgen.motion.assembly import PtpMove, end_search, build_pass, build_program

    wc, path, space = v3
    clearance = wc.cell.process.clearance_mm * MM
    args = _pass_args(wc, path)
    n_retreat = lambda p: len(p.s) - int(np.searchsorted(p.s, p.s_off, side="right"))  # noqa: E731

    plain = build_pass(*args)  # no clearance test: the first curve the joints can follow
    qr = plain.q[-n_retreat(plain):]
    assert not space.free(qr, clearance, nozzle=0.0).all()  # that retreat collides (link_3)
    assert plain.conditioning["retreat"] == {"height_mm": 50.0, "turn": True, "lean": 0.0}

    clear = lambda Q: space.free(Q, clearance, nozzle=0.0)  # noqa: E731
    fixed = build_pass(*args, clear=clear, ends=end_search(wc, space))
    used = fixed.conditioning["retreat"]
    assert "clear" not in used and "runup_mm" in used, used  # found by the wider search
    assert used["min_clearance_mm"] >= wc.cell.process.clearance_mm
    qf = fixed.q[-n_retreat(fixed):]
    assert space.free(qf, clearance, nozzle=0.0).all() and space.free(qf[-1:])[0]
    assert np.array_equal(fixed.q[:len(fixed.q) - len(qf)], plain.q[:len(plain.q) - len(qr)])  # approach + seam kept

    program = build_program(wc, path, space)
    ptps = [m for m in program.moves if isinstance(m, PtpMove)]
    assert ptps and not any("not clear" in m.name or "no collision-free" in m.name for m in ptps)
    assert all(space.segment(m.q0, m.q1) for m in ptps)  # pre-point and the move home: collision-free
    assert program.passes[0].conditioning["retreat"] == used


def test_a_ptp_to_or_from_a_pose_that_is_not_clear_is_an_error_before_timing(v3):
    """The retreat's end without the clearance test is not clear: a PTP from it, or to it,
    raises a MotionError naming the move, which end and the part nearest the body."""
    from seamgen.motion.assembly import MotionError, _ptp_moves, build_pass

    wc, path, space = v3
    plain = build_pass(*_pass_args(wc, path))
    bad, home = plain.q[-1], np.asarray(wc.home, float)
    assert not space.free(bad[None])[0]
    with pytest.raises(MotionError, match=r"^PTP 1 -> home: the start pose is not clear \(link_3 -?\d+\.\d mm "
                                          r"from the body \(PTP moves keep 15 mm\)"):
        _ptp_moves(space, "PTP 1 -> home", bad, home, wc.chain)
    with pytest.raises(MotionError, match=r"^PTP home -> 1: the end pose is not clear \(link_3 .* deg\), so no "
                                          r"collision-free PTP leaves for it"):
        _ptp_moves(space, "PTP home -> 1", home, bad, wc.chain)
    assert len(_ptp_moves(space, "PTP home -> home", home, home + 1e-3, wc.chain)) == 1  # free ends: planned as before
