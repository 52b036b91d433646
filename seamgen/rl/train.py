"""PPO training of the moving-target agent (`train`); `seamgen learn`'s flow around it is
seamgen.rl.learn.

Set-up (docs/learn.md): SB3 PPO on `DummyVecEnv` (several envs in one process, one
torch thread) wrapped in `VecNormalize`. A callback evaluates the deterministic policy
every `eval_every` steps on every leg and keeps the best checkpoint by return, writes a
resumable checkpoint every `checkpoint_every` steps, logs each reward term and reports
progress. Checkpoints are taken at rollout starts, i.e. after the gradient step of the
previous rollout, so a resumed run repeats no update and loses at most one interval.

Checkpoint folder layout (`ckpt_dir`): last/ (model.safetensors, vecnormalize.json,
state.json), best/ (model.safetensors, vecnormalize.json), bundle/ (the finished policy
bundle). Like a bundle (seamgen.rl.bundle) a checkpoint holds no pickle: weights and Adam
state in safetensors, the VecNormalize statistics in JSON, and what SB3 would pickle into
model.zip that a resumed run needs (step and update counters, episode buffers, the
adaptive clip range's state) in state.json's "model" block; a resumed run rebuilds PPO
from the settings and loads these into it."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from seamgen.errors import PolicyError
from seamgen.files import atomic_write_json, staged_dir
from seamgen.rl.bundle import LEGACY_MODEL, LEGACY_VECNORM, OBSNORM, WEIGHTS
from seamgen.rl.config import TrainConfig
from seamgen.rl.env import SeamEnv
from seamgen.rl.rollout import batch_eval, passes, quick_eval, sb3_batch_policy, sb3_policy

LAST, BEST, STATE = "last", "best", "state.json"
MODEL, VECNORM = WEIGHTS, OBSNORM  # the file names of a checkpoint (those of a bundle)
PROGRESS_EVERY = 512  # steps between progress reports

Progress = Callable[[int, int, str], None]  # (steps done, steps total, status text)
# called after every periodic evaluation with its history record and the training wall
# seconds so far (seamgen tune's pruner); an exception it raises ends the training
EvalHook = Callable[[dict, float], None]


@dataclass
class TrainResult:
    model: object  # the best checkpoint's policy (SB3 ActorCriticPolicy, rebuilt: `predict`)
    vecnorm: object  # its frozen observation statistics (bundle.ObsNormalizer: `normalize_obs`)
    best_dir: Path
    timesteps: int
    wall_s: float  # all sessions of this run (a resumed run adds up)
    steps_per_s: float  # this session
    best: dict
    history: list[dict] = field(default_factory=list)
    resumed_from: Optional[int] = None
    init_from: Optional[str] = None
    clip: Optional[dict] = None  # the clip range's mode, target and history (seamgen.rl.aclip.clip_summary)
    budget_s: Optional[float] = None  # the wall budget it ran under, if any
    stopped_at_budget: bool = False
    stopped_at_gate: bool = False  # until_gate: stopped at the first evaluation that passed the gate

    def figures(self) -> dict:
        """The `train` block of metrics.json and meta.json."""
        return {"timesteps": int(self.timesteps), "wall_s": round(self.wall_s, 2), "steps_per_s": round(self.steps_per_s, 1),
                "best_step": self.best.get("step"), "best_eval": {k: v for k, v in self.best.items() if k != "step"},
                "eval_terms": [[h["step"], h.get("terms", {})] for h in self.history],
                "resumed_from": self.resumed_from, "init_from": self.init_from,
                **({"clip": self.clip} if self.clip is not None else {}),
                **({"budget_s": self.budget_s, "stopped_at_budget": self.stopped_at_budget}
                   if self.budget_s is not None else {}),
                **({"stopped_at_gate": True} if self.stopped_at_gate else {}),
                "curve": [[h["step"], round(h["return"], 3), round(h["tracking_mean_mm"], 5), round(h["min_clearance_mm"], 2)]
                          for h in self.history]}


def _round(d: dict) -> dict:
    return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in d.items()}


def make_venv(wc, scene, starts, cfg: TrainConfig, n_envs: int):
    """The training envs: one BatchSeamEnv stepping all n_envs in one batch (VecMonitor
    reports the episodes); with the pybullet clearance back end, which has no batched query,
    SeamEnvs in SB3's DummyVecEnv."""
    from stable_baselines3.common.vec_env import VecMonitor

    if cfg.env.clearance_backend == "bullet":
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        return DummyVecEnv([lambda: Monitor(SeamEnv(wc, starts, cfg.env, scene=scene)) for _ in range(n_envs)])
    from seamgen.rl.batch import BatchSeamEnv

    return VecMonitor(BatchSeamEnv(wc, starts, n_envs, cfg.env, scene=scene))


