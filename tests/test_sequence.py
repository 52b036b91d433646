"""The station program's seam order (plan.sequence on cells/door_full, five seam files):
the planner plans every seam both ways, the order and directions with the shortest cycle
are written into the run's cell, check times exactly that program, and the file order stays
available. Naive planner (~15 s per plan) so that the module runs in about a minute."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from conftest import ROOT, run_cli
from seamgen.workcell import load_workcell

CELL = ROOT / "cells" / "door_full" / "cell.yaml"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for order in ("auto", "as-given"):
        run = tmp_path_factory.mktemp(f"door-full-{order}") / "run"
        code, _, err = run_cli(["plan", "--cell", CELL, "--planner", "naive", "--order", order, "--out", run])
        assert code == 0, err
        code, _, err = run_cli(["check", run])
        assert code == 0, err
        out[order] = run
    return out


def _metrics(run):
    return json.loads((run / "metrics.json").read_text())


def test_the_chosen_order_is_the_shortest_and_check_times_it(runs):
    m = _metrics(runs["auto"])
    p = m["program"]
    assert p["method"] == "exact" and len(p["seam_order"]) == 5
    alts = p["alternatives"]
    assert p["cycle_time_s"] == alts["exact"] <= min(alts["as_given"], alts["file_order"], alts["nearest_neighbour"])
    # check times the program in that order: its cycle time is the ordering's (all PTPs direct here)
    assert m["cycle_time_s"] == pytest.approx(p["cycle_time_s"], abs=1e-6)
    assert p["stops_at_via_points"] == 0
    # the file order, planned and checked as given, takes what the ordering said it would
    g = _metrics(runs["as-given"])
    assert g["program"]["method"] == "as-given"
    assert g["cycle_time_s"] == pytest.approx(p["as_given_cycle_time_s"], abs=1e-6)
    assert g["cycle_time_s"] > m["cycle_time_s"]


def test_the_run_cell_lists_the_seams_in_order_and_direction(runs):
    m = _metrics(runs["auto"])
    cell = yaml.safe_load((runs["auto"] / "cell.yaml").read_text())
    names = [e["seam"] for e in m["program"]["seam_order"]]
    files = [ROOT / "cells" / "door_full" / f for f in
             ("hem.csv", "lock.csv", "window_frame.csv", "hinge.csv", "drain.csv")]  # the file order
    by_index = [files[e["index"]] for e in m["program"]["seam_order"]]
    assert [str(s["file"]) for s in cell["seams"]] == [str(f) for f in by_index]
    assert [s.get("reverse", False) for s in cell["seams"]] == [e["variant"] == "reversed" for e in m["program"]["seam_order"]]
    assert [s["id"] for s in m["seams"]] == names
    g = yaml.safe_load((runs["as-given"] / "cell.yaml").read_text())
    assert [str(s["file"]) for s in g["seams"]] == [str(f) for f in files] and not any(s.get("reverse") for s in g["seams"])


def test_a_reversed_seam_is_rebuilt_from_the_run_cell_as_it_was_planned(runs):
    """What check loads (the run's cell.yaml) gives the very legs the planner planned."""
    run = runs["auto"]
    wc = load_workcell(None, None, run / "cell.yaml")
    z = np.load(run / "trajectory.npz")
    ids = [str(x) for x in z["path_leg_ids"]] if "path_leg_ids" in z else [str(x) for x in z["leg_ids"]]
    assert [leg.id for leg in wc.legs] == ids
    m = _metrics(run)
    rev = {e["seam"] for e in m["program"]["seam_order"] if e["variant"] == "reversed"}
    assert rev, "the door's best program runs some seam backwards"
    fwd = {leg.id: leg for leg in load_workcell(None, None, CELL).legs}
    for leg in wc.legs:
        if leg.seam_id in rev:  # the same surface points, run the other way, the frame turned about the normal
            assert np.allclose(leg.surface, fwd[leg.id].surface[::-1], atol=1e-9)
            assert np.allclose(leg.frames[:, :3, 2], fwd[leg.id].frames[::-1, :3, 2], atol=1e-9)
            assert np.allclose(leg.frames[:, :3, 0], -fwd[leg.id].frames[::-1, :3, 0], atol=1e-6)


def test_the_heuristic_finds_the_exact_order_on_the_door(runs, tmp_path):
    from seamgen.plan.stage import plan

    wc = load_workcell(None, None, CELL)
    res = plan(wc, "naive", order="heuristic")
    p = res.metrics["program"]
    assert p["method"] == "heuristic"
    assert p["cycle_time_s"] == pytest.approx(_metrics(runs["auto"])["program"]["cycle_time_s"], abs=1e-9)


@pytest.mark.parametrize("fmt", ["krl", "rapid", "urscript", "csv"])
def test_the_ordered_program_exports_and_verifies(fmt, runs, tmp_path):
    """Five seams, some reversed, in one program: every module re-imports and verifies, the
    bead included (the URScript flow thread looks one dosing lag ahead where the lock seam's
    plate corners slow the robot sharply - docs/formats/urscript.md)."""
    v = _exported_and_verified(runs["auto"], fmt, tmp_path / fmt)
    assert v["ok"] and v["metrics"]["collisions"] == 0


def _exported_and_verified(run, fmt: str, out) -> dict:
    """`seamgen export RUN --format FMT` + `seamgen verify`, both asserted to exit 0 (RAPID
    modules also rapidchecker-clean); verify.json."""
    code, _, err = run_cli(["export", run, "--format", fmt, "--out", out])
    assert code == 0, err
    code, _, err = run_cli(["verify", out, "--run", run])
    assert code == 0, err
    if fmt == "rapid":
        from test_rapid import rapidchecker_errors

        for mod in out.glob("*.mod*"):
            assert rapidchecker_errors(mod.read_text()) == [], mod.name
    return json.loads((out / "verify.json").read_text())


def test_the_report_shows_the_order_and_its_alternatives(runs):
    import re

    run = runs["auto"]
    code, _, err = run_cli(["report", run])
    assert code == 0, err
    text = re.sub(r"<[^>]+>", " ", (run / "report.html").read_text())
    i = text.index("Station program")
    section = text[i:i + 2000]
    p = _metrics(run)["program"]
    first = p["seam_order"][0]
    assert f"{first['seam']} ({first['variant']})" in section
    assert f"as given {p['as_given_cycle_time_s']:.3f} s" in section and "longest PTP moves" in section


@pytest.fixture(scope="module")
def roof_run(tmp_path_factory):
    """cells/roof_full (KR 210 L150, three seams), naive, ordered, checked."""
    run = tmp_path_factory.mktemp("roof-full") / "run"
    code, _, err = run_cli(["plan", "--cell", ROOT / "cells" / "roof_full" / "cell.yaml", "--planner", "naive",
                            "--out", run])
    assert code == 0, err
    code, _, err = run_cli(["check", run])
    assert code == 0, err
    return run


@pytest.mark.parametrize("fmt", ["krl", "rapid", "urscript", "csv"])
def test_the_other_robots_station_program_exports_and_verifies(fmt, roof_run, tmp_path):
    """The second multi-seam cell, on another robot: every format verifies, bead included."""
    p = _metrics(roof_run)["program"]
    assert len(p["seam_order"]) == 3 and p["cycle_time_s"] <= p["as_given_cycle_time_s"]
    v = _exported_and_verified(roof_run, fmt, tmp_path / fmt)
    assert v["ok"] and v["metrics"]["collisions"] == 0 and v["metrics"]["bead_deviation_pct"]["max"] <= 5.0
