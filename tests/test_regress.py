"""`seamgen regress`: a cell replayed with its shipped policy matches its expected.json;
an expectation edited to an impossible value fails naming the cell and the metric (and
nothing else fails); a malformed expected.json is a one-line input error before any work."""

from __future__ import annotations

import json
import shutil

from conftest import ROOT, run_cli

from seamgen.regress import compare, default_tol, failing_figures, updated_expected


def _copy_cell(tmp_path, name="door_inner"):
    dst = tmp_path / "cells" / name
    shutil.copytree(ROOT / "cells" / name, dst, ignore=shutil.ignore_patterns("*.png", "__pycache__"))
    return dst


def test_regress_passes_and_an_impossible_expectation_fails_naming_cell_and_metric(tmp_path, capsys):
    cell = _copy_cell(tmp_path)
    exp = json.loads((cell / "expected.json").read_text())
    assert exp["cell"] == "door_inner"
    keys = set(exp["metrics"])
    # what regress must guard: the rollout, the check, every format's export and verify
    assert {"all_gates", "collisions", "min_clearance_mm", "cycle_time_s", "tracking_error_mm.max"} <= keys
    for fmt in ("krl", "rapid", "urscript", "csv"):
        assert f"verify.{fmt}.ok" in keys and f"export.{fmt}.lin_points" in keys, fmt
    exp["metrics"]["min_clearance_mm"]["value"] = 1e6
    (cell / "expected.json").write_text(json.dumps(exp))
    code, out, err = run_cli(["regress", tmp_path / "cells", "--out", tmp_path / "runs"], capsys)
    assert code == 1, err
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("door_inner: min_clearance_mm = "), err
    assert "REGRESSION" in out and "Traceback" not in err


def test_malformed_expected_is_a_one_line_error(tmp_path, capsys):
    cell = _copy_cell(tmp_path)
    (cell / "expected.json").write_text('{"metrics": {"x": 1}}')
    code, out, err = run_cli(["regress", tmp_path / "cells", "--out", tmp_path / "runs"], capsys)
    assert code == 2
    assert err.strip().count("\n") == 0 and "expected.json" in err
    assert not (tmp_path / "runs" / "door_inner").exists()


def test_unknown_cell_and_missing_folder(tmp_path, capsys):
    code, _, err = run_cli(["regress", tmp_path / "nothing"], capsys)
    assert (code, err) == (2, f"error: {tmp_path / 'nothing'}: cells folder not found\n")
    # an unknown --cell is refused naming the option and the folder searched, before any replay
    code, out, err = run_cli(["regress", ROOT / "cells", "--cell", "no_such", "--out", tmp_path / "r"], capsys)
    assert (code, out, err) == (2, "", f"error: --cell: no example cell named no_such in {ROOT / 'cells'}\n")
    assert not (tmp_path / "r").exists()


def test_compare_rules():
    exp = {"a": {"value": 1.0, "tol": 0.1}, "b": {"value": True}, "c": {"value": 3}, "d": {"value": 2.0, "tol": 0.5}}
    rows = {r.key: r.ok for r in compare("x", exp, {"a": 1.09, "b": False, "c": 3, "d": float("nan")})}
    assert rows == {"a": True, "b": False, "c": True, "d": False}
    assert not compare("x", {"e": {"value": 1.0, "tol": 1.0}}, {})[0].ok  # a figure that vanished regresses
    assert default_tol("min_clearance_mm", 18.0) == 0.5 and default_tol("all_gates", True) is None


def test_update_keeps_tolerances_and_adds_new_keys():
    old = {"min_clearance_mm": {"value": 10.0, "tol": 2.0}}
    new = updated_expected("c", old, {"min_clearance_mm": 12.0, "collisions": 0, "all_gates": True})
    assert new["metrics"]["min_clearance_mm"] == {"value": 12.0, "tol": 2.0}
    assert new["metrics"]["collisions"] == {"value": 0, "tol": 0.0}
    assert new["metrics"]["all_gates"] == {"value": True}


def test_failing_figures_are_what_update_must_not_bless():
    figs = {"all_gates": True, "gates.speed": False, "verify.rapid.ok": False, "verify.rapid.collisions": 0,
            "collisions": 0, "export.krl.lin_points": 60}
    assert failing_figures(figs) == ["gates.speed", "verify.rapid.ok"]
    assert failing_figures({"all_gates": True, "verify.krl.ok": True}) == []
