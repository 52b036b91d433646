"""URScript post-processor: render -> parse -> format is byte-identical (random motion lists
and the real door_inner export), the image reproduces the motion list (poses mapped through
the stated robot base, joint targets, speeds, blends, gun switches), malformed programs are
refused naming the line, and `seamgen export --format urscript` writes the program."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from conftest import run_cli
from hypothesis import HealthCheck, given, settings
from scipy.spatial.transform import Rotation
from strategies import assert_flows, motion_lists, SyntheticConfigs

from seamgen.errors import ProgramError
from seamgen.program import urscript as ur
from seamgen.program.motionlist import Lin, Ptp, build_motion_list

POS_TOL = 0.5e-6 * math.sqrt(3) + 1e-12  # 6 decimals in m
ROT_TOL = 2e-6  # 6 decimals of a rotation vector (rad), plus the angle's sensitivity near pi


def rot_err(A, B) -> float:
    return Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude()


def expected_moves(ml):
    """(move, seam program or None, index in the seam) in program order, home first and last."""
    out = [(None, None, -1)]
    for sp in ml.seams:
        out += [(m, sp, i) for i, m in enumerate(sp.moves)]
    out += [(m, None, i) for i, m in enumerate(ml.final)]
    return out + [(None, None, -1)]


def assert_image_matches(im, ml, pos_tol, rot_tol, world_pos_tol, world_rot_tol):
    """The image holds the motion list: every step in order, joint targets, movel poses =
    Lin poses once both are in the world (image.base is the robot base), speeds, blends, guns."""
    assert im.fmt == "urscript" and im.config_kind is None
    assert np.allclose(im.tool, ml.tool.T, atol=pos_tol) and rot_err(im.tool, ml.tool.T) < rot_tol
    assert np.allclose(im.base[:3, 3], ml.robroot.T[:3, 3], atol=pos_tol) and rot_err(im.base, ml.robroot.T) < rot_tol
    assert np.array_equal(im.base, im.robroot)
    moves = expected_moves(ml)
    assert len(im.steps) == len(moves)
    pct = ml.vel_ptp_pct / 100
    for step, (m, sp, i) in zip(im.steps, moves):
        if m is None or isinstance(m, Ptp):
            q = ml.home if m is None else m.q
            assert step.kind == "ptp" and step.pose is None and step.config is None
            assert np.allclose(step.q, q, atol=0.5e-6 + 1e-12)
            vmax = pct * (ml.joint_speed_max or ur.JOINT_SPEED_MAX)  # written rounded down: never above the limit
            assert 0 <= vmax - step.joint_speed < 1e-4 + 1e-12 and step.vel_scale is None
            assert step.approx_m == (ur.PTP_BLEND if m is not None and m.approx else 0.0)
        else:
            assert isinstance(m, Lin) and step.kind == "lin" and step.q is None
            world_prog = im.base @ step.pose
            world_ml = ml.base.T @ m.pose
            assert np.linalg.norm(world_prog[:3, 3] - world_ml[:3, 3]) <= world_pos_tol
            assert rot_err(world_prog, world_ml) <= world_rot_tol
            assert abs(step.speed_m_s - m.speed_m_s) <= 0.5e-4 + 1e-12
            assert step.approx_m <= m.approx_m + 0.5e-6 and step.approx_m >= 0
    # guns: the switch stands before the move GunEvent.move names; delay from the comment
    first = {}
    k = 1
    for sp in ml.seams:
        first[sp.seam] = k
        k += len(sp.moves)
    want = sorted((first[sp.seam] + g.move, g.on, g.delay_ms) for sp in ml.seams for g in sp.guns)
    got = sorted((g.step, g.on, round(g.delay_s * 1000, 1)) for g in im.guns)
    assert len(got) == len(want)
    for (ws, won, wd), (gs, gon, gd) in zip(want, got):
        assert (ws, won) == (gs, gon) and abs(wd - gd) < 1e-9
    for g in im.guns:
        assert im.steps[g.step].line > g.line  # the statement precedes its move


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(motion_lists())
def test_random_motion_lists_round_trip_and_image(ml):
    files = ur.render(ml, name="seam prog")
    assert list(files) == ["SEAM_PROG.script"]
    doc = ur.parse(files)
    assert doc == ur.lower(ml, "seam prog")
    assert ur.format(doc) == files
    text = files["SEAM_PROG.script"]
    assert text.startswith("def SEAM_PROG():\n") and text.endswith("\nend\nSEAM_PROG()\n")
    code = "\n".join(ln.split("#")[0] for ln in text.splitlines())
    for rv in re.findall(r"p\[[^\]]*\]", code):  # every rotation vector has its angle in [0, pi]
        v = np.array([float(x) for x in rv[2:-1].split(",")])
        assert np.linalg.norm(v[3:]) <= math.pi + 1e-5
    # world = robroot (6 decimals) @ pose (6 decimals): robroot's rounding moves far poses a little more
    assert_image_matches(ur.image(doc), ml, POS_TOL, ROT_TOL, 2e-5, 5e-6)
    assert_flows(ml, ur.image(doc), lead=False)  # the thread cannot write early: lead 0 (it extrapolates: test_urflow)


@settings(max_examples=30, deadline=None)
@given(motion_lists(max_seams=1))
def test_blend_radius_never_overlaps(ml):
    """UR refuses overlapping blends: r is at most half of either neighbouring segment."""
    im = ur.image(ur.parse(ur.render(ml)))
    prev = None
    for s in im.steps:
        if s.kind == "lin" and prev is not None and prev.kind == "lin" and prev.approx_m > 0:
            d = np.linalg.norm(s.pose[:3, 3] - prev.pose[:3, 3])
            assert prev.approx_m <= 0.5 * d + 1e-6
        prev = s


# -- the real export -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def door(checked_run, tmp_path_factory):
    run = checked_run("door_inner")
    out = tmp_path_factory.mktemp("ur") / "urscript"
    code, stdout, err = run_cli(["export", run, "--format", "urscript", "--out", out])
    assert code == 0, err
    return run, out, stdout


def test_export_cli_writes_the_script(door):
    run, out, stdout = door
    assert sorted(p.name for p in out.iterdir()) == ["SEAMGEN.script", "export.json"]
    assert "SEAMGEN.script" in stdout
    text = (out / "SEAMGEN.script").read_text()
    assert not re.search(r"\d,\d", text)  # '.' decimals, ', ' between values
    assert text.count("set_standard_digital_out(0, True)") == 1
    assert text.count("set_standard_digital_out(0, False)") == 1
    assert "# robroot = p[" in text and "set_tcp(p[" in text


def test_door_export_round_trips_byte_identically(door):
    _, out, _ = door
    files = {"SEAMGEN.script": (out / "SEAMGEN.script").read_text()}
    assert ur.format(ur.parse(files)) == files
    # export.json beside it is ignored
    assert ur.parse({**files, "export.json": "{}"}) == ur.parse(files)


def test_door_image_equals_the_motion_list(door):
    run, out, _ = door
    ml, _, _ = build_motion_list(run)
    im = ur.image(ur.parse({"SEAMGEN.script": (out / "SEAMGEN.script").read_text()}))
    # robroot is the identity here, so world poses carry only the program's own rounding
    assert_image_matches(im, ml, POS_TOL, ROT_TOL, POS_TOL, ROT_TOL)
    lins = [s for s in im.steps if s.kind == "lin"]
    assert len(lins) == sum(len(sp.lins) for sp in ml.seams)
    for s, m in zip(lins, [m for sp in ml.seams for m in sp.lins]):
        assert abs(s.approx_m - m.approx_m) <= 0.5e-6  # no blend was cut on the door
    assert [g.on for g in im.guns] == [True, False]


def test_gun_switch_stands_before_the_move_gunevent_names(door):
    run, out, _ = door
    ml, _, _ = build_motion_list(run)
    lines = (out / "SEAMGEN.script").read_text().splitlines()
    sp = ml.seams[0]
    for g in sp.guns:
        i = next(k for k, ln in enumerate(lines) if f"set_standard_digital_out(0, {g.on})" in ln)
        assert f"delay {g.delay_ms:.1f} ms" in lines[i]
        nxt = lines[i + 1].strip()
        assert nxt.startswith("movel(") and f"t {sp.moves[g.move].t:.3f} s" in nxt


# -- malformed programs --------------------------------------------------------------------
def small_program() -> str:
    return ur.render(_door_like(), name="P")["P.script"]


def _door_like():
    from seamgen.program.motionlist import Frame, GunEvent, MotionList, SeamProgram

    T = np.eye(4)
    T[:3, 3] = [0.5, 0.1, 0.3]
    moves = (Ptp("pre", np.radians([0, -80, 90, 0, 40, 0]), T, True, False, 1.0, "pre-point"),
             Lin("a 1", T, np.zeros(6), 0.1, 0.001, 2.0, 1, "seal"),
             Lin("a 2", T @ np.array([[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), np.zeros(6),
                 0.1, 0.0, 3.0, 2, "seal"))
    sp = SeamProgram("a", moves, (GunEvent(True, 1, 5.0, 1.0), GunEvent(False, 2, -3.0, 2.0)), 0.1, 10, 0, 0)
    return MotionList("kr16", tuple(f"a{i}" for i in range(6)), np.radians([0, -90, 90, 0, 45, 0]),
                      Frame("tool", np.eye(4), "flange"), Frame("base", np.eye(4), "world"),
                      Frame("robroot", np.eye(4), "world"), (sp,), (), 50.0, 3e-4, 0.01, SyntheticConfigs(0.0, 1.0))


def edit(text: str, find: str, new: str | None) -> tuple[str, int]:
    """Replace the first line containing `find` (ending in '$': the line that is `find`) by
    `new` (None: delete it); returns the text and that line's number."""
    lines = text.split("\n")
    hit = (lambda ln: ln.strip() == find[:-1]) if find.endswith("$") else (lambda ln: find in ln)
    i = next(k for k, ln in enumerate(lines) if hit(ln))
    if new is None:
        del lines[i]
    else:
        lines[i] = new
    return "\n".join(lines), i + 1


