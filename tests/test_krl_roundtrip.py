"""KRL read-back (seamgen.program.krl parse / format / image): random motion lists and the
real door_inner export round-trip byte for byte in both styles (expert KRL and inline
forms), both styles mean the same motion, malformed programs are refused naming FILE:LINE,
and the S/T written for every E6POS point of three checked cells selects, among all IK
solutions, exactly the class holding the checked joint solution."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import assert_flows, motion_lists, SyntheticConfigs

from seamgen.errors import ProgramError
from seamgen.program import krl
from seamgen.program.motionlist import Lin, Ptp

HYP = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
POS_M = 0.5e-6 + 1e-12  # printed precision: 0.001 mm, 0.0001 deg
ANG_RAD = math.radians(0.5e-4) + 1e-12


@st.composite
def blending_lists(draw):
    """motion_lists(), and sometimes the pre-point PTP of a seam blends into its first LIN
    (C_PTP C_DIS) or the home vias blend (C_PTP)."""
    ml = draw(motion_lists())
    seams = []
    for sp in ml.seams:
        moves = list(sp.moves)
        k = next(i for i, m in enumerate(moves) if isinstance(m, Lin)) - 1
        if draw(st.booleans()):
            moves[k] = dataclasses.replace(moves[k], approx=True)
        seams.append(dataclasses.replace(sp, moves=tuple(moves)))
    final = tuple(dataclasses.replace(m, approx=draw(st.booleans())) for m in ml.final)
    return dataclasses.replace(ml, seams=tuple(seams), final=final)


def _rot_err(A, B) -> float:
    R = A[:3, :3].T @ B[:3, :3]
    return math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))


def assert_same_motion(a, b):
    """Two ProgramImages step by step within the printed precision."""
    assert len(a.steps) == len(b.steps)
    for x, y in zip(a.steps, b.steps):
        assert (x.kind, x.label, x.config, x.file) == (y.kind, y.label, y.config, y.file), (x.where, y.where)
        assert (x.q is None) == (y.q is None) and (x.pose is None) == (y.pose is None)
        if x.q is not None:
            assert np.abs(x.q - y.q).max() <= ANG_RAD
        else:
            assert np.abs(x.pose[:3, 3] - y.pose[:3, 3]).max() <= POS_M and _rot_err(x.pose, y.pose) <= 3 * ANG_RAD
        for f in ("speed_m_s", "vel_scale", "approx_m"):
            u, v = getattr(x, f), getattr(y, f)
            assert (u is None and v is None) or math.isclose(u, v, rel_tol=0, abs_tol=1e-9), (f, x.where, u, v)
    assert [(g.on, g.step, g.delay_s, g.file) for g in a.guns] == [(g.on, g.step, g.delay_s, g.file) for g in b.guns]
    for f in ("tool", "base", "robroot"):
        assert np.allclose(getattr(a, f), getattr(b, f), atol=1e-12)


def assert_image_of(ml, im, gun_output=krl.GUN_OUTPUT):
    """The image means the motion list: home, each seam's moves, the vias back, home."""
    moves = [None]
    for sp in ml.seams:
        moves += list(sp.moves)
    moves += [*ml.final, None]
    assert len(im.steps) == len(moves)
    assert im.fmt == "krl" and im.config_kind == "kuka"
    for T, frame in ((im.tool, ml.tool), (im.base, ml.base), (im.robroot, ml.robroot)):
        assert np.abs(T[:3, 3] - frame.T[:3, 3]).max() <= POS_M and _rot_err(T, frame.T) <= 3 * ANG_RAD
    seam_start = {1 + sum(len(sp.moves) for sp in ml.seams[:k]) for k in range(len(ml.seams))}
    speed = None
    for i, (s, m) in enumerate(zip(im.steps, moves)):
        q = ml.home if m is None else m.q
        if i in seam_start:  # each subprogram writes its own $VEL.CP
            speed = None
        assert s.vel_scale == (pytest.approx(ml.vel_ptp_pct / 100) if s.kind == "ptp" else None)
        if m is None or (isinstance(m, Ptp) and not m.cartesian):
            assert s.kind == "ptp" and s.pose is None and np.abs(s.q - q).max() <= ANG_RAD
        else:
            assert s.q is None and s.config == ml.status_turn(m.q)
            assert np.abs(s.pose[:3, 3] - m.pose[:3, 3]).max() <= POS_M and _rot_err(s.pose, m.pose) <= 3 * ANG_RAD
        if isinstance(m, Lin):
            assert s.kind == "lin"
            if speed is None or abs(m.speed_m_s - speed) > 5e-4:  # $VEL.CP written on a change only
                speed = m.speed_m_s
            assert abs(s.speed_m_s - speed) <= 0.5e-3 + 1e-12
            assert (s.approx_m > 0) == (m.approx_m > 0)
            if m.approx_m > 0:
                assert abs(s.approx_m - m.approx_m) <= 0.5e-6 + 1e-12
        elif m is not None and m.approx:
            assert s.approx_m > 0  # C_PTP (inf: by $APO.CPTP) or C_PTP C_DIS ($APO.CDIS)
        else:
            assert s.approx_m == 0
    # gun: one on and one off per seam, at the moves the motion list names
    want, base = [], 1
    for sp in ml.seams:
        want += [(g.on, base + g.move, round(g.delay_ms) / 1000.0) for g in sp.guns]
        base += len(sp.moves)
    got = sorted((g.on, g.step, g.delay_s) for g in im.guns)
    assert got == sorted(want) and im.meta["gun_output"] == gun_output


