"""CSV export as a program format: render -> parse -> format is byte-identical for every file
(random motion lists with random trajectories, and the real door_inner export), the image
of points.csv + frames.csv reproduces the motion list, malformed files are refused naming
the file and line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import export_to
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from strategies import assert_flows, motion_lists, poses

from seamgen.errors import ProgramError
from seamgen.motion.trajectory import Trajectory
from seamgen.program import csvout
from seamgen.program.motionlist import Lin, Ptp, build_motion_list

POS_TOL = 0.5e-6 * math.sqrt(3) + 1e-12  # 3 decimals in mm
ROT_TOL = math.radians(1e-4)  # 4 decimals in deg (three angles)


def rot_err(A, B) -> float:
    return Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude()


leg_labels = st.text(alphabet="abcdefghij ->(),/\"'0123456789", min_size=1, max_size=20)


@st.composite
def trajectories(draw, n: int = 6):
    """A small random timed trajectory (the CSV writer only formats it)."""
    K = draw(st.integers(1, 12))
    L = draw(st.integers(1, 3))
    t = np.cumsum([0.0] + [draw(st.floats(0.001, 1.0)) for _ in range(K - 1)])
    q = np.radians(draw(st.lists(st.floats(-179, 179), min_size=K * n, max_size=K * n))).reshape(K, n)
    qd = np.array(draw(st.lists(st.floats(-3, 3), min_size=K * n, max_size=K * n))).reshape(K, n)
    tcp = np.stack([draw(poses()) for _ in range(K)])
    leg = np.sort(np.array(draw(st.lists(st.integers(0, L - 1), min_size=K, max_size=K))))
    gun = np.array(draw(st.lists(st.booleans(), min_size=K, max_size=K)))
    names = tuple(draw(leg_labels) for _ in range(L))
    return Trajectory(0.012, t, q, qd, np.zeros((K, n)), tcp, gun, leg, np.full(K, np.nan), np.full(K, np.nan),
                      names, tuple(draw(st.sampled_from(["ptp", "lin"])) for _ in range(L)),
                      tuple("seal" for _ in range(L)), tuple("" for _ in range(L)),
                      np.zeros((L, 2)), np.zeros(0), np.zeros(0))


def expected_moves(ml):
    out = [None]
    for sp in ml.seams:
        out += list(sp.moves)
    return out + list(ml.final) + [None]


def assert_image_matches(im, ml, world_pos_tol=2e-5, world_rot_tol=5e-6):
    assert im.fmt == "csv" and im.config_kind == "kuka"
    for T, F in ((im.tool, ml.tool.T), (im.base, ml.base.T), (im.robroot, ml.robroot.T)):
        assert np.allclose(T[:3, 3], F[:3, 3], atol=POS_TOL) and rot_err(T, F) < ROT_TOL
    moves = expected_moves(ml)
    assert len(im.steps) == len(moves) == len(im.meta["q"])
    for step, q, m in zip(im.steps, im.meta["q"], moves):
        joints = ml.home if m is None else m.q
        assert np.allclose(q, joints, atol=math.radians(0.5e-4) + 1e-12)
        if m is None or isinstance(m, Ptp):
            assert step.kind == "ptp" and np.array_equal(step.q, q) and step.pose is None
            assert abs(step.vel_scale - ml.vel_ptp_pct / 100) < 1e-9
        else:
            assert isinstance(m, Lin) and step.kind == "lin" and step.q is None
            world_prog, world_ml = im.base @ step.pose, ml.base.T @ m.pose
            assert np.linalg.norm(world_prog[:3, 3] - world_ml[:3, 3]) <= world_pos_tol
            assert rot_err(world_prog, world_ml) <= world_rot_tol
            assert np.linalg.norm(step.pose[:3, 3] - m.pose[:3, 3]) <= POS_TOL
            assert step.config == ml.status_turn(m.q)
            assert abs(step.speed_m_s - m.speed_m_s) <= 0.5e-4 and abs(step.approx_m - m.approx_m) <= 0.5e-6
    first, k = {}, 1
    for sp in ml.seams:
        first[sp.seam] = k
        k += len(sp.moves)
    want = sorted((first[sp.seam] + g.move, g.on, g.delay_ms) for sp in ml.seams for g in sp.guns)
    got = sorted((g.step, g.on, round(g.delay_s * 1000, 1)) for g in im.guns)
    assert got == want
    for g in im.guns:
        assert im.steps[g.step].line == g.line  # the switch is written on the row of its move


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(motion_lists(), trajectories())
def test_random_exports_round_trip_and_image(ml, traj):
    files = csvout.render(ml, traj=traj)
    dosed = ["dosing.csv"] if ml.dosing is not None and any(sp.flow for sp in ml.seams) else []
    assert sorted(files) == sorted(["frames.csv", "joints.csv", "path.csv", "points.csv", *dosed])
    doc = csvout.parse(files)
    assert doc == csvout.lower(ml, traj=traj)
    assert csvout.format(doc) == files
    assert csvout.parse({**files, "export.json": "{}"}) == doc
    assert len(doc.get("joints.csv").rows) == len(doc.get("path.csv").rows) == traj.n_samples
    assert_image_matches(csvout.image(doc), ml)
    assert_flows(ml, csvout.image(doc), factor_tol=5e-6)


@settings(max_examples=30, deadline=None)
@given(motion_lists())
def test_without_trajectory_points_and_frames(ml):
    files = csvout.render(ml)
    dosed = ["dosing.csv"] if ml.dosing is not None and any(sp.flow for sp in ml.seams) else []
    assert sorted(files) == sorted(["frames.csv", "points.csv", *dosed])
    assert csvout.format(csvout.parse(files)) == files


# -- the real export -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def door(checked_run, tmp_path_factory):
    run = checked_run("door_inner")
    out = tmp_path_factory.mktemp("csv") / "csv"
    export_to(run, "csv", out)
    files = {p.name: p.read_text() for p in out.iterdir() if p.suffix == ".csv"}
    return run, files


def test_door_export_round_trips_every_file(door):
    run, files = door
    assert sorted(files) == ["dosing.csv", "frames.csv", "joints.csv", "path.csv", "points.csv"]
    doc = csvout.parse(files)
    out = csvout.format(doc)
    for name in files:
        assert out[name] == files[name], name
    ml, traj, _ = build_motion_list(run)
    assert doc == csvout.lower(ml, traj=traj)


def test_door_image_equals_the_motion_list(door):
    run, files = door
    ml, _, _ = build_motion_list(run)
    im = csvout.image(csvout.parse(files))
    assert_image_matches(im, ml, world_pos_tol=3e-6, world_rot_tol=3 * ROT_TOL)
    assert [g.on for g in im.guns] == [True, False]
    pre = im.steps[1]  # the pre-point: PTP to the joints of the checked solution
    assert pre.kind == "ptp" and np.allclose(pre.q, ml.seams[0].moves[0].q, atol=1e-6)


# -- malformed files -----------------------------------------------------------------------
def small_files():
    from test_urscript import _door_like

    return csvout.render(_door_like())


def set_field(text: str, line: int, col: str, value: str) -> str:
    rows = text.split("\n")
    head = rows[0].split(",")
    r = rows[line - 1].split(",")
    r[head.index(col)] = value
    rows[line - 1] = ",".join(r)
    return "\n".join(rows)


def drop_field(text: str, line: int) -> str:
    rows = text.split("\n")
    rows[line - 1] = rows[line - 1].rsplit(",", 1)[0]
    return "\n".join(rows)


BAD = [  # (what, file, edit(text) -> text, where line, message part)
    ("unknown type", "points.csv", lambda s: set_field(s, 3, "type", "CIRC"), 3, "'PTP' or 'LIN'"),
    ("not a number", "points.csv", lambda s: set_field(s, 4, "x_mm", "12,5".replace(",", ";")), 4, "not a number"),
    ("incomplete pose", "points.csv", lambda s: set_field(s, 4, "b_deg", ""), 4, "pose incomplete: b_deg"),
    ("missing field", "points.csv", lambda s: drop_field(s, 5), 5, "fields, the header has"),
    ("LIN without speed", "points.csv", lambda s: set_field(s, 4, "speed_mm_s", ""), 4, "speed_mm_s is empty"),
    ("negative speed", "points.csv", lambda s: set_field(s, 4, "speed_mm_s", "-5.0"), 4, "must be > 0"),
    ("gun without delay", "points.csv", lambda s: set_field(s, 4, "gun_delay_ms", ""), 4, "gun_delay_ms is empty"),
    ("bad gun word", "points.csv", lambda s: set_field(s, 4, "gun", "open"), 4, "expected '' or 'on' or 'off'"),
    ("PTP without speed", "points.csv", lambda s: set_field(s, 2, "vel_ptp_pct", ""), 2, "vel_ptp_pct is empty"),
    ("missing column", "points.csv", lambda s: s.replace("approx_mm", "blend_mm", 1), 1, "missing column(s) approx_mm"),
    ("no robroot frame", "frames.csv", lambda s: s.rstrip("\n").rsplit("\n", 1)[0] + "\n", 4, "robroot"),
    ("frame twice", "frames.csv", lambda s: s.replace("robroot,", "base,"), 4, "given twice"),
    ("joints gun", "joints.csv", lambda s: set_field(s, 2, "gun", "yes"), 2, "gun 'yes'"),
    ("path kind", "path.csv", lambda s: set_field(s, 3, "kind", "circ"), 3, "kind 'circ'"),
    ("unterminated quote", "points.csv", lambda s: set_field(s, 3, "seam", '"a'), 3, "not CSV"),
]


@pytest.mark.parametrize("what,file,fix,line,msg", BAD, ids=[b[0] for b in BAD])
def test_malformed_files_name_the_line(what, file, fix, line, msg):
    files = small_files()
    if file in ("joints.csv", "path.csv"):
        files = {**files, **{k: v for k, v in _traj_files().items() if k == file}}
    files[file] = fix(files[file])
    with pytest.raises(ProgramError) as e:
        csvout.parse(files)
    assert e.value.where == f"{file}:{line}", str(e.value)
    assert msg in e.value.message and "\n" not in str(e.value)


def _traj_files():
    from test_urscript import _door_like

    K = 3
    T = np.tile(np.eye(4), (K, 1, 1))
    tr = Trajectory(0.012, np.array([0.0, 0.012, 0.024]), np.zeros((K, 6)), np.zeros((K, 6)), np.zeros((K, 6)), T,
                    np.array([False, True, False]), np.zeros(K, int), np.full(K, np.nan), np.full(K, np.nan),
                    ("seal a",), ("lin",), ("seal",), ("a",), np.zeros((1, 2)), np.zeros(0), np.zeros(0))
    return csvout.render(_door_like(), traj=tr)


def test_image_needs_points_and_frames():
    files = small_files()
    with pytest.raises(ProgramError) as e:
        csvout.image(csvout.parse({"points.csv": files["points.csv"]}))
    assert e.value.where == "frames.csv"
    with pytest.raises(ProgramError):
        csvout.parse({"export.json": "{}"})


def test_edited_points_are_read():
    """Dropping the joints of the Cartesian pre-point makes it a PTP to the pose + s/t; an
    edited speed and gun delay reach the image; the edit formats back byte for byte."""
    files = small_files()
    text = files["points.csv"]
    head = text.split("\n")[0].split(",")
    for c in [h for h in head if h.startswith("a") and h.endswith("_deg") and h[1].isdigit()]:
        text = set_field(text, 3, c, "")
    text = set_field(text, 4, "speed_mm_s", "250.0")
    text = set_field(text, 4, "gun_delay_ms", "-20.0")
    files["points.csv"] = text
    doc = csvout.parse(files)
    assert csvout.format(doc) == files
    im = csvout.image(doc)
    pre = im.steps[1]
    assert pre.kind == "ptp" and pre.q is None and pre.pose is not None and pre.config is not None
    assert im.meta["q"][1] is None
    assert im.steps[2].speed_m_s == 0.25
    on = next(g for g in im.guns if g.on)
    assert on.step == 2 and on.delay_s == -0.02 and on.line == 4
