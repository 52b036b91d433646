"""The policies shipped in cells/<name>/policy: accepted by `seamgen learn --load` on the
repository's cell files without --force, and a real rollout (no training) reproduces the
metrics of the training run they came from (cells/<name>/policy/shipped_metrics.json)."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from conftest import ROOT, run_cli

CELLS = tuple(sorted(p.name for p in (ROOT / "cells").iterdir() if (p / "policy").is_dir()))  # every example cell


def _close(a: float, b: float, rel: float = 0.01, abs_: float = 1e-4) -> bool:
    return abs(a - b) <= max(rel * abs(b), abs_)


@pytest.mark.parametrize("name", CELLS)
def test_shipped_policy_reproduces_its_metrics(name, tmp_path, capsys):
    cell = ROOT / "cells" / name
    policy = cell / "policy"
    assert (policy / "model.safetensors").is_file(), f"no shipped policy in {policy}"
    assert not (policy / "model.zip").exists() and not (policy / "vecnormalize.pkl").exists()  # no pickle ships
    assert sum(p.stat().st_size for p in policy.iterdir()) <= 1_000_000
    run = tmp_path / "run"
    code, out, err = run_cli(["learn", "--cell", cell / "cell.yaml", "--load", policy, "--out", run], capsys)
    assert code == 0, err
    want = json.loads((policy / "shipped_metrics.json").read_text())
    got = json.loads((run / "metrics.json").read_text())
    assert got["planner"] == "ppo" and all(got["gates"].values())
    for key in ("tracking_error_mm", "axis_error_deg"):
        for stat in ("mean", "max"):
            assert _close(got[key][stat], want[key][stat]), (key, stat, got[key], want[key])
    assert _close(got["min_clearance_mm"], want["min_clearance_mm"]), (got["min_clearance_mm"], want["min_clearance_mm"])
    assert got["collisions"] == want["collisions"]


def test_shipped_bundles_hold_no_absolute_paths():
    for name in CELLS:
        for f in (ROOT / "cells" / name / "policy").glob("*.json"):
            text = f.read_text()
            assert not re.search(r'"(/|[A-Za-z]:\\\\)[^"]*"', text), f"absolute path in {f}"


def test_robot_hash_does_not_depend_on_the_install_folder(tmp_path):
    """The resolved URDF names its meshes by absolute path; the bundle's robot hash must
    not change when the same meshes live elsewhere (another clone or venv)."""
    from seamgen.rl.bundle import robot_hash
    from seamgen.workcell import load_workcell

    urdf = load_workcell(None, None, ROOT / "cells" / "door_inner" / "cell.yaml").robot.resolved_urdf
    names = re.findall(r'filename="([^"]*)"', urdf)
    assert names

    def moved(m):
        dst = tmp_path / f"{len(list(tmp_path.iterdir()))}_{m.group(1).rsplit('/', 1)[-1]}"
        shutil.copyfile(m.group(1), dst)
        return f'filename="{dst}"'

    assert robot_hash(re.sub(r'filename="([^"]*)"', moved, urdf)) == robot_hash(urdf)