# -- (a) random motion lists ----------------------------------------------------------------
@HYP
@given(blending_lists())
def test_random_motion_lists_round_trip_in_both_styles(ml):
    images = []
    for inline in (False, True):
        files = krl.render(ml, "SEAMGEN", inline_forms=inline)
        assert krl.format(krl.lower(ml, "SEAMGEN", inline_forms=inline)) == files
        doc = krl.parse(files)
        assert krl.format(doc) == files  # byte for byte
        im = krl.image(doc)
        assert_image_of(ml, im)
        assert_flows(ml, im)
        assert im.meta["style"] == ("inline" if inline else "expert")
        images.append(im)
    assert_same_motion(*images)


def test_ptp_blending_is_written():
    """C_PTP where a PTP blends into a PTP, C_PTP C_DIS into a LIN, in both styles."""
    ml = _fixed_list()
    expert, inline = krl.render(ml, "M"), krl.render(ml, "M", inline_forms=True)
    sub = next(k for k in expert if k.startswith("SEAM_") and k.endswith(".src"))
    assert re.search(r"^PTP XVIA1 C_PTP  ;", expert[sub], re.M)
    assert re.search(r"^PTP XPRE C_PTP C_DIS  ;", expert[sub], re.M)
    assert re.search(r"^;FOLD PTP PRE CONT Vel=50 % PDAT2 .*3:C_PTP C_DIS,", inline[sub], re.M)
    assert "\nPTP XPRE C_PTP C_DIS\n;ENDFOLD" in inline[sub]
    dat = inline[sub.replace(".src", ".dat")]
    assert re.search(r"^DECL PDAT PPDAT2=\{VEL 50.000,ACC 50.000,APO_DIST 2.500,APO_MODE #CDIS,", dat, re.M)
    a, b = krl.image(krl.parse(expert)), krl.image(krl.parse(inline))
    assert_same_motion(a, b)
    via, pre = a.steps[1], a.steps[2]
    assert via.approx_m == math.inf and pre.approx_m == pytest.approx(2.5e-3)
    assert a.meta["blend"][1:3] == ("C_PTP", "C_PTP C_DIS")


