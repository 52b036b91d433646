"""`seamgen learn` benchmark: PPO (default settings, seed 0) on every example cell next to
the `naive` and `search` planners on the same cell, the `joint` / `cartesian` action
variants on door_inner with the same budget, and the bare environment's steps/s (random
actions) next to SB3's own ceiling (PPO with the same hyper-parameters on a trivial numpy
env with the same spaces), all measured in one run. Writes benchmarks/results/learn.json.

    .venv/bin/python benchmarks/learn.py [--quick] [--cells door_inner ...] [--no-variants]
    .venv/bin/python benchmarks/learn.py --table   # markdown tables of the last results

--quick: door_inner only, 4 096 training steps, 1 000 bare-env steps, a 4 096-step ceiling
(a smoke run of the whole pipeline; its numbers are not the documented ones).

Steps / wall to the gate: the first periodic evaluation of the training (deterministic
policy, env-side figures) at which every leg completes and tracking max, axis max and min
clearance are within the cell's tolerances (env-side figures: no self-collision or wrist
check, those come with the final exact evaluation); its wall time is counted from the start
of the run, start configurations included (the step-0 evaluation is the untrained policy)."""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CELLS = ("door_inner", "wheel_arch", "roof_ditch")
KEYS = ("tracking_error_mm", "axis_error_deg", "min_clearance_mm", "collisions", "joint_limit_margin_deg",
        "min_wrist_angle_deg")


def _final(m: dict, ok: bool) -> dict:
    return {**{k: m.get(k) for k in KEYS}, "ok": bool(ok),
            "failed_gates": [k for k, v in m.get("gates", {}).items() if not v]}


def env_gate(wc, h: dict) -> bool:
    p = wc.cell.process
    return (not h["failures"] and h["tracking_max_mm"] <= p.position_tolerance_mm
            and h["axis_max_deg"] <= p.axis_tolerance_deg and h["min_clearance_mm"] >= p.clearance_mm)


def run_ppo(wc, scene, cfg) -> dict:
    """What `seamgen learn` does without the run folder: start configurations, train, roll
    the best checkpoint out and evaluate it exactly."""
    from seamgen.rl.env import SeamEnv, start_configs
    from seamgen.rl.rollout import rollout, sb3_policy
    from seamgen.rl.train import train

    seen: dict[int, float] = {}
    t0 = time.perf_counter()

    def progress(done: int, total: int, status: str) -> None:
        seen[int(done)] = time.perf_counter() - t0  # the last report at a step is its evaluation

    starts = start_configs(wc, scene, cfg.env)
    env = SeamEnv(wc, starts, cfg.env, scene=scene)
    t_train = time.perf_counter()
    with tempfile.TemporaryDirectory() as ckpt:
        res = train(wc, scene, starts, cfg, Path(ckpt), progress=progress)
    train_s = time.perf_counter() - t_train
    t_roll = time.perf_counter()
    out = rollout(wc, env, scene, sb3_policy(res.model, res.vecnorm))
    roll_s = time.perf_counter() - t_roll
    wall = time.perf_counter() - t0
    gate = next((h for h in res.history if env_gate(wc, h)), None)
    return {
        "action": cfg.env.action, "timesteps": res.timesteps, "wall_s": round(wall, 2), "train_s": round(train_s, 2),
        "rollout_s": round(roll_s, 2), "steps_per_s": round(res.steps_per_s, 1), "best_step": res.best.get("step"),
        "gate_step": gate["step"] if gate else None,
        "gate_wall_s": round(seen.get(gate["step"], float("nan")), 2) if gate else None,
        "evals": [{k: h[k] for k in ("step", "return", "tracking_mean_mm", "tracking_max_mm", "axis_max_deg",
                                     "min_clearance_mm", "failures")} | {"wall_s": round(seen.get(h["step"], float("nan")), 2),
                                                                         "gate": env_gate(wc, h)}
                  for h in res.history],
        **_final(out.metrics, out.ok),
    }


def run_planner(wc, scene, planner: str) -> dict:
    from seamgen.plan.stage import plan

    t = time.perf_counter()
    out = plan(wc, planner, scene)
    return {"wall_s": round(time.perf_counter() - t, 2), **_final(out.metrics, out.ok)}


