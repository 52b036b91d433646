"""Adaptive against fixed PPO clipping (issue 15): `seamgen learn`'s training with
`ppo.clip_mode` fixed (0.2) and adaptive (start 0.2, target KL 0.01) on one example cell,
the same seeds and budget, each run rolled out, written as a run folder and timed by
`seamgen check`. Writes benchmarks/results/aclip.json.

    .venv/bin/python benchmarks/aclip.py [--cell wheel_arch] [--seeds 5] [--first-seed 0] [--timesteps 20480]
                                         [--eval-every 2048] [--target-kl 0.01] [--modes fixed adaptive]
                                         [--extra-targets KL ...] [--append] [--out RESULTS.json] [--quick]
    .venv/bin/python benchmarks/aclip.py --table [--out RESULTS.json]   # markdown table of the last results

Per setting: steps to the gate (median over the seeds; the gate is the first periodic
evaluation within the cell's tolerances, env-side figures as in benchmarks/learn.py),
the final pass rate (the exact gates of the rollout of the best checkpoint, then
`seamgen check`), and the spread across seeds (std) of the rollout's path length (TCP
path mm, joint path rad, episode steps) and of the checked cycle time.
--extra-targets: more adaptive runs with these target KLs ("adaptive kl X"); --append keeps
the runs of --out of other labels or seeds (e.g. more seeds with --first-seed 5).
--quick: 2 seeds, 8 192 steps (a smoke run; its numbers are not the documented ones)."""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
OUT = ROOT / "benchmarks" / "results" / "aclip.json"
MODES = ("fixed", "adaptive")
DEFAULT_KL = 0.01  # PPOConfig.clip_target_kl


def env_gate(wc, h: dict) -> bool:
    p = wc.cell.process
    return (not h["failures"] and h["tracking_max_mm"] <= p.position_tolerance_mm
            and h["axis_max_deg"] <= p.axis_tolerance_deg and h["min_clearance_mm"] >= p.clearance_mm)


def path_lengths(evals) -> dict:
    tcp_mm = joint_rad = 0.0
    for e in evals:
        t = np.asarray(e.tcp)
        p = t[:, :3, 3] if t.ndim == 3 else t[:, :3]
        tcp_mm += 1e3 * float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        joint_rad += float(np.linalg.norm(np.diff(np.asarray(e.q), axis=0), axis=1).sum())
    return {"tcp_path_mm": round(tcp_mm, 3), "joint_path_rad": round(joint_rad, 5)}


def label(mode: str, target_kl: float) -> str:
    return "fixed" if mode == "fixed" else ("adaptive" if target_kl == DEFAULT_KL else f"adaptive kl {target_kl:g}")


def one_run(wc, scene, mode: str, target_kl: float, seed: int, args) -> dict:
    from seamgen.check.stage import check_run
    from seamgen.errors import SeamgenError
    from seamgen.plan.stage import trajectory_arrays
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import SeamEnv, start_configs
    from seamgen.rl.rollout import rollout, sb3_policy
    from seamgen.rl.train import train
    from seamgen.runfolder import write_run
    from seamgen.workcell import cell_to_yaml_dict

    cfg = TrainConfig.model_validate({"timesteps": args.timesteps, "seed": seed, "eval_every": args.eval_every,
                                      "checkpoint_every": args.timesteps,
                                      "ppo": {"clip_mode": mode, "clip_target_kl": target_kl}})
    t0 = time.perf_counter()
    starts = start_configs(wc, scene, cfg.env)
    env = SeamEnv(wc, starts, cfg.env, scene=scene)
    with tempfile.TemporaryDirectory() as tmp:
        res = train(wc, scene, starts, cfg, Path(tmp) / "ckpt")
        out = rollout(wc, env, scene, sb3_policy(res.model, res.vecnorm))
        run = Path(tmp) / "run"
        m = dict(out.metrics)
        m["train"] = res.figures()
        write_run(run, cell_to_yaml_dict(wc.cell), trajectory_arrays(out.evals), m, setup=wc.setup)
        try:
            checked, _ = check_run(run)
            check_ok, cycle = bool(checked.ok), checked.metrics.get("cycle_time_s")
            check_error = ", ".join(k for k, v in checked.gates.items() if not v) or None  # the failed gates
        except SeamgenError as e:  # `seamgen check` refuses the path (e.g. it cannot be timed): a failed run
            check_ok, cycle, check_error = False, None, str(e)
    gate = next((h for h in res.history if env_gate(wc, h)), None)
    return {"label": label(mode, target_kl), "mode": mode, "seed": seed, "wall_s": round(time.perf_counter() - t0, 2),
            "gate_step": gate["step"] if gate else None, "best_step": res.best.get("step"),
            "learn_ok": bool(out.ok), "check_ok": check_ok, "check_error": check_error, "cycle_time_s": cycle,
            "episode_steps": int(sum(len(r.s) - 1 for r in out.rollouts)),
            **path_lengths(out.evals),
            "tracking_max_mm": out.metrics["tracking_error_mm"]["max"], "min_clearance_mm": out.metrics["min_clearance_mm"],
            "clip": res.clip, "curve": [[h["step"], round(h["return"], 2), env_gate(wc, h)] for h in res.history]}


def _mean(xs, nd: int) -> float | None:
    xs = [x for x in xs if x is not None]
    return round(statistics.mean(xs), nd) if xs else None