def _fixed_list():
    """A small motion list by hand: one seam, a blended via, a blended pre-point."""
    from seamgen.program.motionlist import Frame, GunEvent, MotionList, SeamProgram

    def pose(x):
        T = np.eye(4)
        T[:3, 3] = [x, 0.1, 0.2]
        return T

    q = np.radians([10, -80, 95, 5, 40, -3])
    moves = (Ptp("via s 1", q, None, False, True, 1.0, "via point"),
             Ptp("pre s", q + 0.1, pose(0.5), True, True, 2.0, "pre-point"),
             Lin("s 1", pose(0.51), q + 0.11, 0.1, 0.0025, 2.5, 10, "approach"),
             Lin("s 2", pose(0.61), q + 0.12, 0.1, 0.0025, 3.5, 20, "seal"),
             Lin("s 3", pose(0.71), q + 0.13, 0.1, 0.0, 4.5, 30, "retreat"))
    sp = SeamProgram("s", moves, (GunEvent(True, 3, 5.0, 3.0), GunEvent(False, 4, -3.0, 4.0)), 0.2, 100, 1e-4, 1e-3)
    return MotionList("kr16", tuple(f"a{i}" for i in range(6)), q, Frame("tool", pose(0.0), "flange"),
                      Frame("base", pose(1.0), "world"), Frame("robroot", np.eye(4), "world"), (sp,), (), 50.0,
                      3e-4, math.radians(0.5), SyntheticConfigs(0.0, 1.0))


# -- (b) the real door_inner export ---------------------------------------------------------
def _export(run, out, *extra) -> dict[str, str]:
    code, _, err = run_cli(["export", run, "--format", "krl", "--out", out, *extra])
    assert code == 0, err
    return {p.name: p.read_text() for p in sorted(out.iterdir())}


@pytest.fixture(scope="module")
def door_files(door_run, tmp_path_factory):
    """(expert, inline) {file name: text} of the door_inner export (read-only)."""
    tmp = tmp_path_factory.mktemp("krl-door")
    return _export(door_run, tmp / "expert"), _export(door_run, tmp / "inline", "--inline-forms")


def test_door_inner_export_round_trips_and_both_styles_agree(door_run, door_files):
    from seamgen.program.motionlist import build_motion_list

    expert, inline = door_files
    assert "export.json" in expert  # kept verbatim next to the program
    images = []
    for files in (expert, inline):
        doc = krl.parse(files)
        assert krl.format(doc) == files
        images.append(krl.image(doc))
    assert_same_motion(*images)
    ml, _, _ = build_motion_list(door_run)
    assert_image_of(ml, images[0])
    im = images[0]
    assert [s.label for s in im.steps[:3]] == ["XHOME", "XPRE", "XP1"] and im.steps[-1].label == "XHOME"
    first = im.steps[1]  # the PTP to the pre-point: line of the statement in the subprogram
    assert expert[first.file].splitlines()[first.line - 1].startswith("PTP XPRE")
    assert inline[images[1].steps[1].file].splitlines()[images[1].steps[1].line - 1] == "PTP XPRE"
    assert im.steps[2].speed_m_s == pytest.approx(0.1) and im.steps[2].approx_m == pytest.approx(0.684e-3)
    # comments and folds are kept as metadata
    assert (9, "  assumed TOOL_DATA[1] (TCP in the flange frame) = {X 250.000,Y 0.000,Z 0.000,A 0.0000,"
               "B 90.0000,C 0.0000}") in im.meta["comments"]["SEAM_SEAM1.src"]
    assert (7, " INI") in im.meta["folds"]["SEAMGEN.src"]


