"""`seamgen plan` end to end on a small plate cell, and the planners' contracts."""

from __future__ import annotations

import json

import numpy as np
import yaml

from conftest import run_cli, write_plate, write_seam
from seamgen.plan.stage import plan
from seamgen.workcell import load_workcell


def test_plan_search_on_a_plate_writes_a_complete_run(plate_cell, capsys):
    run = plate_cell / "run"
    code, out, err = run_cli(["plan", "--cell", plate_cell / "cell.yaml", "--planner", "search", "--out", run], capsys)
    assert code == 0, err
    m = json.loads((run / "metrics.json").read_text())
    assert m["planner"] == "search"
    assert m["tracking_error_mm"]["max"] < 0.01
    assert m["axis_error_deg"]["max"] < 0.01
    assert m["collisions"] == 0
    assert m["min_clearance_mm"] >= 10
    assert all(s["ok"] for s in m["seams"])
    assert m["seams"][0]["length_mm"] == 300.0
    cell = yaml.safe_load((run / "cell.yaml").read_text())
    assert len(cell["body"]["sha256"]) == 64 and len(cell["seams"][0]["sha256"]) == 64
    assert cell["body"]["mesh"].startswith("/")
    tr = np.load(run / "trajectory.npz")
    assert tr["q"].shape == (61, 6) and abs(tr["s"][-1] - 0.3) < 1e-12
    assert np.all(np.diff(tr["s"]) > 0)


def test_naive_and_search_agree_on_a_free_seam(plate_cell):
    wc = load_workcell(None, None, plate_cell / "cell.yaml")
    a, b = plan(wc, "naive"), plan(wc, "search")
    assert a.ok and b.ok
    assert a.metrics["tracking_error_mm"]["max"] < 0.01
    # search may rotate about the nozzle axis, never tilt it
    assert b.metrics["axis_error_deg"]["max"] < 0.01


def test_placement_without_a_cell_is_written_to_the_run(plate_cell, capsys):
    """No cell file: seamgen.place puts the body in front of the robot (docs/placement.md);
    RUN/cell.yaml carries the chosen pose and home, metrics.json the placement's score."""
    run = plate_cell / "run0"
    code, out, err = run_cli(["plan", plate_cell / "body.stl", plate_cell / "seam.csv", "--out", run], capsys)
    assert code == 0, err
    cell = yaml.safe_load((run / "cell.yaml").read_text())
    wc = load_workcell(plate_cell / "body.stl", plate_cell / "seam.csv")
    assert cell["robot"] == "kr16" and cell["body"]["xyz_mm"] == list(wc.cell.body.xyz_mm)
    assert cell["home_deg"] == wc.cell.home_deg
    m = json.loads((run / "metrics.json").read_text())
    assert m["setup"]["placement"]["reachable"] == 1.0 and m["setup"]["placement"]["score"] > 0.5
    # the plate faces up: the seam lies below the shoulder, in front of the robot
    mid = (wc.legs[0].surface.min(0) + wc.legs[0].surface.max(0)) / 2
    assert mid[2] <= 0.675 + 1e-9 and np.hypot(mid[0], mid[1]) > 0.3


def test_dp_picks_least_motion_and_wraps_the_rotation_circle():
    from seamgen.plan.search import _dp

    v = np.ones(6)
    # three samples, two branches: branch 0 jumps, branch 1 is smooth -> branch 1 wins
    Q = np.zeros((3, 2, 6))
    Q[:, 1, 0] = [0.0, 0.01, 0.02]
    Q[:, 0, 0] = [0.0, 0.05, 0.1]
    path, fail = _dp(Q, np.ones((3, 2), bool), np.array([0, 0]), np.full(6, 1.0), v, np.zeros(6))
    assert fail is None and list(path[1:]) == [1, 1]
    # a step larger than the joint bound is not allowed: the DP reports the sample it cannot reach
    path, fail = _dp(Q, np.ones((3, 2), bool), np.array([0, 0]), np.full(6, 0.001), v, np.zeros(6))
    assert path is None and fail == 1
    # rotation index 35 neighbours index 0 only on a full circle
    Q2 = np.zeros((2, 2, 6))
    valid = np.array([[False, True], [True, False]])
    k = np.array([0, 35])
    assert _dp(Q2, valid, k, np.ones(6), v, np.zeros(6), 0)[0] is None
    assert list(_dp(Q2, valid, k, np.ones(6), v, np.zeros(6), 36)[0]) == [1, 0]


