"""One trial of `seamgen tune`: the search space, the gate of a periodic evaluation, and the
scalar J (seconds) the study minimises.

Search space (the PPO keys of seamgen.rl.config.PPOConfig; everything else stays as the
base TrainConfig has it):

| parameter | range | TrainConfig key |
|---|---|---|
| net_width | 32-256, integer, log scale | ppo.net_arch = [w] * depth of the base (2) |
| learning_rate | 3e-5 - 3e-3, log scale | ppo.learning_rate (the initial rate; annealed as always) |
| batch_size | 64, 128, 256, 512, 1024 (factors of the 2048-step rollout) | ppo.batch_size |
| gamma | 0.9-0.99 | ppo.gamma |
| n_epochs | 3-20, integer | ppo.n_epochs |
| clip_range | 0.1-0.3 | ppo.clip_range |

The gate of an evaluation (the training's periodic deterministic evaluation, env-side
figures, as in benchmarks/learn.py): every leg completes, tracking max <= the cell's
position tolerance, axis max <= its axis tolerance, min clearance >= its clearance_mm.

    J = t_gate + q        if an evaluation passed the gate
    J = 2 W + q           if none did within the budget

t_gate: training wall seconds (from the start of PPO's learn, evaluations included; the
start configurations and the env set-up, the same for every trial, are not counted) up to
the first evaluation from which on every evaluation passes (a pass that training later
loses does not count: an untrained policy that passes at step 0 by the luck of its
initialisation and then drifts off is no gate); W: the trial's training wall at the end of
its budget.
q (dimensionless, counted as seconds) is the quality of the evaluation whose checkpoint
`learn` keeps (the best return): the mean of tracking max / position tolerance, axis max /
axis tolerance and clearance_mm / min clearance (each capped at 10), plus 1 when that
evaluation does not pass the gate. A passing trial's q is below 1 s, so wall to gate
decides first and quality breaks near-ties.

The median pruner sees, at each evaluation at step n > 0 (not at step 0: the untrained
policy says nothing about the settings), the value J would have if
training stopped there: t_gate + q(now) once passed, else 2 · wall(now) · budget / n + q(now)
(the never-passing penalty, projected to the budget), where "passed" means every
evaluation since t_gate passed."""

from __future__ import annotations

import math
import os
import socket
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from seamgen.rl.config import PPOConfig, TrainConfig
from seamgen.rl.rollout import passes  # the gate of an evaluation record (re-exported: tune.objective.passes)
from seamgen.tune.profile import merge

BATCH_SIZES = (64, 128, 256, 512, 1024)
Q_CAP = 10.0  # cap of each quality ratio (a zero clearance would be infinite)
PENALTY_FACTOR = 2.0  # a trial that never passes costs twice its budget's wall time

_D = PPOConfig()
DEFAULT_PARAMS = {"net_width": _D.net_arch[0], "learning_rate": _D.learning_rate, "batch_size": _D.batch_size,
                  "gamma": _D.gamma, "n_epochs": _D.n_epochs, "clip_range": _D.clip_range}


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def suggest(trial) -> dict:
    """The trial's parameters from the search space (module docstring)."""
    return {"net_width": trial.suggest_int("net_width", 32, 256, log=True),
            "learning_rate": trial.suggest_float("learning_rate", 3e-5, 3e-3, log=True),
            "batch_size": trial.suggest_categorical("batch_size", BATCH_SIZES),
            "gamma": trial.suggest_float("gamma", 0.9, 0.99),
            "n_epochs": trial.suggest_int("n_epochs", 3, 20),
            "clip_range": trial.suggest_float("clip_range", 0.1, 0.3)}


def settings_of(params: dict, depth: int = len(_D.net_arch)) -> dict:
    """The profile settings (TrainConfig keys) of a trial's parameters."""
    return {"ppo": {"net_arch": [int(params["net_width"])] * depth, "learning_rate": float(params["learning_rate"]),
                    "batch_size": int(params["batch_size"]), "gamma": float(params["gamma"]),
                    "n_epochs": int(params["n_epochs"]), "clip_range": float(params["clip_range"])}}




def quality(rec: dict, process) -> float:
    """q of an evaluation record (module docstring)."""
    def ratio(a: float, b: float) -> float:
        return min(Q_CAP, a / b) if b > 0 else Q_CAP

    r = (ratio(rec["tracking_max_mm"], process.position_tolerance_mm) + ratio(rec["axis_max_deg"], process.axis_tolerance_deg)
         + ratio(process.clearance_mm, max(rec["min_clearance_mm"], 0.0)))
    return r / 3 + (0.0 if passes(rec, process) else 1.0)