BAD = [  # (what, line to find, replacement, message part, line offset: 0 = that line)
    ("missing comma", "movel(p[0.600000", "  movel(p[0.600000, 0.100000, 0.300000 0.0, 0.0, 0.0], a=1.2, v=0.1, r=0)",
     "unexpected", 0),
    ("pose with 5 values", "movel(p[0.600000", "  movel(p[0.6, 0.1, 0.3, 0.0, 0.0], a=1.2, v=0.1, r=0)", "unexpected", 0),
    ("unknown statement", "# home", "  textmsg(\"hello\")", "unexpected", 0),
    ("movej with 5 joints", "# pre-point", "  movej([0.1, 0.2, 0.3, 0.4, 0.5], a=1.0, v=1.0, r=0)", "6 joint values", 0),
    ("negative speed", "movel(p[0.600000", "  movel(p[0.6, 0.1, 0.3, 0.0, 0.0, 0.0], a=1.2, v=-0.1, r=0)",
     "v > 0", 0),
    ("negative blend", "movel(p[0.500000", "  movel(p[0.5, 0.1, 0.3, 0.0, 0.0, 0.0], a=1.2, v=0.1, r=-0.001)",
     "r must be >= 0", 0),
    ("no such output", "set_standard_digital_out(0, True)", "  set_standard_digital_out(12, True)", "does not exist", 0),
    ("not a boolean", "set_standard_digital_out(0, True)", "  set_standard_digital_out(0, 1)", "unexpected", 0),
    ("wrong call", "P()$", "Q()", "calls Q() but defines P()", 0),
    ("motion before set_tcp", "set_tcp(", "  # tcp removed", "before set_tcp", 1),
    ("second tcp", "# home", "  set_tcp(p[0.0, 0.0, 0.1, 0.0, 0.0, 0.0])", "changes the TCP", 0),
    ("bad robroot", "# robroot", "  # robroot = p[0.0, 0.0, 0.0]", "six numbers", 0),
]


