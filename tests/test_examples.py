"""The example scripts in examples/ run as a user runs them (a fresh interpreter, an output
folder argument) and produce what they print: programs, policy bundles, plans."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, out: Path, cwd: Path) -> str:
    """Run examples/<name> OUT in a subprocess from `cwd`; assert exit 0; return stdout."""
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), str(out)], cwd=cwd, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc.stdout


def number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not in:\n{text}"
    return float(m.group(1))


def test_every_example_has_a_docstring_and_main():
    scripts = sorted(EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert [p.name[:2] for p in scripts] == ["01", "02", "03"]
    for p in scripts:
        text = p.read_text()
        assert text.startswith('"""'), p.name
        assert "def main(argv" in text and "sys.exit(main(sys.argv))" in text, p.name


def test_01_plan_check_export_writes_the_krl_it_reports(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("01_plan_and_export.py", out, tmp_path)

    folder = Path(re.search(r"program folder: (.+)", stdout).group(1).strip())
    assert folder == out / "run" / "programs" / "krl"
    for stem in ("SEAMGEN", "SEAM_SEAM1"):
        assert (folder / f"{stem}.src").is_file() and (folder / f"{stem}.dat").is_file()
    lin_printed = int(number(r"export krl: (\d+) LIN points", stdout))
    lin_lines = sum(len(re.findall(r"^\s*LIN\s+XP\d+", f.read_text(), re.M)) for f in folder.glob("*.src"))
    assert lin_lines == lin_printed > 0
    # every LIN target is declared in the seam's .dat
    dat = (folder / "SEAM_SEAM1.dat").read_text()
    assert len(re.findall(r"^DECL E6POS XP\d+=", dat, re.M)) == lin_printed
    stats = json.loads((folder / "export.json").read_text())
    assert stats["lin_points"] == lin_printed and stats["check_failed_gates"] == []
    assert stats["max_deviation_mm"] <= stats["tolerance_mm"]

    # the run was checked: metrics.json has the timed figures the script printed
    m = json.loads((out / "run" / "metrics.json").read_text())
    assert m["planner"] == "search" and all(m["gates"].values())
    assert m["cycle_time_s"] == pytest.approx(number(r"cycle time ([\d.]+) s", stdout), abs=0.01)
    assert m["collisions"] == 0 and m["min_clearance_mm"] >= 10
    assert not (tmp_path / "seamgen-runs").exists()  # an explicit output folder: no default run folder


def test_02_learn_trains_saves_a_policy_and_compares_with_naive(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("02_learn_from_python.py", out, tmp_path)

    track = number(r"ppo: +tracking mean [\d.]+ max ([\d.eE+-]+|nan|inf) mm", stdout)
    assert math.isfinite(track) and track < 0.5  # the cell's position tolerance
    clear = number(r"ppo: .*min clearance ([\d.]+) mm", stdout)
    assert 10 <= clear <= 100
    naive_track = number(r"naive: +tracking mean [\d.]+ max ([\d.]+) mm", stdout)
    delta = number(r"ppo - naive: tracking max ([+-][\d.]+) mm", stdout)
    assert delta == pytest.approx(track - naive_track, abs=2e-4)
    assert "reloaded policy/: same joint path True" in stdout
    assert int(number(r"trained (\d+) steps", stdout)) >= 2048

    policy = out / "run" / "policy"
    assert Path(re.search(r"policy folder: (.+)", stdout).group(1).strip()) == policy
    for f in ("model.safetensors", "vecnormalize.json", "meta.json"):
        assert (policy / f).is_file(), f
    meta = json.loads((policy / "meta.json").read_text())
    assert meta["config"]["timesteps"] == 2048 and meta["legs"] == ["seam1"]
    m = json.loads((out / "run" / "metrics.json").read_text())
    assert m["planner"] == "ppo" and m["tracking_error_mm"]["max"] == pytest.approx(track, abs=1e-4)
    with np.load(out / "run" / "trajectory.npz") as npz:
        assert npz["q"].shape == (41, 6)  # 200 mm every 5 mm
    assert not list(out.glob(".*.ckpt"))  # the checkpoint folder was cleaned up


def test_03_dh_robot_plans_within_tolerance(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("03_custom_robot_dh.py", out, tmp_path)

    assert "robot ur5e: 6 joints" in stdout
    assert number(r"max flange position difference ([\d.eE+-]+) mm", stdout) < 1e-3
    n_configs = int(number(r"(\d+) distinct arm configurations", stdout))
    assert 1 <= n_configs <= 8  # an arm with this structure has at most 8 branches
    track = number(r"tracking max ([\d.]+) mm \(tolerance", stdout)
    tol = number(r"\(tolerance ([\d.]+) mm\)", stdout)
    assert tol == 0.5 and track < tol
    assert number(r"axis max ([\d.]+) deg", stdout) < 2.0
    assert number(r"collisions (\d+)", stdout) == 0
    assert "seam seam1: ok" in stdout

    cell = (out / "run" / "cell.yaml").read_text()
    assert "dh:" in cell and "ur5e" in cell
    m = json.loads((out / "run" / "metrics.json").read_text())
    assert all(m["gates"].values()) and m["tracking_error_mm"]["max"] < 0.5
