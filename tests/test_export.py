"""`seamgen export`: KRL and CSV programs of a checked door_inner run. The kept LIN points
lie on the checked path, the controller's interpolation between them (position linear,
orientation slerp) stays within 0.3 mm / 0.5 deg of every dense sample, far fewer points
than a dense export, valid names, S/T consistent with the joint solution, one gun on/off
trigger per seam, '.' decimals, atomic output."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from scipy.spatial.transform import Rotation, Slerp

from seamgen.program.fmt import matrix_from_abc, num, sanitize_name, unique_names
from seamgen.program.motionlist import kuka_status_turn

TOL_MM, TOL_DEG = 0.3, 0.5
NAME = re.compile(r"^[A-Z_][A-Z0-9_]{0,23}$")
E6POS = re.compile(r"^DECL E6POS (\w+)=\{X (\S+),Y (\S+),Z (\S+),A (\S+),B (\S+),C (\S+),S (\d+),T (\d+),E1 ")


@pytest.fixture(scope="module")
def motion(door_motion):
    return door_motion


@pytest.fixture
def krl(door_run, capsys):
    code, out, err = run_cli(["export", door_run, "--format", "krl"], capsys)
    assert code == 0, err
    return door_run / "programs" / "krl", out


def parse_dat(path: Path) -> dict:
    pts = {}
    for line in path.read_text().splitlines():
        m = E6POS.match(line)
        if m:
            v = [float(x) for x in m.groups()[1:7]]
            T = np.eye(4)
            T[:3, :3] = matrix_from_abc(*np.radians(v[3:]))
            T[:3, 3] = np.array(v[:3]) / 1000.0
            pts[m.group(1)] = (T, int(m.group(8)), int(m.group(9)))
    return pts


def lin_order(src: Path) -> list[str]:
    return [m.group(1) for m in re.finditer(r"^(?:PTP|LIN) (X\w+)", src.read_text(), re.M)]


def test_names_and_structure(krl, motion):
    folder, out = krl
    ml, _, _ = motion
    stems = sorted({p.stem for p in folder.iterdir() if p.suffix in (".src", ".dat")})
    assert "SEAMGEN" in stems and len(stems) == 1 + len(ml.seams)
    for stem in stems:
        src, dat = (folder / f"{stem}.src").read_text(), (folder / f"{stem}.dat").read_text()
        assert NAME.match(stem) and len(stem) <= 24
        assert re.search(rf"^DEF {stem}\( \)$", src, re.M) and src.rstrip().endswith("END")
        assert re.search(rf"^DEFDAT {stem}$", dat, re.M) and dat.rstrip().endswith("ENDDAT")
        assert "BAS (#INITMOV,0 )" in src
        declared = set(re.findall(r"^DECL E6(?:POS|AXIS) (\w+)=", dat, re.M))
        for used in re.findall(r"^(?:PTP|LIN) (\w+)", src, re.M):  # every target is declared
            assert used in declared and len(used) <= 24
    main = (folder / "SEAMGEN.src").read_text()
    for stem in stems:
        if stem != "SEAMGEN":
            assert f"\n{stem}( )\n" in main


def test_kept_points_on_path_and_interpolation_within_tolerance(krl, motion, door_run):
    folder, _ = krl
    ml, traj, wc = motion
    body_T_world = np.linalg.inv(wc.cell.body.matrix())
    dense = body_T_world @ traj.tcp
    for sp in ml.seams:
        stem = "SEAM_" + sanitize_name(sp.seam)
        pts = parse_dat(folder / f"{stem}.dat")
        order = lin_order(folder / f"{stem}.src")
        assert order[0] == "XPRE"
        lins = sp.lins
        assert len(order) == len(sp.moves) and len(lins) == len(order) - 1
        # the pre-point is the first sample of the pass; the LIN points follow in order
        first = int(np.flatnonzero(np.isin(traj.leg, [i for i, s in enumerate(traj.leg_seams) if s == sp.seam]))[0])
        samples = [first] + [m.sample for m in lins]
        poses = [pts[n][0] for n in order]
        for k, T in zip(samples, poses):  # on the checked path (to the written digits)
            assert np.linalg.norm(T[:3, 3] - dense[k, :3, 3]) < 2e-6
            assert Rotation.from_matrix(T[:3, :3].T @ dense[k, :3, :3]).magnitude() < math.radians(2e-4)
        for (ka, Ta), (kb, Tb) in zip(zip(samples[:-1], poses[:-1]), zip(samples[1:], poses[1:])):
            d = Tb[:3, 3] - Ta[:3, 3]
            slerp = Slerp([0, 1], Rotation.from_matrix([Ta[:3, :3], Tb[:3, :3]]))
            P = list(dense[ka:kb + 1])
            for i in range(ka, kb):  # the mid-points between samples too
                mid = np.eye(4)
                mid[:3, 3] = (dense[i, :3, 3] + dense[i + 1, :3, 3]) / 2
                mid[:3, :3] = Slerp([0, 1], Rotation.from_matrix([dense[i, :3, :3], dense[i + 1, :3, :3]]))(0.5).as_matrix()
                P.append(mid)
            for Q in P:
                u = float(np.clip((Q[:3, 3] - Ta[:3, 3]) @ d / (d @ d), 0, 1)) if d @ d > 0 else 0.0
                assert np.linalg.norm(Q[:3, 3] - (Ta[:3, 3] + u * d)) <= TOL_MM * 1e-3
                e = (slerp(u).inv() * Rotation.from_matrix(Q[:3, :3])).magnitude()
                assert math.degrees(e) <= TOL_DEG


def test_points_per_metre_reported_and_far_below_dense(krl, motion):
    folder, out = krl
    st = json.loads((folder / "export.json").read_text())
    assert st["points_per_m"] > 0 and st["points_per_m"] * 5 < st["dense_points_per_m"]
    assert 0 < st["seal_points_per_m"] * 10 < st["seal_dense_points_per_m"]
    assert st["lin_points"] == sum(len(s.lins) for s in motion[0].seams)
    assert st["max_deviation_mm"] <= TOL_MM and st["max_deviation_deg"] <= TOL_DEG
    assert f"{st['points_per_m']:g} /m" in out and "dense" in out


def test_status_turn_consistent_with_joints(krl, motion):
    """S and T of every E6POS re-derived from the joint solution of that point (by the
    rules of docs/formats/krl.md and rapid.md, independently of kuka_status_turn), and the joints reach the pose."""
    folder, _ = krl
    ml, traj, wc = motion
    chain = wc.chain
    body_T_world = np.linalg.inv(wc.cell.body.matrix())
    phi = math.radians(math.degrees(math.atan2(-35, 670)))  # KR 16-2
    assert abs(ml.configs.phi_a3 - phi) < math.radians(0.01)
    n = 0
    for sp in ml.seams:
        stem = "SEAM_" + sanitize_name(sp.seam)
        pts = parse_dat(folder / f"{stem}.dat")
        for name, (T, s, t) in pts.items():
            k = int(np.argmin(np.linalg.norm(traj.tcp[:, :3, 3] - (wc.cell.body.matrix() @ T)[:3, 3], axis=1)))
            q = traj.q[k]
            assert np.linalg.norm((body_T_world @ chain.fk(q))[:3, 3] - T[:3, 3]) < 1e-5
            t_ref = sum(1 << i for i in range(6) if q[i] < 0)
            L1 = chain.link_poses(q)[1]
            wrist = chain.joint_axes(q)[1][4]
            x = (np.linalg.inv(L1) @ np.append(wrist, 1))[0]
            a5 = math.degrees(q[4])
            s_ref = (x < 0) * 1 + (q[2] >= phi) * 2 + (-180 <= a5 < 0 or a5 >= 180) * 4
            assert (s, t) == (s_ref, t_ref), name
            n += 1
    assert n == sum(len(s.moves) for s in ml.seams)


def test_kuka_status_turn_examples():
    # home {A1 0,A2 -90,A3 90,A4 0,A5 45,A6 0}: wrist in front, A3 >= phi, A5 > 0; only A2 < 0
    assert kuka_status_turn(np.radians([0, -90, 90, 0, 45, 0]), 0.5, math.radians(-2.99)) == (2, 2)
    assert kuka_status_turn(np.radians([-10, -90, -20, -5, -30, -1]), -0.1, math.radians(-2.99)) == (5, 63)
    assert kuka_status_turn(np.radians([0, 0, 0, 0, 0, 0]), 0.5, math.radians(-2.99)) == (2, 0)


def test_gun_triggers_once_per_seam(krl, motion):
    folder, _ = krl
    ml, traj, _ = motion
    for sp in ml.seams:
        src = (folder / f"SEAM_{sanitize_name(sp.seam)}.src").read_text()
        on = re.findall(r"^TRIGGER WHEN DISTANCE=0 DELAY=-?\d+ DO \$OUT\[\d+\]=TRUE", src, re.M)
        off = re.findall(r"^TRIGGER WHEN DISTANCE=0 DELAY=-?\d+ DO \$OUT\[\d+\]=FALSE", src, re.M)
        assert len(on) == 1 and len(off) == 1
        lines = src.splitlines()
        i_on = next(i for i, ln in enumerate(lines) if ln.startswith("TRIGGER") and "TRUE" in ln)
        i_off = next(i for i, ln in enumerate(lines) if ln.startswith("TRIGGER") and "FALSE" in ln)
        assert i_on < i_off and lines[i_on + 1].startswith("LIN ") and lines[i_off + 1].startswith("LIN ")
    assert len(traj.gun_on_t) == len(ml.seams)
    main = (folder / "SEAMGEN.src").read_text()
    assert "TRIGGER" not in main


def test_numbers_use_dot_and_atomic_output(krl):
    folder, _ = krl
    for p in folder.iterdir():
        assert not p.name.startswith(".") and not p.name.endswith(".tmp")
        text = p.read_text()
        if p.suffix in (".src", ".dat"):
            assert not re.search(r"\d,\d", text)  # fields are "X 1.000,Y ...", never "1,000"
            for v in re.findall(r"[A-Z]\d? (-?[\d.]+)[,}]", text):
                float(v)
                assert v.count(".") <= 1
    leftovers = [p for p in folder.parent.iterdir() if p.name.startswith(".")]
    assert not leftovers


def test_vel_cp_in_m_per_s(krl, motion):
    folder, _ = krl
    src = next(p for p in folder.glob("SEAM_*.src")).read_text()
    v = [float(x) for x in re.findall(r"^\$VEL\.CP=([\d.]+)", src, re.M)]
    assert v and all(abs(x - 0.1) < 1e-3 for x in v)  # door_inner: 100 mm/s


def test_csv_export(door_run, motion, capsys, tmp_path):
    ml, traj, _ = motion
    out = tmp_path / "csv"
    code, _, err = run_cli(["export", door_run, "--format", "csv", "--out", out], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["dosing.csv", "export.json", "frames.csv", "joints.csv", "path.csv",
                                                     "points.csv"]
    j = np.genfromtxt(out / "joints.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert len(j) == traj.n_samples
    q = np.column_stack([j[f"a{i + 1}_deg"] for i in range(6)])
    assert np.allclose(np.radians(q), traj.q, atol=1e-5)
    assert np.allclose(j["t_s"], traj.t, atol=1e-3)
    p = np.genfromtxt(out / "path.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert int(p["program_point"].sum()) == sum(len(s.lins) for s in ml.seams)
    assert set(p["gun"]) == {0, 1}
    pts = (out / "points.csv").read_text().splitlines()
    assert sum(",LIN," in ln for ln in pts) == sum(len(s.lins) for s in ml.seams)


def test_export_is_reproducible_and_replaces_folder(door_run, capsys, tmp_path):
    out = tmp_path / "k"
    texts = []
    for _ in range(2):
        code, _, err = run_cli(["export", door_run, "--format", "krl", "--out", out], capsys)
        assert code == 0, err
        texts.append({p.name: p.read_text() for p in out.iterdir()})
    assert texts[0] == texts[1]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_bad_format_and_missing_run(door_run, capsys, tmp_path):
    code, _, _ = run_cli(["export", door_run, "--format", "rapidx"], capsys)
    assert code == 2
    code, _, err = run_cli(["export", tmp_path / "nope", "--format", "krl"], capsys)
    assert code == 2 and "run folder not found" in err


def test_untimed_run_is_refused(door_run, tmp_path, capsys):
    """A planned but unchecked run has no timed trajectory: exit 2 naming `seamgen check`."""
    run = tmp_path / "r"
    run.mkdir()
    (run / "cell.yaml").write_text((door_run / "cell.yaml").read_text())
    np.savez(run / "trajectory.npz", q=np.zeros((2, 6)))
    code, _, err = run_cli(["export", run, "--format", "krl"], capsys)
    assert code == 2 and "seamgen check" in err


def test_fmt_core():
    assert num(-0.0001, 3) == "0.000" and num(1234.5678, 2) == "1234.57"
    assert sanitize_name("1st seam-A.b") == "P_1ST_SEAM_A_B"
    assert sanitize_name("end") == "P_END"
    long = sanitize_name("x" * 40)
    assert len(long) == 24
    names = unique_names(["seam " + "y" * 30, "seam " + "y" * 31])
    assert len(set(names)) == 2 and all(len(n) <= 24 and NAME.match(n) for n in names)
    with pytest.raises(ValueError):
        num(float("nan"))


def test_export_leaves_the_run_unchanged(door_run, capsys):
    """Export reads the run and writes only below RUN/programs/."""
    from seamgen.files import sha256_file

    before = {p.name: sha256_file(p) for p in door_run.iterdir() if p.is_file()}
    code, _, err = run_cli(["export", door_run, "--format", "csv"], capsys)
    assert code == 0, err
    assert {p.name: sha256_file(p) for p in door_run.iterdir() if p.is_file()} == before
    assert (door_run / "programs" / "csv" / "joints.csv").is_file()


def test_ptp_via_points_are_found():
    """A PTP leg that stops at a via point inside it (qd = 0 there) exports that stop."""
    from seamgen.program.motionlist import _rest_points

    class T:
        pass

    tr = T()
    qd = np.ones((9, 6))
    qd[[0, 4, 8]] = 0.0  # rest at the ends and at sample 4
    tr.qd = qd
    assert _rest_points(tr, np.arange(9)) == [4]
    qd[[3, 5]] = 0.0  # a stop over three samples: its middle one
    assert _rest_points(tr, np.arange(9)) == [4]
    qd[:] = 1.0
    assert _rest_points(tr, np.arange(9)) == []
    qd[[0, 1, 2, 7, 8]] = 0.0  # standing at the start or the end is not a via point
    assert _rest_points(tr, np.arange(9)) == []


def test_reduction_on_a_straight_line_keeps_the_ends():
    from seamgen.program.reduce import reduce_poses

    T = np.tile(np.eye(4), (50, 1, 1))
    T[:, 0, 3] = np.linspace(0, 0.5, 50)
    r = reduce_poses(T, 0.3e-3, math.radians(0.5))
    assert list(r.keep) == [0, 49] and r.max_pos_m < 1e-12
    # an arc of radius 100 mm over 90 deg with the tool turning along: sagitta bound holds
    a = np.linspace(0, np.pi / 2, 200)
    T = np.tile(np.eye(4), (200, 1, 1))
    T[:, 0, 3], T[:, 1, 3] = 0.1 * np.cos(a), 0.1 * np.sin(a)
    T[:, :3, :3] = Rotation.from_euler("z", a[:, None]).as_matrix()
    r = reduce_poses(T, 0.3e-3, math.radians(0.5), budget=1.0, must_keep=[77])
    assert 77 in r.keep and r.max_pos_m <= 0.3e-3 + 1e-12 and r.max_ang_rad <= math.radians(0.5) + 1e-12
    assert len(r.keep) < 200 / 3


def test_ptp_split_into_legs_exports_via_points(door_run, tmp_path, capsys):
    """`check` writes a PTP with via points as one leg per stretch ('PTP home -> 1 (1/3)'...):
    the program stops at each via point, as the checked motion does."""
    import shutil

    from seamgen.motion.trajectory import Trajectory
    from seamgen.runfolder import npz_bytes

    run = tmp_path / "run"
    shutil.copytree(door_run, run, ignore=shutil.ignore_patterns("programs"))
    with np.load(run / "trajectory.npz") as z:
        a = {k: z[k] for k in z.files if k != "format_version"}
    tr = Trajectory.from_arrays(a)
    first = np.flatnonzero(tr.leg == 0)
    split = int(first[len(first) // 2])  # pretend the robot stopped here
    leg = a["leg"].copy()
    leg[leg >= 1] += 1
    leg[split:first[-1] + 1] = 1
    a["leg"] = leg
    for k in ("leg_names", "leg_kinds", "leg_roles", "leg_seams"):
        v = list(a[k])
        v.insert(1, {"leg_names": "PTP home -> seam1 (2/2)"}.get(k, v[0]))
        a[k] = np.asarray(v, dtype=str)
    a["leg_t"] = np.insert(a["leg_t"], 1, [a["t"][split], a["leg_t"][0, 1]], axis=0)
    a["leg_t"][0, 1] = a["t"][split]
    (run / "trajectory.npz").write_bytes(npz_bytes(a))
    code, _, err = run_cli(["export", run, "--format", "krl"], capsys)
    assert code == 0, err
    src = (run / "programs/krl/SEAM_SEAM1.src").read_text()
    assert re.findall(r"^PTP (X\w+)", src, re.M) == ["XVIA1", "XPRE"]
    dat = (run / "programs/krl/SEAM_SEAM1.dat").read_text()
    m = re.search(r"DECL E6AXIS XVIA1=\{A1 (\S+),A2 (\S+),A3 (\S+),A4 (\S+),A5 (\S+),A6 (\S+),", dat)
    assert np.allclose(np.radians([float(x) for x in m.groups()]), tr.q[split], atol=1e-5)


def test_run_that_failed_the_check_exits_1(door_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(door_run, run, ignore=shutil.ignore_patterns("programs"))
    m = json.loads((run / "metrics.json").read_text())
    m["gates"]["collisions"] = False
    (run / "metrics.json").write_text(json.dumps(m))
    code, _, err = run_cli(["export", run, "--format", "krl"], capsys)
    assert code == 1 and "collisions" in err
    assert (run / "programs/krl/SEAMGEN.src").is_file()


def test_labels_do_not_flip_on_round_off_at_a_boundary():
    """A joint at exactly 0 (or a multiple of 90 deg for ABB) computed as +-1e-13 by FK/IK
    round-off gets the label of the exact value, so a written label still selects its
    solution when the program is read back; a real 0.01 deg off the boundary still counts."""
    from seamgen.program.config import Configurations
    from seamgen.robots.kinematics import Chain
    from seamgen.robots.library import load_robot

    phi = math.radians(-2.99)
    q0 = np.array([0.0, -math.pi / 2, math.pi / 2, 0.0, 0.7, 0.0])
    for e in (1e-13, -1e-13, 5e-7, -5e-7):
        assert kuka_status_turn(q0 + np.array([e, 0, 0, e, 0, e]), 0.5, phi) == kuka_status_turn(q0, 0.5, phi)
    assert kuka_status_turn(q0 - math.radians(0.01) * np.array([1, 0, 0, 0, 0, 0]), 0.5, phi)[1] == 3  # A1, A2 < 0
    abb = Configurations(Chain(load_robot("irb140")))
    qa = np.array([0.0, 0.0, 0.0, 0.0, 0.5, math.pi / 2])
    for e in (1e-13, -1e-13):
        assert abb.abb(qa + e) == abb.abb(qa) == (0, 0, 1, 0)
    assert abb.abb(qa - math.radians(0.01))[:3] == (-1, -1, 0)
