"""`seamgen verify`: an exported program, read back and run as a controller would, keeps to
the checked path (tracking, nozzle axis, coverage, sealing speed) and is free of
collisions; an expert's edit that changes the bead is caught and named by FILE:LINE of the
motion statement, a harmless one is approved."""

from __future__ import annotations

import dataclasses
import importlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import export_to, run_cli

from seamgen.program import FORMATS, MODULES
from seamgen.program.fmt import matrix_from_abc
from seamgen.program.image import FlowSwitch, GunSwitch, ProgramImage, Step
from seamgen.program.motionlist import Ptp, build_motion_list

LIN_LINE = re.compile(r"^LIN (X\w+)\b.*;\s*(\w+)", re.M)
TRIGGER = re.compile(r"^TRIGGER WHEN DISTANCE=\d DELAY=-?\d+ DO \$OUT\[\d+\]=(TRUE|FALSE).*$", re.M)


# -- helpers ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def door_run(checked_run):
    return checked_run("door_inner")


@pytest.fixture(scope="module")
def door_krl(door_run, tmp_path_factory):
    """The KRL export of the checked door_inner run (read-only: copy before editing)."""
    out = tmp_path_factory.mktemp("door-krl") / "krl"
    return export_to(door_run, "krl", out)


def copy_program(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    (dst / "verify.json").unlink(missing_ok=True)
    return dst


def seal_lins(src: Path) -> list[tuple[int, str]]:
    """(1-based line, point name) of the seal LINs of a .src, in order."""
    out = []
    for n, line in enumerate(src.read_text().splitlines(), 1):
        m = LIN_LINE.match(line)
        if m and m.group(2) == "seal":
            out.append((n, m.group(1)))
    return out


def move_point(dat: Path, name: str, offset_mm) -> None:
    """Shift DECL E6POS <name> by offset_mm (callable R -> mm vector in the base frame, or
    a vector) and write the .dat back, every other character unchanged."""
    text = dat.read_text()
    pat = re.compile(rf"^(DECL E6POS {name}=\{{X )(\S+),Y (\S+),Z (\S+),A (\S+),B (\S+),C (\S+?)(,S .*)$", re.M)
    m = pat.search(text)
    assert m, name
    x, y, z, a, b, c = (float(v) for v in m.groups()[1:7])
    R = matrix_from_abc(*np.radians([a, b, c]))
    p = np.array([x, y, z]) + (offset_mm(R) if callable(offset_mm) else np.asarray(offset_mm, float))
    new = f"{m.group(1)}{p[0]:.3f},Y {p[1]:.3f},Z {p[2]:.3f},A {m.group(5)},B {m.group(6)},C {m.group(7)}{m.group(8)}"
    dat.write_text(text[:m.start()] + new + text[m.end():])


def dat_position(dat: Path, name: str) -> np.ndarray:
    m = re.search(rf"^DECL E6POS {name}=\{{X (\S+),Y (\S+),Z (\S+),", dat.read_text(), re.M)
    return np.array([float(v) for v in m.groups()])


def violation_lines(err: str) -> list[str]:
    return [ln.strip() for ln in err.splitlines() if re.match(r"^\s+\S+\.\w+:\d+: ", ln)]


def verify(program, capsys, *extra):
    code, out, err = run_cli(["verify", program, *extra], capsys)
    return code, out, err


def image_from_motion_list(ml) -> ProgramImage:
    """The ProgramImage a parser should make of the KRL export of `ml` (one line per step
    in a fictitious PROG.src): PTP home, per seam its PTPs and LINs, PTP home."""
    vs = ml.vel_ptp_pct / 100.0
    steps, guns, flows = [], [], []

    def add(**kw):
        steps.append(Step(file="PROG.src", line=len(steps) + 1, **kw))

    add(kind="ptp", q=ml.home.copy(), vel_scale=vs, label="XHOME")
    for sp in ml.seams:
        first = len(steps)
        for n, m in enumerate(sp.moves):
            if isinstance(m, Ptp):
                if m.cartesian:
                    add(kind="ptp", pose=m.pose, config=ml.status_turn(m.q), vel_scale=vs, label=f"XPRE{n}")
                else:
                    add(kind="ptp", q=m.q, vel_scale=vs, label=f"XVIA{n}")
            else:
                add(kind="lin", pose=m.pose, speed_m_s=m.speed_m_s, approx_m=m.approx_m, label=f"XP{n}")
        for g in sp.guns:
            guns.append(GunSwitch("PROG.src", 0, g.on, first + g.move, g.delay_ms / 1000.0))
        if sp.flow is not None and ml.dosing is not None:  # the dosing signal around the pass
            d = ml.dosing
            flows.append(FlowSwitch("PROG.src", 0, True, first + sp.flow[0], d.signal, d.output, d.mode, d.factor,
                                    d.offset, d.lead_s, d.minimum, d.maximum))
            flows.append(FlowSwitch("PROG.src", 0, False, first + sp.flow[1] + 1, d.signal))
    for n, m in enumerate(ml.final):
        add(kind="ptp", q=m.q, vel_scale=vs, label=f"XVH{n}")
    add(kind="ptp", q=ml.home.copy(), vel_scale=vs, label="XHOME")
    return ProgramImage("krl", ml.tool.T.copy(), ml.base.T.copy(), ml.robroot.T.copy(), "kuka", tuple(steps), tuple(guns),
                        tuple(flows))


def reader_or_skip(fmt: str):
    """The post-processor of fmt if it reads programs back, else skip with the reason."""
    try:
        module = importlib.import_module(f"seamgen.program.{MODULES[fmt]}")
    except Exception as e:  # noqa: BLE001 (any import failure means: not there yet)
        pytest.skip(f"seamgen.program.{MODULES[fmt]} does not import ({type(e).__name__}: {e})")
    missing = [f for f in ("parse", "image") if not callable(getattr(module, f, None))]
    if missing:
        pytest.skip(f"seamgen.program.{MODULES[fmt]} has no {' / '.join(missing)} yet")
    return module


# -- the interpretation on its own (no parser) --------------------------------------------
@pytest.fixture(scope="module")
def door_image(door_run):
    from seamgen.runfolder import load_trajectory

    ml, _, wc = build_motion_list(door_run)
    return image_from_motion_list(ml), wc, load_trajectory(door_run)


def test_motion_list_image_verifies(door_image):
    """The interpretation of the motion list itself: on the checked path within the export
    tolerance, every sample inside the limits, PTP profiles within the scaled velocity."""
    from seamgen.verify import verify_image

    image, wc, ref = door_image
    interp, m, gates, viol = verify_image(image, wc, ref)
    assert all(gates.values()), [v.message for v in viol[:5]]
    assert m["tracking_error_mm"]["max"] <= 0.3 and m["coverage"]["uncovered_samples"] == 0
    traj = interp.trajectory
    assert traj.leg_names[0] == "PROG.src:1" and len(traj.leg_names) == len(image.steps)
    assert np.all(np.diff(traj.t) > 0) and np.max(np.diff(traj.t)) <= wc.cell.motion.ipo_cycle_ms / 1000 + 1e-9
    # an exact LIN target (no C_DIS, or the last LIN before a PTP) is a sample, reached exactly
    # (program TCP = cell TCP here); a blended one is not: its motion (the blend included)
    # ends d after it on the next line, d = min(C_DIS, half of either segment)
    blended = 0
    for i, st in enumerate(image.steps):
        k = np.flatnonzero(traj.leg == i)
        if st.kind != "lin" or not len(k):
            continue
        p = (image.base @ st.pose)[:3, 3]
        nxt = image.steps[i + 1] if i + 1 < len(image.steps) else None
        if st.approx_m > 0 and nxt is not None and nxt.kind == "lin":
            blended += 1
            p_prev, p_next = (image.base @ image.steps[i - 1].pose)[:3, 3], (image.base @ nxt.pose)[:3, 3]
            d = min(st.approx_m, np.linalg.norm(p - p_prev) / 2, np.linalg.norm(p_next - p) / 2)
            e = p + d * (p_next - p) / np.linalg.norm(p_next - p)
            assert np.linalg.norm(traj.tcp[k[-1], :3, 3] - e) < 1e-6, st.label
        else:
            assert np.linalg.norm(traj.tcp[k[-1], :3, 3] - p) < 1e-5, st.label
    assert blended == sum(s.kind == "lin" for s in image.steps) - 1  # one pass: all but its last LIN
    # the gun opens and closes where the checked run switched it (delays: 0.1 ms at 100 mm/s)
    from seamgen.verify import beads

    (p_prog, _, _), = beads(traj)
    (p_ref, _, _), = beads(ref)
    assert np.linalg.norm(p_prog[0] - p_ref[0]) < 0.05e-3 and np.linalg.norm(p_prog[-1] - p_ref[-1]) < 0.05e-3
    # PTP samples at most the scaled limits, LIN at the programmed speed
    assert m["velocity_use"] <= 1 + 1e-6
    sd = m["speed_deviation_pct"]
    assert sd["max"] <= wc.cell.motion.speed_tolerance_pct


def test_cartesian_ptp_takes_the_written_configuration(door_image):
    """The PTP to the pre-point goes to the IK solution whose S/T is the written one: the
    exported one reproduces the checked joints; another existing label gives that solution."""
    from seamgen.program.config import Configurations
    from seamgen.verify import cartesian_solutions, interpret, program_chain

    image, wc, ref = door_image
    i = next(k for k, st in enumerate(image.steps) if st.kind == "ptp" and st.pose is not None)
    conf = Configurations(wc.chain)

    def end_joints(img):  # interpret up to that PTP only
        it = interpret(dataclasses.replace(img, steps=img.steps[:i + 1], guns=()), wc)
        return it.trajectory.q[np.flatnonzero(it.trajectory.leg == i)[-1]], it

    q, it = end_joints(image)
    assert not it.violations
    k_ref = int(np.argmin(np.abs(ref.t - ref.leg_t[list(ref.leg_kinds).index("lin")][0])))
    assert np.max(np.abs(q - ref.q[k_ref])) < 1e-4  # the checked run's joints at the pre-point
    sols = cartesian_solutions(program_chain(wc, image.tool), image.base @ image.steps[i].pose, q)
    others = sorted({conf.kuka(s) for s in sols} - {image.steps[i].config})
    assert others
    steps = list(image.steps)
    steps[i] = dataclasses.replace(steps[i], config=others[0])
    q2, it2 = end_joints(dataclasses.replace(image, steps=tuple(steps)))
    assert conf.kuka(q2) == others[0] and np.max(np.abs(q2 - q)) > 0.1
    assert not [v for v in it2.violations if v.kind == "configuration"]


def test_ptp_is_timed_as_check_times_it(door_image):
    """verify's PTP is check's (Ruckig, jerk-limited, phase-synchronised): the move from home
    to the first pre-point takes as long and follows the same samples."""
    from seamgen.verify import interpret

    image, wc, traj = door_image
    it = interpret(image, wc)
    k = next(i for i, st in enumerate(image.steps) if st.kind == "ptp" and it.step_end[i] > it.step_start[i])
    leg = traj.leg_names.index(next(n for n, r in zip(traj.leg_names, traj.leg_roles) if r == "ptp"))
    t0, t1 = traj.leg_t[leg]
    assert it.step_end[k] - it.step_start[k] == pytest.approx(t1 - t0, abs=1e-9)
    mine = it.trajectory.q[(it.trajectory.t > it.step_start[k]) & (it.trajectory.t <= it.step_end[k] + 1e-9)]
    checked = traj.q[(traj.t > t0 + 1e-9) & (traj.t <= t1 + 1e-9)]
    assert mine.shape == checked.shape and np.max(np.abs(mine - checked)) < 1e-6


# -- the CLI on exported programs ---------------------------------------------------------
@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_verifies(fmt, door_run, door_krl, tmp_path, capsys):
    """The door_inner export of every format that reads programs back verifies: on the
    checked path, all of the bead covered, no collision. KRL: the folder, the run from
    export.json; the others: a file of the folder (all files of its format are read)."""
    from seamgen.verify import SUFFIXES

    reader_or_skip(fmt)
    if fmt == "krl":
        prog = copy_program(door_krl, tmp_path / "krl")
        code, out, err = verify(prog, capsys)
        assert str(door_run) in out  # the run export.json names
    else:
        prog = tmp_path / fmt
        export_to(door_run, fmt, prog, capsys)
        first = sorted(p for p in prog.iterdir() if p.suffix in SUFFIXES[fmt])[0]
        code, out, err = verify(first, capsys, "--run", door_run)
    assert code == 0, f"{fmt}: {err}"
    assert f"verify {fmt}" in out and "tracking_error_mm" in out
    rep = json.loads((prog / "verify.json").read_text())
    m = rep["metrics"]
    assert rep["ok"] and all(rep["gates"].values()) and rep["violations"] == [] and rep["format"] == fmt
    assert m["tracking_error_mm"]["mean"] <= 0.3 and m["tracking_error_mm"]["max"] <= 0.5
    assert m["axis_error_deg"]["max"] <= 2.0
    assert m["collisions"] == 0 and m["min_clearance_mm"] >= 10.0
    assert m["coverage"]["uncovered_samples"] == 0 and m["coverage"]["checked_samples"] > 500
    assert sorted(rep["program"]) == sorted(p.name for p in prog.iterdir() if p.suffix in SUFFIXES[fmt])
    assert str(door_run) not in json.dumps(rep)  # RUN-independent: the run is named by its hash only


@pytest.mark.parametrize("cell", ["wheel_arch", "roof_ditch"])
def test_other_cells_krl_verify(cell, checked_run, tmp_path, capsys):
    run = checked_run(cell)
    out_dir = tmp_path / "krl"
    export_to(run, "krl", out_dir, capsys)
    code, out, err = verify(out_dir, capsys)
    assert code == 0, f"{cell}: {err}"
    m = json.loads((out_dir / "verify.json").read_text())["metrics"]
    assert m["tracking_error_mm"]["mean"] <= 0.3 and m["tracking_error_mm"]["max"] <= 0.5 and m["collisions"] == 0


# -- edits --------------------------------------------------------------------------------
def test_moved_seal_point_is_named(door_krl, tmp_path, capsys):
    """5 mm off the bead (along the nozzle axis, away from the sheet): exit 1 naming that
    point's LIN statement (the worst sample a little under 5 mm: the C_DIS blend cuts the
    tip of the spike); 0.05 mm: approved."""
    seals = seal_lins(door_krl / "SEAM_SEAM1.src")
    line, name = seals[len(seals) // 2]
    prog = copy_program(door_krl, tmp_path / "moved5")
    move_point(prog / "SEAM_SEAM1.dat", name, lambda R: -5.0 * R[:, 2])
    code, out, err = verify(prog, capsys)
    assert code == 1, out
    lines = violation_lines(err)
    assert lines and lines[0].startswith(f"SEAM_SEAM1.src:{line}: {name}: tracking error"), err
    assert all(ln.startswith(f"SEAM_SEAM1.src:{line}: {name}: ") for ln in lines), err
    assert re.search(r"\((4\.[5-9]\d*|5(\.0\d*)?) mm vs 0\.5 mm\)", lines[0]), lines[0]
    rep = json.loads((prog / "verify.json").read_text())
    v = rep["violations"][0]
    assert (v["file"], v["line"], v["label"], v["kind"]) == ("SEAM_SEAM1.src", line, name, "tracking")
    assert v["limit"] == 0.5 and 4.5 < v["value"] < 5.01 and v["message"] == lines[0]
    assert not rep["gates"]["tracking"] and rep["gates"]["collisions"]
    assert rep["gates"]["bead"]  # the blend's curve is run at the programmed speed, not read from its chords

    prog = copy_program(door_krl, tmp_path / "moved005")
    move_point(prog / "SEAM_SEAM1.dat", name, lambda R: -0.05 * R[:, 2])
    code, _, err = verify(prog, capsys)
    assert code == 0, err


def test_point_pushed_into_the_sheet_collides(door_krl, tmp_path, capsys):
    """8 mm towards the sheet (stand-off 5 mm): the nozzle touches the body, found by the
    collision check of `seamgen check` on the interpreted program, named at that LIN."""
    seals = seal_lins(door_krl / "SEAM_SEAM1.src")
    line, name = seals[len(seals) // 2]
    prog = copy_program(door_krl, tmp_path / "into")
    move_point(prog / "SEAM_SEAM1.dat", name, lambda R: 8.0 * R[:, 2])
    code, _, err = verify(prog, capsys)
    assert code == 1 and "collisions" in err.splitlines()[0]
    contact = [ln for ln in violation_lines(err) if "nozzle - body contact" in ln]
    assert contact and contact[0].startswith(f"SEAM_SEAM1.src:{line}: {name}: nozzle - body contact (-"), err
    rep = json.loads((prog / "verify.json").read_text())
    assert rep["metrics"]["collisions"] > 0 and rep["metrics"]["min_nozzle_clearance_mm"] < -2


def test_slow_lin_speed_fails_bead(door_krl, tmp_path, capsys):
    """$VEL.CP at 40 %: with speed-proportional dosing the bead itself stays right, but the
    TCP speed is below min_speed_pct (50 %): gate bead, named at a seal LIN."""
    prog = copy_program(door_krl, tmp_path / "slow")
    src = prog / "SEAM_SEAM1.src"
    text = src.read_text()
    assert set(re.findall(r"^\$VEL\.CP=(\S+)", text, re.M))
    src.write_text(re.sub(r"^\$VEL\.CP=(\S+)", lambda m: f"$VEL.CP={float(m.group(1)) * 0.4:.3f}", text, flags=re.M))
    code, _, err = verify(prog, capsys)
    assert code == 1
    failed = err.splitlines()[0]
    assert "bead" in failed and "tracking" not in failed  # (coverage: the gun's DELAY ms now lie 0.5 mm off)
    slow = [ln for ln in violation_lines(err) if "min_speed_pct" in ln]
    assert slow and re.search(r"^SEAM_SEAM1\.src:\d+: XP\d+: TCP speed 40\.0 mm/s is 40 % of the process speed "
                              r"100 mm/s, below min_speed_pct \(40(\.\d+)? % vs 50 %\)", slow[0]), slow
    m = json.loads((prog / "verify.json").read_text())["metrics"]
    assert abs(m["min_speed_pct"] - 40.0) < 0.1 and m["bead_deviation_pct"]["max"] < 5.0


@pytest.mark.parametrize("which", ["TRUE", "FALSE"])
def test_deleted_gun_trigger_fails(which, door_krl, tmp_path, capsys):
    """Without the gun-on trigger the bead is missing (coverage); without the gun-off
    trigger the gun stays open off the bead (tracking, and open during the PTP home)."""
    prog = copy_program(door_krl, tmp_path / f"trigger-{which}")
    src = prog / "SEAM_SEAM1.src"
    text = src.read_text()
    trig = [m for m in TRIGGER.finditer(text) if m.group(1) == which]
    assert len(trig) == 1
    src.write_text(text[:trig[0].start()] + text[trig[0].end() + 1:])
    code, _, err = verify(prog, capsys)
    assert code == 1
    failed = err.splitlines()[0]
    if which == "TRUE":
        assert "coverage" in failed and "checked bead not covered" in err
    else:
        assert "tracking" in failed and "gun open during a PTP" in err


def test_deleted_lin_block_fails_coverage(door_krl, tmp_path, capsys):
    """Delete the 3 consecutive seal LINs that bend the path most: the straight LIN across
    the gap leaves the bead; the violation names the LIN at one end of the gap."""
    src0 = door_krl / "SEAM_SEAM1.src"
    seals = seal_lins(src0)
    pos = {n: dat_position(door_krl / "SEAM_SEAM1.dat", n) for _, n in seals}
    best = None
    for i in range(1, len(seals) - 4):
        a, b = pos[seals[i - 1][1]], pos[seals[i + 3][1]]
        u = (b - a) / np.linalg.norm(b - a)
        dev = max(np.linalg.norm((pos[seals[i + j][1]] - a) - ((pos[seals[i + j][1]] - a) @ u) * u) for j in range(3))
        if best is None or dev > best[0]:
            best = (dev, i)
    dev, i = best
    assert dev > 1.0  # mm: the door seam bends enough somewhere
    prog = copy_program(door_krl, tmp_path / "gap")
    src = prog / "SEAM_SEAM1.src"
    gone = {seals[i + j][0] for j in range(3)}
    src.write_text("\n".join(ln for n, ln in enumerate(src.read_text().split("\n"), 1) if n not in gone))
    code, _, err = verify(prog, capsys)
    assert code == 1
    assert "coverage" in err.splitlines()[0]
    cov = [ln for ln in violation_lines(err) if "not covered" in ln]
    # line numbers after the deletion: the LIN before the gap keeps its line, the one after moved up by 3
    before, after = seals[i - 1], seals[i + 3]
    assert cov and any(cov[0].startswith(f"SEAM_SEAM1.src:{ln}: {nm}:") for ln, nm in
                       ((before[0], before[1]), (after[0] - 3, after[1]))), cov


def test_unreachable_point_is_named(door_krl, door_run, tmp_path, capsys):
    from seamgen.runfolder import load_workcell as load_run_cell

    wc = load_run_cell(door_run)
    B = wc.cell.body.matrix()
    seals = seal_lins(door_krl / "SEAM_SEAM1.src")
    line, name = seals[len(seals) // 3]
    p_world = B[:3, :3] @ dat_position(door_krl / "SEAM_SEAM1.dat", name) / 1000 + B[:3, 3]
    r = p_world - wc.chain.base[:3, 3]
    shift_world = r / np.linalg.norm(r) * (2.3 - np.linalg.norm(r))  # 2.3 m from the robot base: out of reach
    prog = copy_program(door_krl, tmp_path / "far")
    move_point(prog / "SEAM_SEAM1.dat", name, B[:3, :3].T @ shift_world * 1000)
    code, _, err = verify(prog, capsys)
    assert code == 1
    assert "reachable" in err.splitlines()[0]
    first = violation_lines(err)[0]
    assert first.startswith(f"SEAM_SEAM1.src:{line}: {name}: LIN target out of reach"), first


def test_program_tool_differs_from_cell(door_krl, tmp_path, capsys):
    """The program says its TCP is 2 mm longer than the cell's: a frames violation naming
    the line that states the tool, and the real nozzle (the cell's) misses the bead."""
    prog = copy_program(door_krl, tmp_path / "tool")
    for src in prog.glob("*.src"):
        src.write_text(re.sub(r"(assumed TOOL_DATA\[1\][^=]*= \{X )250\.000", r"\g<1>252.000", src.read_text()))
    line = next(n for n, ln in enumerate((prog / "SEAMGEN.src").read_text().splitlines(), 1) if "assumed TOOL_DATA" in ln)
    code, _, err = verify(prog, capsys)
    assert code == 1
    assert err.startswith("quality gates failed: frames, tracking")
    first = violation_lines(err)[0]
    assert first.startswith(f"SEAMGEN.src:{line}: TOOL: tool (TCP in the flange) differs from the cell's (2 mm vs 0.05 mm)"), first


def test_unknown_configuration_is_named(door_krl, tmp_path, capsys):
    """S/T that no joint solution of the pre-point has (T bit 5: A6 < 0 is out of range
    there): a configuration violation naming the PTP."""
    prog = copy_program(door_krl, tmp_path / "st")
    dat = prog / "SEAM_SEAM1.dat"
    text = dat.read_text()
    m = re.search(r"^DECL E6POS XPRE=\{.*,S (\d+),T (\d+),", text, re.M)
    s, t = int(m.group(1)), int(m.group(2)) ^ 32
    dat.write_text(text[:m.start(1)] + f"{s},T {t}" + text[m.end(2):])
    line = next(n for n, ln in enumerate((prog / "SEAM_SEAM1.src").read_text().splitlines(), 1)
                if ln.startswith("PTP XPRE"))
    code, _, err = verify(prog, capsys)
    assert code == 1 and err.startswith("quality gates failed: reachable")
    first = violation_lines(err)[0]
    assert first.startswith(f"SEAM_SEAM1.src:{line}: XPRE: no joint solution has the written configuration "
                            f"S {s}, T {t} (0 vs 1)"), first


# -- blending (C_DIS, zones, movel r) -----------------------------------------------------
def _pose(p, R=None) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    if R is not None:
        T[:3, :3] = R
    return T


def _rz(a: float) -> np.ndarray:
    from seamgen.geometry.rotations import axis_angle_matrix

    return axis_angle_matrix(np.array([0.0, 0.0, 1.0]), a)


def test_blend_curve_of_a_right_angle():
    """The blend of a 90 deg corner with distance d: it starts d before the corner and ends
    d after it, tangent to both lines there (position and tangent continuous with the
    segments), passes the corner at the model's analytic d sin(45 deg) / 2, is parameterised
    by arc length, and its length is the parabola's (and the sum of its samples' steps)."""
    from seamgen.verify import Blend, LinSegment

    d, v = 0.010, 0.1
    A, P, E = _pose([-0.1, 0, 0]), _pose([0, 0, 0], _rz(0.2)), _pose([0, 0.1, 0], _rz(0.5))
    a, b = LinSegment(A, P, v), LinSegment(P, E, v)
    bl = Blend(a, b, d)
    assert bl.d == d  # below half of either 100 mm segment: not clamped
    analytic = d * np.sin(np.pi / 4) / 2
    assert np.isclose(bl.corner_distance, analytic, rtol=1e-12)
    N = 20000
    s = np.linspace(0.0, bl.length, N + 1)
    pts = bl.point(s)
    assert np.isclose(np.min(np.linalg.norm(pts - P[:3, 3], axis=1)), analytic, rtol=1e-9)
    # ends on the two lines, d from the corner, with their directions as tangents
    assert np.allclose(pts[0], [-d, 0, 0], atol=1e-12) and np.allclose(pts[-1], [0, d, 0], atol=1e-12)
    assert np.allclose(bl.tangent(0.0), [1, 0, 0], atol=1e-9)
    assert np.allclose(bl.tangent(bl.length), [0, 1, 0], atol=1e-9)
    # inside: equal arc-length steps (continuous, constant speed), the tangent turning smoothly by 90 deg
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(steps, bl.length / N, rtol=1e-4)
    tang = bl.tangent(s)
    turn = np.arccos(np.clip(np.sum(tang[1:] * tang[:-1], axis=1), -1.0, 1.0))
    assert turn.max() < 10 * (np.pi / 2) / N and np.isclose(turn.sum(), np.pi / 2, rtol=1e-6)
    # length: the parabola's, d (1 + asinh(1) / sqrt(2)); the samples' steps add up to it
    assert np.isclose(bl.length, d * (1 + np.arcsinh(1.0) / np.sqrt(2)), rtol=1e-9)
    assert np.isclose(steps.sum(), bl.length, rtol=1e-8)
    assert np.isclose(bl.T, bl.length / v)
    # orientation: segment a's slerp at the start, b's at the end, its rate continuous there
    R = bl.rotation(s)
    assert np.allclose(R[0], a.rotation(bl.ua), atol=1e-12) and np.allclose(R[-1], b.rotation(bl.ub), atol=1e-12)
    yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    rate = np.diff(yaw) / np.diff(s)  # rad per m of path
    assert np.isclose(rate[0], 0.2 / 0.1, rtol=1e-3) and np.isclose(rate[-1], 0.3 / 0.1, rtol=1e-3)
    assert np.max(np.abs(np.diff(rate))) < 1e-2 * np.max(np.abs(rate))
    # clamped to half of the shorter neighbouring segment
    assert np.isclose(Blend(a, LinSegment(P, _pose([0, 0.012, 0]), v), d).d, 0.006)


def test_blend_is_sampled_at_the_programmed_speed(door_image):
    """Through the interpretation: a 90 deg corner between two 40 mm LINs above the door's
    pre-point, blended with 10 mm. The samples run on the parabola sqrt(-x) + sqrt(y) =
    sqrt(d) (corner coordinates), every <= 12 ms at the programmed speed; the blend costs
    its length / v; its samples belong to the corner's LIN, the next LIN starts where it ends."""
    from seamgen.verify import interpret, tcp_speed

    image, wc, _ = door_image
    ipre = next(k for k, st in enumerate(image.steps) if st.kind == "ptp" and st.pose is not None)
    pre = image.steps[ipre].pose
    ex, ey = pre[:3, 0], pre[:3, 1]  # tool x, y in the base frame: a plane across the nozzle
    d, v, L = 0.010, 0.1, 0.040
    corner = _pose(pre[:3, 3] + L * ex, pre[:3, :3])
    end = _pose(corner[:3, 3] + L * ey, pre[:3, :3])
    steps = (image.steps[0], image.steps[ipre],
             Step("C.src", 3, "lin", pose=corner, speed_m_s=v, approx_m=d, label="XC"),
             Step("C.src", 4, "lin", pose=end, speed_m_s=v, label="XE"))
    it = interpret(dataclasses.replace(image, steps=steps, guns=()), wc)
    assert not it.violations, [x.message for x in it.violations]
    traj = it.trajectory
    k2, k3 = np.flatnonzero(traj.leg == 2), np.flatnonzero(traj.leg == 3)
    c_world = (image.base @ corner)[:3, 3]
    R_base = image.base[:3, :3]
    rel = (traj.tcp[:, :3, 3] - c_world) @ (R_base @ np.column_stack([ex, ey]))  # (x along ex, y along ey)
    x, y = rel[:, 0], rel[:, 1]
    on_blend = np.r_[k2, k3][(x[np.r_[k2, k3]] > -d + 1e-9) & (y[np.r_[k2, k3]] < d - 1e-9)]
    assert len(on_blend) >= 3
    parabola = np.sqrt(np.maximum(-x[on_blend], 0)) + np.sqrt(np.maximum(y[on_blend], 0))
    assert np.allclose(parabola, np.sqrt(d), atol=1e-6)
    assert set(on_blend) <= set(k2)  # the corner's LIN owns its blend
    assert np.isclose(y[k2[-1]], d, atol=1e-7) and abs(x[k2[-1]]) < 1e-7  # ... which ends d after the corner
    assert np.all(y[k3] > d) and np.allclose(x[k3], 0, atol=1e-7)
    t = traj.t[np.r_[k2[0] - 1, k2, k3]]
    p = traj.tcp[np.r_[k2[0] - 1, k2, k3], :3, 3]
    assert np.max(np.diff(t)) <= wc.cell.motion.ipo_cycle_ms / 1000 + 1e-9
    chord_speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert np.allclose(chord_speed, v, rtol=2e-3)  # chords of the curve: at most 0.2 % short at 1.2 mm steps
    speed = tcp_speed(traj, it.arc_factor)[np.r_[k2, k3]]  # what the speed gate reads: along the curve
    assert np.allclose(speed, v, rtol=1e-5) and np.min(chord_speed) < v * (1 - 1e-4)
    blend_len = d * (1 + np.arcsinh(1.0) / np.sqrt(2))
    assert np.isclose(t[-1] - t[0], (2 * L - 2 * d + blend_len) / v, rtol=1e-9)


@pytest.mark.parametrize("cell", ["wheel_arch", "roof_ditch"])
def test_rapid_confdata_is_checked_at_the_blended_target(cell, checked_run, tmp_path, capsys):
    """ABB ConfL: the written confdata is that of the programmed point. A blended MoveL does
    not end there but d after it, where a joint near a quadrant boundary (A4, A6 ~ 0) can be
    in the next quadrant already: verify compares the confdata at the target (solved from
    the blend's nearest sample), and the RAPID exports of these cells pass."""
    from seamgen.runfolder import load_workcell as load_run_cell
    from seamgen.program.config import Configurations
    from seamgen.verify import verify_program

    reader_or_skip("rapid")
    run = checked_run(cell)
    out_dir = tmp_path / "rapid"
    export_to(run, "rapid", out_dir, capsys)
    code, _, err = verify(out_dir, capsys)
    assert code == 0, f"{cell}: {err}"
    res = verify_program(out_dir, write=False)
    conf, traj = Configurations(load_run_cell(run).chain), res.interpretation.trajectory
    ends = [(st.config, conf.abb(traj.q[np.flatnonzero(traj.leg == i)[-1]])) for i, st in enumerate(res.image.steps)
            if st.kind == "lin" and st.config is not None and st.approx_m > 0 and (traj.leg == i).any()]
    assert ends and any(tuple(w) != tuple(e) for w, e in ends)  # some blend ends in another quadrant


def _seal_corners(image, traj, min_deg=1.0):
    """(step index, clamped blend distance d, analytic corner distance d sin(theta/2)/2,
    nearest interpreted sample to the corner) of every blended gun-on LIN whose corner turns
    more than min_deg."""
    steps, out = image.steps, []
    for i in range(1, len(steps) - 1):
        pv, st, nx = steps[i - 1], steps[i], steps[i + 1]
        if st.kind != "lin" or nx.kind != "lin" or pv.pose is None or not st.approx_m > 0:
            continue
        a, p, c = ((image.base @ s.pose)[:3, 3] for s in (pv, st, nx))
        u, w = (p - a) / np.linalg.norm(p - a), (c - p) / np.linalg.norm(c - p)
        theta = float(np.arccos(np.clip(u @ w, -1.0, 1.0)))
        if theta < np.radians(min_deg) or not traj.gun[traj.leg == i].any():
            continue
        d = min(st.approx_m, np.linalg.norm(p - a) / 2, np.linalg.norm(c - p) / 2)
        near = float(np.min(np.linalg.norm(traj.tcp[:, :3, 3] - p, axis=1)))
        out.append((i, d, d * np.sin(theta / 2) / 2, near))
    return out


def test_door_krl_export_verifies_with_blending(door_krl, tmp_path, capsys):
    """(a) The door_inner KRL export, read back with its C_DIS blends (0.68 mm): verify still
    passes, within the export tolerance (0.3 mm) of the checked path, and the blends are
    really run: no sample lies on a blended seal corner, each passes it at the analytic
    distance of its blend or farther (a sample falls on the curve, not always at its middle)."""
    from seamgen.verify import verify_program

    prog = copy_program(door_krl, tmp_path / "krl")
    code, _, err = verify(prog, capsys)
    assert code == 0, err
    rep = json.loads((prog / "verify.json").read_text())
    tr = rep["metrics"]["tracking_error_mm"]
    print(f"door_inner KRL with blending: tracking mean {tr['mean']} max {tr['max']} mm")
    assert tr["mean"] <= 0.3 and tr["max"] <= 0.3 and rep["metrics"]["coverage"]["uncovered_samples"] == 0
    assert rep["interpretation"]["blending"].startswith("LIN-LIN blends simulated")
    res = verify_program(prog, write=False)
    corners = _seal_corners(res.image, res.interpretation.trajectory)
    assert len(corners) > 10
    assert all(near >= cut * (1 - 1e-6) - 1e-8 and near > 1e-6 for _, _, cut, near in corners), corners
    assert max(cut for _, _, cut, _ in corners) > 0.01e-3  # mm-scale blends, really cutting


def test_cdis_20mm_on_the_door_export(door_krl, tmp_path, capsys):
    """(b) $APO.CDIS raised to 20 mm in SEAM_SEAM1.src: every blend is clamped to half of its
    shorter segment (the seal points lie 3-150 mm apart, dense where the path bends), so the
    corners are cut by at most ~0.2 mm and the bead stays on the checked path: verify passes,
    with the cut it simulates (nearest sample to the sharpest seal corner >= the clamped
    blend's analytic distance, > 0.1 mm) and a tracking figure that differs from the export's."""
    from seamgen.verify import verify_program

    prog = copy_program(door_krl, tmp_path / "cdis20")
    src = prog / "SEAM_SEAM1.src"
    text, n = re.subn(r"^\$APO\.CDIS=\S+", "$APO.CDIS=20", src.read_text(), flags=re.M)
    assert n == 1
    src.write_text(text)
    code, _, err = verify(prog, capsys)
    rep = json.loads((prog / "verify.json").read_text())
    assert code == 0, err
    tr = rep["metrics"]["tracking_error_mm"]
    print(f"door_inner KRL, $APO.CDIS=20: tracking mean {tr['mean']} max {tr['max']} mm")
    assert tr["max"] <= 0.5 and tr["mean"] <= 0.3
    res = verify_program(prog, write=False)
    assert {st.approx_m for st in res.image.steps if st.kind == "lin"} == {0.0, 0.020}
    corners = _seal_corners(res.image, res.interpretation.trajectory)
    i, d, cut, near = max(corners, key=lambda c: c[2])
    assert d < 0.010 and cut > 0.1e-3 and near >= cut * (1 - 1e-6) - 1e-8, (res.image.steps[i].where, d, cut, near)
    base = json.loads(json.dumps(verify_program(door_krl, write=False).metrics["tracking_error_mm"]))
    assert tr["mean"] > base["mean"] + 0.005  # the 20 mm blends cut more than the exported 0.68 mm


def test_blend_that_cuts_a_real_corner_fails(door_image):
    """(b) A large blend fails where the checked path has a real corner. The checked path
    here is the exact run of the door program (no C_DIS) with one seal point, the one with
    the longest neighbouring segments, lifted 6 mm: a kink of about 10 deg between two
    60 mm segments. That program itself verifies against it; with C_DIS 20 mm the blend
    cuts the kink by d sin(5 deg) / 2 = 0.87 mm: tracking and coverage fail, named at that
    point's LIN."""
    from seamgen.verify import interpret, verify_image

    image, wc, _ = door_image
    on = next(g.step for g in image.guns if g.on)
    off = next(g.step for g in image.guns if not g.on)
    pos = [(image.base @ st.pose)[:3, 3] if st.pose is not None else None for st in image.steps]
    seal = [k for k in range(on, off - 1) if image.steps[k + 1].kind == "lin" and image.steps[k - 1].pose is not None]
    k = max(seal, key=lambda k: min(np.linalg.norm(pos[k] - pos[k - 1]), np.linalg.norm(pos[k + 1] - pos[k])))
    assert min(np.linalg.norm(pos[k] - pos[k - 1]), np.linalg.norm(pos[k + 1] - pos[k])) > 0.040  # d = 20 mm unclamped
    steps = [dataclasses.replace(st, approx_m=0.0) for st in image.steps]
    lifted = steps[k].pose.copy()
    lifted[:3, 3] -= 0.006 * lifted[:3, 2]  # 6 mm back along the nozzle axis, away from the sheet
    steps[k] = dataclasses.replace(steps[k], pose=lifted)
    exact = dataclasses.replace(image, steps=tuple(steps))
    kinked_ref = interpret(exact, wc).trajectory
    _, m0, g0, v0 = verify_image(exact, wc, kinked_ref)
    assert g0["tracking"] and g0["coverage"] and m0["tracking_error_mm"]["max"] < 1e-3, [x.message for x in v0[:3]]
    blended = dataclasses.replace(image, steps=tuple(dataclasses.replace(st, approx_m=0.020) if st.kind == "lin" else st
                                                     for st in steps))
    _, _, gates, viol = verify_image(blended, wc, kinked_ref)
    assert not gates["tracking"] and not gates["coverage"]
    tracking = [x for x in viol if x.kind == "tracking"]
    coverage = [x for x in viol if x.kind == "coverage"]
    print(tracking[0].message)
    print(coverage[0].message)
    st = image.steps[k]
    assert (tracking[0].file, tracking[0].line, tracking[0].label) == (st.file, st.line, st.label)
    assert (coverage[0].file, coverage[0].line) == (st.file, st.line)
    assert 0.7 < tracking[0].value < 1.0 and tracking[0].limit == 0.5


# -- bad input ----------------------------------------------------------------------------
def test_run_without_trajectory_is_exit_2(door_krl, door_run, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(door_run / "cell.yaml", run / "cell.yaml")
    code, out, err = verify(door_krl, capsys, "--run", run)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "trajectory.npz" in err and "Traceback" not in err


def test_bad_program_paths_are_exit_2(door_krl, tmp_path, capsys):
    code, _, err = verify(tmp_path / "nothing", capsys)
    assert code == 2 and "program not found" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "notes.txt").write_text("hello\n")
    code, _, err = verify(tmp_path / "notes.txt", capsys)
    assert code == 2 and "unknown program file type" in err
    prog = copy_program(door_krl, tmp_path / "broken")
    src = prog / "SEAM_SEAM1.src"
    lines = src.read_text().split("\n")
    n = next(k for k, ln in enumerate(lines) if ln.startswith("LIN "))
    lines[n] = "LIN XNOSUCHPOINT C_DIS"
    src.write_text("\n".join(lines))
    code, _, err = verify(prog, capsys)
    assert code == 2 and f"SEAM_SEAM1.src:{n + 1}" in err and len(err.strip().splitlines()) == 1


# -- the bead from the written flow signal, the slow-down (issue "bead-true dosing") ------
ANOUT_ON = re.compile(r"^ANOUT ON SEAL_FLOW = (\S+) \* \$VEL_ACT.*$", re.M)


def anout_on_line(src: Path) -> int:
    return next(n for n, ln in enumerate(src.read_text().splitlines(), 1) if ANOUT_ON.match(ln))


def flows_of(prog: Path):
    from seamgen.verify.read import load_program

    image = load_program(prog)[3]
    assert image.flows, f"{prog}: the parser found no flow switch"
    return image


def test_halved_flow_factor_is_named_at_the_anout_line(door_krl, tmp_path, capsys):
    """ANOUT ON ... = 2.0 * $VEL_ACT (the cell's is 4.0): the bead is 50 % of nominal, exit 1
    naming the ANOUT ON line."""
    prog = copy_program(door_krl, tmp_path / "half-factor")
    src = prog / "SEAM_SEAM1.src"
    flows_of(prog)
    text = src.read_text()
    m = ANOUT_ON.search(text)
    assert m and float(m.group(1)) == 4.0
    line = anout_on_line(src)
    src.write_text(text[:m.start(1)] + "2.0000" + text[m.end(1):])
    code, _, err = verify(prog, capsys)
    assert code == 1 and err.startswith("quality gates failed: bead"), err
    first = violation_lines(err)[0]
    assert first.startswith(f"SEAM_SEAM1.src:{line}: SEAL_FLOW: bead 50.0 % of nominal: the flow signal written is "
                            "50.0 % of the cell's dosing (50"), first
    rep = json.loads((prog / "verify.json").read_text())
    assert 49.0 < rep["metrics"]["bead_deviation_pct"]["max"] <= 100.0 and rep["metrics"]["flow"]["switches"] == 2


def test_deleted_anout_on_is_no_flow(door_krl, tmp_path, capsys):
    """Without ANOUT ON the gun opens with no flow signal: exit 1 naming the first gun-on LIN."""
    from seamgen.verify import verify_program

    prog = copy_program(door_krl, tmp_path / "no-anout")
    src = prog / "SEAM_SEAM1.src"
    flows_of(prog)
    line = anout_on_line(src)
    src.write_text("\n".join(ln for n, ln in enumerate(src.read_text().split("\n"), 1) if n != line))
    res = verify_program(prog, write=False)
    traj = res.interpretation.trajectory
    first_on = res.image.steps[int(traj.leg[np.flatnonzero(traj.gun)[0]])]
    code, _, err = verify(prog, capsys)
    assert code == 1 and err.startswith("quality gates failed: bead"), err
    first = violation_lines(err)[0]
    assert first.startswith(f"{first_on.file}:{first_on.line}: {first_on.label}: no flow signal SEAL_FLOW while the "
                            "gun is open (100 % vs 5 %)"), first


def test_deleted_triggspeed_is_no_flow(door_run, tmp_path, capsys):
    """A RAPID program without its TriggSpeed on: no flow while the gun is open, exit 1 naming
    the first gun-on motion; the program as exported passes."""
    prog = export_to(door_run, "rapid", tmp_path / "rapid")
    assert flows_of(prog).flows[0].on
    code, _, err = verify(prog, capsys)
    assert code == 0, err
    mod = next(prog.glob("*.mod"))
    lines = mod.read_text().split("\n")
    on = [n for n, ln in enumerate(lines) if ln.strip().startswith("TriggSpeed") and "\\Start" in ln]
    assert len(on) == 1
    # the TriggSpeed gone, and its TriggL a plain MoveL: TriggL p,v,trigg,z,tool -> MoveL p,v,z,tool
    head, args = lines[on[0] + 1].split("TriggL ", 1)
    a = args.split(",")
    assert a[2].endswith("_FLOW_ON")
    lines[on[0] + 1] = head + "MoveL " + ",".join(a[:2] + a[3:])
    mod.write_text("\n".join(ln for n, ln in enumerate(lines) if n != on[0]))
    (prog / "verify.json").unlink(missing_ok=True)
    code, _, err = verify(prog, capsys)
    assert code == 1 and err.startswith("quality gates failed: bead"), err
    assert "no flow signal SEAL_FLOW while the gun is open" in violation_lines(err)[0], err


def test_unchanged_export_keeps_its_figures(door_krl):
    """The export the axes can run at its speed: not re-timed, the bead within 1 % of nominal,
    the sealing speed the programmed one (the figures of the plain interpretation)."""
    from seamgen.verify import verify_program

    res = verify_program(door_krl, write=False)
    assert res.ok, [v.message for v in res.violations[:3]]
    assert res.interpretation.runs and not any(r.retimed for r in res.interpretation.runs)
    assert all(r.margin >= 1.0 for r in res.interpretation.runs)
    m = res.metrics
    assert m["speed_deviation_pct"]["max"] < 0.01 and m["min_speed_pct"] > 99.9
    assert m["bead_deviation_pct"]["max"] < 1.0, m["bead_deviation_pct"]
    assert res.gates["bead"] and "speed" not in res.gates


def _slow_cell(tmp_path: Path) -> Path:
    """door_inner with the joint velocity limits at 0.1 x the robot's (acceleration and jerk as
    at the default 0.8): the seam's feasible constant speed is ~72 mm/s, process 100 mm/s."""
    from conftest import ROOT

    cell = tmp_path / "slowcell"
    cell.mkdir()
    for f in ("body.stl", "seam.csv"):
        shutil.copy(ROOT / "cells" / "door_inner" / f, cell / f)
    text = (ROOT / "cells" / "door_inner" / "cell.yaml").read_text()
    motion = ("motion: {limit_scale: 0.1, acceleration_deg_s2: [3120, 3120, 3120, 6600, 6600, 12300], "
              "jerk_deg_s3: [31200, 31200, 31200, 66000, 66000, 123000]}\n")
    (cell / "cell.yaml").write_text(text.replace("home_deg:", motion + "home_deg:"))
    return cell / "cell.yaml"


def test_speed_the_axes_cannot_hold_is_slowed_as_in_check(tmp_path, capsys):
    """A cell whose axes cannot hold the process speed on the seam: check slows down (TOPP-RA)
    and the program states the checked speeds; an edit that sets every $VEL.CP back to the
    process speed (0.1 m/s) asks for more than the axes can do. verify re-times that pass
    with the same limits:
    as slow as check, the joint velocities inside the limits, the speed at equal arc length
    along the bead as check's (median within 0.5 %; the worst sample within 10 %: the
    program's LINs turn the wrist a little faster than the checked path where it bends), the
    bead within tolerance."""
    from seamgen.runfolder import load_trajectory, load_workcell as load_run_cell
    from seamgen.verify import verify_program
    from seamgen.verify.bead import speed_agreement

    run = tmp_path / "run"
    code, _, err = run_cli(["plan", "--cell", _slow_cell(tmp_path), "--planner", "search", "--out", run], capsys)
    assert code == 0, err
    code, _, err = run_cli(["check", run], capsys)
    assert code == 0, err
    prog = export_to(run, "krl", tmp_path / "krl", capsys)
    stated = verify_program(prog, write=False)
    checked_cycle = json.loads((run / "metrics.json").read_text())["cycle_time_s"]
    assert abs(stated.metrics["cycle_time_s"] / checked_cycle - 1) < 0.03  # the checked speeds, ~72 mm/s
    for src in prog.glob("*.src"):
        src.write_text(re.sub(r"\$VEL\.CP=0\.\d+", "$VEL.CP=0.100", src.read_text()))
    res = verify_program(prog, write=False)
    (r,) = [x for x in res.interpretation.runs if x.length_m > 0.5]
    assert r.retimed and 0.6 < r.margin < 0.8
    assert res.ok, [v.message for v in res.violations[:3]]
    agree = speed_agreement(load_run_cell(run), load_trajectory(run), res.interpretation)
    print("check vs verify speed agreement:", agree)
    assert agree["median_pct"] <= 0.5 and agree["max_pct"] <= 10.0
    assert 65.0 < agree["v_min_mm_s"] < 75.0  # as slow as check's feasible 72 mm/s
    assert res.metrics["velocity_use"] <= 1 + 1e-6 and res.metrics["bead_deviation_pct"]["max"] <= 5.0