def test_crlf_and_distance_1_triggers(door_files):
    """A program saved with CRLF line ends round-trips as such; a trigger written as
    DISTANCE=1 before the previous motion switches at the same point as DISTANCE=0."""
    expert, _ = door_files
    crlf = {k: v.replace("\n", "\r\n") for k, v in expert.items() if k.endswith((".src", ".dat"))}
    assert krl.format(krl.parse(crlf)) == crlf
    ref = krl.image(krl.parse(expert))
    lines = expert["SEAM_SEAM1.src"].splitlines(keepends=True)
    i = next(i for i, ln in enumerate(lines) if ln.startswith("TRIGGER") and "=TRUE" in ln)
    trig = lines.pop(i).replace("DISTANCE=0", "DISTANCE=1")
    j = max(k for k in range(i) if lines[k].startswith("LIN "))
    lines.insert(j, trig)
    edited = {**expert, "SEAM_SEAM1.src": "".join(lines)}
    im = krl.image(krl.parse(edited))
    assert [(g.on, g.step, g.delay_s) for g in im.guns] == [(g.on, g.step, g.delay_s) for g in ref.guns]
    assert im.guns[0].line == j + 1


def test_expert_edits_are_what_the_image_reports(door_files):
    """What `seamgen verify` gets to check: an edited speed, blend, point, gun delay; a
    seam subprogram no longer called; a data list folded by the pendant."""
    expert, _ = door_files
    ref = krl.image(krl.parse(expert))
    files, _ = _edit(expert, "SEAM_SEAM1.src", "$VEL.CP=", "$VEL.CP=0.150  ; m/s")
    files, _ = _edit(files, "SEAM_SEAM1.src", "$APO.CDIS=", "$APO.CDIS=1.5")
    files, line = _edit(files, "SEAM_SEAM1.dat", "DECL E6POS XP5=", lambda s: re.sub(r"X (-?[\d.]+)",
                        lambda m: f"X {float(m.group(1)) + 2:.3f}", s, 1))
    files, _ = _edit(files, "SEAM_SEAM1.src", "TRIGGER", lambda s: re.sub(r"DELAY=-?\d+", "DELAY=-40", s))
    im = krl.image(krl.parse(files))
    lins = [k for k, s in enumerate(im.steps) if s.kind == "lin"]
    assert all(im.steps[k].speed_m_s == 0.15 for k in lins)
    assert all(im.steps[k].approx_m == pytest.approx(1.5e-3) for k in lins[:-1]) and im.steps[lins[-1]].approx_m == 0
    p5 = next(k for k, s in enumerate(im.steps) if s.label == "XP5")
    assert im.steps[p5].pose[0, 3] - ref.steps[p5].pose[0, 3] == pytest.approx(2e-3)
    assert np.allclose(im.steps[p5 + 1].pose, ref.steps[p5 + 1].pose)
    assert im.guns[0].delay_s == -0.04 and im.guns[0].step == ref.guns[0].step
    # a subprogram nobody calls is not executed; the main program is the one that calls
    copy = {f"SEAM_COPY.{x}": expert[f"SEAM_SEAM1.{x}"].replace("SEAM_SEAM1", "SEAM_COPY") for x in ("src", "dat")}
    im = krl.image(krl.parse({**expert, **copy}))
    assert_same_motion(im, ref)
    assert im.meta["main"] == "SEAMGEN" and im.meta["programs"] == ["SEAMGEN", "SEAM_COPY", "SEAM_SEAM1"]
    files, _ = _edit(expert, "SEAMGEN.src", "SEAM_SEAM1(", None)
    with pytest.raises(ProgramError, match="cannot tell the main program"):
        krl.image(krl.parse(files))
    # a pendant-style fold in the .dat
    dat = expert["SEAM_SEAM1.dat"].replace("DEFDAT SEAM_SEAM1\n", "DEFDAT SEAM_SEAM1\n;FOLD EXTERNAL DECLARATIONS\n"
                                           ";ENDFOLD (EXTERNAL DECLARATIONS)\n;FOLD points\n", 1)
    dat = dat.replace("\nENDDAT", "\n;ENDFOLD\nENDDAT")
    files = {**expert, "SEAM_SEAM1.dat": dat}
    assert krl.format(krl.parse(files)) == files
    assert_same_motion(krl.image(krl.parse(files)), ref)


