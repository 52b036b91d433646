"""`seamgen learn` orders a station program as `seamgen plan` does (docs/order.md): on
cells/door_full (five seam files, KR 16) the shipped generalist kr16-gun is rolled out
zero-shot (no training) on the seams as drawn and again on the reversed seams, and the order
and directions with the shortest cycle are written into the run's cell; `--order as-given`
keeps the file order; a one-seam cell is as before. A per-cell policy's bundle keeps the
inputs of the cell as given, so `--load RUN` of a reordered run works on that cell. No PPO
update anywhere (the "trained" policy is the generalist's weights): about a minute."""

from __future__ import annotations

import json

import pytest
import yaml

from conftest import ROOT, run_cli
from test_sequence import _exported_and_verified
from seamgen.workcell import load_workcell

CELL = ROOT / "cells" / "door_full" / "cell.yaml"
FILES = ("hem.csv", "lock.csv", "window_frame.csv", "hinge.csv", "drain.csv")  # the cell's file order


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """`seamgen learn --cell door_full --order O --out RUN && seamgen check RUN` for auto and
    as-given (zero-shot: the generalist passes every gate on the door)."""
    out = {}
    for order in ("auto", "as-given"):
        run = tmp_path_factory.mktemp(f"learn-door-full-{order}") / "run"
        code, _, err = run_cli(["learn", "--cell", CELL, "--order", order, "--out", run])
        assert code == 0, err
        code, _, err = run_cli(["check", run])
        assert code == 0, err
        out[order] = run
    return out


def _metrics(run):
    return json.loads((run / "metrics.json").read_text())


def _cell_files(run) -> list[tuple[str, bool]]:
    cell = yaml.safe_load((run / "cell.yaml").read_text())
    return [(str(s["file"]), bool(s.get("reverse", False))) for s in cell["seams"]]


def test_learn_chooses_the_shortest_order_and_check_times_it(runs):
    m = _metrics(runs["auto"])
    assert m["train"]["source"] == "zero-shot" and m["train"]["timesteps"] == 0
    p = m["program"]
    assert p["method"] == "exact" and p["requested"] == "auto" and len(p["seam_order"]) == 5
    alts = p["alternatives"]
    assert p["cycle_time_s"] == alts["exact"] <= min(alts["as_given"], alts["file_order"], alts["nearest_neighbour"])
    assert all(m["gates"].values())
    # check times the program in that order (all PTPs direct here): the ordering's cycle, and
    # the file order, rolled out and checked as given, takes what the ordering said it would
    assert m["cycle_time_s"] == pytest.approx(p["cycle_time_s"], abs=1e-6)
    g = _metrics(runs["as-given"])
    assert g["cycle_time_s"] == pytest.approx(p["as_given_cycle_time_s"], abs=1e-6)
    assert m["cycle_time_s"] <= g["cycle_time_s"]


def test_the_run_cell_lists_the_seams_in_the_chosen_order_and_direction(runs):
    run = runs["auto"]
    m = _metrics(run)
    order = m["program"]["seam_order"]
    files = [str(ROOT / "cells" / "door_full" / FILES[e["index"]]) for e in order]
    assert _cell_files(run) == [(f, e["variant"] == "reversed") for f, e in zip(files, order)]
    assert [s["id"] for s in m["seams"]] == [e["seam"] for e in order]
    assert m["program"]["reversed"] == [e["seam"] for e in order if e["variant"] == "reversed"]
    # what check loads (the run's cell.yaml) gives the legs the policy was rolled out on
    import numpy as np

    z = np.load(run / "trajectory.npz")
    ids = [str(x) for x in z["path_leg_ids"]] if "path_leg_ids" in z else [str(x) for x in z["leg_ids"]]
    assert [leg.id for leg in load_workcell(None, None, run / "cell.yaml").legs] == ids