def make_eval_env(wc, scene, starts, cfg: TrainConfig):
    """The periodic evaluation's env: a BatchSeamEnv with one env per leg (all legs in one
    batch), a SeamEnv with the pybullet back end."""
    if cfg.env.clearance_backend == "bullet":
        return SeamEnv(wc, starts, cfg.env, scene=scene)
    from seamgen.rl.batch import BatchSeamEnv

    return BatchSeamEnv(wc, starts, len(wc.legs), cfg.env, scene=scene)


def ppo_kwargs(cfg: TrainConfig) -> dict:
    from stable_baselines3.common.utils import LinearSchedule

    from seamgen.rl.aclip import AdaptiveClip

    p = cfg.ppo
    arch = list(p.net_arch)
    clip = AdaptiveClip(p.clip_range, p.clip_target_kl) if p.clip_mode == "adaptive" else p.clip_range
    return dict(
        learning_rate=LinearSchedule(p.learning_rate, p.learning_rate * p.lr_final_fraction, 1.0),
        n_steps=p.n_steps, batch_size=p.batch_size, n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda,
        clip_range=clip, ent_coef=p.ent_coef, seed=cfg.seed, device="cpu", verbose=0,
        policy_kwargs=dict(log_std_init=p.log_std_init, net_arch=dict(pi=arch, vf=arch)),
    )


def save_checkpoint(dest: Path, model, vecnorm, state: dict | None = None) -> None:
    from seamgen.rl.bundle import save_obs_stats, save_weights

    with staged_dir(dest) as tmp:
        save_weights(tmp / MODEL, model.policy)
        save_obs_stats(tmp / VECNORM, vecnorm)
        if state is not None:
            atomic_write_json(tmp / STATE, state)


def _plain(x):
    """numpy scalars (a VecMonitor's episode records) as JSON numbers."""
    return x.item() if isinstance(x, np.generic) else x


def model_state(model) -> dict:
    """What a resumed run needs of the PPO object besides its weights and its settings:
    SB3 pickles these into model.zip's "data"; here they are plain JSON."""
    from seamgen.rl.aclip import adaptive_clip

    ac = adaptive_clip(model)
    return {"num_timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates),
            "episode_num": int(model._episode_num), "progress_remaining": float(model._current_progress_remaining),
            "ep_info_buffer": [{k: _plain(v) for k, v in e.items()} for e in (model.ep_info_buffer or ())],
            "ep_success_buffer": [_plain(v) for v in (model.ep_success_buffer or ())],
            "clip": None if ac is None else {"value": ac.value, "history": list(ac.history), "kls": list(ac.kls)}}


