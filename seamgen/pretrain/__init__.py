"""`seamgen pretrain`: one PPO policy trained on many generated tasks of one robot and tool —
a generalist, meant to seal bodies it never saw (docs/learn.md, "Generalists").

The pool: `train_per_family` tasks of each family of the tool from the train split of the
task seeds and `val_per_family` from the validation split (seamgen.tasks.pool; written once
as cell folders under $SEAMGEN_CACHE/tasks). The example cells are never in it.

Training is `seamgen learn`'s PPO (the same settings, VecNormalize, safe checkpoints) on a
`TaskMixEnv`: `tasks_per_round` tasks side by side, `ppo.n_envs / tasks_per_round` envs
each. Every `round_steps` steps a new set of tasks is drawn, seeded by (seed, round), from
the curriculum's share of the pool: the shortest seams first, widening to the whole pool.
One `learn` call covers the whole budget, so the learning-rate schedule is the global one.

Every `eval_every_rounds` rounds (and at the start and the end) the deterministic policy
runs every validation task (`batch_eval`, env-side figures) and each task gets the gate of
`seamgen tune` (complete, tracking, axis, clearance within the task's tolerances). The best
checkpoint is the one with the highest validation pass rate (then the higher mean return).
A checkpoint (last/) is written at every round boundary; `resume` continues from it.

The result is a policy bundle (seamgen.rl.bundle) whose meta.json has a `generalist` block:
robot, tool (and its geometry), families, the pool's task names, the budget, the curve of
validation pass rates and the best checkpoint's per-task scores."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from seamgen.errors import PolicyError
from seamgen.files import atomic_write_json
from seamgen.rl.config import PretrainConfig

TOOLS = {"gun": "gun", "lance": "cranked lance"}  # PretrainConfig.tool -> Family.tool
Log = Callable[[str], None]


def families_of(cfg: PretrainConfig) -> list[str]:
    from seamgen.errors import CellError
    from seamgen.tasks import FAMILIES

    tool = TOOLS[cfg.tool]
    names = list(cfg.families) if cfg.families else [n for n, f in FAMILIES.items() if f.tool == tool]
    for n in names:
        if n not in FAMILIES:
            raise CellError(f"unknown task family {n!r} (families: {', '.join(FAMILIES)})", "--families")
        if FAMILIES[n].tool != tool:
            raise CellError(f"family {n!r} is sealed with the {FAMILIES[n].tool}, not the {tool}", "--families")
    return names


@dataclass
class TaskEnv:
    """One task of the pool, built: its workcell, scene, start configurations, env."""

    name: str
    family: str
    wc: object
    env: object  # BatchSeamEnv
    length_m: float


def build_task(task, cfg: PretrainConfig, n_envs: int | None = None) -> TaskEnv:
    """n_envs None: one env per leg (a validation task, `batch_eval`)."""
    from seamgen.plan.stage import make_scene
    from seamgen.rl.batch import BatchSeamEnv
    from seamgen.rl.env import start_configs
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, task.cell)
    scene = make_scene(wc)
    env_cfg = cfg.train.env
    starts = start_configs(wc, scene, env_cfg)
    env = BatchSeamEnv(wc, starts, n_envs or len(wc.legs), env_cfg, scene=scene)
    return TaskEnv(task.name, task.family, wc, env, float(sum(leg.length for leg in wc.legs)))


def validate(model, vecnorm, tasks: list[TaskEnv]) -> dict:
    """Every validation task once, deterministically: per task the env-side figures and the
    gate; the pass rate overall and per family, the mean return."""
    from seamgen.rl.rollout import batch_eval, passes, sb3_batch_policy

    policy = sb3_batch_policy(model, vecnorm)
    per = {}
    for t in tasks:
        rec = batch_eval(t.env, policy)
        per[t.name] = {"family": t.family, "pass": bool(passes(rec, t.wc.cell.process)),
                       "return": round(float(rec["return"]), 3),
                       "tracking_max_mm": round(float(rec["tracking_max_mm"]), 4),
                       "axis_max_deg": round(float(rec["axis_max_deg"]), 3),
                       "min_clearance_mm": round(float(rec["min_clearance_mm"]), 2),
                       "failures": list(rec["failures"])}
    fams = sorted({v["family"] for v in per.values()})
    return {"pass_rate": round(float(np.mean([v["pass"] for v in per.values()])), 4),
            "mean_return": round(float(np.mean([v["return"] for v in per.values()])), 3),
            "families": {f: round(float(np.mean([v["pass"] for v in per.values() if v["family"] == f])), 4)
                         for f in fams},
            "tasks": per}


def draw(pool: list[TaskEnv], cfg: PretrainConfig, rnd: int) -> list[int]:
    """The pool indices trained in round `rnd` (curriculum, seeded by (seed, rnd))."""
    rounds = max(1, math.ceil(cfg.timesteps / cfg.round_steps))
    p = rnd / rounds
    share = 1.0 if cfg.curriculum_full <= 0 else min(1.0, cfg.curriculum_start + (1 - cfg.curriculum_start)
                                                     * p / cfg.curriculum_full)
    order = sorted(range(len(pool)), key=lambda k: (pool[k].length_m, pool[k].name))
    n = min(len(pool), max(cfg.tasks_per_round, math.ceil(share * len(pool))))
    rng = np.random.default_rng([cfg.seed, rnd])
    k = min(cfg.tasks_per_round, n)
    picked = list(rng.choice(n, size=k, replace=False))
    while len(picked) < cfg.tasks_per_round:  # a pool smaller than a round: repeat tasks
        picked.append(int(rng.integers(n)))
    return [order[i] for i in picked]


@dataclass
class PretrainResult:
    bundle: Path
    timesteps: int
    wall_s: float
    steps_per_s: float
    best: dict
    history: list[dict] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def check_config(cfg: PretrainConfig) -> int:
    """Refuse settings that cannot run (bad input, before anything is built); the envs per
    task."""
    families_of(cfg)
    p = cfg.train.ppo
    if p.n_envs % cfg.tasks_per_round:
        raise PolicyError(f"ppo.n_envs {p.n_envs} is not a multiple of tasks_per_round {cfg.tasks_per_round}",
                          "--tasks-per-round")
    rollout = p.n_envs * p.n_steps
    if cfg.round_steps % rollout:
        raise PolicyError(f"round_steps {cfg.round_steps} is not a multiple of the rollout ({p.n_envs} envs × "
                          f"{p.n_steps} steps = {rollout})", "--round-steps")
    return p.n_envs // cfg.tasks_per_round


def pretrain(cfg: PretrainConfig, out: Path, ckpt_dir: Path, resume: bool = False, log: Log = lambda s: None,
             progress: Callable[[int, int, str], None] | None = None) -> PretrainResult:
    """Train the generalist (module docstring) and write its bundle at `out`."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from seamgen.rl.aclip import AdaptiveClipPPO
    from seamgen.rl.bundle import load_weights_into, make_meta, read_obs_stats, read_weights, robot_hash, save_bundle
    from seamgen.rl.bundle import vecnormalize_from_stats
    from seamgen.rl.taskmix import TaskMixEnv
    from seamgen.rl.train import BEST, LAST, MODEL, STATE, VECNORM, last_checkpoint, ppo_kwargs, save_checkpoint
    from seamgen.rl.train import model_state, restore_model_state
    from seamgen.tasks.pool import pool as task_pool

    ckpt_dir = Path(ckpt_dir)
    state = None
    if resume:
        last = last_checkpoint(ckpt_dir)
        if last is None:
            raise PolicyError("nothing to resume: no checkpoint of this pretraining", ckpt_dir)
        try:
            state = json.loads((last / STATE).read_text())
            saved = PretrainConfig.model_validate(state["pretrain"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise PolicyError(f"unreadable checkpoint state: {type(e).__name__}: {e}", last / STATE) from None
        cfg = saved.model_copy(update={"timesteps": max(cfg.timesteps, saved.timesteps)})
    per_task = check_config(cfg)
    names = families_of(cfg)
    torch.set_num_threads(cfg.train.torch_threads)
    t_setup = time.perf_counter()
    train_tasks, skipped = task_pool(names, "train", cfg.train_per_family, log=log)
    val_tasks, skipped_val = task_pool(names, "validation", cfg.val_per_family, log=log)
    if not train_tasks or not val_tasks:
        raise PolicyError(f"no reachable task of {', '.join(names)} in the {'train' if not train_tasks else 'validation'}"
                          " split", "--families")
    log(f"pool: {len(train_tasks)} train and {len(val_tasks)} validation tasks of {', '.join(names)}"
        + (f"; skipped (unreachable): {', '.join(skipped + skipped_val)}" if skipped or skipped_val else ""))
    pool = [build_task(t, cfg, per_task) for t in train_tasks]
    val = [build_task(t, cfg) for t in val_tasks]
    setup_s = time.perf_counter() - t_setup
    log(f"tasks built in {setup_s:.1f} s")

    mix = TaskMixEnv([pool[k].env for k in draw(pool, cfg, 0)])
    venv = VecMonitor(mix)
    tc = cfg.train
    algo = AdaptiveClipPPO if tc.ppo.clip_mode == "adaptive" else PPO
    if state is not None:
        vecnorm = vecnormalize_from_stats(read_obs_stats(last / VECNORM), venv, last / VECNORM)
        model = algo("MlpPolicy", vecnorm, **ppo_kwargs(tc))
        load_weights_into(model.policy, read_weights(last / MODEL), last / MODEL)
        model.policy.set_training_mode(True)
        restore_model_state(model, state["model"])
    else:
        vecnorm = VecNormalize(venv, gamma=tc.ppo.gamma, clip_obs=10.0)
        model = algo("MlpPolicy", vecnorm, **ppo_kwargs(tc))
    history: list[dict] = state["history"] if state else []
    best: dict = state["best"] if state else {}
    wall_before = float(state["wall_s"]) if state else 0.0
    t0 = time.perf_counter()
    rounds_done = {"n": int(model.num_timesteps) // cfg.round_steps}

    def wall() -> float:
        return wall_before + time.perf_counter() - t0

    def evaluate() -> None:
        nonlocal best
        n = int(model.num_timesteps)
        rec = {"step": n, "wall_s": round(wall(), 2), **validate(model, vecnorm, val)}
        history.append(rec)
        if not best or (rec["pass_rate"], rec["mean_return"]) > (best["pass_rate"], best["mean_return"]):
            save_checkpoint(ckpt_dir / BEST, model, vecnorm)
            best = rec
        log(f"step {n}: validation pass rate {rec['pass_rate']:.2f} "
            f"({', '.join(f'{f} {v:.2f}' for f, v in rec['families'].items())}), mean return {rec['mean_return']:.1f}")

    def checkpoint() -> None:
        st = {"num_timesteps": int(model.num_timesteps), "wall_s": wall(), "history": history, "best": best,
              "pretrain": cfg.model_dump(mode="json"), "model": model_state(model)}
        save_checkpoint(ckpt_dir / LAST, model, vecnorm, st)

    def start_round(rnd: int) -> None:
        mix.set_tasks([pool[k].env for k in draw(pool, cfg, rnd)])
        venv.seed(cfg.seed + rnd * mix.num_envs)
        model._last_obs = vecnorm.reset()
        model._last_episode_starts = np.ones(mix.num_envs, bool)

    class Rounds(BaseCallback):
        def _on_training_start(self) -> None:
            start_round(rounds_done["n"])
            if not history:
                evaluate()

        def _on_rollout_start(self) -> None:
            rnd = int(self.num_timesteps) // cfg.round_steps
            if rnd != rounds_done["n"]:
                rounds_done["n"] = rnd
                if rnd % cfg.eval_every_rounds == 0:
                    evaluate()
                checkpoint()
                start_round(rnd)

        def _on_step(self) -> bool:
            if progress is not None and self.num_timesteps % 1024 < self.training_env.num_envs:
                progress(int(self.num_timesteps), cfg.timesteps, f"round {rounds_done['n']}")
            return True

    remaining = cfg.timesteps - int(model.num_timesteps)
    resumed_from = int(model.num_timesteps) if state else None
    if remaining > 0:
        model.learn(remaining, callback=Rounds(), reset_num_timesteps=state is None)
    if not history or history[-1]["step"] != int(model.num_timesteps):
        evaluate()
    checkpoint()
    session = time.perf_counter() - t0
    steps = int(model.num_timesteps) - (resumed_from or 0)
    ref = pool[0]
    gen = {
        "robot": cfg.robot, "robot_hash": robot_hash(ref.wc.robot.resolved_urdf), "tool": cfg.tool,
        "tool_geometry": ref.wc.cell.tool.model_dump(mode="json"),
        "families": names, "train_tasks": [t.name for t in pool], "validation_tasks": [t.name for t in val],
        "skipped": skipped + skipped_val, "pretrain": cfg.model_dump(mode="json"),
        "budget": {"timesteps": int(model.num_timesteps), "wall_s": round(wall(), 1), "setup_s": round(setup_s, 1)},
        "curve": [[h["step"], h["wall_s"], h["pass_rate"], h["mean_return"]] for h in history],
        "best": best,
    }
    train_fig = {"timesteps": int(model.num_timesteps), "wall_s": round(wall(), 2),
                 "steps_per_s": round(steps / session, 1) if session > 0 else 0.0, "best_step": best.get("step"),
                 "resumed_from": resumed_from, "source": "pretrain"}
    meta = make_meta(ref.wc, ref.env, tc, ref.env.starts, cfg.seed, train_fig)
    meta["inputs"] = {}  # a generalist is not tied to one cell's inputs
    meta["legs"], meta["starts"] = [], []
    meta["generalist"] = gen
    bundle = save_bundle(Path(out), ckpt_dir / BEST / MODEL, ckpt_dir / BEST / VECNORM, meta)
    atomic_write_json(ckpt_dir / "history.json", history)
    return PretrainResult(bundle, int(model.num_timesteps), wall(), train_fig["steps_per_s"], best, history,
                          skipped + skipped_val)