@pytest.mark.parametrize("what,find,new,msg,off", BAD, ids=[b[0] for b in BAD])
def test_malformed_programs_name_the_line(what, find, new, msg, off):
    text, line = edit(small_program(), find, new)
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": text})
    assert e.value.where == f"P.script:{line + off}", str(e.value)
    assert msg in e.value.message and "\n" not in str(e.value)


def test_structural_errors():
    text = small_program()
    n = text.count("\n")
    # no end: the parser runs into the call
    t, line = edit(text, "end$", None)
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": t})
    assert e.value.where == f"P.script:{line}"
    # no end and no call: the file ends early (last line)
    t, _ = edit(text, "P()$", None)
    t, _ = edit(t, "end$", None)
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": t})
    assert e.value.where == f"P.script:{n - 2}" and "ends early" in e.value.message
    # no robroot comment: named at the def line
    t, _ = edit(text, "# robroot", None)
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": t})
    assert e.value.where == "P.script:1" and "robroot" in e.value.message
    # a gun switch after the last motion
    t, line = edit(text, "end$", "  set_standard_digital_out(0, False)\nend")
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": t})
    assert e.value.where == f"P.script:{line}" and "no motion after it" in e.value.message
    # no or two .script files
    with pytest.raises(ProgramError):
        ur.parse({"export.json": "{}"})
    with pytest.raises(ProgramError):
        ur.parse({"A.script": text, "B.script": text})


def test_call_line_is_optional():
    """A script for the secondary interface (port 30002) must end with `end`: without the
    call it reads the same."""
    text = small_program()
    t, _ = edit(text, "P()$", None)
    doc = ur.parse({"P.script": t})
    assert ur.format(doc) == {"P.script": t}
    a, b = ur.image(doc), ur.image(ur.parse({"P.script": text}))
    assert [(s.line, s.kind) for s in a.steps] == [(s.line, s.kind) for s in b.steps] and a.guns == b.guns


def test_edits_the_expert_may_make_are_read():
    """Changed numbers, an added comment line, a changed gun delay and a blank line parse; the
    image follows the edit; the canonical layout is written back."""
    text = small_program()
    text, _ = edit(text, "# gun on", "  set_standard_digital_out(0, True)  # gun on, delay -12.5 ms")
    text, _ = edit(text, "movel(p[0.600000", "  movel(p[0.61, 0.1, 0.3, 0.0, 0.0, 0.0], a=1.2, v=0.25, r=0)  # moved")
    text = text.replace("end\n", "  # my note\n\nend\n")
    doc = ur.parse({"P.script": text})
    assert ur.format(doc) == {"P.script": text}
    im = ur.image(doc)
    lin = [s for s in im.steps if s.kind == "lin"]
    assert lin[-1].pose[0, 3] == 0.61 and lin[-1].speed_m_s == 0.25 and lin[-1].approx_m == 0.0
    on = next(g for g in im.guns if g.on)
    assert on.delay_s == -0.0125 and im.steps[on.step] is lin[0]
    assert im.steps[0].where == "P.script:14"  # movej home, after the header and set_tcp