def objective_value(gate_wall_s: float | None, wall_s: float, q: float) -> float:
    """J in seconds (module docstring)."""
    return (gate_wall_s if gate_wall_s is not None else PENALTY_FACTOR * wall_s) + q


@dataclass
class Watch:
    """The training's evaluation hook for one trial: finds the first evaluation of the
    final run of passing ones, reports the interim J to the pruner and prunes."""

    trial: object
    process: object
    timesteps: int
    gate_step: int | None = None
    gate_wall_s: float | None = None
    wall_s: float = 0.0
    last_step: int = 0
    evals: list = field(default_factory=list)  # [step, wall s, passed] of every evaluation

    def __call__(self, rec: dict, wall_s: float) -> None:
        import optuna

        n = int(rec["step"])
        self.wall_s, self.last_step = wall_s, n
        self.evals.append([n, round(wall_s, 3), passes(rec, self.process)])
        if not passes(rec, self.process):
            self.gate_step = self.gate_wall_s = None  # the gate must hold from t_gate on
        elif self.gate_step is None:
            self.gate_step, self.gate_wall_s = n, wall_s
        if n == 0:
            return  # the untrained policy: nothing to prune on (and nothing to project from)
        q = quality(rec, self.process)
        value = (self.gate_wall_s + q if self.gate_wall_s is not None
                 else PENALTY_FACTOR * wall_s * self.timesteps / n + q)
        self.trial.report(value, n)
        if self.trial.should_prune():
            self.attrs(self.trial)
            raise optuna.TrialPruned(f"interim J {value:.2f} s at step {n} is above the median")

    def attrs(self, trial) -> None:
        trial.set_user_attr("gate_step", self.gate_step)
        trial.set_user_attr("gate_wall_s", None if self.gate_wall_s is None else round(self.gate_wall_s, 3))
        trial.set_user_attr("train_wall_s", round(self.wall_s, 3))
        trial.set_user_attr("steps", self.last_step)
        trial.set_user_attr("evals", self.evals)


@dataclass
class TrialContext:
    """What every trial of one worker shares: the workcell, its scene and start
    configurations (the env settings are not tuned), the base settings, the budget."""

    wc: object
    scene: object
    starts: object
    base: dict  # TrainConfig keys of the base settings
    out: Path  # where the trials' temporary checkpoints go
    worker: str = field(default_factory=worker_id)
    log: Callable[[str], None] = lambda s: None


def run_trial(trial, ctx: TrialContext) -> float:
    """Train with the trial's settings and return J (module docstring)."""
    import optuna

    from seamgen.rl.train import train

    seen = trial.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED))
    trial.set_user_attr("worker", ctx.worker)
    trial.set_user_attr("seen", [t.number for t in seen])  # the finished trials the sampler drew on
    trial.set_user_attr("seen_workers", sorted({t.user_attrs.get("worker", "?") for t in seen}))
    params = suggest(trial)
    cfg = TrainConfig.model_validate(merge(ctx.base, settings_of(params)))
    process = ctx.wc.cell.process
    watch = Watch(trial, process, cfg.timesteps)
    ctx.out.mkdir(parents=True, exist_ok=True)
    try:
        with tempfile.TemporaryDirectory(dir=ctx.out, prefix=f".trial-{trial.number}-") as ckpt:
            res = train(ctx.wc, ctx.scene, ctx.starts, cfg, Path(ckpt), on_eval=watch)
    except optuna.TrialPruned:
        ctx.log(f"trial {trial.number} [{ctx.worker}] {describe(params)}: pruned at step {watch.last_step}")
        raise
    watch.attrs(trial)
    q = quality(res.best, process)
    value = objective_value(watch.gate_wall_s, res.wall_s, q)
    trial.set_user_attr("train_wall_s", round(res.wall_s, 3))
    trial.set_user_attr("steps", int(res.timesteps))
    trial.set_user_attr("q", round(q, 6))
    trial.set_user_attr("best_step", res.best.get("step"))
    trial.set_user_attr("best_eval", {k: res.best[k] for k in ("tracking_max_mm", "axis_max_deg", "min_clearance_mm",
                                                                "complete")})
    gate = (f"gate at step {watch.gate_step} ({watch.gate_wall_s:.2f} s)" if watch.gate_step is not None
            else f"no gate in {res.timesteps} steps")
    ctx.log(f"trial {trial.number} [{ctx.worker}] {describe(params)}: {gate}, q {q:.3f}, J {value:.2f} s")
    if not math.isfinite(value):
        raise ValueError(f"objective is not finite: {value}")
    return value


def describe(params: dict) -> str:
    return (f"width {params['net_width']}, lr {params['learning_rate']:.2e}, batch {params['batch_size']}, "
            f"gamma {params['gamma']:.3f}, epochs {params['n_epochs']}, clip {params['clip_range']:.2f}")
