"""Cell model and loading: frozen models, unknown keys, relative paths, DH robots."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from conftest import line_seam, write_plate, write_seam
from seamgen.cell.load import load_cell
from seamgen.cell.models import Cell, Process
from seamgen.errors import CellError
from seamgen.workcell import load_workcell

RB5_DH = """
robot:
  name: rb5_850e
  dh:
    - {alpha_deg: -90, a_mm: 0, theta_offset_deg: 0, d_mm: 169.2, lower_deg: -360, upper_deg: 360, velocity_deg_s: 180}
    - {alpha_deg: 0, a_mm: 425, theta_offset_deg: -90, d_mm: 0, lower_deg: -360, upper_deg: 360, velocity_deg_s: 180}
    - {alpha_deg: 0, a_mm: 392, theta_offset_deg: 0, d_mm: 0, lower_deg: -150, upper_deg: 150, velocity_deg_s: 180}
    - {alpha_deg: 90, a_mm: 0, theta_offset_deg: 90, d_mm: -110.7, lower_deg: -360, upper_deg: 360, velocity_deg_s: 180}
    - {alpha_deg: -90, a_mm: 0, theta_offset_deg: 0, d_mm: 110.7, lower_deg: -360, upper_deg: 360, velocity_deg_s: 180}
    - {alpha_deg: 0, a_mm: 0, theta_offset_deg: 0, d_mm: -96.7, lower_deg: -360, upper_deg: 360, velocity_deg_s: 180}
"""


def test_models_are_frozen_and_reject_unknown_keys():
    p = Process()
    with pytest.raises(ValidationError):
        p.speed_mm_s = 3  # type: ignore[misc]
    with pytest.raises(ValidationError):
        Process(speed=100)


def test_paths_are_relative_to_the_cell_file(tmp_path):
    sub = tmp_path / "cell"
    sub.mkdir()
    write_plate(sub / "body.stl")
    write_seam(sub / "seam.csv", line_seam())
    (sub / "c.yaml").write_text("body: {mesh: body.stl}\nseams: [{file: seam.csv}]\n")
    cell = load_cell(sub / "c.yaml")
    assert cell.body.mesh == sub / "body.stl"
    assert cell.seams[0].file == sub / "seam.csv"
    assert cell.robot == "kr16" and cell.process.speed_mm_s == 100


def test_error_names_the_yaml_line(tmp_path):
    (tmp_path / "c.yaml").write_text("body: {mesh: body.stl}\nseams: [{file: s.csv}]\nprocess:\n  speed_mm_s: 100\n  standof_mm: 5\n")
    with pytest.raises(CellError) as e:
        load_cell(tmp_path / "c.yaml")
    assert "c.yaml:5" in str(e.value) and "process.standof_mm" in str(e.value)


def test_cell_poses_in_mm_and_degrees():
    cell = Cell.model_validate({"body": {"mesh": "b.stl", "xyz_mm": [1000, 0, 0], "rpy_deg": [0, 0, 90]},
                                "seams": [{"file": "s.csv"}]})
    T = cell.body.matrix()
    assert np.allclose(T[:3, 3], [1.0, 0, 0])
    assert np.allclose(T[:3, :3] @ [1, 0, 0], [0, 1, 0])


def test_dh_robot_from_a_cell_file_plans(tmp_path):
    """The RB5-850e from its DH table (values from Rainbow Robotics' description, see
    tests/test_kinematics.py) plans a short seam on a plate within its reach."""
    write_plate(tmp_path / "body.stl", size_mm=(300, 200, 2))
    write_seam(tmp_path / "seam.csv", line_seam(n=11, x0=-50, x1=50))
    (tmp_path / "c.yaml").write_text(
        RB5_DH + "body: {mesh: body.stl, xyz_mm: [450, 0, 50]}\ntool: {tcp_mm: [0, 0, 200], body_radius_mm: 25}\n"
        "seams: [{file: seam.csv}]\nhome_deg: [0, 0, 90, 0, 60, 0]\n")
    wc = load_workcell(None, None, tmp_path / "c.yaml")
    assert wc.robot.name == "rb5_850e" and wc.robot.n == 6
    assert all(m is not None for m in wc.robot.link_meshes[1:])
    from seamgen.plan.stage import plan

    out = plan(wc, "search")
    assert out.metrics["tracking_error_mm"]["max"] < 0.01, out.metrics
    assert out.metrics["collisions"] == 0


def test_a_run_folders_resolved_cell_is_a_cell_file(plate_cell, capsys):
    """RUN/cell.yaml (absolute paths, hashes, format_version) plans again as --cell."""
    from conftest import run_cli

    run = plate_cell / "run"
    assert run_cli(["plan", "--cell", plate_cell / "cell.yaml", "--planner", "naive", "--out", run], capsys)[0] == 0
    code, out, err = run_cli(["plan", "--cell", run / "cell.yaml", "--planner", "naive", "--out", plate_cell / "run2"], capsys)
    assert code == 0, err
    import yaml

    again, first = (yaml.safe_load((d / "cell.yaml").read_text()) for d in (plate_cell / "run2", run))
    assert again.pop("source") == str(run / "cell.yaml")
    first.pop("source")
    assert again == first  # same robot, placement, hashes, home: nothing re-derived differently
