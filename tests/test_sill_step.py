"""The example cell sill_step: the seam in the fillet of an L-profile sill crosses a 20 mm
step that the KR 16 cannot take at the process speed. With speed-proportional dosing (the
default) `search` passes check: the robot slows down over the step, the dosing follows and
the gate `bead` holds; with `dosing: constant` the same run fails the constant-speed gate.
One planned and checked run (conftest.checked_run, ~30 s) serves every test here."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml

from conftest import ROOT, run_cli

CELL = ROOT / "cells" / "sill_step"
MARGIN_MM = 30.0  # the slow-down may start / end this far outside the step (the robot brakes ahead of it)


@pytest.fixture(scope="module")
def sill_run(checked_run):
    return checked_run("sill_step")


@pytest.fixture(scope="module")
def step_mm():
    """(first, last) seam arc length of the step's bends, mm (geometry.json of the generator)."""
    s = json.loads((CELL / "geometry.json").read_text())["seam"]["step"]["seam_s_mm"]
    return s[0], s[-1]


def _process():
    return yaml.safe_load((CELL / "cell.yaml").read_text())["process"]


def _gun_on_speed(run):
    z = np.load(run / "trajectory.npz")
    on = z["gun"].astype(bool)
    v = np.linalg.norm(np.gradient(z["tcp"][:, :3, 3], z["t"], axis=0), axis=1)
    return v[on] * 1000.0, z["seam_s"][on] * 1000.0, z["v_ref"][on] * 1000.0


def test_search_passes_the_bead_gate_while_slowing_down_at_the_step(sill_run, step_mm):
    m = json.loads((sill_run / "metrics.json").read_text())
    proc = _process()
    assert proc.get("dosing", "speed_proportional") == "speed_proportional"
    assert all(m["gates"].values()), m["gates"]
    assert "bead" in m["gates"] and "speed" not in m["gates"]
    # the slow-down is real: well below the process speed, above the floor the bead gate allows
    assert 50.0 <= m["min_speed_pct"] < 98.0, m["min_speed_pct"]
    assert m["speed_deviation_pct"]["max"] > 2.0  # beyond the constant-speed gate's tolerance
    assert m["bead_deviation_pct"]["max"] <= 5.0, m["bead_deviation_pct"]
    (feasible,) = [p["feasible_speed"] for p in m["check"]["timing"]["passes"] if p.get("feasible_speed")]
    assert feasible["speed_mm_s"] < proc["speed_mm_s"] and feasible["limit"] == "jerk", feasible
    # ... and it is at the step: slow only there, the process speed everywhere else
    v, s, v_ref = _gun_on_speed(sill_run)
    slow = v < 0.98 * v_ref
    assert slow.any()
    lo, hi = step_mm
    assert lo - MARGIN_MM <= s[slow].min() and s[slow].max() <= hi + MARGIN_MM, (s[slow].min(), s[slow].max())
    assert lo <= s[np.argmin(v)] <= hi
    flat = (s > 20.0) & (s < 980.0) & ((s < lo - MARGIN_MM) | (s > hi + MARGIN_MM))
    assert np.max(np.abs(v[flat] - v_ref[flat]) / v_ref[flat]) < 0.01


def test_constant_dosing_fails_the_speed_gate_on_the_same_run(sill_run, tmp_path):
    from seamgen.check.stage import check_run

    run = tmp_path / "constant"
    shutil.copytree(sill_run, run, ignore=shutil.ignore_patterns("programs"))
    cell = yaml.safe_load((run / "cell.yaml").read_text())
    cell["process"]["dosing"] = "constant"
    (run / "cell.yaml").write_text(yaml.safe_dump(cell, sort_keys=False))
    result, _ = check_run(run)
    assert result.gates["speed"] is False and "bead" not in result.gates
    assert all(ok for gate, ok in result.gates.items() if gate != "speed"), result.gates
    msgs = [f.message for f in result.failures]
    assert any("highest feasible constant speed" in msg for msg in msgs), msgs[:3]
    # constant flow on a slower TCP: a thicker bead, far outside the tolerance
    assert result.metrics["bead_deviation_pct"]["max"] > 10.0


