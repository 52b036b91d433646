"""Cell set-up from a bare body (seamgen.place, docs/placement.md): the side the robot stands
on, determinism, the home pose chosen or refused, a seam no placement reaches, mesh repairs
and units, the reach score's parts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from conftest import line_seam, run_cli, write_plate, write_seam
from seamgen.errors import CellError, PlacementError
from seamgen.units import MM


def write_standing_panel(path: Path) -> Path:
    """A 600 x 400 mm panel 2 mm thick standing upright in the xz plane (faces at y = ±1 mm)."""
    trimesh.creation.box(extents=(600.0, 2.0, 400.0)).export(path)
    return path


def standing_seam(path: Path, y: float = -1.0) -> Path:
    return write_seam(path, [(x, y, 0.0) for x in np.linspace(-150, 150, 31)])


@pytest.fixture(scope="module")
def standing(tmp_path_factory):
    from seamgen.workcell import load_workcell

    d = tmp_path_factory.mktemp("standing")
    write_standing_panel(d / "body.stl")
    standing_seam(d / "seam.csv", y=+1.0)  # the +y face: the robot must come from +y
    return d, load_workcell(d / "body.stl", d / "seam.csv")


def test_the_robot_stands_on_the_side_the_seam_normals_face(standing):
    _, wc = standing
    leg = wc.legs[0]
    centre = leg.surface.mean(0)
    to_robot = wc.chain.base[:3, 3] - centre
    to_robot[2] = 0.0
    n = leg.normal.mean(0)
    assert np.dot(n[:2], to_robot[:2]) / np.linalg.norm(to_robot[:2]) > 0.9
    assert wc.setup["placement"]["side"] == "facing" and wc.setup["placement"]["reachable"] == 1.0


def test_placement_is_deterministic(standing):
    from seamgen.workcell import load_workcell

    d, wc = standing
    again = load_workcell(d / "body.stl", d / "seam.csv")
    assert again.cell.body.xyz_mm == wc.cell.body.xyz_mm and again.cell.body.rpy_deg == wc.cell.body.rpy_deg
    assert again.cell.home_deg == wc.cell.home_deg


def test_the_chosen_home_is_clear(standing):
    from seamgen.collision.scene import CollisionScene
    from seamgen.place.home import HOME_CLEARANCE_MM

    _, wc = standing
    scene = CollisionScene(wc.chain, wc.body, wc.cell.tool)
    d, _, nd = scene.clearance_batch(wc.home[None])
    assert d[0] >= HOME_CLEARANCE_MM * MM and nd[0] > 0
    assert "home" in wc.setup


def test_a_home_inside_the_body_is_refused_before_planning_at_its_line(tmp_path, capsys):
    write_plate(tmp_path / "body.stl", size_mm=(1400.0, 1400.0, 2.0))
    write_seam(tmp_path / "seam.csv", line_seam())
    # the plate's centre at the robot's shoulder: the folded arm stands in it
    (tmp_path / "cell.yaml").write_text(
        "robot: kr16\n"
        "body: {mesh: body.stl, units: mm, xyz_mm: [700, 0, 900]}\n"
        "tool: {tcp_mm: [0, 0, 250]}\n"
        "seams: [{file: seam.csv}]\n"
        "home_deg: [0, -90, 90, 0, 45, 0]\n")
    code, out, err = run_cli(["plan", "--cell", tmp_path / "cell.yaml", "--planner", "naive", "--out", tmp_path / "run"],
                             capsys)
    assert code == 2 and not (tmp_path / "run").exists()
    assert err.strip().startswith(f"error: {tmp_path / 'cell.yaml'}:5: home_deg: ")
    assert "body" in err and len(err.strip().splitlines()) == 1


def test_home_problem_names_the_part_and_its_distance(plate_cell):
    from seamgen.collision.scene import CollisionScene
    from seamgen.place.home import home_problem
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, plate_cell / "cell.yaml")
    scene = CollisionScene(wc.chain, wc.body, wc.cell.tool)
    assert home_problem(scene, wc.home, 10 * MM) is None
    far = scene.clearance_batch(wc.home[None])[0][0]
    msg = home_problem(scene, wc.home, far + 5 * MM)  # a clearance it does not keep
    assert msg is not None and msg.endswith(f"mm from the body (clearance {(far + 5 * MM) / MM:g} mm)")


def test_a_seam_no_placement_reaches_is_exit_1_naming_the_samples(tmp_path, capsys):
    write_plate(tmp_path / "body.stl", size_mm=(4200.0, 300.0, 2.0))
    write_seam(tmp_path / "seam.csv", line_seam(n=81, x0=-2000.0, x1=2000.0))
    code, out, err = run_cli(["plan", tmp_path / "body.stl", tmp_path / "seam.csv", "--out", tmp_path / "run"], capsys)
    assert code == 1 and not (tmp_path / "run").exists()
    assert "no placement lets robot" in err and "s = 0 mm (out of reach)" in err


def test_reach_map_rates_an_unreachable_target_as_out_of_reach(plate_cell):
    from seamgen.place.reach import Requirements, reach_map
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, plate_cell / "cell.yaml")
    F = np.stack([wc.legs[0].frames[0], wc.legs[0].frames[0]])
    F[1, :3, 3] += [5.0, 0, 0]  # 5 m further out
    m = reach_map(wc.chain, F, Requirements.from_cell(wc.cell))
    assert m.reachable.tolist() == [True, False] and m.reasons == ("", "out of reach")
    assert 0 < m.score <= 0.5 and m.binds() == "1 of 2 samples unreachable (out of reach)"


def test_mesh_repairs_are_noted_and_a_clean_mesh_is_left_alone(tmp_path):
    from seamgen.geometry.meshfile import repair_mesh

    clean = trimesh.creation.box(extents=(1, 1, 1))
    before = clean.faces.copy()
    assert repair_mesh(clean) == [] and np.array_equal(clean.faces, before)
    m = trimesh.creation.box(extents=(1, 1, 1))
    F = np.vstack([m.faces, m.faces[:2], [[0, 0, 1]]])  # two duplicates and a degenerate face
    F[3] = F[3][::-1]  # one face wound the wrong way
    bad = trimesh.Trimesh(m.vertices, F, process=False)
    notes = repair_mesh(bad)
    assert notes[:2] == ["1 degenerate faces removed", "2 duplicate faces removed"]
    assert "inconsistent face winding made consistent" in notes and bad.is_winding_consistent
    assert len(bad.faces) == 12


def test_a_mesh_in_metres_is_detected_by_its_size_against_the_seams(tmp_path):
    from seamgen.cell.load import load_mesh, load_seams

    box = trimesh.creation.box(extents=(0.6, 0.4, 0.002))
    box.apply_translation([0, 0, -0.001])
    box.export(tmp_path / "m.stl")
    write_plate(tmp_path / "mm.stl")
    write_seam(tmp_path / "seam.csv", line_seam())
    points = lambda: load_seams(tmp_path / "seam.csv")[0].points  # noqa: E731

    assert load_mesh(tmp_path / "m.stl", "auto", points).metadata["units"] == "m"
    assert load_mesh(tmp_path / "mm.stl", "auto", points).metadata["units"] == "mm"


def test_every_candidate_breaking_a_constraint_is_bad_input(tmp_path):
    from seamgen.place import Constraints
    from seamgen.workcell import load_workcell

    write_plate(tmp_path / "body.stl")
    write_seam(tmp_path / "seam.csv", line_seam())
    with pytest.raises(CellError, match="every candidate placement breaks a constraint"):
        load_workcell(tmp_path / "body.stl", tmp_path / "seam.csv", constraints=Constraints(floor_z=5.0))


def test_long_seams_are_scored_every_50_mm():
    from seamgen.place.search import FINE_SAMPLES, fine_count

    F = np.broadcast_to(np.eye(4), (401, 4, 4)).copy()
    F[:, 0, 3] = np.linspace(0, 4.0, 401)  # 4 m
    assert fine_count(F[:31]) == FINE_SAMPLES and fine_count(F) == 81


def test_placement_error_is_a_quality_gate():
    assert PlacementError("x").exit_code == 1 and CellError("x").exit_code == 2