def _std(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return round(statistics.pstdev(xs), 6) if len(xs) > 1 else None


def summarise(runs: list[dict]) -> dict:
    out = {}
    for name in dict.fromkeys(r["label"] for r in runs):
        rs = [r for r in runs if r["label"] == name]
        gates = [r["gate_step"] for r in rs]
        reached = sorted(g for g in gates if g is not None)
        # a seed that never reached the gate counts as beyond the budget in the median
        med = statistics.median([g if g is not None else float("inf") for g in gates])
        out[name] = {
            "seeds": len(rs), "gate_reached": len(reached),
            "gate_step_median": None if med == float("inf") else med,
            "gate_steps": gates,
            "pass_rate": round(sum(r["learn_ok"] and r["check_ok"] for r in rs) / len(rs), 3),
            "cycle_time_s_mean": _mean([r["cycle_time_s"] for r in rs], 4),
            "cycle_time_s_std": _std(r["cycle_time_s"] for r in rs),
            "cycle_time_s_std_passing": _std(r["cycle_time_s"] for r in rs if r["learn_ok"] and r["check_ok"]),
            "tcp_path_mm_std": _std(r["tcp_path_mm"] for r in rs),
            "joint_path_rad_mean": round(statistics.mean(r["joint_path_rad"] for r in rs), 5),
            "joint_path_rad_std": _std(r["joint_path_rad"] for r in rs),
            "joint_path_rad_std_passing": _std(r["joint_path_rad"] for r in rs if r["learn_ok"] and r["check_ok"]),
            "tracking_max_mm_median": round(statistics.median(r["tracking_max_mm"] for r in rs), 5),
            "wall_s_mean": round(statistics.mean(r["wall_s"] for r in rs), 1),
            "clip_last": [r["clip"]["last"] for r in rs], "clip_min": min(r["clip"]["min"] for r in rs),
            "clip_max": max(r["clip"]["max"] for r in rs),
            "kl_median": [r["clip"].get("kl_median") for r in rs],
        }
    return out


def table(res: dict) -> str:
    rows = ["| clip | seeds | steps to gate (median) | gate reached | final pass rate | cycle time s (mean ± std) "
            "| cycle std, passing runs s | joint path rad (mean ± std) | joint path std, passing runs | TCP path std mm "
            "| clip range min-max |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in res["summary"].items():
        med = "not reached" if s["gate_step_median"] is None else f"{s['gate_step_median']:.0f}"
        cyc = "-" if s["cycle_time_s_mean"] is None else f"{s['cycle_time_s_mean']:.3f} ± {s['cycle_time_s_std'] or 0:.4f}"
        rows.append(f"| {name} | {s['seeds']} | {med} | {s['gate_reached']}/{s['seeds']} | {s['pass_rate']:.2f} | {cyc} | "
                    f"{s.get('cycle_time_s_std_passing') or 0:.4f} | "
                    f"{s['joint_path_rad_mean']:.4f} ± {s['joint_path_rad_std'] or 0:.4f} | "
                    f"{s.get('joint_path_rad_std_passing') or 0:.4f} | {s['tcp_path_mm_std'] or 0:.4f} | "
                    f"{s['clip_min']:.3f}-{s['clip_max']:.3f} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cell", default="wheel_arch")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, default=20480)
    ap.add_argument("--eval-every", type=int, default=2048)
    ap.add_argument("--target-kl", type=float, default=DEFAULT_KL)
    ap.add_argument("--extra-targets", type=float, nargs="*", default=[],
                    help="more adaptive runs with these target KLs (labelled 'adaptive kl X')")
    ap.add_argument("--append", action="store_true", help="keep --out's runs of other labels or seeds")
    ap.add_argument("--modes", nargs="*", choices=MODES, default=list(MODES))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    if args.table:
        res = json.loads(args.out.read_text())
        print(table({**res, "summary": summarise(res["runs"])}))
        return
    if args.quick:
        args.seeds, args.timesteps = 2, 8192
    import torch

    from seamgen.plan.stage import make_scene
    from seamgen.workcell import load_workcell

    torch.set_num_threads(1)
    cell_path = ROOT / "cells" / args.cell / "cell.yaml"
    wc = load_workcell(None, None, cell_path)
    scene = make_scene(wc)
    plan = [(m, args.target_kl) for m in args.modes] + [("adaptive", t) for t in args.extra_targets]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    new = {(label(m, t), s) for m, t in plan for s in seeds}
    runs, commands = [], []
    if args.append and args.out.is_file():
        old = json.loads(args.out.read_text())
        commands = old.get("commands", [old.get("command")])
        runs = [r for r in old["runs"] if (r.setdefault("label", r["mode"]), r["seed"]) not in new]
    for seed in seeds:
        for mode, kl in plan:  # interleaved: a load change on the machine hits every mode alike
            r = one_run(wc, scene, mode, kl, seed, args)
            print(f"{r['label']:8s} seed {seed}: gate {r['gate_step']}, ok {r['learn_ok'] and r['check_ok']}, "
                  f"cycle {r['cycle_time_s']} s, clip {r['clip']['min']:.3f}-{r['clip']['max']:.3f} "
                  f"(last {r['clip']['last']:.3f}), {r['wall_s']:.0f} s", flush=True)
            runs.append(r)
    res = {"cell": args.cell, "timesteps": args.timesteps, "eval_every": args.eval_every, "seeds": sorted({r["seed"] for r in runs}),
           "target_kl": args.target_kl, "quick": args.quick, "labels": list(dict.fromkeys(r["label"] for r in runs)),
           "commands": commands + [" ".join([".venv/bin/python benchmarks/aclip.py", *sys.argv[1:]])],
           "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
           "summary": summarise(runs), "runs": runs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(table(res))


if __name__ == "__main__":
    main()
