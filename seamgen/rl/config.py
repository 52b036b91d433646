"""Frozen settings of the learning stage: reward weights, action scales, the environment,
PPO hyper-parameters and the training budget. Every number has a unit in its name or its
comment and a reason; docs/learn.md lists them with the measurements behind them."""

from __future__ import annotations

from typing import Literal, Optional

from pydantic import BaseModel, ConfigDict, Field

ActionKind = Literal["residual", "joint", "cartesian"]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class RewardWeights(_Frozen):
    """r = alive - distance·sat(d[mm]) - axis·sat(e[deg]) - clearance·Σ pen² - action_rate·Σ Δa²
    - joint_accel·Σ use²,
    plus `terminal` once on collision, joint limit or drift; sat(x) = x / (1 + x/knee)."""

    alive: float = 1.0  # per step: staying on the seam must beat ending the episode early
    distance: float = 1.0  # per mm of TCP-to-target distance (tolerance is ~0.5 mm)
    distance_knee_mm: float = 1.0  # ... saturating: a far-off TCP costs ≤ distance·knee per step
    axis: float = 0.5  # per degree of nozzle-axis error (rotation about the axis is free)
    axis_knee_deg: float = 2.0  # ... saturating like the distance (≤ 1 per step)
    clearance: float = 2.0  # per squared relative intrusion into the clearance margin, per part group
    action_rate: float = 0.05  # per Σ(Δaction²): smooth joint motion, no chatter
    # per Σ_j (joint acceleration use at the process speed)² between steps (rewards.accel_use:
    # |q''(s)| v² / a_j): a path the joints can run faster; 0.01 costs 0.16 a step at use 2 (4x the limit)
    joint_accel: float = 0.01
    terminal: float = -50.0  # once, on collision / joint limit / drift (≫ the 10-step value of alive at γ 0.9)
    clearance_buffer_mm: float = 5.0  # penalty starts this far outside the cell's clearance_mm


class ActionScales(_Frozen):
    """What one unit of action means. Scaled to what a seam needs (the joint limits are
    5-30x too coarse for a seam's 0.1 m/s and 0.2 rad/s), not to the robot's limits."""

    joint_rad_s: float = 0.25  # joint action: joint velocity per unit
    twist_lin_m_s: float = 0.15  # cartesian action: TCP velocity per unit (1.5x a 100 mm/s seam)
    twist_ang_rad_s: float = 0.6  # cartesian action: TCP angular velocity per unit
    residual_lin_m_s: float = 0.002  # residual: extra TCP velocity (≤ 0.1 mm offset per 50 ms step)
    residual_tilt_rad_s: float = 0.05  # residual: rate of the tilt offset (≈ 3 deg/s)
    residual_spin_rad_s: float = 0.6  # residual: rate of the rotation about the nozzle axis (≈ 34 deg/s)
    tilt_max_deg: float = 0.5  # residual: bound of the tilt offset (axis tolerance is 2 deg)
    tracker_gain: float = 1.0  # P gain of the tracker as a fraction of 1/dt (1 = deadbeat)
    tracker_iters: int = Field(2, ge=1)  # DLS iterations per step on the tracker's pose (1 = plain twist map)
    damping: float = 1e-3  # damped least squares: lambda (m, rad scale) for twist -> joint velocity


class EnvConfig(_Frozen):
    action: ActionKind = "residual"
    lookahead_mm: tuple[float, ...] = (10.0, 25.0, 50.0)  # look-ahead points, extrapolated past the seam end
    # sdf: the body's distance field culls, exact distances near the body (3.7-7.5x faster
    # than fcl per configuration in a batch, within 0.5 mm of it near contact); fcl: exact
    # FCL distances, one configuration at a time; bullet: pybullet (docs/learn.md)
    clearance_backend: Literal["fcl", "sdf", "bullet"] = "sdf"
    query_cap_mm: float = 50.0  # clearance features are capped here (pybullet slows sharply beyond ~5 cm)
    drift_mm: float = 10.0  # episode ends when the TCP is this far from the target
    axis_drift_deg: float = 10.0  # ... or the nozzle axis this far off
    start_noise_rad: float = 5e-4  # std of the joint noise at the episode start (training only)
    start_clearance_mm: float = 15.0  # start configuration: prefer candidates at least this clear
    start_spin_deg: Optional[float] = None  # force the start rotation about the nozzle axis (e.g. an existing program's)
    # v1: the 54 floats of the per-cell policies; v2 adds what long seams need (docs/learn.md,
    # "Observations"): the nozzle axis at the look-ahead points, the twist of the seam frame
    # about the nozzle axis left until the leg's end, the margins to both joint limits
    observation: Literal["v1", "v2"] = "v1"
    weights: RewardWeights = RewardWeights()
    scales: ActionScales = ActionScales()