def bare_env_rate(wc, scene, cfg, steps: int) -> float:
    from seamgen.rl.env import SeamEnv, start_configs

    env = SeamEnv(wc, start_configs(wc, scene, cfg.env), cfg.env, scene=scene)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def sb3_ceiling(cfg, obs_space, act_space, steps: int) -> dict:
    """PPO with the same hyper-parameters, DummyVecEnv and VecNormalize on an env whose step
    is a few numpy operations: the steps/s SB3 itself allows on this machine."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from seamgen.rl.train import _ppo_kwargs

    class Trivial(gym.Env):
        def __init__(self):
            self.observation_space, self.action_space = obs_space, act_space
            self.rng = np.random.default_rng(0)
            self.t = 0

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return self.rng.standard_normal(obs_space.shape).astype(np.float32), {}

        def step(self, a):
            self.t += 1
            obs = self.rng.standard_normal(obs_space.shape).astype(np.float32)
            return obs, float(-np.sum(np.square(a))), False, self.t >= 250, {}

    torch.set_num_threads(cfg.torch_threads)
    venv = VecNormalize(DummyVecEnv([lambda: Monitor(Trivial()) for _ in range(cfg.ppo.n_envs)]), gamma=cfg.ppo.gamma,
                        clip_obs=10.0)
    model = PPO("MlpPolicy", venv, **_ppo_kwargs(cfg))
    t = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t
    env = Trivial()
    env.reset()
    t = time.perf_counter()
    for _ in range(20000):
        env.step(env.action_space.sample())
    bare = 20000 / (time.perf_counter() - t)
    return {"timesteps": int(model.num_timesteps), "wall_s": round(wall, 2),
            "steps_per_s": round(model.num_timesteps / wall, 1), "bare_env_steps_per_s": round(bare, 1)}


def _fmt(v, nd=3):
    return "–" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))


def _row(cell: str, method: str, r: dict) -> str:
    t, a = r.get("tracking_error_mm") or {}, r.get("axis_error_deg") or {}
    steps = _fmt(r.get("timesteps"))
    gate = "–"
    if "gate_step" in r:
        gate = "not reached" if r["gate_step"] is None else f"{r['gate_step']} ({r['gate_wall_s']:.1f} s)"
    failed = ", ".join(r["failed_gates"]) or "all pass"
    return (f"| {cell} | {method} | {r['wall_s']:.1f} | {steps} | {_fmt(r.get('steps_per_s'), 0)} | {gate} | "
            f"{_fmt(t.get('mean'), 4)} / {_fmt(t.get('max'), 4)} | {_fmt(a.get('max'))} | "
            f"{_fmt(r.get('min_clearance_mm'), 2)} | {_fmt(r.get('collisions'))} | {failed} |")


def table(result: dict) -> str:
    out = ["| cell | method | wall s | steps | steps/s | steps (wall) to gate | tracking mean / max mm | "
           "axis max ° | min clearance mm | collisions | gates |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, row in result["cells"].items():
        out.append(_row(name, "ppo (residual)", row["ppo"]))
        for v in result["variants"]:
            if v["cell"] == name:
                out.append(_row(name, f"ppo `--action {v['action']}`", v))
        out.append(_row(name, "naive", row["naive"]))
        out.append(_row(name, "search", row["search"]))
    out += ["", "| env | bare env steps/s (random actions) | PPO steps/s (rollouts + gradient phase) |", "|---|---|---|"]
    for name, row in result["cells"].items():
        out.append(f"| {name} | {row['bare_env_steps_per_s']:.0f} | {row['ppo']['steps_per_s']:.0f} |")
    c = result.get("ceiling")
    if c:
        out.append(f"| trivial numpy env, same spaces and PPO settings (SB3 ceiling, {c['timesteps']} steps) | "
                   f"{c['bare_env_steps_per_s']:.0f} | {c['steps_per_s']:.0f} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="door_inner only, tiny budgets (smoke run)")
    ap.add_argument("--cells", nargs="*", default=None, help=f"subset of {', '.join(CELLS)}")
    ap.add_argument("--no-variants", action="store_true", help="skip the joint / cartesian runs on door_inner")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "learn.json")
    ap.add_argument("--table", action="store_true", help="print the markdown tables of --out and exit")
    args = ap.parse_args()
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return

    from seamgen.plan.stage import make_scene
    from seamgen.rl.config import TrainConfig
    from seamgen.workcell import load_workcell

    cfg = TrainConfig(timesteps=4096) if args.quick else TrainConfig()
    cells = args.cells or (["door_inner"] if args.quick else list(CELLS))
    env_steps = 1000 if args.quick else 3000
    ceiling_steps = 4096 if args.quick else 16384
    result = {"machine": platform.processor() or platform.machine(), "quick": args.quick,
              "config": cfg.model_dump(mode="json"), "cells": {}, "variants": [], "ceiling": None}
    ceiling_spaces = None
    for name in cells:
        wc = load_workcell(None, None, ROOT / "cells" / name / "cell.yaml")
        scene = make_scene(wc)
        row = {"samples": int(sum(len(leg.s) for leg in wc.legs)), "legs": len(wc.legs)}
        row["bare_env_steps_per_s"] = round(bare_env_rate(wc, scene, cfg, env_steps), 1)
        print(f"{name}: bare env {row['bare_env_steps_per_s']} steps/s", flush=True)
        row["ppo"] = run_ppo(wc, scene, cfg)
        p = row["ppo"]
        print(f"{name}: ppo {p['wall_s']} s, {p['steps_per_s']} steps/s, gate at {p['gate_step']} ({p['gate_wall_s']} s), "
              f"ok={p['ok']} clear {p['min_clearance_mm']}", flush=True)
        for planner in ("naive", "search"):
            row[planner] = run_planner(wc, scene, planner)
            print(f"{name}: {planner} {row[planner]['wall_s']} s ok={row[planner]['ok']}", flush=True)
        result["cells"][name] = row
        if name == "door_inner":
            from seamgen.rl.env import SeamEnv, start_configs

            e = SeamEnv(wc, start_configs(wc, scene, cfg.env), cfg.env, scene=scene)
            ceiling_spaces = (e.observation_space, e.action_space)
            if not args.no_variants and not args.quick:
                for action in ("joint", "cartesian"):
                    vcfg = TrainConfig.model_validate({**cfg.model_dump(), "env": {**cfg.env.model_dump(), "action": action}})
                    v = {"cell": name, **run_ppo(wc, scene, vcfg)}
                    result["variants"].append(v)
                    print(f"{name} --action {action}: {v['wall_s']} s ok={v['ok']} track max "
                          f"{(v['tracking_error_mm'] or {}).get('max')} clear {v['min_clearance_mm']}", flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")  # partial results survive an interruption
    if ceiling_spaces is None:
        from seamgen.rl.env import SeamEnv, start_configs

        wc = load_workcell(None, None, ROOT / "cells" / "door_inner" / "cell.yaml")
        e = SeamEnv(wc, start_configs(wc, make_scene(wc), cfg.env), cfg.env)
        ceiling_spaces = (e.observation_space, e.action_space)
    result["ceiling"] = sb3_ceiling(cfg, *ceiling_spaces, ceiling_steps)
    print(f"SB3 ceiling: {result['ceiling']}", flush=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