def test_the_shipped_policy_rolls_out_through_the_step(tmp_path, capsys):
    """`learn --load cells/sill_step/policy` (no training) reproduces shipped_metrics.json
    and its rollout passes check, bead gate included."""
    from seamgen.check.stage import check_run

    run = tmp_path / "ppo"
    code, _, err = run_cli(["learn", "--cell", CELL / "cell.yaml", "--load", CELL / "policy", "--out", run], capsys)
    assert code == 0, err
    want = json.loads((CELL / "policy" / "shipped_metrics.json").read_text())
    got = json.loads((run / "metrics.json").read_text())
    for key in ("tracking_error_mm", "axis_error_deg"):
        for stat in ("mean", "max"):
            assert abs(got[key][stat] - want[key][stat]) <= max(0.01 * abs(want[key][stat]), 1e-4), (key, stat)
    assert abs(got["min_clearance_mm"] - want["min_clearance_mm"]) <= 0.01 * want["min_clearance_mm"]
    result, _ = check_run(run)
    assert result.ok and "bead" in result.gates, result.failures[:3]
    assert result.metrics["min_speed_pct"] < 98.0


def test_expected_json_records_a_passing_chain():
    exp = json.loads((CELL / "expected.json").read_text())
    assert exp["cell"] == "sill_step"
    fig = exp["metrics"]
    assert fig["all_gates"]["value"] is True and fig["gates.bead"]["value"] is True
    assert all(fig[f"verify.{fmt}.ok"]["value"] is True for fmt in ("krl", "rapid", "urscript", "csv"))


def test_via_points_are_blended_in_check_and_in_the_verified_program(sill_run, tmp_path):
    """The moves to and from the seam go through a via point each (the gun pulled back along
    its axis): check times them without stopping there, KRL writes C_PTP on them, verify
    runs the same blended motion; a via with its C_PTP deleted stops and takes longer."""
    import re

    m = json.loads((sill_run / "metrics.json").read_text())
    prog = m["program"]
    assert prog["via_points"] >= 1 and prog["stops_at_via_points"] == 0 and prog["blending_saved_s"] > 0, prog
    out = tmp_path / "krl"
    assert run_cli(["export", sill_run, "--format", "krl", "--out", out])[0] == 0
    src = (out / "SEAM_1.src").read_text()
    assert re.search(r"^PTP XVIA\w* C_PTP", src, re.M), src[:2000]
    code, _, err = run_cli(["verify", out, "--run", sill_run])
    assert code == 0, err
    blended = json.loads((out / "verify.json").read_text())["metrics"]["cycle_time_s"]
    stop = tmp_path / "krl-stop"
    shutil.copytree(out, stop)
    (stop / "verify.json").unlink()
    for f in stop.glob("*.src"):
        f.write_text(re.sub(r"^(PTP XVIA\w*) C_PTP", r"\1", f.read_text(), flags=re.M))
    code, _, err = run_cli(["verify", stop, "--run", sill_run])
    assert code == 0, err
    stopping = json.loads((stop / "verify.json").read_text())["metrics"]["cycle_time_s"]
    assert stopping > blended + 0.01, (stopping, blended)


def test_the_program_states_the_checked_speed_over_the_step_and_verify_runs_it(sill_run, step_mm, tmp_path):
    """Where check slows down the KRL program writes the checked speed ($VEL.CP below the
    process speed, only near the step), and verify, interpreting those LINs, runs the bead
    at check's speed: within 2 % at equal arc length along the whole gun-on part. Set back to
    the process speed, the same LINs ask for more than the axes can do, and verify is left to
    slow them down by its own model, which is further from check's."""
    import re

    from seamgen.runfolder import load_trajectory, load_workcell
    from seamgen.verify import verify_program
    from seamgen.verify.bead import speed_agreement

    from conftest import export_to

    prog = export_to(sill_run, "krl", tmp_path / "krl")
    src = (prog / "SEAM_1.src").read_text()
    speeds = [float(x) for x in re.findall(r"^\$VEL\.CP=([0-9.]+)", src, re.M)]
    v_proc = _process()["speed_mm_s"] / 1000.0
    assert speeds[0] == pytest.approx(v_proc) and min(speeds) < 0.9 * v_proc, speeds
    wc, traj = load_workcell(sill_run), load_trajectory(sill_run)
    res = verify_program(prog, run=sill_run, write=False)
    assert res.ok, [v.message for v in res.violations[:3]]
    agree = speed_agreement(wc, traj, res.interpretation)
    assert agree["max_pct"] <= 2.0, agree
    for f in prog.glob("*.src"):
        f.write_text(re.sub(r"^\$VEL\.CP=[0-9.]+", f"$VEL.CP={v_proc:.3f}", f.read_text(), flags=re.M))
    edited = speed_agreement(wc, traj, verify_program(prog, run=sill_run, write=False).interpretation)
    assert edited["max_pct"] > 2 * agree["max_pct"], (edited, agree)
