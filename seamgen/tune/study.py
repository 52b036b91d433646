"""The study of `seamgen tune`: storage, sampler, pruner, the worker loop, best.yaml.

Storage: an Optuna RDB storage, by default SQLite in DIR/study.db (one machine); a
`postgresql://USER:PASSWORD@HOST:PORT/DB` URL shares one study between workers on many
machines (driver psycopg 3: `pip install seamgen[tune]`; a bare postgresql:// URL is read
as postgresql+psycopg://, whatever SQLAlchemy's default driver). Every worker beats a
heartbeat every `heartbeat_s`; a trial whose worker died (no beat for GRACE_BEATS beats) is
marked FAIL by the next worker to start a trial, and the study goes on without it.

`--trials N` is the study's target: a worker runs trials until the study holds N finished
(complete or pruned) trials, so a second run of the same command resumes an interrupted
study and two workers together stop at about N (one trial more per extra worker at most).
Failed trials do not count.

Sampler: TPE (independent, constant liar for the trials still running elsewhere) whose
random state is seeded per trial by (seed, trial number): one worker's study is
reproducible, and concurrent workers never draw the same start-up points. The first trial
of a new study is the default settings (PPOConfig), so the study holds its own baseline.
Pruner: the median pruner on the interim J of every periodic evaluation (objective.py).

Ray (`fan_out_study`, docs/cluster.md): the worker loop as K Ray tasks against one storage;
the driver makes the study first and writes best.yaml and study.html when all are done."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from seamgen.errors import SeamgenError
from seamgen.files import atomic_write_text
from seamgen.tune.objective import DEFAULT_PARAMS, TrialContext, run_trial, settings_of
from seamgen.tune.profile import profile_text

STUDY_DB, BEST_YAML, STUDY_HTML = "study.db", "best.yaml", "study.html"
HEARTBEAT_S = 10  # seconds between a worker's heartbeats
GRACE_BEATS = 6  # a running trial without a beat for this many intervals is a dead worker's
PRUNER_STARTUP_TRIALS = 2  # no pruning before this many trials have finished
CHECKPOINT_NEVER = 10**9  # trials keep no resumable checkpoints (a killed trial is re-drawn)
SQLITE_BUSY_S = 60.0  # how long an SQLite writer waits for another worker's lock (sqlite3's default: 5 s)
WORKERS = "workers"  # DIR/workers/k: the temporary checkpoints of Ray task k (fan_out_study)


class StudyError(SeamgenError):
    """The study's storage cannot be opened or the study does not match this worker."""


def storage_url(storage: str | None, out: Path) -> str:
    """The storage URL: `storage` (postgresql:// with the psycopg 3 driver), else SQLite in
    out/study.db."""
    if storage is None:
        return f"sqlite:///{(Path(out) / STUDY_DB).resolve()}"
    if storage.startswith(("postgresql://", "postgres://")):
        return "postgresql+psycopg://" + storage.split("://", 1)[1]
    return storage


def shown_url(url: str) -> str:
    """The URL without its password (for messages and files)."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def open_storage(url: str, heartbeat_s: int = HEARTBEAT_S, given: str | None = None):
    """An Optuna RDBStorage with heartbeats, or a StudyError naming the URL as `given` (one
    line). Workers that create the schema of an empty database at the same moment race: the
    loser retries. SQLite: a writer waits up to SQLITE_BUSY_S for another process's lock."""
    import sqlalchemy.exc
    from optuna.storages import RDBStorage

    engine = {"connect_args": {"timeout": SQLITE_BUSY_S}} if url.startswith("sqlite") else None
    for attempt in range(4):
        try:
            return RDBStorage(url, engine_kwargs=engine, heartbeat_interval=heartbeat_s,
                              grace_period=GRACE_BEATS * heartbeat_s)
        except (sqlalchemy.exc.SQLAlchemyError, ImportError, ValueError) as e:
            race = isinstance(e, (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError)) or \
                "already exists" in str(e)
            if race and attempt < 3:
                time.sleep(0.5 * (attempt + 1))
                continue
            msg = (str(e).strip().splitlines() or [type(e).__name__])[0]
            if isinstance(e, ImportError):
                msg += " (PostgreSQL needs a driver: pip install 'seamgen[tune]')"
            raise StudyError(f"cannot open the study storage: {msg}", f"--storage {shown_url(given or url)}") from None


