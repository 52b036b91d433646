"""ABB RAPID export (`seamgen export --format rapid`): the module passes the third-party
checker rapidchecker (and a broken copy does not), render -> parse -> format is byte
identical for random motion lists and the real door_inner export, malformed modules are
rejected naming FILE:LINE, and the image of the door export reproduces the motion list:
poses in the body frame, normalised quaternions, confdata of the checked joints, speeds,
zones and the gun switching times."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, run_cli
from hypothesis import HealthCheck, given, settings
from scipy.spatial.transform import Rotation
from strategies import assert_flows, motion_lists

from seamgen.errors import ProgramError
from seamgen.program import rapid
from seamgen.program.config import Configurations
from seamgen.program.motionlist import Lin, Ptp

MOD = "SEAMGEN.mod"


@pytest.fixture(scope="module")
def motion(door_motion):
    return door_motion


@pytest.fixture(scope="module")
def door_export(door_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("rapid") / "rapid"
    code, stdout, err = run_cli(["export", door_run, "--format", "rapid", "--out", out])
    assert code == 0, err
    return out, stdout


@pytest.fixture(scope="module")
def door_text(door_export):
    return (door_export[0] / MOD).read_text()


def rapidchecker_errors(text: str) -> list[str]:
    from rapidchecker.cli import check_file
    from rapidchecker.config import CONFIG

    assert CONFIG.indentation_check and CONFIG.indentation_size == len(rapid.INDENT)
    return [str(e) for e in check_file(text)]


def flat_steps(ml):
    """(kind, move) in execution order: home, each seam's moves, the way home, home."""
    out = [("home", None)]
    for sp in ml.seams:
        out += [("seam", m) for m in sp.moves]
    out += [("final", m) for m in ml.final]
    return out + [("home", None)]


def rot_deg(A, B) -> float:
    return math.degrees(Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude())


# -- (f) the command ---------------------------------------------------------------------------
def test_export_command_writes_one_module(door_export, motion):
    out, stdout = door_export
    assert sorted(p.name for p in out.iterdir()) == [MOD, "export.json"]
    assert MOD in stdout and "LIN points" in stdout
    text = (out / MOD).read_text()
    ml = motion[0]
    assert text.startswith("MODULE SEAMGEN\n") and text.endswith("ENDMODULE\n")
    assert re.search(r"^  PROC main\(\)$", text, re.M)
    procs = re.findall(r"^  PROC (\w+)\(\)$", text, re.M)
    assert len(procs) == 1 + len(ml.seams)
    main = text.split("  PROC main()\n")[1].split("  ENDPROC")[0]
    for p in procs[1:]:
        assert f"\n    {p};\n" in main  # main calls each seam procedure, then goes home
    assert main.rstrip().endswith("MoveAbsJ jHome,vmax,fine,tGun;")
    for name in re.findall(r"^  (?:CONST|PERS|VAR) \w+ (\w+)", text, re.M) + procs:
        assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", name)
    assert "ConfJ\\On;" in text and "ConfL\\On;" in text
    values = re.findall(r"(?<=[\[,])[^\[\],]+(?=[\],])", "".join(re.findall(r":=(\[.*\]);", text)))
    assert len(values) > 1000
    for v in values:  # every number reads back ('.' decimals, never a locale's ',')
        assert v in ("TRUE", "FALSE", '""') or re.fullmatch(r"-?\d+(\.\d+)?|9E\+09", v), v


