"""The task generator (seamgen/tasks, docs/tasks.md): families are pure functions of the
seed, a written task is a cell seamgen loads and a KR 16 reaches at every seam sample, the
split rule's boundaries, and `seamgen tasks` (good and bad input)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from conftest import run_cli
from seamgen.errors import CellError

FAMILY_NAMES = ("panel", "loop", "arch", "ditch", "lprofile", "corner")
SEEDS = {"panel": 2, "loop": 1, "arch": 0, "ditch": 0, "lprofile": 11, "corner": 4}  # ditch 0: two channels


def digest(folder) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """{(family, seed): (folder, geometry.json)}: one task of every family, written."""
    from seamgen.tasks import make_task, write_task

    root = tmp_path_factory.mktemp("tasks")
    out = {}
    for fam, seed in SEEDS.items():
        folder = root / f"{fam}-{seed}"
        out[fam, seed] = folder, write_task(make_task(fam, seed), folder)
    return out


def test_the_registry_holds_the_six_families_with_their_tools():
    from seamgen.tasks import FAMILIES, make_task
    from seamgen.tasks.model import CRANKED_LANCE, DEFAULT_GUN

    assert tuple(FAMILIES) == FAMILY_NAMES
    for name in FAMILY_NAMES:
        t = make_task(name, 3)
        assert t.robot == "kr16" and t.family == name and t.seed == 3
        assert t.tool == (CRANKED_LANCE if name == "arch" else DEFAULT_GUN)
    with pytest.raises(CellError, match="unknown task family 'door'"):
        make_task("door", 0)


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_a_family_is_a_pure_function_of_the_seed(name):
    from seamgen.tasks import make_task
    from seamgen.tasks.write import seam_csv, stl_bytes

    def image(seed):
        t = make_task(name, seed)
        return (stl_bytes(t.mesh), tuple(seam_csv(t, k) for k in range(len(t.seams))), json.dumps(t.params),
                t.body_xyz_mm, t.body_rpy_deg)

    a, b, c = image(7), image(7), image(8)
    assert a == b
    assert a[0] != c[0] and a[1] != c[1] and a[2] != c[2]


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_seams_lie_on_the_body_with_their_normals_out_of_it(name):
    from seamgen.tasks import make_task
    from seamgen.tasks import sheetmetal as sm

    t = make_task(name, 5)
    assert t.mesh.is_watertight
    for s in t.seams:
        c = sm.check_cell(t.mesh, s.points[::5], s.normals[::5])
        assert c["seam_dist_ok"] and c["normals_ok"] and c["seam_no_duplicates"], (s.id, c)
        assert 150.0 <= s.length_mm <= 3000.0


def test_seam_lengths_span_the_families_range():
    from seamgen.tasks import make_task

    assert make_task("arch", 7).seam_length_mm < 400.0  # 0.37 m
    assert make_task("loop", 7).seam_length_mm > 2900.0  # 2.98 m, closed


def test_split_of_has_its_documented_boundaries():
    from seamgen.tasks import seeds_of, split_of

    assert [split_of(s) for s in (0, 9999, 10000, 10999, 11000, 10**9)] == \
        ["train", "train", "validation", "validation", "test", "test"]
    assert list(seeds_of("validation", 3)) == [10000, 10001, 10002]
    assert seeds_of("train", 5, start=9998) == range(9998, 10000)
    assert seeds_of("test", 2)[0] == 11000
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(CellError):
            split_of(bad)


def test_a_written_task_is_a_cell_folder_with_its_facts(written):
    from seamgen.tasks import split_of

    for (fam, seed), (folder, info) in written.items():
        seam_files = [s["file"] for s in info["seams"]]
        assert {p.name for p in folder.iterdir()} == {"cell.yaml", "body.stl", "geometry.json", *seam_files}
        on_disk = json.loads((folder / "geometry.json").read_text())
        assert on_disk == info
        assert (info["family"], info["seed"], info["split"]) == (fam, seed, split_of(seed))
        assert info["generator"]["params"] and info["generator"]["module"] == f"seamgen.tasks.{fam}"
        assert info["robot"] == "kr16" and info["tool"] == ("cranked lance" if fam == "arch" else "gun")
        for s in info["seams"]:
            assert s["checks"]["seam_dist_ok"] and s["checks"]["normals_ok"], (fam, seed, s["id"])
        cell = (folder / "cell.yaml").read_text()
        assert f"family {fam}, seed {seed}" in cell and "home_deg:" in cell
        assert info["placement"]["reach"]["reached"] == info["placement"]["reach"]["scored_samples"]


def every_sample_has_ik(wc) -> list[str]:
    """Independent of seamgen.tasks.reach: IK at every seam sample (nozzle axis, rotation
    about it free; check_reachable's tolerances), warm-started along each leg, from every
    branch where the warm start misses. Returns the samples without a solution."""
    chain, missed = wc.chain, []
    for leg in wc.legs:
        q = None
        for i, T in enumerate(leg.frames):
            r = None if q is None else chain.ik(T, q, iters=150, tol_pos=1e-5, tol_rot=1e-4, free_axis=True)
            if r is None or not r.ok:
                S = chain.seeds(T)
                rs = chain.ik(np.broadcast_to(T, (len(S), 4, 4)), S, iters=150, tol_pos=1e-5, tol_rot=1e-4,
                              free_axis=True)
                if not rs.ok.any():
                    missed.append(f"{leg.id} #{i}")
                    q = None
                    continue
                q = rs.q[np.argmax(rs.ok)]
            else:
                q = r.q
    return missed


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_every_family_loads_as_a_workcell_the_robot_reaches(written, name):
    from seamgen.plan.common import check_reachable
    from seamgen.workcell import load_workcell

    for (fam, seed), (folder, info) in written.items():
        if fam != name:
            continue
        wc = load_workcell(None, None, folder / "cell.yaml")
        assert wc.chain.robot.name.lower().startswith("kr16") or "kr16" in str(wc.cell.robot)
        assert len(wc.legs) >= len(info["seams"])
        check_reachable(wc)
        assert every_sample_has_ik(wc) == [], (fam, seed)
        assert wc.body.vertices[:, 2].min() >= 0.0  # above the floor
        assert list(wc.cell.body.xyz_mm) == info["placement"]["xyz_mm"]


def test_writing_a_task_twice_gives_the_same_bytes(written, tmp_path):
    from seamgen.tasks import make_task, write_task

    first, _ = written["lprofile", SEEDS["lprofile"]]
    write_task(make_task("lprofile", SEEDS["lprofile"]), tmp_path / "again")
    assert digest(tmp_path / "again") == digest(first)
    other, _ = written["panel", SEEDS["panel"]]
    assert digest(other)["body.stl"] != digest(first)["body.stl"]


def test_tasks_list_names_every_family(capsys):
    code, out, _ = run_cli(["tasks", "--list"], capsys)
    assert code == 0
    for name in FAMILY_NAMES:
        assert name in out
    assert "cranked lance" in out


@pytest.mark.parametrize("args, names", [
    (["--family", "door", "--seed", "1"], "unknown task family 'door'"),
    (["--family", "panel", "--seed", "-1"], "seed -1 is negative"),
    (["--family", "panel"], "give --seed, --out"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, names):
    code, _, err = run_cli(["tasks", *args, *(["--out", tmp_path / "t"] if "--seed" in args else [])], capsys)
    assert code == 2
    assert names in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_an_existing_non_empty_out_is_refused(tmp_path, capsys):
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "keep.txt").write_text("mine\n")
    code, _, err = run_cli(["tasks", "--family", "panel", "--seed", "0", "--out", tmp_path / "t"], capsys)
    assert code == 2 and "exists and is not an empty folder" in err and str(tmp_path / "t") in err
    assert len(err.strip().splitlines()) == 1
    assert [p.name for p in (tmp_path / "t").iterdir()] == ["keep.txt"]


def plan_naive(cell, run, capsys) -> dict:
    code, _, err = run_cli(["plan", "--cell", cell, "--planner", "naive", "--out", run], capsys)
    assert code == 0, err
    metrics = json.loads((run / "metrics.json").read_text())
    assert all(metrics["gates"].values()) and metrics["planner"] == "naive"
    return metrics


def test_the_cli_writes_a_cell_that_plan_accepts(tmp_path, capsys):
    code, out, err = run_cli(["tasks", "--family", "panel", "--seed", 10500, "--out", tmp_path / "cell"], capsys)
    assert code == 0, err
    assert "validation" in out and "cell folder" in out
    assert json.loads((tmp_path / "cell" / "geometry.json").read_text())["split"] == "validation"
    plan_naive(tmp_path / "cell" / "cell.yaml", tmp_path / "run", capsys)


def test_plan_orders_and_plans_the_two_seams_of_a_written_ditch(written, tmp_path, capsys):
    folder, info = written["ditch", SEEDS["ditch"]]
    assert [s["id"] for s in info["seams"]] == ["ditch1", "ditch2"]
    metrics = plan_naive(folder / "cell.yaml", tmp_path / "run", capsys)
    assert sorted(s["id"] for s in metrics["seams"]) == ["ditch1", "ditch2"]