def tpe_sampler(seed: int, startup_trials: int):
    """A TPE sampler whose random state is seeded by (seed, trial number) (module docstring)."""
    from optuna.samplers import BaseSampler, TPESampler

    class TrialSeededTPE(BaseSampler):
        def __init__(self) -> None:
            self.number, self.tpe = None, None

        def _for(self, trial) -> TPESampler:
            if self.number != trial.number:
                self.number = trial.number
                self.tpe = TPESampler(seed=(seed * 1_000_003 + trial.number) % 2**32, n_startup_trials=startup_trials,
                                      constant_liar=True)
            return self.tpe

        def infer_relative_search_space(self, study, trial):
            return self._for(trial).infer_relative_search_space(study, trial)

        def sample_relative(self, study, trial, search_space):
            return self._for(trial).sample_relative(study, trial, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            return self._for(trial).sample_independent(study, trial, param_name, param_distribution)

        def before_trial(self, study, trial) -> None:
            self._for(trial).before_trial(study, trial)

        def after_trial(self, study, trial, state, values) -> None:
            self._for(trial).after_trial(study, trial, state, values)

    return TrialSeededTPE()


@dataclass
class StudyOutcome:
    study: object  # the optuna Study
    storage: str  # its URL, password hidden
    counts: dict[str, int]  # trials by state (COMPLETE, PRUNED, FAIL, RUNNING, ...)
    stale_failed: int  # running trials of dead workers this worker marked FAIL
    best: object | None  # the best FrozenTrial (None: no trial complete)
    best_yaml: Path | None
    html: Path | None
    default_value: float | None  # J of the default settings' trial, when it completed


def _check_budget(study, budget: dict) -> None:
    """A study's trials are comparable only with one budget and one cell: the first worker
    records them, the others must match."""
    have = study.user_attrs.get("budget")
    if have is None:
        study.set_user_attr("budget", budget)
        return
    for k, v in budget.items():
        if have.get(k) != v:
            what = "the cell inputs" if k == "inputs" else f"{k} {have.get(k)!r}"
            raise StudyError(f"study {study.study_name!r} was run with {what}, this worker has "
                             f"{'other ones' if k == 'inputs' else repr(v)}: use another --study or the same settings")


def _states(study) -> dict[str, int]:
    out: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


FINISHED = ("COMPLETE", "PRUNED")  # the trial states that count towards --trials


def open_study(wc, out: Path, trials: int, storage: str | None = None, study_name: str = "seamgen",
               timesteps: int | None = None, seed: int = 0, eval_every: int | None = None,
               heartbeat_s: int = HEARTBEAT_S, log: Callable[[str], None] = lambda s: None):
    """The study at `storage` (default: SQLite in out/study.db), created when new with the
    default settings as its first trial, checked against this worker's budget and cell, the
    running trials of dead workers marked failed. Returns (study, storage URL, TrainConfig
    of the trials, how many trials it marked failed)."""
    import optuna
    from optuna.exceptions import ExperimentalWarning

    from seamgen.rl.bundle import input_hashes
    from seamgen.rl.config import TrainConfig

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=ExperimentalWarning)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    url = storage_url(storage, out)
    base = {"seed": seed, "checkpoint_every": CHECKPOINT_NEVER}
    base.update({k: v for k, v in (("timesteps", timesteps), ("eval_every", eval_every)) if v is not None})
    cfg = TrainConfig.model_validate(base)
    st = open_storage(url, heartbeat_s, given=storage)
    study = optuna.create_study(storage=st, study_name=study_name, direction="minimize", load_if_exists=True,
                                sampler=tpe_sampler(seed, max(2, min(10, trials // 2))),
                                pruner=optuna.pruners.MedianPruner(n_startup_trials=PRUNER_STARTUP_TRIALS))
    _check_budget(study, {"timesteps": cfg.timesteps, "eval_every": cfg.eval_every, "seed": cfg.seed,
                          "inputs": input_hashes(wc)})
    failed0 = _states(study).get("FAIL", 0)
    optuna.storages.fail_stale_trials(study)
    stale = _states(study).get("FAIL", 0) - failed0
    if stale:
        log(f"marked {stale} trial(s) of dead workers failed")
    if not study.get_trials(deepcopy=False):
        study.enqueue_trial(DEFAULT_PARAMS, user_attrs={"default": True})
    return study, url, cfg, stale


def _missing(study, url: str, trials: int, log: Callable[[str], None]) -> bool:
    """Whether the study holds fewer than `trials` finished trials (and say so)."""
    done = sum(n for s, n in _states(study).items() if s in FINISHED)
    if done >= trials:
        log(f"study {study.study_name!r} already has {done} finished trials (target {trials})")
        return False
    log(f"study {study.study_name!r} at {shown_url(url)}: {done} of {trials} trials finished")
    return True


def work(study, wc, cfg, out: Path, trials: int, log: Callable[[str], None] = lambda s: None) -> None:
    """The worker loop: trials (their checkpoints in `out`) until the study holds `trials`
    finished ones, whoever finishes them."""
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    from seamgen.plan.common import check_reachable
    from seamgen.plan.stage import make_scene
    from seamgen.rl.env import start_configs

    check_reachable(wc)
    scene = make_scene(wc)
    ctx = TrialContext(wc, scene, start_configs(wc, scene, cfg.env), cfg.model_dump(mode="json"), Path(out), log=log)
    study.optimize(lambda trial: run_trial(trial, ctx), n_trials=None, gc_after_trial=False,
                   callbacks=[MaxTrialsCallback(trials, states=tuple(TrialState[s] for s in FINISHED))])


def outcome(study, out: Path, url: str, stale: int) -> StudyOutcome:
    """Write out/best.yaml and out/study.html from every trial of the study; its outcome."""
    from optuna.trial import TrialState

    from seamgen.tune.html import study_html

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    best = min(complete, key=lambda t: t.value) if complete else None
    best_path = None
    if best is not None:
        best_path = Path(out) / BEST_YAML
        atomic_write_text(best_path, profile_text(settings_of(best.params), _comments(study, best, shown_url(url))))
    html = Path(out) / STUDY_HTML
    atomic_write_text(html, study_html(study, best))
    defaults = [t for t in complete if t.user_attrs.get("default")]
    return StudyOutcome(study, shown_url(url), _states(study), stale, best, best_path, html,
                        defaults[0].value if defaults else None)


def run_study(wc, out: Path, trials: int, storage: str | None = None, study_name: str = "seamgen",
              timesteps: int | None = None, seed: int = 0, eval_every: int | None = None,
              heartbeat_s: int = HEARTBEAT_S, log: Callable[[str], None] = lambda s: None) -> StudyOutcome:
    """Run this worker's share of the study (module docstring), then write out/best.yaml
    and out/study.html from every trial of the study."""
    study, url, cfg, stale = open_study(wc, out, trials, storage, study_name, timesteps, seed, eval_every,
                                        heartbeat_s, log)
    if _missing(study, url, trials, log):
        work(study, wc, cfg, out, trials, log)
    return outcome(study, out, url, stale)


def study_worker(k: int, wc, out: Path, trials: int, storage: str, **study) -> dict:
    """Ray task k of fan_out_study: the worker loop against `storage` (a URL) with its
    checkpoints in out/workers/k; returns plain data: how many trials it marked failed and
    its log lines (a Ray worker's output does not reach the driver)."""
    import socket

    lines: list[str] = []
    sub = Path(out) / WORKERS / str(k)
    try:
        sub.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StudyError(f"cannot make the worker folder on {socket.gethostname()}: {e.strerror or e}", sub) from None
    st, url, cfg, stale = open_study(wc, sub, trials, storage, log=lines.append, **study)
    if _missing(st, url, trials, lines.append):
        work(st, wc, cfg, sub, trials, lines.append)
    return {"stale": stale, "log": lines}


def fan_out_study(wc, out: Path, trials: int, ray: str, workers: int | None = None, storage: str | None = None,
                  study_name: str = "seamgen", timesteps: int | None = None, seed: int = 0,
                  eval_every: int | None = None, heartbeat_s: int = HEARTBEAT_S,
                  log: Callable[[str], None] = lambda s: None) -> StudyOutcome:
    """run_study with the worker loop in `workers` Ray tasks at `ray` (default: one per CPU
    of the cluster), all on one storage; then out/best.yaml and out/study.html of the whole
    study. The study (its budget, its default-settings trial) is made here before any task
    starts, so that the tasks only join it. SQLite storage only with ray="local" (one machine)."""
    from functools import partial

    from seamgen.cluster import LOCAL, ClusterError, fan_out, session

    out = Path(out).resolve()  # absolute: a Ray worker's working directory is not ours
    url = storage_url(storage, out)
    if url.startswith("sqlite") and ray != LOCAL:
        raise ClusterError(f"the workers on other machines cannot share a SQLite file ({shown_url(url)}): "
                           "give --storage postgresql://USER:PASSWORD@HOST:PORT/DB (or use --ray local)")
    with session(ray) as r:  # a bad address or a missing Ray fails before the storage is touched
        study, url, _, stale = open_study(wc, out, trials, storage, study_name, timesteps, seed, eval_every,
                                          heartbeat_s, log)
        if _missing(study, url, trials, log):
            k = workers or max(1, int(r.cluster_resources().get("CPU", 1)))
            log(f"{k} worker(s) as Ray tasks at {ray}")
            task = partial(study_worker, wc=wc, out=out, trials=trials, storage=url, study_name=study_name,
                           timesteps=timesteps, seed=seed, eval_every=eval_every, heartbeat_s=heartbeat_s)
            for i, res in enumerate(fan_out(task, range(k), ray)):
                stale += res["stale"]
                for ln in res["log"]:
                    log(f"worker {i}: {ln}")
    return outcome(study, out, url, stale)


def _comments(study, best, url: str) -> list[str]:
    a = best.user_attrs
    gate = (f"passed the gate at step {a.get('gate_step')} after {a.get('gate_wall_s')} s of training"
            if a.get("gate_step") is not None else "never passed the gate")
    b = study.user_attrs.get("budget", {})
    return [f"seamgen tune profile: study {study.study_name!r} ({url}), best of {len(study.trials)} trials",
            f"trial {best.number}: J = {best.value:.3f} s; {gate}; quality q = {a.get('q')}",
            f"budget {b.get('timesteps')} steps, evaluations every {b.get('eval_every')}, seed {b.get('seed')}",
            "use: seamgen learn BODY SEAM --cell CELL --profile best.yaml (keys: seamgen.rl.config.TrainConfig)"]
