"""Shared fixtures: small synthetic bodies and seams written to tmp folders."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[1]


def write_plate(path: Path, size_mm=(600.0, 400.0, 2.0)) -> Path:
    """A flat plate, top face at z = 0 (mm, body frame)."""
    box = trimesh.creation.box(extents=size_mm)
    box.apply_translation([0, 0, -size_mm[2] / 2])
    box.export(path)
    return path


def write_seam(path: Path, pts_mm, header="x,y,z", extra=None) -> Path:
    lines = [header]
    for i, p in enumerate(pts_mm):
        row = ",".join(f"{v:.3f}" for v in p)
        if extra is not None:
            row += "," + extra[i]
        lines.append(row)
    path.write_text("\n".join(lines) + "\n")
    return path


def line_seam(n=31, x0=-150.0, x1=150.0, y=0.0, z=0.0):
    return [(x, y, z) for x in np.linspace(x0, x1, n)]


@pytest.fixture
def plate_cell(tmp_path):
    """A plate 1 m in front of a KR 16 at 0.5 m height with a 300 mm straight seam."""
    write_plate(tmp_path / "body.stl")
    write_seam(tmp_path / "seam.csv", line_seam())
    (tmp_path / "cell.yaml").write_text(
        "robot: kr16\n"
        "body: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500]}\n"
        "tool: {tcp_mm: [0, 0, 250]}\n"
        "seams: [{file: seam.csv}]\n"
    )
    return tmp_path


def moved_cell(name: str, dest: Path, dxyz_mm, drpy_deg) -> Path:
    """The example cell `name` with its body moved by dxyz_mm / drpy_deg (a zero-shot
    variant of benchmarks/transfer.py), written as dest/cell.yaml with absolute paths."""
    import yaml

    src = ROOT / "cells" / name
    data = yaml.safe_load((src / "cell.yaml").read_text())
    body = data["body"]
    body["mesh"] = str(src / body["mesh"])
    body["xyz_mm"] = [round(a + b, 3) for a, b in zip(body["xyz_mm"], dxyz_mm)]
    body["rpy_deg"] = [round(a + b, 4) for a, b in zip(body["rpy_deg"], drpy_deg)]
    data["seams"] = [{**s, "file": str(src / s["file"])} for s in data["seams"]]
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "cell.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return dest / "cell.yaml"


def run_cli(args, capsys=None):
    """Run the console entry point in-process; returns (exit code, stdout, stderr). Without
    capsys (e.g. in module-scoped fixtures) output is captured with redirects."""
    import io
    from contextlib import ExitStack, redirect_stderr, redirect_stdout

    from seamgen.cli.app import main

    so, se = io.StringIO(), io.StringIO()
    old = sys.argv
    sys.argv = ["seamgen", *[str(a) for a in args]]
    try:
        with ExitStack() as stack:
            if capsys is None:
                stack.enter_context(redirect_stdout(so))
                stack.enter_context(redirect_stderr(se))
            main()
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    finally:
        sys.argv = old
    if capsys is None:
        return code, so.getvalue(), se.getvalue()
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def export_to(run: Path, fmt: str, out: Path | None = None, capsys=None) -> Path:
    """`seamgen export RUN --format FMT [--out OUT]`, asserted to exit 0; returns the program
    folder (OUT, or RUN/programs/FMT without it)."""
    code, _, err = run_cli(["export", run, "--format", fmt, *(["--out", out] if out is not None else [])], capsys)
    assert code == 0, err
    return out if out is not None else run / "programs" / fmt


_CHECKED: dict = {}


@pytest.fixture(scope="session")
def checked_run(tmp_path_factory):
    """checked_run(cell, planner="search") -> a run folder of cells/<cell> planned and
    checked (`seamgen plan --cell ... --planner P --out RUN && seamgen check RUN`), made once
    per test session and shared: treat it as read-only (export into your own --out)."""
    def make(cell: str, planner: str = "search") -> Path:
        key = (cell, planner)
        if key not in _CHECKED:
            from seamgen.check.stage import check_run
            from seamgen.plan.stage import plan
            from seamgen.runfolder import write_run
            from seamgen.workcell import cell_to_yaml_dict, load_workcell

            run = tmp_path_factory.mktemp(f"{cell}-{planner}") / "run"
            wc = load_workcell(None, None, ROOT / "cells" / cell / "cell.yaml")
            res = plan(wc, planner)
            write_run(run, cell_to_yaml_dict(res.workcell.cell), res.trajectory, res.metrics)
            result, _ = check_run(run)
            assert result.ok, result.failures[:3]
            _CHECKED[key] = run
        return _CHECKED[key]

    return make


@pytest.fixture(scope="session")
def door_run(checked_run):
    """The door_inner cell planned with `search` and checked (shared, read-only)."""
    return checked_run("door_inner")


@pytest.fixture(scope="session")
def door_motion(door_run):
    """The motion list of door_run (seamgen.program.motionlist.build_motion_list)."""
    from seamgen.program.motionlist import build_motion_list

    return build_motion_list(door_run)
