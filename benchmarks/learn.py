"""`seamgen learn` benchmark: PPO (default settings, seed 0) on every example cell next to
the `naive` and `search` planners on the same cell, the `joint` / `cartesian` action
variants on door_inner with the same budget, and the bare environment's steps/s (random
actions) next to SB3's own ceiling (PPO with the same hyper-parameters on a trivial numpy
env with the same spaces), all measured in one run. Writes benchmarks/results/learn.json.

    .venv/bin/python benchmarks/learn.py [--quick] [--cells door_inner ...] [--no-variants]
    .venv/bin/python benchmarks/learn.py --table   # markdown tables of the last results
    .venv/bin/python benchmarks/learn.py --throughput [--quick] [--table]   # steps/s only
    .venv/bin/python benchmarks/learn.py --sweep [SETTING ...] [--cells ...] [--table]   # PPO settings

--quick: door_inner only, 4 096 training steps, 1 000 bare-env steps, a 4 096-step ceiling
(a smoke run of the whole pipeline; its numbers are not the documented ones).

Steps / wall to the gate: the first periodic evaluation of the training (deterministic
policy, env-side figures) at which every leg completes and tracking max, axis max and min
clearance are within the cell's tolerances (env-side figures: no self-collision or wrist
check, those come with the final exact evaluation); its wall time is counted from the start
of the run, start configurations included (the step-0 evaluation is the untrained policy)."""

from __future__ import annotations

import argparse
import contextlib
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


def trivial_vec_env(obs_space, act_space, n_envs: int):
    """A VecEnv with the given spaces whose batch step is a few numpy operations (random
    observations, reward -|a|², episodes of 250 steps): what SB3 itself costs per step."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class Trivial(VecEnv):
        def __init__(self):
            self.render_mode = None
            super().__init__(n_envs, obs_space, act_space)
            self.rng = np.random.default_rng(0)
            self.t = np.zeros(n_envs, int)

        def _obs(self):
            return self.rng.standard_normal((n_envs,) + obs_space.shape).astype(np.float32)

        def reset(self):
            self.t[:] = 0
            return self._obs()

        def step_async(self, actions):
            self.a = actions

        def step_wait(self):
            self.t += 1
            done = self.t >= 250
            obs = self._obs()
            infos = [{} for _ in range(n_envs)]
            for e in np.nonzero(done)[0]:
                infos[e] = {"terminal_observation": obs[e], "TimeLimit.truncated": True}
            self.t[done] = 0
            return obs, -np.sum(np.square(self.a), axis=1).astype(np.float32), done, infos

        def close(self):
            pass

        def get_attr(self, name, indices=None):
            return [getattr(self, name) for _ in self._get_indices(indices)]

        def set_attr(self, name, value, indices=None):
            setattr(self, name, value)

        def env_method(self, *a, **k):
            raise NotImplementedError

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    return Trivial()


def ppo_rate(cfg, venv, steps: int) -> dict:
    """PPO.learn (no callback) with the configured hyper-parameters on venv wrapped in
    VecMonitor + VecNormalize, as training does: steps/s of rollouts + gradient phase."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from seamgen.rl.train import ppo_kwargs

    torch.set_num_threads(cfg.torch_threads)
    venv = VecNormalize(VecMonitor(venv), gamma=cfg.ppo.gamma, clip_obs=10.0)
    model = PPO("MlpPolicy", venv, **ppo_kwargs(cfg))
    t = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t
    return {"timesteps": int(model.num_timesteps), "wall_s": round(wall, 2),
            "steps_per_s": round(model.num_timesteps / wall, 1)}


def sb3_ceiling(cfg, obs_space, act_space, steps: int) -> dict:
    """PPO with the same hyper-parameters and VecNormalize on a trivial batched env with the
    same spaces (`trivial_vec_env`): the steps/s SB3 itself allows on this machine."""
    venv = trivial_vec_env(obs_space, act_space, cfg.ppo.n_envs)
    out = ppo_rate(cfg, venv, steps)
    venv.reset()
    a = np.zeros((cfg.ppo.n_envs,) + act_space.shape, np.float32)
    t = time.perf_counter()
    for _ in range(2000):
        venv.step(a)
    bare = 2000 * cfg.ppo.n_envs / (time.perf_counter() - t)
    return {**out, "bare_env_steps_per_s": round(bare, 1)}


