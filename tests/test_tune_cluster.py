"""`seamgen tune --ray`: on a real local Ray (test_cluster's fixture) two Ray workers share
one SQLite study (test_tune's tiny trials on the 100 mm plate), the driver writes best.yaml
and study.html of the whole study, the start-up trials are those of the serial run with the
same seed, a second run resumes the study with one worker per CPU of the cluster; a SQLite
study on other machines, --workers without --ray and a bad address are one line and exit 2."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import run_cli
from test_cluster import local_ray  # noqa: F401 (the module's fixture: a local Ray of 2 CPUs)
from test_tune import TUNE, load, short_plate, sqlite

TRIALS = 3
STARTUP = 2  # random start-up trials of a 3-trial study: max(2, min(10, 3 // 2)) (seamgen.tune.study)
SEAMGEN = Path(sys.executable).with_name("seamgen")


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    return short_plate(tmp_path_factory.mktemp("tune-ray") / "cell")


@pytest.fixture(scope="module")
def fanned(local_ray, cell):  # noqa: F811
    out = cell.parent.parent / "ray"
    res = run_cli(["tune", "--cell", cell, "--trials", TRIALS, *TUNE, "--ray", "local", "--workers", 2, "--out", out])
    return out, res


@pytest.fixture(scope="module")
def serial(cell):
    out = cell.parent.parent / "serial"
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", TRIALS, *TUNE, "--out", out])
    assert code == 0, err
    return load(sqlite(out))


def finished(study) -> list:
    from optuna.trial import TrialState

    return [t for t in study.trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]


def test_two_ray_workers_share_the_study_and_the_driver_writes_its_best(fanned):
    from optuna.trial import TrialState

    from seamgen.tune.objective import settings_of, worker_id
    from seamgen.tune.profile import load_profile

    out, (code, so, err) = fanned
    assert code == 0, err
    assert "2 worker(s) as Ray tasks at local" in err and "Traceback" not in err
    study = load(sqlite(out))
    done = finished(study)
    assert TRIALS <= len(done) <= TRIALS + 1  # the target, overshot by at most the other worker's trial
    workers = {t.user_attrs["worker"] for t in done}
    # Ray workers ran the trials, not the driver; both tasks joined the study (their log
    # lines come back to the driver). How many trials each one got is up to timing: a task
    # that starts late may find the target reached, so it is not asserted.
    assert 1 <= len(workers) <= 2 and worker_id() not in workers
    assert "worker 0: " in err and "worker 1: " in err
    assert sorted(t.number for t in study.trials) == list(range(len(study.trials)))
    best = min((t for t in done if t.state == TrialState.COMPLETE), key=lambda t: t.value)
    text = (out / "best.yaml").read_text()
    assert f"# trial {best.number}: J = {best.value:.3f} s" in text and f"best of {len(study.trials)} trials" in text
    assert load_profile(out / "best.yaml") == settings_of(best.params)
    assert f"best: trial {best.number}, J {best.value:.3f} s" in so and f"study 'seamgen' ({sqlite(out)})" in so
    page = (out / "study.html").read_text()
    for t in study.trials:  # every worker's trials, as the storage holds them at the end
        assert f"<td>{t.number}{' (default)' if t.user_attrs.get('default') else ''}</td><td>{t.state.name}</td>" in page
    assert sorted(p.name for p in (out / "workers").iterdir()) == ["0", "1"]  # each task's checkpoint folder
    assert not [p for p in (out / "workers").rglob("*") if p.is_file()]  # no profile, no plots, no leftovers


def test_the_start_up_trials_are_those_of_the_serial_run(fanned, serial):
    """Trial n's random start-up draw is seeded by (seed, n), whichever worker draws it, and
    every trial trains with the same seed: the same parameters and the same training figures
    (not J, which is wall-clock seconds)."""
    ray = load(sqlite(fanned[0]))
    by_number = {t.number: t for t in finished(ray)}

    def start_up(t) -> bool:  # the sampler saw fewer finished trials than its start-up count
        return len(t.user_attrs["seen"]) < STARTUP

    compared = [t.number for t in finished(serial) if start_up(t) and t.number in by_number
                and start_up(by_number[t.number])]
    assert compared[:2] == [0, 1]  # the default settings and the first random draw, at least
    for n in compared:
        s, r = serial.trials[n].user_attrs, by_number[n].user_attrs
        assert by_number[n].params == serial.trials[n].params, n
        if by_number[n].state != serial.trials[n].state:
            continue  # the median pruner reads J (wall-clock seconds): the machine's load may prune one run only
        for key in ("steps", "gate_step", "q", "best_eval"):
            assert r.get(key) == s.get(key), (n, key)
        assert [(e[0], e[2]) for e in r["evals"]] == [(e[0], e[2]) for e in s["evals"]], n  # [step, wall, passed]
    assert serial.trials[0].user_attrs["default"] is True and by_number[0].user_attrs["default"] is True


def test_a_second_run_resumes_with_one_worker_per_cpu(fanned, cell, tmp_path):
    out = tmp_path / "ray"
    shutil.copytree(fanned[0], out)
    before = {t.number: t.params for t in finished(load(sqlite(out)))}
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", len(before) + 1, *TUNE, "--ray", "local", "--out", out])
    assert code == 0, err
    assert f"{len(before)} of {len(before) + 1} trials finished" in err
    assert "2 worker(s) as Ray tasks at local" in err  # the fixture's Ray has 2 CPUs
    after = finished(load(sqlite(out)))
    assert len(before) + 1 <= len(after) <= len(before) + 2
    assert {t.number: t.params for t in after if t.number in before} == before
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", len(before), *TUNE, "--ray", "local", "--out", out])
    assert code == 0 and "already has" in err and "Ray tasks" not in err  # target reached: no tasks


@pytest.mark.parametrize("extra", [["--ray", "auto"], ["--ray", "10.0.0.1:6379"],
                                   ["--ray", "auto", "--storage", "sqlite:////srv/shared/study.db"]])
def test_a_sqlite_study_is_refused_on_a_cluster(cell, tmp_path, extra):
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", 1, *TUNE, *extra, "--out", tmp_path / "s"])
    assert code == 2, err
    assert err.startswith("error: --ray: the workers on other machines cannot share a SQLite file (sqlite:///")
    assert "give --storage postgresql://USER:PASSWORD@HOST:PORT/DB" in err and err.count("\n") == 1
    assert not (tmp_path / "s").exists()


def test_workers_without_ray_is_refused(cell, tmp_path):
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", 1, "--workers", 2, "--out", tmp_path / "s"])
    assert code == 2 and err == "error: --workers: needs --ray (use --ray local on one machine)\n"
    assert not (tmp_path / "s").exists()


def test_a_bad_address_is_one_line_and_exit_2_before_the_storage_is_touched(cell, tmp_path):
    # a fresh process: this one may be attached to the fixture's Ray, which it would use
    p = subprocess.run([SEAMGEN, "tune", "--cell", cell, "--trials", "1", "--ray", "127.0.0.1:1", "--storage",
                        "postgresql://tuner:secret@127.0.0.1:1/study", "--out", tmp_path / "s"],
                       capture_output=True, text=True, timeout=120, env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith("error: --ray: cannot reach the Ray head at 127.0.0.1:1") and p.stderr.count("\n") == 1
    assert not (tmp_path / "s").exists()
