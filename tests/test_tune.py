"""`seamgen tune` with tiny real trials (2,048 PPO steps on a 100 mm plate seam): a SQLite
study resumed, best.yaml + study.html, the --profile round trip into `learn`, one-line
errors, a killed worker's trial marked failed, and two worker processes sharing one study
through a real PostgreSQL server (pgserver's bundled binaries)."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import pytest
from conftest import run_cli
from test_learn import short_plate as learn_plate

STEPS = 2048  # one rollout of the default 64 envs x 32 steps
TUNE = ["--timesteps", STEPS, "--eval-every", 1024]


def short_plate(d: Path) -> Path:
    """test_learn's plate: a 100 mm seam 1 m in front of a KR 16; its cell.yaml."""
    return learn_plate(d) / "cell.yaml"


def load(url: str, name: str = "seamgen"):
    import optuna

    return optuna.load_study(study_name=name, storage=url)


def sqlite(out: Path) -> str:
    return f"sqlite:///{(out / 'study.db').resolve()}"


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    return short_plate(tmp_path_factory.mktemp("tune") / "cell")


@pytest.fixture(scope="module")
def resumed(cell):
    """`tune --trials 1`, then the same command with `--trials 2` (a resumed study)."""
    out = cell.parent.parent / "study"
    first = run_cli(["tune", "--cell", cell, "--trials", 1, *TUNE, "--out", out])
    assert first[0] == 0, first[2]
    after_first = [(t.number, t.state.name, t.params) for t in load(sqlite(out)).trials]
    second = run_cli(["tune", "--cell", cell, "--trials", 2, *TUNE, "--out", out])
    assert second[0] == 0, second[2]
    return out, after_first, first, second


def test_a_second_run_resumes_the_sqlite_study(resumed, cell):
    out, after_first, _, second = resumed
    assert [(n, s) for n, s, _ in after_first] == [(0, "COMPLETE")]
    study = load(sqlite(out))
    assert [(t.number, t.state.name) for t in study.trials] == [(0, "COMPLETE"), (1, "COMPLETE")]
    assert study.trials[0].params == after_first[0][2]  # the first run's trial is still there, unchanged
    assert "1 of 2 trials finished" in second[2]
    # the second trial's sampler drew on the first (TPE reads the study's finished trials)
    assert study.trials[1].user_attrs["seen"] == [0]
    # the first trial of a new study is the default settings
    assert study.trials[0].user_attrs["default"] is True
    assert study.trials[0].params == {"net_width": 64, "learning_rate": 3e-4, "batch_size": 256, "gamma": 0.9,
                                      "n_epochs": 10, "clip_range": 0.2}
    # a third run with the target reached trains nothing
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", 2, *TUNE, "--out", out])
    assert code == 0 and "already has 2 finished trials" in err
    assert len(load(sqlite(out)).trials) == 2


def test_tune_writes_the_best_profile_and_the_study_plots(resumed):
    from seamgen.tune.profile import load_profile

    out, _, _, second = resumed
    study = load(sqlite(out))
    best = min(study.trials, key=lambda t: t.value)
    prof = load_profile(out / "best.yaml")
    p = best.params
    assert prof == {"ppo": {"net_arch": [p["net_width"]] * 2, "learning_rate": p["learning_rate"],
                            "batch_size": p["batch_size"], "gamma": p["gamma"], "n_epochs": p["n_epochs"],
                            "clip_range": p["clip_range"]}}
    assert f"trial {best.number}: J = {best.value:.3f} s" in (out / "best.yaml").read_text()
    # the objective: the plate's untrained tracker passes at step 0, so J = wall to that gate + q (< 1)
    a = best.user_attrs
    assert a["gate_step"] == 0 and a["steps"] == STEPS and 0 < a["q"] < 1
    assert best.value == pytest.approx(a["gate_wall_s"] + a["q"], abs=2e-3)
    page = (out / "study.html").read_text()
    for title in ("Optimisation history", "Parameter importances", "Parallel coordinates"):
        assert f"<h2>{title}</h2>" in page
    assert page.count("plotly-graph-div") >= 3 and "class=\"missing\"" not in page
    assert "<td>0 (default)</td><td>COMPLETE</td>" in page and "<td>1</td><td>COMPLETE</td>" in page
    assert f"best: trial {best.number}" in second[1]