def test_as_given_keeps_the_file_order(runs):
    run = runs["as-given"]
    m = _metrics(run)
    assert m["program"]["method"] == "as-given" and m["program"]["reversed"] == []
    assert _cell_files(run) == [(str(ROOT / "cells" / "door_full" / f), False) for f in FILES]
    assert [s["id"] for s in m["seams"]] == ["hem", "lock", "window", "hinge", "drain"]


def test_the_ordered_learn_program_exports_and_verifies(runs, tmp_path):
    v = _exported_and_verified(runs["auto"], "krl", tmp_path / "krl")
    assert v["ok"] and v["metrics"]["collisions"] == 0


def test_one_seam_cell_has_no_program_and_keeps_its_cell(tmp_path):
    """door_inner (one seam file) with its shipped policy: nothing ordered, the outcome's
    workcell is the one given, and auto and as-given give the same figures."""
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.learn import learn

    wc = load_workcell(None, None, ROOT / "cells" / "door_inner" / "cell.yaml")
    res = {o: learn(wc, TrainConfig(), tmp_path / o, load=ROOT / "cells" / "door_inner" / "policy", order=o)
           for o in ("auto", "as-given")}
    for r in res.values():
        assert "program" not in r.metrics and r.workcell is wc and r.ok
    assert res["auto"].metrics == res["as-given"].metrics
    with pytest.raises(ValueError, match="unknown seam order"):
        learn(wc, TrainConfig(), tmp_path / "x", load=ROOT / "cells" / "door_inner" / "policy", order="fastest")


def test_a_reordered_per_cell_policy_loads_on_the_cell_as_given(monkeypatch, tmp_path):
    """The scratch / fine-tune path writes a bundle of its own (make_meta): it records the
    inputs of the cell as given, not of the reordered one, so `seamgen learn --load RUN` on
    the original cell is not refused as stale and rolls out to the same program. The
    training is replaced by the generalist's weights (no PPO update)."""
    from seamgen.rl import learn as learn_mod
    from seamgen.rl.bundle import input_hashes, load_bundle, load_policy
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.generalist import find_generalist
    from seamgen.rl.train import TrainResult
    from seamgen.runfolder import write_run
    from seamgen.workcell import cell_to_yaml_dict

    wc = load_workcell(None, None, CELL)
    g, why = find_generalist(wc)
    assert g is not None, why

    def no_training(wc, scene, starts, cfg, ckpt_dir, **kw):
        model, vecnorm = load_policy(g)
        return TrainResult(model, vecnorm, g.path, 0, 0.0, 0.0, {"step": 0})

    monkeypatch.setattr(learn_mod, "train", no_training)
    res = learn_mod.learn(wc, TrainConfig.model_validate(g.meta["config"]), tmp_path / "ckpt")
    assert res.metrics["train"]["source"] == "scratch"
    order = res.metrics["program"]["seam_order"]
    assert [e["index"] for e in order] != list(range(5)) or res.metrics["program"]["reversed"]
    run = tmp_path / "run"
    write_run(run, cell_to_yaml_dict(res.workcell.cell), res.trajectory, res.metrics, extra_dirs={"policy": res.bundle_dir})
    bundle = load_bundle(run)
    assert "generalist" not in bundle.meta and bundle.meta["inputs"] == input_hashes(wc)
    assert bundle.meta["legs"] == [leg.id for leg in wc.legs]  # the file order
    again = tmp_path / "again"
    code, _, err = run_cli(["learn", "--cell", CELL, "--load", run, "--out", again])
    assert code == 0, err
    m = _metrics(again)
    assert m["train"]["source"] == "load" and m["program"]["seam_order"] == order
    # the run's own (reordered) cell lists the same seam files: the bundle fits it too
    own = tmp_path / "own"
    code, _, err = run_cli(["learn", "--cell", run / "cell.yaml", "--load", run, "--out", own])
    assert code == 0, err
    assert _metrics(own)["train"]["source"] == "load"