# -- (a) third-party checker -------------------------------------------------------------------
def test_rapidchecker_accepts_the_door_module_and_rejects_a_broken_copy(door_text, tmp_path):
    assert rapidchecker_errors(door_text) == []
    lines = door_text.splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("MoveL "))
    broken = "".join(lines[:k] + [lines[k].replace(";\n", "\n")] + lines[k + 1:])  # missing ';'
    errs = rapidchecker_errors(broken)
    assert errs and "Expected ';'" in errs[0]
    assert int(errs[0].split(":")[0]) in (k + 1, k + 2)  # it reports the line or the next token
    # the checker's own command line, as a CI step would call it: it lists only the broken
    # file and exits 1
    good, bad = tmp_path / "good.mod", tmp_path / "bad.mod"
    good.write_text(door_text)
    bad.write_text(broken)
    env = {**os.environ, "COLUMNS": "1000"}  # rich would fold a long path at 80 columns
    r = subprocess.run([sys.executable, "-m", "rapidchecker", str(good), str(bad)], cwd=ROOT, capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 1 and "bad.mod" in r.stdout and "good.mod" not in r.stdout, r.stdout + r.stderr


# -- (c) the real export round trips ------------------------------------------------------------
def test_door_module_round_trips_byte_identically(door_export, door_text):
    files = {MOD: door_text}
    assert rapid.format(rapid.parse(files)) == files
    # other files of the program folder are not part of the program
    assert rapid.format(rapid.parse({**files, "export.json": "{}"})) == files


# -- (e) the image against the motion list --------------------------------------------------------
def test_image_reproduces_the_motion_list(door_text, motion):
    ml, traj, wc = motion
    im = rapid.image(rapid.parse({MOD: door_text}))
    cfg = Configurations(wc.chain)
    assert im.fmt == "rapid" and im.config_kind == "abb"
    assert np.allclose(im.tool, ml.tool.T, atol=1e-6) and np.allclose(im.base, ml.base.T, atol=1e-6)
    assert im.robroot is not None and np.allclose(im.robroot, ml.robroot.T, atol=1e-6)
    flat = flat_steps(ml)
    assert len(im.steps) == len(flat)
    lines = door_text.splitlines()
    n_lin = 0
    for st, (where, m) in zip(im.steps, flat):
        src = lines[st.line - 1].strip()
        assert st.file == MOD and re.match(r"(MoveAbsJ|MoveJ|MoveL|TriggL|TriggJ) " + st.label + ",", src)
        if m is None:
            assert st.kind == "ptp" and np.allclose(st.q, ml.home, atol=1e-6)
            assert st.vel_scale == pytest.approx(ml.vel_ptp_pct / 100)
            continue
        if isinstance(m, Ptp) and not m.cartesian:
            assert st.kind == "ptp" and np.allclose(st.q, m.q, atol=math.radians(1e-4))
            continue
        assert st.pose is not None and st.q is None
        assert np.linalg.norm(st.pose[:3, 3] - m.pose[:3, 3]) < 1e-6  # 0.001 mm, body frame
        assert rot_deg(st.pose, m.pose) < 1e-4
        assert st.config == cfg.abb(m.q)  # confdata of the checked joint solution
        if isinstance(m, Lin):
            n_lin += 1
            assert st.kind == "lin" and abs(st.speed_m_s - m.speed_m_s) < 1e-6
            assert abs(st.approx_m - m.approx_m) < 1e-6
        else:
            assert st.kind == "ptp" and st.vel_scale == pytest.approx(ml.vel_ptp_pct / 100)
    assert n_lin == sum(len(s.lins) for s in ml.seams) > 20
    # the written quaternions are unit quaternions, scalar first, q1 >= 0
    quats = re.findall(r"^  CONST robtarget \w+:=\[\[[^\]]*\],\[([^\]]*)\]", door_text, re.M)
    assert len(quats) == n_lin + len(ml.seams)
    for q in quats:
        v = np.array([float(x) for x in q.split(",")])
        assert abs(np.linalg.norm(v) - 1.0) < 1e-6 and v[0] >= 0
    # the world pose of every robtarget is the checked TCP (wobj uframe relative to the world)
    for st, (_, m) in zip(im.steps, flat):
        if isinstance(m, Lin):
            assert np.linalg.norm((im.base @ st.pose)[:3, 3] - traj.tcp[m.sample, :3, 3]) < 1e-6
    # gun: one on and one off per seam, at the switching times of the motion list
    guns = [(g.on, g.step, g.delay_s) for g in im.guns]
    want, k0 = [], 1
    for sp in ml.seams:
        want += [(g.on, k0 + g.move, g.delay_ms / 1000) for g in sp.guns]
        k0 += len(sp.moves)
    assert len(guns) == len(want) == 2 * len(ml.seams)
    for g, (on_w, k_w, d_w) in zip(im.guns, want):
        assert g.on == on_w and g.step == k_w and abs(g.delay_s - d_w) < 1e-6
        trig = re.match(r"TriggIO (\w+),0\\Start\\DOp:=doGun,[01]", lines[g.line - 1].strip()).group(1)
        assert lines[g.line].strip().startswith(f"TriggL {im.steps[g.step].label},V_SEAL_1,{trig},")


def test_confdata_rule_examples(motion):
    """Configurations.abb by the confdata rule of docs/formats/rapid.md on the KR 16 of the door cell: quadrants of
    A1/A4/A6, wrist behind A1 (4), behind the lower arm (2), A5 < 0 (1)."""
    _, traj, wc = motion
    cfg = Configurations(wc.chain)
    deg = lambda *a: np.radians(a)  # noqa: E731
    assert cfg.abb(deg(0, -90, 90, 0, 45, 0)) == (0, 0, 0, 0)  # home: wrist in front of everything
    assert cfg.abb(deg(0, -90, 60, 0, -45, 0)) == (0, 0, 0, 1)  # A5 < 0
    assert cfg.abb(deg(180, -90, 90, 100, 45, -200)) == (2, 1, -3, 0)  # quadrants, floor(angle / 90)
    assert cfg.abb(deg(-0.1, -90, 90, -0.1, 45, 359.9)) == (-1, -1, 3, 0)
    # lower arm vertical, forearm leaning back 30 deg past the stretched pose: the wrist is
    # behind the lower arm and (0.26 m A1 offset < forearm) behind axis 1
    q = deg(0, -90, -30, 0, 45, 0)
    x = wc.chain.link_poses(q)[1][:3, :3].T @ (wc.chain.joint_axes(q)[1][4] - wc.chain.link_poses(q)[1][:3, 3])
    assert x[0] < 0 and cfg.abb(q) == (0, 0, 0, 6)
    assert cfg.abb(deg(0, -20, -80, 0, 30, 0))[3] == 2  # behind the lower arm, in front of axis 1
    assert cfg.of("abb", q) == cfg.abb(q) and cfg.of(None, q) is None
    # an ABB model (IRB 140, rtb-data): stretched upwards at A3 = -90 deg; folding the forearm
    # back past that puts the wrist behind the lower arm, then behind axis 1 as well
    from seamgen.robots.kinematics import Chain
    from seamgen.robots.library import load_robot

    abb = Configurations(Chain(load_robot("irb140")))
    assert abb.abb(deg(0, 0, 0, 0, 30, 0)) == (0, 0, 0, 0)
    assert abb.abb(deg(0, 0, -100, 0, 30, 0)) == (0, 0, 0, 2)
    assert abb.abb(deg(0, 0, -120, 0, 30, 0)) == (0, 0, 0, 6)
    assert abb.abb(deg(0, 40, -120, 0, 30, 0)) == (0, 0, 0, 2)  # lower arm tilted forward
    assert abb.abb(deg(90, 0, 0, 0, -30, 0)) == (1, 0, 0, 1)  # the rule turns with axis 1
    # on this KUKA arm "behind the lower arm" is A3 < phi (the synthetic labeller's rule)
    for k in range(0, traj.n_samples, 25):
        assert (cfg.abb(traj.q[k])[3] & 2) == 2 * int(traj.q[k][2] < cfg.phi_a3)


# -- (b) random motion lists ---------------------------------------------------------------------
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(motion_lists())
def test_render_parse_format_round_trip(ml):
    files = rapid.render(ml, name="SEAMGEN")
    assert list(files) == [MOD]
    text = files[MOD]
    names = re.findall(r"^  (?:CONST|PERS|VAR) \w+ (\w+)", text, re.M) + re.findall(r"^  PROC (\w+)\(", text, re.M)
    assert len({n.upper() for n in names}) == len(names)  # unique (RAPID is case-insensitive)
    assert all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", n) for n in names)
    doc = rapid.parse(files)
    assert rapid.format(doc) == files
    assert rapid.format(rapid.lower(ml)) == files
    im = rapid.image(doc)
    flat = flat_steps(ml)
    assert len(im.steps) == len(flat)
    label = ml.confdata
    for st, (_, m) in zip(im.steps, flat):
        if m is None or (isinstance(m, Ptp) and not m.cartesian):
            q = ml.home if m is None else m.q
            assert st.kind == "ptp" and np.allclose(st.q, q[:6], atol=math.radians(6e-5))
            continue
        assert np.linalg.norm(st.pose[:3, 3] - m.pose[:3, 3]) <= 0.5e-6 * math.sqrt(3) + 1e-12  # 3 decimals in mm
        assert rot_deg(st.pose, m.pose) < 1e-4
        assert st.config == label(m.q)
        assert st.kind == ("lin" if isinstance(m, Lin) else "ptp")
        if isinstance(m, Lin):
            assert abs(st.speed_m_s - m.speed_m_s) < 1e-6
            assert abs(st.approx_m - m.approx_m) <= 0.5e-6 + 1e-12
    want, k0 = [], 1
    for sp in ml.seams:
        want += [(g.on, k0 + g.move, round(g.delay_ms / 1000, 4)) for g in sp.guns]
        k0 += len(sp.moves)
    got = sorted((g.step, g.delay_s, g.on) for g in im.guns)
    assert len(got) == len(want)
    for (k, d, on), (on_w, k_w, d_w) in zip(got, sorted(want, key=lambda w: (w[1], w[2]))):
        assert (k, on) == (k_w, on_w) and abs(d - d_w) < 1e-9
    assert_flows(ml, im, factor_tol=5e-6)  # ScaleValue per mm/s with 8 decimals


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(motion_lists(max_seams=2))
def test_random_modules_pass_rapidchecker(ml):
    text = rapid.render(ml)[MOD]
    assert rapidchecker_errors(text) == []


def test_negative_gun_delay_is_a_time_trigger_on_the_move_before(motion):
    """delay < 0: TriggIO ..\\Time on the TriggL (TriggJ for the pre-point) before the move;
    image puts it back on the move with the negative delay."""
    import dataclasses

    ml = motion[0]
    sp = ml.seams[0]
    on, off = sp.guns
    first_lin = next(i for i, m in enumerate(sp.moves) if isinstance(m, Lin))
    guns = (dataclasses.replace(on, move=first_lin, delay_ms=-30.0), dataclasses.replace(off, delay_ms=-12.5))
    ml2 = dataclasses.replace(ml, seams=(dataclasses.replace(sp, guns=guns),) + ml.seams[1:])
    text = rapid.render(ml2)[MOD]
    assert re.search(r"^    TriggIO \w+_ON,0\.0300\\Time\\DOp:=doGun,1;\n"
                     r"    TriggJ \w+_PRE,vmax,\w+_ON,fine,", text, re.M)
    assert re.search(r"^    TriggIO \w+_OFF,0\.0125\\Time\\DOp:=doGun,0;\n    TriggL ", text, re.M)
    im = rapid.image(rapid.parse({MOD: text}))
    assert [(g.on, g.step, round(g.delay_s, 6)) for g in im.guns] == [
        (True, 1 + first_lin, -0.03), (False, 1 + off.move, -0.0125)]
    assert rapidchecker_errors(text) == []


# -- (d) malformed modules -------------------------------------------------------------------------
def _line_no(text: str, pattern: str) -> int:
    return next(i + 1 for i, ln in enumerate(text.splitlines()) if re.search(pattern, ln))


def _edit(text: str, pattern: str, old: str, new: str) -> tuple[str, int]:
    """Replace the regex `old` by `new` once in the first line matching `pattern`."""
    n = _line_no(text, pattern)
    lines = text.splitlines(keepends=True)
    lines[n - 1], k = re.subn(old, new, lines[n - 1], count=1)
    assert k == 1, (pattern, old)
    return "".join(lines), n


BREAKS = {  # what: line pattern, old (regex), new, message fragment
    "missing ;": (r"^    MoveL \w+_P3,", r";$", "", "unexpected end of line"),
    "unknown instruction": (r"^    MoveL \w+_P5,", "MoveL", "MoveC", "not an instruction"),
    "long quaternion": (r"CONST robtarget \w+_P2:=", r"\],\[(-?\d+,-?\d+,-?\d+,-?\d+)\],\[9E", r",0.5],[\1],[9E",
                        "quaternion"),
    "undeclared target": (r"^    MoveL \w+_P7,", "_P7,", "_P7X,", "not declared"),
    "not normalised": (r"CONST robtarget \w+_P4:=", r"(:=\[\[[^\]]*\],\[)", r"\g<1>1", "not normalised"),
    "fractional confdata": (r"CONST robtarget \w+_P6:=", r"\],\[(-?\d+),(-?\d+),", r"],[\1,\2.5,", "integer"),
    "wrong type": (r"^    MoveL \w+_P8,", ",V_SEAL_1,", ",Z_SEAL_1,", "not a speeddata"),
    "bad character": (r"^    VelSet 100", "VelSet 100", "VelSet 1#00", "cannot read"),
    "no WObj": (r"^    MoveL \w+_P9,", r"\\WObj:=wBody", "", "WObj"),
    "unknown data type": (r"CONST speeddata V_SEAL_1", "speeddata", "speeddatax", "data type"),
    "trigger never set": (r"^    TriggIO \w+_ON,", "TriggIO", "!TriggIO", "not set by a TriggIO"),
}


@pytest.mark.parametrize("kind", sorted(BREAKS))
def test_malformed_module_names_file_and_line(door_text, kind):
    pattern, old, new, msg = BREAKS[kind]
    text, n = _edit(door_text, pattern, old, new)
    if kind == "trigger never set":  # reported at the TriggL that uses it
        n += 1
    with pytest.raises(ProgramError) as e:
        rapid.parse({MOD: text})
    assert e.value.where == f"{MOD}:{n}", (kind, str(e.value))
    assert msg in e.value.message and "\n" not in str(e.value)


def test_structural_errors(door_text):
    # a missing ENDPROC: reported where the next PROC starts instead
    text = door_text.replace("  ENDPROC\n", "", 1)
    with pytest.raises(ProgramError) as e:
        rapid.parse({MOD: text})
    assert e.value.where == f"{MOD}:{_line_no(text, r'^  PROC SEAM_')}"
    # the module ends early
    text = door_text.replace("ENDMODULE\n", "")
    with pytest.raises(ProgramError) as e:
        rapid.parse({MOD: text})
    assert e.value.where == f"{MOD}:{len(text.splitlines())}" and "ends early" in e.value.message
    # no main
    text = door_text.replace("PROC main()", "PROC main2()")
    with pytest.raises(ProgramError, match="no PROC main"):
        rapid.parse({MOD: text})
    # a recursive call
    text, n = _edit(door_text, r"^    VelSet 100", r"VelSet 100,5000;", "SEAM_SEAM1;")
    with pytest.raises(ProgramError) as e:
        rapid.parse({MOD: text})
    assert e.value.where == f"{MOD}:{n}" and "recursively" in e.value.message
    with pytest.raises(ProgramError, match="no .mod file"):
        rapid.parse({"export.json": "{}"})


def test_expert_edits_are_read(door_text):
    """The documented edits: speed, zone, gun delay, a predefined zone; spacing is free."""
    text = door_text.replace("CONST speeddata V_SEAL_1:=[100.000,", "CONST speeddata V_SEAL_1:=[150,")
    text = re.sub(r"\\DODelay:=[\d.]+;", r"\\DODelay:=0.0200;", text, count=1)
    text, n = _edit(text, r"^    MoveL \w+_P20,", "Z_SEAL_1", "z5")
    text = text.replace("    MoveL SEAM1_P21,V_SEAL_1,", "    MoveL   SEAM1_P21 , V_SEAL_1 , ")
    im = rapid.image(rapid.parse({MOD: text}))
    lin = [s for s in im.steps if s.kind == "lin"]
    assert all(abs(s.speed_m_s - 0.15) < 1e-9 for s in lin)
    assert next(s for s in im.steps if s.line == n).approx_m == 0.005
    assert im.guns[0].on and abs(im.guns[0].delay_s - 0.02) < 1e-12
    assert "MoveL SEAM1_P21,V_SEAL_1," in rapid.format(rapid.parse({MOD: text}))[MOD]  # normalised layout
    # comments: whole-line and after a statement, kept (metadata) and written back as they were
    text, n = _edit(door_text, r"^    MoveL \w+_P30,", r";$", "; ! touched up 2026-01-12")
    text = text.replace("  PROC main()\n", "  ! cell 4, line B\n  PROC main()\n")
    doc = rapid.parse({MOD: text})
    assert rapid.format(doc) == {MOD: text}
    comments = [c for _, c in rapid.image(doc).meta["comments"]]
    assert " touched up 2026-01-12" in comments and " cell 4, line B" in comments