def batch_env_rate(wc, scene, cfg, steps: int, n_envs: int) -> float:
    """Env steps/s of the batched training env (all n_envs per call), uniform random actions."""
    from seamgen.rl.batch import BatchSeamEnv
    from seamgen.rl.env import start_configs

    venv = BatchSeamEnv(wc, start_configs(wc, scene, cfg.env), n_envs, cfg.env, scene=scene)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    A = rng.uniform(-1, 1, (max(steps // n_envs, 1), n_envs, 6)).astype(np.float32)
    t = time.perf_counter()
    for a in A:
        venv.step(a)
    return len(A) * n_envs / (time.perf_counter() - t)


def throughput(cfg, cells, steps: int, env_steps: int, repeats: int = 3) -> dict:
    """`--throughput`: per cell the bare scalar env (today's reference, FCL features) and the
    bare batched env, then `repeats` rounds of SB3's ceiling and PPO on the batched env of
    every cell, interleaved (ceiling, cell 1, ceiling, cell 2, ...; one more ceiling at the
    end), all with the default settings; the medians count. Torch threads 1 vs 2 on the
    ceiling and on door_inner."""
    from seamgen.plan.stage import make_scene
    from seamgen.rl.batch import BatchSeamEnv
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import start_configs
    from seamgen.workcell import load_workcell

    scalar_cfg = TrainConfig.model_validate({**cfg.model_dump(), "env": {**cfg.env.model_dump(), "clearance_backend": "fcl"}})
    wcs = {name: load_workcell(None, None, ROOT / "cells" / name / "cell.yaml") for name in cells}
    scenes = {name: make_scene(wc) for name, wc in wcs.items()}
    first = next(iter(cells))
    probe = BatchSeamEnv(wcs[first], start_configs(wcs[first], scenes[first], cfg.env), cfg.ppo.n_envs, cfg.env,
                         scene=scenes[first])
    spaces = (probe.observation_space, probe.action_space)
    sb3_ceiling(cfg, *spaces, 4096)  # warm-up: torch's and SB3's first-use costs are not SB3's rate
    out = {"config": cfg.model_dump(mode="json"), "repeats": repeats, "cells": {}}
    venvs = {}
    for name in cells:
        wc, scene = wcs[name], scenes[name]
        row = {"scalar_env_steps_per_s": round(bare_env_rate(wc, scene, scalar_cfg, env_steps // 3), 1),
               "env_steps_per_s": round(batch_env_rate(wc, scene, cfg, env_steps, cfg.ppo.n_envs), 1)}
        row["env_speedup"] = round(row["env_steps_per_s"] / row["scalar_env_steps_per_s"], 2)
        row["ppo_runs"] = []
        out["cells"][name] = row
        venvs[name] = BatchSeamEnv(wc, start_configs(wc, scene, cfg.env), cfg.ppo.n_envs, cfg.env, scene=scene)
        print(f"{name}: {row}", flush=True)
    ceilings = []
    for _ in range(repeats):
        for name in cells:
            ceilings.append(sb3_ceiling(cfg, *spaces, steps))
            print(f"ceiling: {ceilings[-1]}", flush=True)
            out["cells"][name]["ppo_runs"].append(ppo_rate(cfg, venvs[name], steps))
            print(f"{name} ppo: {out['cells'][name]['ppo_runs'][-1]}", flush=True)
    ceilings.append(sb3_ceiling(cfg, *spaces, steps))
    print(f"ceiling: {ceilings[-1]}", flush=True)
    ceiling = float(np.median([c["steps_per_s"] for c in ceilings]))
    out["ceiling"] = {"ppo_steps_per_s": round(ceiling, 1), "runs": ceilings,
                      "note": "median of the runs interleaved with the cells' PPO runs (after a warm-up run)"}
    for row in out["cells"].values():
        rates = [r["steps_per_s"] for r in row["ppo_runs"]]
        row["ppo_steps_per_s"] = round(float(np.median(rates)), 1)
        row["share_of_ceiling"] = round(row["ppo_steps_per_s"] / ceiling, 3)
        row["share_of_ceiling_runs"] = [round(r / ceiling, 3) for r in rates]
    threads = {}
    for n in (1, 2):
        tcfg = TrainConfig.model_validate({**cfg.model_dump(), "torch_threads": n})
        venv = BatchSeamEnv(wcs[first], start_configs(wcs[first], scenes[first], cfg.env), cfg.ppo.n_envs, cfg.env,
                            scene=scenes[first])
        threads[str(n)] = {"ceiling_steps_per_s": sb3_ceiling(tcfg, *spaces, steps)["steps_per_s"],
                           f"{first}_ppo_steps_per_s": ppo_rate(tcfg, venv, steps)["steps_per_s"]}
        print(f"torch threads {n}: {threads[str(n)]}", flush=True)
    out["torch_threads"] = threads
    return out


def throughput_table(r: dict) -> str:
    c = r["ceiling"]["ppo_steps_per_s"]
    rows = ["| cell | scalar env steps/s (FCL, today) | batched env steps/s | env speed-up | PPO steps/s | share of ceiling "
            "(runs) |", "|---|---|---|---|---|---|"]
    for name, row in r["cells"].items():
        runs = row.get("share_of_ceiling_runs") or [row["share_of_ceiling"]]
        rows.append(f"| {name} | {row['scalar_env_steps_per_s']:.0f} | {row['env_steps_per_s']:.0f} | "
                    f"{row['env_speedup']:.1f}× | {row['ppo_steps_per_s']:.0f} | {100 * row['share_of_ceiling']:.0f} % "
                    f"({', '.join(f'{100 * x:.0f}' for x in runs)}) |")
    rows.append(f"| SB3 ceiling (trivial batched env, same spaces and settings) | | | | {c:.0f} | 100 % |")
    t = r.get("torch_threads", {})
    if t:
        rows += ["", "| torch threads | ceiling steps/s | " + " | ".join(k for k in t["1"] if k != "ceiling_steps_per_s") + " |",
                 "|---|---|---|"]
        for n, v in t.items():
            rows.append(f"| {n} | " + " | ".join(f"{x:.0f}" for x in v.values()) + " |")
    return "\n".join(rows)


LEGACY = "legacy 4x512 fcl"  # the training before the batched env: DummyVecEnv of 4 SeamEnvs, FCL features
SWEEP = (  # (name, PPO settings over the defaults): rollout size, minibatch, epochs, width
    (LEGACY, {"n_envs": 4, "n_steps": 512}),
    ("4x512", {"n_envs": 4, "n_steps": 512}),
    ("16x128", {"n_envs": 16, "n_steps": 128}),
    ("32x64", {"n_envs": 32, "n_steps": 64}),
    ("64x32", {"n_envs": 64, "n_steps": 32}),
    ("64x32 b512", {"n_envs": 64, "n_steps": 32, "batch_size": 512}),
    ("64x32 e5", {"n_envs": 64, "n_steps": 32, "n_epochs": 5}),
    ("64x32 w128", {"n_envs": 64, "n_steps": 32, "net_arch": (128, 128)}),
    ("64x16", {"n_envs": 64, "n_steps": 16}),
)


@contextlib.contextmanager
def legacy_training(on: bool):
    """Train as before the batched env (side by side in one run): SB3's DummyVecEnv of
    SeamEnvs and the periodic evaluation on a SeamEnv."""
    import seamgen.rl.train as T

    if not on:
        yield
        return
    saved = T.make_venv, T.make_eval_env

    def venv(wc, scene, starts, cfg, n_envs):
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        return DummyVecEnv([lambda: Monitor(T.SeamEnv(wc, starts, cfg.env, scene=scene)) for _ in range(n_envs)])

    T.make_venv, T.make_eval_env = venv, lambda wc, scene, starts, cfg: T.SeamEnv(wc, starts, cfg.env, scene=scene)
    try:
        yield
    finally:
        T.make_venv, T.make_eval_env = saved


def sweep(cfg, cells, names=None) -> dict:
    """`--sweep`: each PPO setting of SWEEP (over cfg) trained with the same seed and budget
    on every cell: steps and wall seconds to the gate, steps/s, final exact gates."""
    from seamgen.plan.stage import make_scene
    from seamgen.rl.config import TrainConfig
    from seamgen.workcell import load_workcell

    out = {"config": cfg.model_dump(mode="json"), "runs": []}
    wcs = {name: load_workcell(None, None, ROOT / "cells" / name / "cell.yaml") for name in cells}
    for label, ppo in SWEEP:
        if names and label not in names:
            continue
        scfg = TrainConfig.model_validate({**cfg.model_dump(), "ppo": {**cfg.ppo.model_dump(), **ppo}})
        if label == LEGACY:
            scfg = TrainConfig.model_validate({**scfg.model_dump(), "env": {**scfg.env.model_dump(),
                                                                             "clearance_backend": "fcl"}})
        for name, wc in wcs.items():
            with legacy_training(label == LEGACY):
                r = run_ppo(wc, make_scene(wc), scfg)
            row = {"setting": label, "cell": name, **{k: r[k] for k in ("timesteps", "wall_s", "train_s", "steps_per_s",
                                                                        "gate_step", "gate_wall_s", "best_step", "ok",
                                                                        "failed_gates", "min_clearance_mm")},
                   "tracking_max_mm": (r.get("tracking_error_mm") or {}).get("max")}
            out["runs"].append(row)
            print(row, flush=True)
    return out


def sweep_table(r: dict) -> str:
    rows = ["| setting | cell | steps to gate | wall s to gate | train steps/s | final gates | tracking max mm | min clearance mm |",
            "|---|---|---|---|---|---|---|---|"]
    for x in r["runs"]:
        gate = "not reached" if x["gate_step"] is None else f"{x['gate_step']}"
        wall = "–" if x["gate_wall_s"] is None else f"{x['gate_wall_s']:.1f}"
        rows.append(f"| {x['setting']} | {x['cell']} | {gate} | {wall} | {x['steps_per_s']:.0f} | "
                    f"{'pass' if x['ok'] else ', '.join(x['failed_gates'])} | {_fmt(x['tracking_max_mm'], 4)} | "
                    f"{_fmt(x['min_clearance_mm'], 2)} |")
    return "\n".join(rows)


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
    ap.add_argument("--throughput", action="store_true",
                    help="steps/s only: SB3 ceiling, scalar vs batched env, PPO per cell -> results/throughput.json")
    ap.add_argument("--sweep", nargs="*", default=None, metavar="SETTING",
                    help="PPO settings on the learning curve (all of SWEEP, or the named ones) -> results/sweep.json")
    args = ap.parse_args()
    if args.sweep is not None or args.throughput:
        from seamgen.rl.config import TrainConfig

        name, show = ("sweep", sweep_table) if args.sweep is not None else ("throughput", throughput_table)
        out = ROOT / "benchmarks" / "results" / f"{name}.json"
        if args.table:
            print(show(json.loads(out.read_text())))
            return
        if args.sweep is not None:
            r = sweep(TrainConfig(), args.cells or list(CELLS), args.sweep)
        else:
            cells = args.cells or (["door_inner"] if args.quick else list(CELLS))
            r = throughput(TrainConfig(), cells, 4096 if args.quick else 32768, 1000 if args.quick else 6000)
            r["quick"] = args.quick
        r["machine"] = platform.processor() or platform.machine()
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(r, indent=2) + "\n")
        print(show(r))
        print(f"wrote {out}")
        return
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
