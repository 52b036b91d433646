"""Deterministic rollout of a policy into joint paths on every seam leg, evaluated with the
planners' own `evaluate_leg` so `ppo`, `naive` and `search` numbers are comparable.

A policy here is any callable obs (D,) -> action (6,); `sb3_policy` wraps an SB3 model and
its VecNormalize statistics, `zero_policy` is the plain tracker (residual action 0)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.plan.evaluate import PathEval, evaluate_leg, first_failure, gates, metrics
from seamgen.units import MM


@dataclass(frozen=True)
class LegRollout:
    leg_id: str
    s: np.ndarray  # (K+1,) target arc length at every step
    q: np.ndarray  # (K+1, n) joints at every step
    ret: float  # undiscounted episode return
    failure: str  # "" or collision / joint limit / drift
    terms: dict[str, float]  # summed reward terms
    distance: np.ndarray  # (K,) m, env-side tracking error per step
    axis_error: np.ndarray  # (K,) rad
    clearance: np.ndarray  # (K,) m, capped arm + gun clearance


def zero_policy(obs: np.ndarray) -> np.ndarray:
    return np.zeros(6, np.float32)


def sb3_policy(model, vecnorm=None):
    """Deterministic action of an SB3 model on raw observations (normalised with the
    frozen VecNormalize statistics when given)."""

    def act(obs: np.ndarray) -> np.ndarray:
        o = obs[None]
        if vecnorm is not None:
            o = vecnorm.normalize_obs(o)
        a, _ = model.predict(o, deterministic=True)
        return np.asarray(a, np.float32).reshape(-1)

    return act


def sb3_batch_policy(model, vecnorm=None):
    """The deterministic action of an SB3 model for a batch of raw observations (N, D)."""

    def act(obs: np.ndarray) -> np.ndarray:
        o = vecnorm.normalize_obs(obs) if vecnorm is not None else obs
        a, _ = model.predict(o, deterministic=True)
        return np.asarray(a, np.float32)

    return act


def run_episode(env, policy, leg: int) -> LegRollout:
    obs, _ = env.reset(options={"leg": leg, "noise": False})
    ret, failure, terms = 0.0, "", {}
    D, A, C = [], [], []
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        for k, v in info["terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        D.append(info["distance"])
        A.append(info["axis_error"])
        C.append(info["clearance"])
        if term or trunc:
            failure = info["failure"]
            break
    return LegRollout(env.track.leg.id, np.array(env.history_s), np.array(env.history_q), float(ret), failure,
                      terms, np.array(D), np.array(A), np.array(C))


def joint_path(leg, ro: LegRollout) -> np.ndarray:
    """Joints at the leg's samples: linear in arc length between steps (steps are one sample
    apart at the default dt); after an early failure the last joints are held, so the
    evaluation shows the miss instead of hiding it."""
    s, q = ro.s, ro.q
    keep = np.concatenate([[True], np.diff(s) > 1e-12])
    s, q = s[keep], q[keep]
    if len(s) == 1:
        return np.repeat(q, len(leg.s), axis=0)
    return np.stack([np.interp(leg.s, s, q[:, j]) for j in range(q.shape[1])], axis=1)


def quick_eval(env, policy) -> dict:
    """Env-side figures of a deterministic run on every leg (no FCL self-collision, no
    exact evaluation): what the training callback ranks checkpoints by."""
    ros = [run_episode(env, policy, k) for k in range(len(env.tracks))]
    return eval_figures([r.ret for r in ros], [r.terms for r in ros], [r.distance for r in ros],
                        [r.axis_error for r in ros], [r.clearance for r in ros], [r.failure for r in ros])


def eval_figures(returns, terms, distance, axis_error, clearance, failures) -> dict:
    """The evaluation's figures from per-leg returns, summed terms (dicts), per-step
    distance / axis error / clearance (m, rad) and failures ("" when none)."""
    d, a, c = (np.concatenate([np.asarray(x) for x in X]) for X in (distance, axis_error, clearance))
    return {
        "return": float(np.mean(returns)),
        "tracking_mean_mm": float(d.mean() / MM), "tracking_max_mm": float(d.max() / MM),
        "axis_max_deg": float(np.degrees(a.max())), "min_clearance_mm": float(c.min() / MM),
        "terms": {k: float(np.mean([t.get(k, 0.0) for t in terms])) for k in terms[0]},
        "failures": [f for f in failures if f],
        "complete": not any(failures),
    }


def batch_eval(venv, policy) -> dict:
    """`quick_eval` on a BatchSeamEnv with one env per leg, all legs stepped together until
    each one's first episode end (the envs that ended are stepped on but not counted).
    policy: obs (N, D) -> actions (N, 6), e.g. `sb3_batch_policy`."""
    N = venv.num_envs
    venv.set_options([{"leg": k, "noise": False} for k in range(N)])
    obs = venv.reset()
    live = np.ones(N, bool)
    ret, terms, fail = np.zeros(N), [dict() for _ in range(N)], [""] * N
    D, A, C = ([[] for _ in range(N)] for _ in range(3))
    while live.any():
        obs, r, done, infos = venv.step(policy(obs))
        for e in np.nonzero(live)[0]:
            info = infos[e]
            ret[e] += info_reward(info)
            for k, v in info["terms"].items():
                terms[e][k] = terms[e].get(k, 0.0) + v
            D[e].append(info["distance"])
            A[e].append(info["axis_error"])
            C[e].append(info["clearance"])
            if done[e]:
                live[e] = False
                fail[e] = info["failure"]
    return eval_figures(ret, terms, D, A, C, fail)


def passes(rec: dict, process) -> bool:
    """The env-side gate of one evaluation record (`quick_eval` / `batch_eval` figures):
    every leg complete, tracking max, axis max and min clearance within the cell's process
    tolerances (seamgen tune's gate, seamgen pretrain's validation)."""
    return (not rec["failures"] and rec["tracking_max_mm"] <= process.position_tolerance_mm
            and rec["axis_max_deg"] <= process.axis_tolerance_deg and rec["min_clearance_mm"] >= process.clearance_mm)


def info_reward(info: dict) -> float:
    """The step reward as the sum of its terms, in float64 (the VecEnv's reward is float32)."""
    return float(sum(info["terms"].values()))


@dataclass(frozen=True)
class RolloutOutcome:
    evals: list[PathEval]
    rollouts: list[LegRollout]
    metrics: dict
    gates: dict[str, bool]

    @property
    def ok(self) -> bool:
        return all(self.gates.values())


def stop_reason(ro) -> str:
    """Why an episode stopped before the seam end ("" when it reached it)."""
    return f"policy stopped at s = {ro.s[-1] / MM:.0f} mm: {ro.failure}" if ro.failure else ""


def rollout(wc, env, scene, policy, planner: str = "ppo") -> RolloutOutcome:
    """Roll the policy out on every leg of the workcell, evaluate each joint path exactly
    (FCL clearance, self-collision, limits, wrist) and build the contract metrics."""
    evals, ros, reasons = [], [], {}
    for k, leg in enumerate(wc.legs):
        ro = run_episode(env, policy, k)
        ros.append(ro)
        ev = evaluate_leg(wc, scene, leg, joint_path(leg, ro))
        fail = first_failure(ev, wc)
        reasons[leg.id] = stop_reason(ro) or (fail[1] if fail else "")
        evals.append(ev)
    m = metrics(wc, evals, planner, reasons)
    g = gates(wc, m)
    m["gates"] = g
    return RolloutOutcome(evals, ros, m, g)