# -- (c) malformed programs -----------------------------------------------------------------
def _edit(files, fname, find, replace):
    """Replace the first line starting with `find` (None: delete it); returns (files, line)."""
    lines = files[fname].split("\n")
    i = next(i for i, ln in enumerate(lines) if ln.startswith(find))
    if replace is None:
        del lines[i]
    else:
        lines[i] = replace(lines[i]) if callable(replace) else replace
    return {**files, fname: "\n".join(lines)}, i + 1


BAD = [
    ("unknown statement", "SEAM_SEAM1.src", "LIN XP5 ", lambda s: "WAIT SEC 1", "unknown statement"),
    ("undeclared point", "SEAM_SEAM1.src", "LIN XP7 ", lambda s: s.replace("XP7", "XP700"), "not declared"),
    ("bad number (comma)", "SEAM_SEAM1.dat", "DECL E6POS XP3=", lambda s: re.sub(r"X (\d+)\.", r"X \1,", s, 1),
     "bad number"),
    ("bad number (two points)", "SEAM_SEAM1.src", "$VEL.CP=", lambda s: s.replace("0.100", "0.1.00"), "number"),
    ("bad number (S not whole)", "SEAM_SEAM1.dat", "DECL E6POS XP9=", lambda s: s.replace(",S 2,", ",S 2.5,"),
     "whole number"),
    ("bad delay", "SEAM_SEAM1.src", "TRIGGER", lambda s: re.sub(r"DELAY=-?\d+", "DELAY=7.5", s), "milliseconds"),
    ("name longer than 24", "SEAM_SEAM1.src", "LIN XP2 ", lambda s: s.replace("XP2", "X" + "P" * 24), "24"),
    ("DEF does not match the file", "SEAM_SEAM1.src", "DEF ", "DEF SEAM_OTHER( )", "file name"),
    ("call of a missing program", "SEAMGEN.src", "SEAM_SEAM1(", "SEAM_NONE( )", "no SEAM_NONE.src"),
    ("unknown variable", "SEAM_SEAM1.src", "$ORI_TYPE", "$ACC.CP=2.0", "unknown statement"),
    ("unknown field", "SEAM_SEAM1.dat", "DECL E6POS XP4=", lambda s: s.replace(",S 2,", ",Q 2,"), "no field"),
    ("LIN with C_PTP", "SEAM_SEAM1.src", "LIN XP6 ", lambda s: s.replace("C_DIS", "C_PTP"), "C_DIS, not C_PTP"),
    ("ENDFOLD without FOLD", "SEAM_SEAM1.src", "LIN XP5 ", ";ENDFOLD", "ENDFOLD"),
    ("point declared twice", "SEAM_SEAM1.dat", "DECL E6POS XP8=", lambda s: s.replace("XP8", "XP7"), "twice"),
]


@pytest.mark.parametrize("what,fname,find,replace,msg", BAD, ids=[b[0] for b in BAD])
def test_malformed_programs_name_file_and_line(door_files, what, fname, find, replace, msg):
    files, line = _edit(door_files[0], fname, find, replace)
    with pytest.raises(ProgramError) as e:
        krl.image(krl.parse(files))
    assert e.value.where == f"{fname}:{line}" and msg in e.value.message, str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("fname,end", [("SEAM_SEAM1.src", "END"), ("SEAMGEN.dat", "ENDDAT")])
def test_missing_end_names_the_last_line(door_files, fname, end):
    files, _ = _edit(door_files[0], fname, end, None)
    n_lines = files[fname].count("\n")
    with pytest.raises(ProgramError) as e:
        krl.parse(files)
    assert e.value.where == f"{fname}:{n_lines}" and f"missing {end}" in e.value.message


