"""Reward terms as pure functions of arrays (SI units in, dimensionless reward out).

Each returns a number ≤ 0 except `alive`; `step_reward` sums them and returns the terms so
the environment can log every one."""

from __future__ import annotations

import numpy as np

from seamgen.units import DEG, MM


def saturating(x: float, knee: float) -> float:
    """x / (1 + x/knee): slope 1 at 0, bounded by `knee` (knee ≤ 0: plain x). Keeps the
    precision signal near zero error while a far-off state costs at most `knee` per step,
    so that surviving beats ending the episode even before the agent tracks well."""
    return x if knee <= 0 else x / (1.0 + x / knee)


def distance_term(distance_m: float, weight_per_mm: float, knee_mm: float = 0.0) -> float:
    """-a · TCP-to-target distance in mm (saturating beyond ~knee_mm)."""
    return -weight_per_mm * saturating(float(distance_m) / MM, knee_mm)


def axis_term(axis_error_rad: float, weight_per_deg: float, knee_deg: float = 0.0) -> float:
    """-b · angle between the nozzle axis and the reference axis in degrees, saturating
    beyond ~knee_deg (rotation about the axis is not an error: the caller measures only
    the axis direction)."""
    return -weight_per_deg * saturating(float(axis_error_rad) / DEG, knee_deg)


def clearance_penalty(distance_m: np.ndarray, margin_m: float) -> np.ndarray:
    """Relative intrusion into the margin, squared, per part: 0 outside, 1 at contact, > 1
    when penetrating."""
    d = np.asarray(distance_m, float)
    return np.square(np.maximum(0.0, (margin_m - d) / margin_m))


def clearance_term(distance_m: np.ndarray, margin_m: float, weight: float) -> float:
    """-c · Σ over part groups of the clearance penalty."""
    return -weight * float(np.sum(clearance_penalty(distance_m, margin_m)))


def action_rate_term(action: np.ndarray, prev_action: np.ndarray, weight: float) -> float:
    """-λ · Σ (a_t - a_{t-1})²."""
    return -weight * float(np.sum(np.square(np.asarray(action) - np.asarray(prev_action))))


def accel_use(dqds_prev, dqds, ds_mid, speed, accel):
    """Acceleration use of the joint path at the process speed, per joint: |q''(s)| v² / a
    with q''(s) = (q'(s) of this step - q'(s) of the last step) / ds_mid, q'(s) = Δq / Δs
    (rad/m), ds_mid the mean of the two steps' arc lengths (m), v (m/s), a the joint
    acceleration limits (rad/s²). At 1 the joint needs its whole acceleration at the process
    speed; the highest constant speed the path allows is v / sqrt(max use). Arrays (..., n)
    with ds_mid, speed (...,)."""
    ds_mid, speed = np.asarray(ds_mid, float), np.asarray(speed, float)
    q2 = (np.asarray(dqds, float) - np.asarray(dqds_prev, float)) / ds_mid[..., None]
    return np.abs(q2) * (speed * speed)[..., None] / np.asarray(accel, float)


def joint_accel_term(use, weight: float):
    """-μ · Σ_j use_j² (see `accel_use`) over the last axis."""
    return -weight * np.sum(np.square(use), axis=-1)


def step_reward(weights, distance_m: float, axis_error_rad: float, clearance_m: np.ndarray, margin_m: float,
                action: np.ndarray, prev_action: np.ndarray, failed: bool,
                joint_accel_use: np.ndarray | None = None) -> tuple[float, dict[str, float]]:
    """Total reward and its terms for one step. `weights`: a RewardWeights;
    joint_accel_use: `accel_use` of the step (None on an episode's first step: no term)."""
    terms = {
        "alive": 0.0 if failed else float(weights.alive),
        "distance": distance_term(distance_m, weights.distance, weights.distance_knee_mm),
        "axis": axis_term(axis_error_rad, weights.axis, weights.axis_knee_deg),
        "clearance": clearance_term(clearance_m, margin_m, weights.clearance),
        "action_rate": action_rate_term(action, prev_action, weights.action_rate),
        "joint_accel": 0.0 if joint_accel_use is None else float(joint_accel_term(joint_accel_use, weights.joint_accel)),
        "terminal": float(weights.terminal) if failed else 0.0,
    }
    return float(sum(terms.values())), terms
