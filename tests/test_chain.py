"""The chain the tool is known by works as written: a bare body is placed, learned, exported
(checked on the way) and verified with nothing typed in between, for a z-up model in mm and
a y-up model in metres."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
import yaml

from conftest import ROOT, run_cli, write_seam

POLICY = ROOT / "cells" / "door_inner" / "policy"


def test_plan_then_export_gives_a_checked_program(plate_cell, capsys):
    run = plate_cell / "run"
    code, _, err = run_cli(["plan", "--cell", plate_cell / "cell.yaml", "--planner", "naive", "--out", run], capsys)
    assert code == 0, err
    assert json.loads((run / "metrics.json").read_text())["cycle_time_s"] is None
    code, out, err = run_cli(["export", run, "--format", "krl"], capsys)
    assert code == 0, err
    assert "checking it first" in err and "program folder" in out
    m = json.loads((run / "metrics.json").read_text())
    assert m["cycle_time_s"] > 0 and all(m["gates"].values())
    assert (run / "programs" / "krl" / "SEAMGEN.src").is_file()


def bare_panel(d, up: str, units: str):
    """A 500 x 300 mm plate with a 200 mm seam and its normals in the CSV; modelled z up (the
    seam face up) or y up (the same plate turned so its up is the model's +y); the mesh
    written in mm or m (the seam CSV is always mm)."""
    box = trimesh.creation.box(extents=(500.0, 300.0, 2.0))
    box.apply_translation([0, 0, -1.0])
    pts = np.array([(x, 0.0, 0.0) for x in np.linspace(-100, 100, 21)])
    n = np.array([0.0, 0.0, 1.0])
    if up == "y":
        R = trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])  # model z -> y
        box.apply_transform(R)
        pts = pts @ R[:3, :3].T
        n = R[:3, :3] @ n
    if units == "m":
        box.apply_scale(0.001)
    box.export(d / "body.stl")
    write_seam(d / "seam.csv", pts, header="x,y,z,nx,ny,nz", extra=[",".join(f"{v:.6f}" for v in n)] * len(pts))
    return d / "body.stl", d / "seam.csv"


@pytest.mark.parametrize("up, units", [("z", "mm"), ("y", "m")])
def test_place_learn_export_verify_on_a_bare_body(tmp_path, capsys, up, units):
    body, seam = bare_panel(tmp_path, up, units)
    cell, run = tmp_path / "cell.yaml", tmp_path / "run"
    up_option = ["--up", "y"] if up == "y" else []  # stand the y-up model the way it was drawn
    code, out, err = run_cli(["place", body, seam, "--out", cell, "--map", tmp_path / "map.json", *up_option], capsys)
    assert code == 0, err
    placed = cell.read_text()
    assert f"units: {units}" in placed and "home_deg:" in placed
    assert yaml.safe_load(placed)["body"]["rpy_deg"][:2] == [90.0 if up == "y" else 0.0, 0.0]
    reach = json.loads((tmp_path / "map.json").read_text())
    assert all(r["reachable"] for r in reach["samples"])
    code, out, err = run_cli(["learn", "--cell", cell, "--init-from", POLICY, "--timesteps", 512, "--seed", 0,
                              "--out", run], capsys)
    assert code == 0, err
    code, out, err = run_cli(["export", run, "--format", "krl"], capsys)
    assert code == 0, err
    code, out, err = run_cli(["verify", run / "programs" / "krl"], capsys)
    assert code == 0, err
    v = json.loads((run / "programs" / "krl" / "verify.json").read_text())
    assert v["ok"] and v["metrics"]["tracking_error_mm"]["max"] < 0.5