def test_the_profile_round_trip_into_learn(resumed, cell, tmp_path):
    """best.yaml -> `learn --profile`: the run trains with exactly those settings."""
    from seamgen.cli.learn import learn_config
    from seamgen.rl.config import TrainConfig
    from seamgen.tune.profile import load_profile

    out = resumed[0]
    prof = load_profile(out / "best.yaml")["ppo"]
    cfg = learn_config(None, None, None, None, None, None, None, profile=out / "best.yaml")
    want = TrainConfig().ppo.model_copy(update={**prof, "net_arch": tuple(prof["net_arch"])})
    assert cfg.ppo == want and cfg.env == TrainConfig().env
    run = tmp_path / "run"
    code, _, err = run_cli(["learn", "--cell", cell, "--profile", out / "best.yaml",
                            "--timesteps", 64, "--out", run])
    assert code == 0, err
    trained = json.loads((run / "policy" / "meta.json").read_text())["config"]
    assert trained["ppo"] == want.model_dump(mode="json")
    assert trained["timesteps"] == 64  # the command line wins over the profile


def test_an_unknown_profile_key_is_exit_2_naming_key_and_line(cell, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("# a profile\nppo:\n  gamma: 0.95\n  learnig_rate: 0.001\n")
    code, _, err = run_cli(["learn", "--cell", cell, "--profile", bad, "--out", tmp_path / "run"])
    assert code == 2
    assert err.strip() == f"error: {bad}:4: ppo.learnig_rate: unknown key"
    bad.write_text("ppo:\n  gamma: lots\n")
    code, _, err = run_cli(["learn", "--cell", cell, "--profile", bad, "--out", tmp_path / "run"])
    assert code == 2 and err.startswith(f"error: {bad}:2: ppo.gamma: ") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("url, shown", [("nosuchdb://somewhere/x", "nosuchdb://somewhere/x"),
                                        ("postgresql://tuner:secret@127.0.0.1:1/study", "postgresql://tuner:***@127.0.0.1:1/study"),
                                        ("not a url", "not a url")])
def test_a_bad_storage_url_is_exit_2_naming_it(cell, tmp_path, url, shown):
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", 1, "--storage", url, "--out", tmp_path / "s"])
    assert code == 2, err
    assert err.startswith(f"error: --storage {shown}: cannot open the study storage: ")
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and "secret" not in err


def test_a_study_refuses_a_worker_with_another_budget(resumed, cell):
    out = resumed[0]
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", 3, "--timesteps", 4096,
                            "--eval-every", 1024, "--out", out])
    assert code == 2 and "was run with timesteps 2048, this worker has 4096" in err
    assert len(load(sqlite(out)).trials) == 2


def tune_cmd(cell: Path, out: Path, *extra) -> list[str]:
    return [sys.executable, "-m", "seamgen.cli.app", "tune", "--cell", str(cell), *[str(a) for a in TUNE],
            "--out", str(out), *[str(a) for a in extra]]


def running_with_heartbeat(db: Path) -> bool:
    """A trial is RUNNING and its worker has beaten its heartbeat (read-only, without Optuna,
    which would create the schema the worker is creating). A worker killed before its first
    beat leaves a trial Optuna cannot tell from a live one: the test kills after it."""
    import sqlite3

    if not db.is_file():
        return False
    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0)) as con:
            return bool(con.execute("SELECT count(*) FROM trials JOIN trial_heartbeats USING (trial_id) "
                                    "WHERE trials.state = 'RUNNING'").fetchone()[0])
    except sqlite3.Error:
        return False  # the schema is not there yet