def test_smoothness_cost_picks_the_path_with_less_joint_acceleration(plate_cell):
    """Two branches that cannot switch: branch 0 zig-zags (least joint motion), branch 1
    moves steadily (more motion, no acceleration). The plain DP takes branch 0; with the
    smoothness cost it takes branch 1, whose max |q''(s)| is lower and whose feasible
    constant speed (motion.timing.path_feasible_speed) is higher."""
    from seamgen.motion.timing import Limits, path_feasible_speed
    from seamgen.plan.search import Smoothness, _dp

    wc = load_workcell(None, None, plate_cell / "cell.yaml")
    lim = Limits.from_cell(wc.robot, wc.cell.motion)
    M = 12
    s = np.arange(M) * 0.005
    Q = np.repeat(wc.home[None, None], 2, axis=1).repeat(M, axis=0)  # (M, 2, 6)
    Q[:, 0, 0] += 0.002 * (np.arange(M) % 2)  # zig-zag: 11 steps of 2 mrad
    Q[:, 1, 0] += 0.003 * np.arange(M)  # steady: 11 steps of 3 mrad, the same start
    valid, k = np.ones((M, 2), bool), np.array([0, 5])  # rotation indices 5 apart: no switching
    v, step = wc.chain.robot.velocity, np.full(6, 1.0)
    plain, _ = _dp(Q, valid, k, step, v, wc.home)
    sm = Smoothness(s, np.full(M, 0.1), lim.acceleration, lim.jerk, 1.0)
    smooth, _ = _dp(Q, valid, k, step, v, wc.home, 0, sm)
    assert set(plain.tolist()) == {0} and set(smooth.tolist()) == {1}
    q0, q1 = Q[np.arange(M), plain], Q[np.arange(M), smooth]
    acc = [np.abs(np.diff(q, 2, axis=0)).max() / 0.005**2 for q in (q0, q1)]
    assert acc[1] < 0.01 * acc[0]
    f0, f1 = (path_feasible_speed(wc.chain, s, q, lim)["speed_mm_s"] for q in (q0, q1))
    assert f1 > 2 * f0


def test_plan_metrics_report_the_feasible_speed_per_seam(plate_cell):
    """Per seam: the highest constant TCP speed of the planned path, on the path as check
    conditions it and raw, with the limit that binds."""
    wc = load_workcell(None, None, plate_cell / "cell.yaml")
    seam = plan(wc, "search").metrics["seams"][0]
    assert seam["feasible_speed_mm_s"] > 0 and seam["feasible_speed_raw_mm_s"] > 0
    assert seam["feasible_limit"]["limit"] in ("velocity", "acceleration", "jerk")
    assert 0 <= seam["feasible_limit"]["at_seam_mm"] <= seam["length_mm"] + 1e-6


def test_search_may_slow_down_where_the_dosing_follows_the_speed(tmp_path, capsys):
    """1.5 m/s is beyond the joints on a plate arc: with constant dosing search refuses it,
    with speed-proportional dosing it plans the arc at down to min_speed_pct."""
    write_plate(tmp_path / "body.stl")
    t = np.linspace(0, np.pi, 61)
    write_seam(tmp_path / "seam.csv", [(150 * np.cos(a), 120 * np.sin(a) - 60, 0.0) for a in t])
    codes = {}
    for name, extra in (("constant", "dosing: constant, "), ("proportional", "min_speed_pct: 20, ")):
        (tmp_path / f"{name}.yaml").write_text(
            "robot: kr16\nbody: {mesh: body.stl, units: mm, xyz_mm: [900, 0, 400]}\n"
            f"process: {{speed_mm_s: 1500, {extra}flow_signal: {{full_scale_mm_s: 2000}}}}\nseams: [{{file: seam.csv}}]\n")
        code, out, err = run_cli(["plan", "--cell", tmp_path / f"{name}.yaml", "--planner", "search",
                                  "--out", tmp_path / name], capsys)
        codes[name] = (code, err)
    assert codes["constant"][0] == 1 and "no joint-continuous way" in codes["constant"][1]
    assert codes["proportional"][0] == 0, codes["proportional"][1]