def restore_model_state(model, st: dict) -> None:
    from collections import deque

    from seamgen.rl.aclip import adaptive_clip

    model.num_timesteps = int(st["num_timesteps"])
    model._n_updates = int(st["n_updates"])
    model._episode_num = int(st["episode_num"])
    model._current_progress_remaining = float(st["progress_remaining"])
    model.ep_info_buffer = deque(st["ep_info_buffer"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(st["ep_success_buffer"], maxlen=model._stats_window_size)
    ac = adaptive_clip(model)
    if ac is not None and st.get("clip"):
        ac.value, ac.history, ac.kls = float(st["clip"]["value"]), list(st["clip"]["history"]), list(st["clip"]["kls"])


def last_checkpoint(ckpt_dir: Path) -> Path | None:
    """The newest complete checkpoint (a kill between the two renames of staged_dir leaves
    it under its .old name)."""
    cands = [ckpt_dir / LAST] + sorted(ckpt_dir.glob(f".{LAST}.old.*"))
    for c in cands:
        if (c / STATE).is_file() and (c / MODEL).is_file() and (c / VECNORM).is_file():
            return c
    return None


def _legacy_checkpoint(ckpt_dir: Path) -> Path | None:
    """A checkpoint written by seamgen before the safe format (model.zip + pickle)."""
    for c in [ckpt_dir / LAST] + sorted(ckpt_dir.glob(f".{LAST}.old.*")):
        if (c / STATE).is_file() and ((c / LEGACY_MODEL).is_file() or (c / LEGACY_VECNORM).is_file()):
            return c
    return None


def _callback(trainer: "_Trainer"):
    from stable_baselines3.common.callbacks import BaseCallback

    class LearnCallback(BaseCallback):
        def _on_training_start(self) -> None:
            trainer.session_t0 = time.perf_counter()
            trainer.session_steps0 = self.num_timesteps
            if not trainer.history:
                trainer.evaluate(self.model)

        def _on_rollout_start(self) -> None:
            n = self.num_timesteps
            if n - trainer.last_eval >= trainer.cfg.eval_every:
                trainer.evaluate(self.model)
            if n - trainer.last_ckpt >= trainer.cfg.checkpoint_every:
                trainer.checkpoint(self.model)

        def _on_step(self) -> bool:
            if trainer.stopped_at_gate:
                return False  # until_gate: the best checkpoint passes the gate, nothing left to learn
            if trainer.budget_s is not None and trainer.wall() >= trainer.budget_s:
                trainer.stopped_at_budget = True
                return False  # the wall budget (a fine-tune's): the training ends with an evaluation
            for info in self.locals.get("infos", ()):
                trainer.dist.append(info["distance"])
                for k, v in info["terms"].items():
                    trainer.terms[k] = trainer.terms.get(k, 0.0) + v
                trainer.term_n += 1
            if self.num_timesteps - trainer.last_report >= PROGRESS_EVERY:
                trainer.report(self.num_timesteps)
            return True

        def _on_rollout_end(self) -> None:
            if trainer.term_n:
                for k, v in trainer.terms.items():
                    self.logger.record(f"reward/{k}", v / trainer.term_n)
                self.logger.record("track/distance_mm", 1e3 * float(np.mean(trainer.dist)))
            trainer.terms, trainer.term_n = {}, 0

        def _on_training_end(self) -> None:
            if trainer.last_eval != self.num_timesteps:
                trainer.evaluate(self.model)
            trainer.checkpoint(self.model)

    return LearnCallback()


class _Trainer:
    def __init__(self, cfg: TrainConfig, ckpt_dir: Path, eval_env, vecnorm, progress: Progress | None,
                 on_eval: EvalHook | None = None, budget_s: float | None = None, gate=None):
        self.cfg, self.ckpt_dir, self.eval_env, self.vecnorm = cfg, ckpt_dir, eval_env, vecnorm
        self.progress, self.on_eval = progress, on_eval
        self.budget_s, self.stopped_at_budget = budget_s, False
        self.gate, self.stopped_at_gate = gate, False  # gate: the cell's process settings (until_gate)
        self.history: list[dict] = []
        self.best: dict = {}
        self.last_eval = self.last_ckpt = self.last_report = 0
        self.wall_before = 0.0
        self.session_t0 = time.perf_counter()
        self.session_steps0 = 0
        self.dist: list[float] = []
        self.terms: dict[str, float] = {}
        self.term_n = 0
        self.status = ""

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self.session_t0

    def evaluate(self, model) -> None:
        n = int(model.num_timesteps)
        if isinstance(self.eval_env, SeamEnv):
            fig = quick_eval(self.eval_env, sb3_policy(model, self.vecnorm))
        else:
            fig = batch_eval(self.eval_env, sb3_batch_policy(model, self.vecnorm))
        rec = _round({"step": n, **{k: v for k, v in fig.items() if k not in ("failures", "terms")}})
        rec["failures"] = fig["failures"]
        rec["terms"] = _round(fig["terms"])  # summed reward terms of the evaluation episode(s)
        self.history.append(rec)
        self.last_eval = n
        if not self.best or rec["return"] > self.best["return"] + 1e-9:
            save_checkpoint(self.ckpt_dir / BEST, model, self.vecnorm)
            self.best = rec
            self.stopped_at_gate = self.gate is not None and passes(rec, self.gate)
        self.status = (f"eval: track {rec['tracking_mean_mm']:.3f}/{rec['tracking_max_mm']:.3f} mm, "
                       f"axis {rec['axis_max_deg']:.2f}°, clear {rec['min_clearance_mm']:.1f} mm"
                       + ("" if rec["complete"] else f", {'/'.join(rec['failures'])}"))
        self.report(n)
        if self.on_eval is not None:
            self.on_eval(rec, self.wall())

    def checkpoint(self, model) -> None:
        n = int(model.num_timesteps)
        state = {"num_timesteps": n, "total": self.cfg.timesteps, "wall_s": self.wall(), "history": self.history,
                 "best": self.best, "last_eval": self.last_eval, "config": self.cfg.model_dump(mode="json"),
                 "model": model_state(model)}
        save_checkpoint(self.ckpt_dir / LAST, model, self.vecnorm, state)
        self.last_ckpt = n

    def report(self, n: int) -> None:
        self.last_report = n
        if self.progress is None:
            return
        train = f"train track {1e3 * float(np.mean(self.dist[-2048:])):.3f} mm" if self.dist else ""
        self.dist = self.dist[-2048:]
        self.progress(n, self.cfg.timesteps, " | ".join(x for x in (train, self.status) if x))


def train(wc, scene, starts, cfg: TrainConfig, ckpt_dir: Path, resume: bool = False, init_from=None,
          progress: Progress | None = None, tensorboard: str | Path | None = None,
          on_eval: EvalHook | None = None, budget_s: float | None = None, until_gate: bool = False) -> TrainResult:
    """Train PPO on the workcell's legs. resume: continue from ckpt_dir's last checkpoint
    (its settings win); init_from: a Bundle whose weights and observation statistics
    start this run (brown-field warm start); on_eval: see EvalHook; budget_s: stop once the
    training wall (evaluations included, set-up not) reaches it, whatever the steps left;
    until_gate: stop at the first evaluation that is the best so far and passes the env-side
    gate (rollout.passes on the cell's process tolerances) - a fine-tune needs no more."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from seamgen.rl.aclip import AdaptiveClipPPO, clip_summary
    from seamgen.rl.bundle import load_weights_into, read_obs_stats, read_weights, vecnormalize_from_stats

    torch.set_num_threads(cfg.torch_threads)
    ckpt_dir = Path(ckpt_dir)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    state = None
    if resume:
        last = last_checkpoint(ckpt_dir)
        if last is None:
            old = _legacy_checkpoint(ckpt_dir)
            if old is not None:
                raise PolicyError(f"checkpoint written by an older seamgen ({LEGACY_MODEL} + {LEGACY_VECNORM}, pickles): "
                                  "it is not resumed; start the run again without --resume", old)
            raise PolicyError("nothing to resume: no checkpoint of this run", ckpt_dir)
        try:
            state = json.loads((last / STATE).read_text())
            state["model"]["num_timesteps"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise PolicyError(f"unreadable checkpoint state: {type(e).__name__}: {e}", last / STATE) from None
        cfg = TrainConfig.model_validate({**state["config"], "timesteps": max(cfg.timesteps, state["total"])})
    algo = AdaptiveClipPPO if cfg.ppo.clip_mode == "adaptive" else PPO  # the adaptive clip steps after each update
    venv = make_venv(wc, scene, starts, cfg, cfg.ppo.n_envs)
    eval_env = make_eval_env(wc, scene, starts, cfg)
    tb = None
    if tensorboard is not None:
        try:
            import tensorboard as _  # noqa: F401
        except ImportError:
            raise PolicyError("TensorBoard logs need the tensorboard package (pip install tensorboard)") from None
        tb = str(tensorboard)
    if state is not None:  # PPO rebuilt from the settings, then the checkpoint's weights and counters
        vecnorm = vecnormalize_from_stats(read_obs_stats(last / VECNORM), venv, last / VECNORM)
        model = algo("MlpPolicy", vecnorm, tensorboard_log=tb, **ppo_kwargs(cfg))
        load_weights_into(model.policy, read_weights(last / MODEL), last / MODEL)
        model.policy.set_training_mode(True)
        restore_model_state(model, state["model"])
        venv.seed(cfg.seed + int(model.num_timesteps))
    else:
        if init_from is not None:
            vecnorm = vecnormalize_from_stats(init_from.obs_stats(), venv, init_from.obsnorm_path)
            vecnorm.training, vecnorm.norm_reward = True, True
        else:
            vecnorm = VecNormalize(venv, gamma=cfg.ppo.gamma, clip_obs=10.0)
        model = algo("MlpPolicy", vecnorm, tensorboard_log=tb, **ppo_kwargs(cfg))
        if init_from is not None:
            sd, opt = init_from.weights()
            params = {"policy": sd, **({"policy.optimizer": opt} if opt is not None else {})}
            try:
                model.set_parameters(params, exact_match=opt is not None, device="cpu")
            except Exception as e:
                raise PolicyError(f"cannot warm-start from this policy: {type(e).__name__}: "
                                  f"{str(e).splitlines()[0] if str(e) else ''}", init_from.path) from None
    trainer = _Trainer(cfg, ckpt_dir, eval_env, vecnorm, progress, on_eval, budget_s,
                       wc.cell.process if until_gate else None)
    resumed_from = None
    if state is not None:
        trainer.history, trainer.best = state["history"], state["best"]
        trainer.wall_before = float(state["wall_s"])
        trainer.last_eval = int(state.get("last_eval", state["num_timesteps"]))
        trainer.last_ckpt = trainer.last_report = resumed_from = int(state["num_timesteps"])
    remaining = cfg.timesteps - int(model.num_timesteps)
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(remaining, callback=_callback(trainer), reset_num_timesteps=state is None, tb_log_name="ppo")
    session = time.perf_counter() - t0
    steps = int(model.num_timesteps) - (resumed_from or 0)
    clip = clip_summary(model, cfg.ppo.clip_range)
    venv.close()
    best_model, best_vecnorm = load_checkpoint_policy(ckpt_dir / BEST, model, cfg)
    return TrainResult(best_model, best_vecnorm, ckpt_dir / BEST, int(model.num_timesteps), trainer.wall(),
                       steps / session if session > 0 else 0.0, trainer.best, trainer.history, resumed_from,
                       str(init_from.path) if init_from is not None else None, clip, budget_s,
                       trainer.stopped_at_budget, trainer.stopped_at_gate)


def load_checkpoint_policy(folder: Path, model, cfg: TrainConfig):
    """(policy, frozen ObsNormalizer) of a checkpoint folder (best/): the network rebuilt
    like the training model's (its spaces, cfg.ppo), the saved weights loaded into it."""
    from seamgen.rl.bundle import ObsNormalizer, build_policy, load_weights_into, read_obs_stats, read_weights

    act = model.action_space
    policy = build_policy(model.observation_space.shape, act.shape, float(act.low.min()), float(act.high.max()),
                          cfg.ppo.model_dump(mode="json"))
    load_weights_into(policy, read_weights(folder / MODEL), folder / MODEL)
    return policy, ObsNormalizer(read_obs_stats(folder / VECNORM))