class PPOConfig(_Frozen):
    """Defaults measured in the prototype on a KR 16 (docs/learn.md, "Training")."""

    # 64 envs x 32 steps (the same 2048-step rollout as the old 4 x 512): the batched env's
    # cost per call is mostly fixed, so wide batches are cheap; every setting of the sweep
    # reached the gate at the same step (docs/benchmarks.md, "Training throughput")
    n_envs: int = Field(64, ge=1)
    n_steps: int = Field(32, ge=8)  # per env
    batch_size: int = Field(256, ge=8)
    n_epochs: int = Field(10, ge=1)
    gamma: float = 0.9  # 0.9 beat 0.99 for every action space (~2x fewer steps)
    gae_lambda: float = 0.95
    learning_rate: float = 3e-4
    lr_final_fraction: float = 0.1  # annealed linearly to this fraction (a constant rate regressed)
    clip_range: float = Field(0.2, gt=0)  # fixed: the clip range; adaptive: its start value
    # adaptive: after each update the clip range is scaled ×1.5 / ÷1.5 when the approximate KL is
    # below ½× / above 2× clip_target_kl, within 0.05-0.4 (seamgen.rl.aclip; docs/learn.md)
    clip_mode: Literal["fixed", "adaptive"] = "fixed"
    clip_target_kl: float = Field(0.01, gt=0)  # adaptive: the KL per update it steers to
    ent_coef: float = 0.0
    log_std_init: float = -1.0
    net_arch: tuple[int, ...] = (64, 64)


class TrainConfig(_Frozen):
    timesteps: int = Field(40_000, ge=1)  # default budget (docs/learn.md: door_inner in < 5 min)
    seed: int = 0
    eval_every: int = Field(8192, ge=1)  # steps between deterministic evaluations
    checkpoint_every: int = Field(8192, ge=1)  # steps between resumable checkpoints
    torch_threads: int = Field(1, ge=1)  # the gradient phase is small: one thread per core is fastest
    ppo: PPOConfig = PPOConfig()
    env: EnvConfig = EnvConfig()


class PretrainConfig(_Frozen):
    """`seamgen pretrain`: one policy trained on many generated tasks (seamgen.pretrain,
    docs/learn.md "Generalists"). `train` holds the PPO and env settings; its `timesteps`,
    `eval_every` and `checkpoint_every` are not used (the budget is counted here)."""

    robot: Literal["kr16"] = "kr16"  # the task generator places a KR 16
    tool: Literal["gun", "lance"] = "gun"  # gun: the default sealing gun; lance: the cranked lance
    families: Optional[tuple[str, ...]] = None  # default: every family of the tool
    train_per_family: int = Field(8, ge=1)  # tasks of the train split per family
    val_per_family: int = Field(2, ge=1)  # tasks of the validation split per family
    tasks_per_round: int = Field(4, ge=1)  # tasks trained side by side (ppo.n_envs split evenly)
    round_steps: int = Field(8192, ge=1)  # env steps between task draws (a multiple of the rollout)
    timesteps: int = Field(262_144, ge=1)  # the whole budget
    eval_every_rounds: int = Field(4, ge=1)  # validation (every validation task) every this many rounds
    # curriculum: the draw starts from the shortest `curriculum_start` share of the pool (by
    # seam length) and widens linearly to all of it at `curriculum_full` of the budget
    curriculum_start: float = Field(0.4, gt=0, le=1)
    curriculum_full: float = Field(0.6, ge=0, le=1)
    seed: int = 0
    train: TrainConfig = TrainConfig()