def test_a_killed_workers_trial_is_marked_failed_and_the_study_goes_on(cell, tmp_path):
    out = tmp_path / "study"
    url = sqlite(out)
    proc = subprocess.Popen(tune_cmd(cell, out, "--trials", 1, "--heartbeat-s", 1), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and not running_with_heartbeat(out / "study.db"):
            time.sleep(0.1)
        assert proc.poll() is None, f"the worker ended before it was killed: {proc.stderr.read()}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert [t.state.name for t in load(url).trials] == ["RUNNING"]  # a dead worker's trial looks alive
    time.sleep(7.5)  # the grace period: 6 heartbeats of 1 s
    code, _, err = run_cli(["tune", "--cell", cell, "--trials", 1, *TUNE, "--heartbeat-s", 1, "--out", out])
    assert code == 0, err
    assert "marked 1 trial(s) of dead workers failed" in err
    assert [t.state.name for t in load(url).trials] == ["FAIL", "COMPLETE"]


# -- a real PostgreSQL server ------------------------------------------------------------
@pytest.fixture(scope="module")
def postgres():
    """A PostgreSQL server of pgserver's bundled binaries in a short /tmp folder (its unix
    socket path must stay under ~100 characters); fails the test, saying why, if it does
    not start."""
    try:
        import pgserver
    except ImportError as e:
        pytest.fail(f"the PostgreSQL test needs the pgserver wheel (pip install -e '.[dev]'): {e}")
    try:
        import psycopg  # noqa: F401
    except ImportError as e:
        pytest.fail(f"the PostgreSQL test needs the psycopg driver (pip install -e '.[tune]'): {e}")
    d = tempfile.mkdtemp(prefix="pg")
    try:
        with warnings.catch_warnings():  # platformdirs: no XDG_RUNTIME_DIR under root
            warnings.simplefilter("ignore")
            srv = pgserver.get_server(d, cleanup_mode="stop")
        srv.psql("CREATE DATABASE tune;")
    except Exception as e:
        shutil.rmtree(d, ignore_errors=True)
        pytest.fail(f"the PostgreSQL server did not start: {type(e).__name__}: {e}")
    uri = srv.get_uri()  # postgresql://postgres:@/postgres?host=/tmp/pgXXXX
    yield uri.replace("/postgres?", "/tune?")
    srv.cleanup()
    shutil.rmtree(d, ignore_errors=True)


def test_two_workers_share_one_study_through_postgresql(cell, tmp_path, postgres):
    """A first worker finishes one trial; then two workers run the study concurrently.
    Every trial of the two must have seen the first worker's trial (another process's,
    read through PostgreSQL), whatever the timing; whether they also saw each other's is
    up to how long their trials take, so each trial's `seen` is checked against the
    finish times in the storage instead."""
    from optuna.trial import TrialState

    def worker(k: int, trials: int) -> subprocess.Popen:
        return subprocess.Popen(tune_cmd(cell, tmp_path / f"w{k}", "--trials", trials, "--storage", postgres,
                                         "--study", "shared"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    first = worker(0, 1)
    _, se = first.communicate(timeout=900)
    assert first.returncode == 0, se
    procs = [worker(k, 5) for k in (1, 2)]
    outs = [p.communicate(timeout=900) for p in procs]
    for p, (_, se) in zip(procs, outs):
        assert p.returncode == 0, se
    study = load(postgres, "shared")
    done = [t for t in study.trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    assert 5 <= len(done) <= 6  # the target, overshot by at most one trial of the other worker
    by_worker = {}
    for t in done:
        by_worker.setdefault(t.user_attrs["worker"], []).append(t)
    pid = {w: w.rsplit(":", 1)[1] for w in by_worker}
    assert sorted(pid.values()) == sorted(str(p.pid) for p in (first, *procs))  # all three ran trials
    (w0,) = [w for w in by_worker if pid[w] == str(first.pid)]
    assert [t.number for t in by_worker[w0]] == [0]
    for t in done:
        if t.number == 0:
            continue
        assert w0 in t.user_attrs["seen_workers"], (t.number, t.user_attrs)  # read through the server
        # `seen` is what the storage held as finished when the trial started: everything that
        # finished well before, nothing that finished well after (1 s of slack either way)
        ahead = {u.number: (t.datetime_start - u.datetime_complete).total_seconds() for u in done}
        settled = {n for n, dt in ahead.items() if dt > 1}
        possible = {n for n, dt in ahead.items() if dt > -1 and n != t.number}
        assert settled <= set(t.user_attrs["seen"]) <= possible, (t.number, t.user_attrs["seen"], ahead)
    numbers = sorted(t.number for t in study.trials)
    assert numbers == list(range(len(numbers)))  # one numbering: the storage hands out the trials
    # each worker's best.yaml is the best of the study as it stood when that worker ended
    from seamgen.tune.profile import load_profile

    complete = [t for t in done if t.state == TrialState.COMPLETE]
    for k in (1, 2):
        text = (tmp_path / f"w{k}" / "best.yaml").read_text()
        number = int(text.split("\n")[1].split(":")[0].removeprefix("# trial "))
        t = study.trials[number]
        assert t in complete and f"J = {t.value:.3f} s" in text and "postgresql+psycopg://postgres" in text
        assert load_profile(tmp_path / f"w{k}" / "best.yaml")["ppo"]["n_epochs"] == t.params["n_epochs"]
    printed = min(float(so.split("best: trial ")[1].split("J ")[1].split(" s")[0]) for so, _ in outs)
    assert min(t.value for t in complete) == pytest.approx(printed, abs=5e-4)