def test_inline_form_errors(door_files):
    _, inline = door_files
    # a fold left open: named at its ;FOLD line
    lines = inline["SEAM_SEAM1.src"].split("\n")
    i = next(i for i, ln in enumerate(lines) if ln.startswith(";FOLD LIN P4 "))
    k = next(k for k in range(i, len(lines)) if lines[k] == ";ENDFOLD")
    files = {**inline, "SEAM_SEAM1.src": "\n".join(lines[:k] + lines[k + 1:])}
    with pytest.raises(ProgramError) as e:
        krl.parse(files)
    assert e.value.where == f"SEAM_SEAM1.src:{i + 1}" and "ENDFOLD" in e.value.message
    # the title says another speed than the body
    files, line = _edit(inline, "SEAM_SEAM1.src", ";FOLD LIN P4 ", lambda s: s.replace("Vel=0.100", "Vel=0.200", 1))
    with pytest.raises(ProgramError) as e:
        krl.image(krl.parse(files))
    assert e.value.where == f"SEAM_SEAM1.src:{line}" and "edit both" in e.value.message
    # a data set that is not declared
    files, line = _edit(inline, "SEAM_SEAM1.src", "LDAT_ACT=LCPDAT3", "LDAT_ACT=LCPDAT99")
    with pytest.raises(ProgramError) as e:
        krl.parse(files)
    assert e.value.where == f"SEAM_SEAM1.src:{line}" and "no DECL LDAT LCPDAT99" in e.value.message


def test_missing_assumed_frame(door_files):
    files = dict(door_files[0])
    for f in ("SEAMGEN.src", "SEAM_SEAM1.src"):
        files, _ = _edit(files, f, ";  assumed $ROBROOT", None)
    with pytest.raises(ProgramError) as e:
        krl.image(krl.parse(files))
    assert e.value.where == "SEAMGEN.src:3" and "$ROBROOT" in e.value.message


# -- (d) S/T re-derived by inverse kinematics ---------------------------------------------
@pytest.mark.parametrize("cell", ["door_inner", "wheel_arch", "roof_ditch"])
def test_status_turn_selects_the_checked_solution(checked_run, cell, tmp_path):
    """For every E6POS point: the pose read back (BASE frame -> world with image.base, the
    TCP image.tool), all IK solutions; the solutions labelled with the written (S, T) must
    hold the checked joint solution (nearest within 0.5 deg per joint), and the nearest of
    all solutions carries that label."""
    from seamgen.runfolder import load_workcell as load_run_cell
    from seamgen.program.config import Configurations
    from seamgen.program.motionlist import build_motion_list
    from seamgen.robots.kinematics import Chain

    run = checked_run(cell)
    im = krl.image(krl.parse(_export(run, tmp_path / "krl")))
    ml, _, _ = build_motion_list(run)
    wc = load_run_cell(run)
    rob = wc.chain.robot
    flange = np.eye(4)
    flange[:3, 3] = rob.tip[:3, 3]  # KUKA's $FLANGE: the URDF tip moved to the flange origin
    chain = Chain(rob, im.robroot, np.linalg.inv(rob.tip) @ flange @ im.tool)
    cfg = Configurations(chain)
    moves = [None, *[m for sp in ml.seams for m in sp.moves], *ml.final, None]
    assert len(moves) == len(im.steps)
    n = multi = 0
    for s, m in zip(im.steps, moves):
        if s.pose is None:
            continue
        sols = chain.ik_all(im.base @ s.pose)
        labels = [cfg.kuka(q) for q in sols]
        err = [float(np.degrees(np.abs(q - m.q)).max()) for q in sols]
        same = [e for e, lab in zip(err, labels) if lab == s.config]
        assert same and min(same) <= 0.5, (s.where, s.config, min(err))
        assert labels[int(np.argmin(err))] == s.config, s.where
        multi += len(set(labels)) > 1
        n += 1
    assert n == sum(isinstance(m, Lin) or m.cartesian for sp in ml.seams for m in sp.moves)  # every PRE and LIN
    assert multi > 0  # the label has something to choose from
    print(f"{cell}: {n} E6POS points, {multi} with more than one S/T class among the IK solutions")
