"""The example cell hem_corner: a hem seam around a SHARP 90 deg corner. With the default
corner_strategy (blend) `search` plans it as ONE pass with the gun on through the corner
(no gap in the bead), the robot slows down on the rounded corner and the bead gate passes;
with corner_strategy split the seam becomes two passes with the gun off at the corner."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml

from conftest import ROOT

CELL = ROOT / "cells" / "hem_corner"
CORNER_BODY_MM = (687.0, 13.0)  # the seam's sharp vertex (tools/cells/make_hem_corner.py)
LEGS_MM = (387.0, 317.0)  # front edge to the vertex, vertex to the end of the right edge


def _speed(traj):
    """TCP speed (m/s) of the timed trajectory's samples."""
    return np.linalg.norm(np.gradient(traj["tcp"][:, :3, 3], traj["t"], axis=0), axis=1)


def _sharp_vertex(points):
    """Index of the one CSV vertex turning more than 45 deg, and its turn (deg)."""
    d = np.diff(points, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    turn = np.degrees(np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1, 1)))
    (k,) = np.nonzero(turn > 45)[0]
    return int(k) + 1, float(turn[k])


@pytest.fixture(scope="module")
def blend(checked_run):
    """cells/hem_corner planned with `search` and checked (the shared session run)."""
    from seamgen import runfolder

    run = checked_run("hem_corner")
    return run, dict(np.load(run / "trajectory.npz")), runfolder.read_metrics(run)


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    """A copy of the cell with process.corner_strategy: split, planned (naive: the legs are
    straight, and it is 4x faster than search here) and checked."""
    from seamgen import runfolder
    from seamgen.check.stage import check_run
    from seamgen.plan.stage import plan
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    folder = tmp_path_factory.mktemp("hem_corner-split")
    for name in ("body.stl", "seam.csv"):
        shutil.copy(CELL / name, folder / name)
    doc = yaml.safe_load((CELL / "cell.yaml").read_text())
    doc["process"]["corner_strategy"] = "split"
    (folder / "cell.yaml").write_text(yaml.safe_dump(doc))
    wc = load_workcell(None, None, folder / "cell.yaml")
    res = plan(wc, "naive")
    run = folder / "run"
    runfolder.write_run(run, cell_to_yaml_dict(wc.cell), res.trajectory, res.metrics)
    result, _ = check_run(run)
    return wc, result, dict(np.load(run / "trajectory.npz")), runfolder.read_metrics(run)


def test_the_csv_has_one_sharp_90_degree_vertex_and_blend_keeps_one_leg():
    from seamgen.cell.load import load_seams
    from seamgen.workcell import load_workcell

    (seam,) = load_seams(CELL / "seam.csv")
    k, turn = _sharp_vertex(seam.points)  # exactly one, else the unpacking fails
    assert turn == pytest.approx(90, abs=0.01)
    assert seam.points[k, :2] * 1000 == pytest.approx(CORNER_BODY_MM, abs=1e-3)
    wc = load_workcell(None, None, CELL / "cell.yaml")
    assert wc.cell.process.corner_strategy == "blend"
    (leg,) = wc.legs  # one leg: the corner rounded by an R4 arc, 2 r - pi r / 2 shorter
    assert leg.length * 1000 == pytest.approx(sum(LEGS_MM) - (2 - np.pi / 2) * 4, abs=0.5)


def test_search_seals_the_corner_in_one_pass_with_the_gun_on(blend):
    run, traj, metrics = blend
    roles = list(traj["leg_roles"])
    assert roles.count("seal") == 1 and len(traj["gun_on_t"]) == 1 and len(traj["gun_off_t"]) == 1
    on = np.nonzero(traj["gun"])[0]
    assert np.all(np.diff(on) == 1)  # one gun-on stretch: no gap anywhere
    s = traj["seam_s"][on] * 1000
    length = metrics["seams"][0]["length_mm"]
    assert s[0] < 1.5 and s[-1] > length - 1.5  # from the first to the last seam sample
    assert np.all(traj["path_gun"])  # every planned seam sample is sealed, the arc included
    # the nozzle goes round the corner with the gun on: through the R4 arc, whose middle
    # cuts the vertex by 0.414 r = 1.66 mm (TCP = surface + 5 mm standoff along +z)
    from seamgen.cell.load import load_seams
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, CELL / "cell.yaml")
    (seam,) = load_seams(CELL / "seam.csv")
    k, _ = _sharp_vertex(seam.points)
    T = wc.cell.body.matrix()  # world <- body, m
    corner = T[:3, :3] @ (seam.points[k] + 0.005 * seam.normals[k]) + T[:3, 3]  # the TCP over the vertex
    d = np.linalg.norm(traj["tcp"][on, :3, 3] - corner, axis=1) * 1000
    assert 1.0 < d.min() < 2.3, d.min()


def test_the_bead_gate_passes_while_the_speed_dips_at_the_corner(blend):
    run, traj, metrics = blend
    assert metrics["gates"]["bead"] and all(metrics["gates"].values())
    assert "speed" not in metrics["gates"]  # speed-proportional dosing: bead replaces speed
    assert metrics["bead_deviation_pct"]["max"] < 5.0
    assert 50.0 <= metrics["min_speed_pct"] < 90.0  # a real slow-down, above min_speed_pct
    on = np.nonzero(traj["gun"])[0]
    v, s = _speed(traj)[on] * 1000, traj["seam_s"][on] * 1000
    corner_s = LEGS_MM[0] - 4 + np.pi  # the middle of the R4 arc on the rounded leg
    assert abs(s[np.argmin(v)] - corner_s) < 15  # the slowest point is the corner
    assert v.min() == pytest.approx(metrics["min_speed_pct"], abs=1.0)
    far = np.abs(s - corner_s) > 60
    assert np.all(np.abs(v[far] - 100) < 2)  # the process speed away from the corner


def test_split_makes_two_passes_with_the_gun_off_at_the_corner(split):
    wc, result, traj, metrics = split
    assert [round(leg.length * 1000) for leg in wc.legs] == list(LEGS_MM)
    assert result.ok
    roles = list(traj["leg_roles"])
    assert roles.count("seal") == 2 and len(traj["gun_on_t"]) == 2
    off, on = traj["gun_off_t"][0], traj["gun_on_t"][1]
    assert on - off > 0.5  # retreat, PTP, approach: seconds without sealant
    gap = (traj["t"] > off) & (traj["t"] < on)
    assert gap.any() and not traj["gun"][gap].any()
    # the first pass stops and the second starts at the corner: the gap in the bead is there
    g = np.nonzero(traj["gun"])[0]
    last1, first2 = g[np.nonzero(np.diff(g) > 1)[0][0]], g[np.nonzero(np.diff(g) > 1)[0][0] + 1]
    assert np.linalg.norm(traj["tcp"][last1, :3, 3] - traj["tcp"][first2, :3, 3]) < 0.002
    assert metrics["min_speed_pct"] > 98  # straight legs: no slow-down, but a gap
