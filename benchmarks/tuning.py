"""The tuning figure (issue 15): `seamgen tune` on a target, then the tuned profile against
the default settings on several training seeds, wall time and steps to the gate.
Writes benchmarks/results/tuning.json.

    .venv/bin/python benchmarks/tuning.py [--targets wheel_arch task:arch:10007 ...] [--trials 16]
                                          [--timesteps 16384] [--eval-every 2048] [--seeds 0 1 2 3 4 5]
                                          [--repeats 1] [--no-transfer] [--append] [--keep DIR]
                                          [--out RESULTS.json] [--quick]
    .venv/bin/python benchmarks/tuning.py --table [--out RESULTS.json]   # markdown tables of the last results

The documented figure (docs/benchmarks.md, "Tuning figure") was made with these three, one
after the other (--append adds seeds or targets to --out and reuses its studies):

    .venv/bin/python benchmarks/tuning.py --targets wheel_arch task:arch:10007 task:loop:10007 --trials 16 \\
        --timesteps 16384 --eval-every 2048 --seeds 0 1 2 3 4 5
    .venv/bin/python benchmarks/tuning.py --append --targets wheel_arch task:arch:10007 --seeds 6 7 8 9 10 11 12 13 14 15
    .venv/bin/python benchmarks/tuning.py --append --targets task:arch:10000 task:arch:10003 task:loop:10001 --trials 16 \\
        --timesteps 16384 --eval-every 2048 --seeds 0 1 2 3 4 5

Per target (a cell under cells/, or `task:FAMILY:SEED`, a procedural task that
`seamgen tasks` writes into a temporary folder; validation seeds are 10000-10999):

1. a study: `seamgen tune`'s run_study (a fresh SQLite study in a temporary folder, its
   training seed 0) with --trials / --timesteps / --eval-every -> the best trial's profile;
2. the comparison: the default settings and the tuned profile (and, with the transfer on,
   wheel_arch's tuned profile on the other targets: one profile for many tasks, as a
   generalist would have) trained on every seed of --seeds with the same budget and
   evaluation spacing, interleaved (default s0, tuned s0, default s1, ...: a load change on
   the shared machine hits both alike), each run rolled out and evaluated exactly as
   `seamgen learn` does.

Per run: the gate step and the gate wall s (seamgen.tune.objective.Watch, the study's own
gate: the first periodic evaluation from which on every evaluation passes the cell's
tolerances, env-side figures; wall s of training from the start of PPO's learn, the step-0
evaluation included, the start configurations not), whether the gate was reached, whether
`learn`'s final exact gates pass on the rollout of the kept checkpoint, the final quality
q of that checkpoint (seamgen.tune.objective.quality: below 1 when it passes the gate, lower is
better), the training wall and steps/s, and the load average.

Medians over the seeds other than the study's own seed 0 (the honest test: the study has
seen seed 0) and over all seeds; a seed that never reached the gate counts as beyond the
budget (infinite) in the median. Ratio = median(default) / median(tuned) (> 1: tuned is
faster). "wins": the tuned median wall to gate (seeds other than 0) is below the default
one and the tuned profile reaches the gate and passes the final gates on every seed on
which the default does.

The gate resolution is one evaluation, and an evaluation happens only at a rollout start
(64 envs x 32 steps = 2,048 steps with the defaults; the rollout is not tuned): with
--eval-every 2048 the gate step is 0, 2,048, 4,096, ...
--quick: wheel_arch only, 4 trials of 8,192 steps, seeds 0 1 (a smoke run; its numbers are
not the documented ones)."""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "tuning.json"
SHIP_FROM = "wheel_arch"  # the target whose profile is the transfer profile


class _NoPruner:
    """The trial Watch reports to outside a study: never prunes."""

    def report(self, value: float, step: int) -> None:
        pass

    def should_prune(self) -> bool:
        return False


def _target_cell(target: str, tmp: Path) -> tuple[Path, dict]:
    """The cell.yaml of a target and what it is."""
    if target.startswith("task:"):
        from seamgen.tasks import make_task, split_of, write_task

        _, fam, seed = target.split(":")
        folder = tmp / "tasks" / f"{fam}-{seed}"
        if not (folder / "cell.yaml").is_file():
            info = write_task(make_task(fam, int(seed)), folder)
        else:
            info = json.loads((folder / "geometry.json").read_text())
        seams = info.get("seams", [])
        return folder / "cell.yaml", {"kind": "task", "family": fam, "seed": int(seed), "split": split_of(int(seed)),
                                      "description": info.get("description"),
                                      "seam_mm": [round(s.get("length_mm", 0.0), 1) for s in seams] if isinstance(seams, list)
                                      else None}
    return ROOT / "cells" / target / "cell.yaml", {"kind": "cell"}


def _trial_summary(t) -> dict:
    a = t.user_attrs
    return {"number": t.number, "state": t.state.name, "default": bool(a.get("default")),
            "J_s": None if t.value is None else round(t.value, 4), "params": t.params,
            "gate_step": a.get("gate_step"), "gate_wall_s": a.get("gate_wall_s"), "train_wall_s": a.get("train_wall_s"),
            "steps": a.get("steps"), "q": a.get("q"),
            "evals": "".join("P" if e[2] else "." for e in a.get("evals", []))}


def run_target_study(wc, target: str, args, folder: Path) -> dict:
    from seamgen.tune.objective import settings_of
    from seamgen.tune.study import run_study

    if folder.exists():
        shutil.rmtree(folder)  # a fresh study every run (run_study would resume an old one)
    t0 = time.perf_counter()
    res = run_study(wc, folder, args.trials, timesteps=args.timesteps, eval_every=args.eval_every, seed=0,
                    log=lambda s: print(f"  [{target}] {s}", flush=True))
    wall = time.perf_counter() - t0
    best = res.best
    return {"wall_s": round(wall, 1), "trials": [_trial_summary(t) for t in res.study.trials], "counts": res.counts,
            "default_J_s": None if res.default_value is None else round(res.default_value, 4),
            "best": None if best is None else {"number": best.number, "J_s": round(best.value, 4), "params": best.params,
                                               "gate_step": best.user_attrs.get("gate_step"),
                                               "gate_wall_s": best.user_attrs.get("gate_wall_s"), "q": best.user_attrs.get("q")},
            "profile": None if best is None else settings_of(best.params),
            "best_yaml": None if res.best_yaml is None else res.best_yaml.read_text()}


def one_run(wc, scene, starts, settings: dict, seed: int, args) -> dict:
    """`seamgen learn`'s training and rollout with `settings` laid over the defaults (the
    budget, seed and evaluation spacing win, as the command-line options do over a
    --profile), timed by the study's Watch."""
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import SeamEnv
    from seamgen.rl.rollout import rollout, sb3_policy
    from seamgen.rl.train import train
    from seamgen.tune.objective import Watch, passes, quality
    from seamgen.tune.profile import merge
    from seamgen.tune.study import CHECKPOINT_NEVER

    base = {"timesteps": args.timesteps, "seed": seed, "eval_every": args.eval_every, "checkpoint_every": CHECKPOINT_NEVER}
    cfg = TrainConfig.model_validate(merge(settings, base))
    process = wc.cell.process
    load0 = os.getloadavg()[0]
    watch = Watch(_NoPruner(), process, cfg.timesteps)
    with tempfile.TemporaryDirectory(prefix="seamgen-tuning-") as ckpt:
        res = train(wc, scene, starts, cfg, Path(ckpt), on_eval=watch)
    env = SeamEnv(wc, starts, cfg.env, scene=scene)
    out = rollout(wc, env, scene, sb3_policy(res.model, res.vecnorm))
    m = out.metrics
    return {"seed": seed, "gate_step": watch.gate_step,
            "gate_wall_s": None if watch.gate_wall_s is None else round(watch.gate_wall_s, 3),
            "gate_reached": watch.gate_step is not None, "final_ok": bool(out.ok),
            "failed_gates": [k for k, v in m.get("gates", {}).items() if not v],
            "q": round(quality(res.best, process), 4), "best_step": res.best.get("step"),
            "best_passes_gate": passes(res.best, process),
            "tracking_max_mm": m["tracking_error_mm"]["max"], "axis_max_deg": m["axis_error_deg"]["max"],
            "min_clearance_mm": m["min_clearance_mm"],
            "train_wall_s": round(res.wall_s, 2), "steps_per_s": round(res.steps_per_s, 1),
            "evals": "".join("P" if e[2] else "." for e in watch.evals),
            "eval_walls_s": [e[1] for e in watch.evals],
            "load_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def _starts(wc, scene, prof: dict, cache: dict):
    """The start configurations of the profile's env settings (cached: the same for every
    profile without env keys)."""
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import start_configs

    env = TrainConfig.model_validate(prof).env
    key = env.model_dump_json()
    if key not in cache:
        cache[key] = start_configs(wc, scene, env)
    return cache[key]


def _median(xs) -> float | None:
    """Median with None (never reached) as +inf; None if the median itself is infinite."""
    if not xs:
        return None
    m = statistics.median([math.inf if x is None else x for x in xs])
    return None if math.isinf(m) else m


def _ratio(a, b) -> float | None:
    if a is None or b is None or b <= 0:
        return None
    return round(a / b, 3)


def _paired(runs: list[dict], name: str) -> dict:
    """Seed by seed (first repeat), `name` against the default: on how many seeds its wall to
    the gate is shorter / longer, its gate step earlier / the same / later (never = beyond
    the budget)."""
    inf = math.inf
    d = {r["seed"]: r for r in runs if r["setting"] == "default" and r.get("repeat", 0) == 0}
    t = {r["seed"]: r for r in runs if r["setting"] == name and r.get("repeat", 0) == 0}
    both = sorted(set(d) & set(t))

    def v(r, k):
        return inf if r[k] is None else r[k]
    out = {"seeds": len(both), "wall_shorter": 0, "wall_longer": 0, "steps_earlier": 0, "steps_same": 0, "steps_later": 0}
    for sd in both:
        wd, wt, sd_, st = v(d[sd], "gate_wall_s"), v(t[sd], "gate_wall_s"), v(d[sd], "gate_step"), v(t[sd], "gate_step")
        out["wall_shorter"] += wt < wd
        out["wall_longer"] += wt > wd
        out["steps_earlier"] += st < sd_
        out["steps_same"] += st == sd_
        out["steps_later"] += st > sd_
    return out


def summarise(runs: list[dict], study_seed: int = 0) -> dict:
    """Per target and setting: medians over the seeds other than the study's and over all."""
    out: dict = {}
    for target in dict.fromkeys(r["target"] for r in runs):
        rt = [r for r in runs if r["target"] == target]
        s: dict = {"settings": {}}
        for name in dict.fromkeys(r["setting"] for r in rt):
            rs = [r for r in rt if r["setting"] == name]
            block = {}
            for scope, sel in (("held_out", [r for r in rs if r["seed"] != study_seed]), ("all", rs)):
                # one median per seed first (repeats: the median of its walls), then over the seeds
                seeds = sorted({r["seed"] for r in sel})
                per = {sd: [r for r in sel if r["seed"] == sd] for sd in seeds}
                walls = [_median([r["gate_wall_s"] for r in per[sd]]) for sd in seeds]
                steps = [_median([r["gate_step"] for r in per[sd]]) for sd in seeds]
                block[scope] = {
                    "seeds": seeds, "gate_wall_s_median": _median(walls), "gate_step_median": _median(steps),
                    # the gate steps are discrete (0, 2048, ...): the mean says more than the median
                    "gate_step_mean": None if None in steps or not steps else round(statistics.mean(steps), 1),
                    "gate_reached": f"{sum(r['gate_reached'] for r in sel)}/{len(sel)}",
                    "final_ok": f"{sum(r['final_ok'] for r in sel)}/{len(sel)}",
                    "q_median": round(statistics.median(r["q"] for r in sel), 4) if sel else None,
                    "steps_per_s_median": round(statistics.median(r["steps_per_s"] for r in sel), 1) if sel else None,
                    "train_wall_s_median": round(statistics.median(r["train_wall_s"] for r in sel), 2) if sel else None}
            s["settings"][name] = block
        d = s["settings"].get("default")
        for name, b in s["settings"].items():
            if name == "default" or d is None:
                continue
            for scope in ("held_out", "all"):
                b[scope]["wall_ratio"] = _ratio(d[scope]["gate_wall_s_median"], b[scope]["gate_wall_s_median"])
                b[scope]["step_ratio"] = _ratio(d[scope]["gate_step_median"], b[scope]["gate_step_median"])
            lost = [(r0["seed"], r0.get("repeat", 0)) for r0 in rt if r0["setting"] == "default"
                    for r1 in rt if r1["setting"] == name and r1["seed"] == r0["seed"] and r1.get("repeat", 0) == r0.get("repeat", 0)
                    and ((r0["gate_reached"] and not r1["gate_reached"]) or (r0["final_ok"] and not r1["final_ok"]))]
            b["paired_held_out"] = _paired([r for r in rt if r["seed"] != study_seed], name)
            dm, tm = d["held_out"]["gate_wall_s_median"], b["held_out"]["gate_wall_s_median"]
            b["lost_seeds"] = sorted({x[0] for x in lost})
            b["wins"] = bool(tm is not None and (dm is None or tm < dm) and not lost)
        out[target] = s
    return out


def table(res: dict) -> str:
    summ = summarise(res["runs"], res.get("study_seed", 0))
    rows = [("| target | settings | median wall to gate s (seeds ≠ 0) | ratio default/this | median steps to gate (seeds ≠ 0) | ratio of medians "
              "| median wall to gate s (all seeds) | ratio | seed by seed vs default (seeds ≠ 0): wall shorter/longer, "
             "gate earlier/same/later | gate reached | final gates | median q | steps/s | wins |"),
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for target, s in summ.items():
        for name, b in s["settings"].items():
            h, a = b["held_out"], b["all"]
            steps = "not reached" if h["gate_step_median"] is None else f"{h['gate_step_median']:.0f}"
            if h.get("gate_step_mean") is not None:
                steps += f" (mean {h['gate_step_mean']:.0f})"
            wall_h = "not reached" if h["gate_wall_s_median"] is None else f"{h['gate_wall_s_median']:.2f}"
            wall_a = "not reached" if a["gate_wall_s_median"] is None else f"{a['gate_wall_s_median']:.2f}"

            def r(x, name=name):
                return "-" if name == "default" else ("n/a" if x is None else f"{x:.2f}×")
            wins = "-" if name == "default" else ("yes" if b.get("wins") else "no")
            pr = b.get("paired_held_out")
            paired = "-" if pr is None else (f"{pr['wall_shorter']}/{pr['wall_longer']} of {pr['seeds']}; "
                                             f"{pr['steps_earlier']}/{pr['steps_same']}/{pr['steps_later']}")
            rows.append(f"| {target} | {name} | {wall_h} | {r(h.get('wall_ratio'))} | {steps} | {r(h.get('step_ratio'))} "
                        f"| {wall_a} | {r(a.get('wall_ratio'))} | {paired} | {a['gate_reached']} | {a['final_ok']} | {a['q_median']:.3f} "
                        f"| {a['steps_per_s_median']:.0f} | {wins} |")
    out = ["\n".join(rows), ""]
    runs = ["| target | seed | settings | gate step | gate wall s | evaluations (P pass) | final gates | q | train wall s | steps/s |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        gs = "-" if r["gate_step"] is None else str(r["gate_step"])
        gw = "-" if r["gate_wall_s"] is None else f"{r['gate_wall_s']:.2f}"
        fin = "pass" if r["final_ok"] else "fail: " + ", ".join(r["failed_gates"])
        rep = f" (rep {r['repeat']})" if r.get("repeat") else ""
        runs.append(f"| {r['target']} | {r['seed']}{rep} | {r['setting']} | {gs} | {gw} | `{r['evals']}` | {fin} | {r['q']:.3f} "
                    f"| {r['train_wall_s']:.1f} | {r['steps_per_s']:.0f} |")
    out.append("\n".join(runs))
    studies = ["", "| target | study wall s | trials (complete/pruned) | default J s | best trial | best J s | best gate step | best params |",
               "|---|---|---|---|---|---|---|---|"]
    for target, st in res["studies"].items():
        b = st["best"]
        c = st["counts"]
        p = "-" if b is None else ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in sorted(b["params"].items()))
        studies.append(f"| {target} | {st['wall_s']:.0f} | {c.get('COMPLETE', 0)}/{c.get('PRUNED', 0)} | {st['default_J_s']} "
                       f"| {'-' if b is None else b['number']} | {'-' if b is None else b['J_s']} "
                       f"| {'-' if b is None else b['gate_step']} | {p} |")
    out.append("\n".join(studies))
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", nargs="+", default=["wheel_arch"],
                    help="cells under cells/ or task:FAMILY:SEED (a procedural task)")
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--timesteps", type=int, default=16384)
    ap.add_argument("--eval-every", type=int, default=2048)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    ap.add_argument("--repeats", type=int, default=1, help="runs per (seed, settings) (the wall time's noise)")
    ap.add_argument("--no-transfer", action="store_true", help="do not run wheel_arch's profile on the other targets")
    ap.add_argument("--keep", type=Path, default=None, help="keep the studies and tasks in this folder")
    ap.add_argument("--append", action="store_true",
                    help="add to --out: a target studied there keeps its study and profile (no new study); "
                         "its runs of other seeds are kept")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return
    if args.quick:
        args.targets, args.trials, args.timesteps, args.seeds = ["wheel_arch"], 4, 8192, [0, 1]
    import torch

    from seamgen.plan.common import check_reachable
    from seamgen.plan.stage import make_scene
    from seamgen.rl.config import TrainConfig
    from seamgen.workcell import load_workcell

    torch.set_num_threads(1)
    t_start, load_start = time.perf_counter(), [round(x, 2) for x in os.getloadavg()]
    tmp_ctx = tempfile.TemporaryDirectory(prefix="seamgen-tuning-") if args.keep is None else None
    tmp = Path(tmp_ctx.name) if tmp_ctx is not None else args.keep
    tmp.mkdir(parents=True, exist_ok=True)
    targets = list(dict.fromkeys(args.targets))
    if SHIP_FROM in targets:  # its profile is the transfer profile: study it first
        targets.remove(SHIP_FROM)
        targets.insert(0, SHIP_FROM)
    studies, infos, runs, sessions = {}, {}, [], []
    old = json.loads(args.out.read_text()) if args.append and args.out.is_file() else None
    if old is not None:
        for k in ("timesteps", "eval_every"):
            if old[k] != getattr(args, k):
                sys.exit(f"error: --append: {args.out} has {k} {old[k]}, this run {getattr(args, k)}")
        studies, infos = dict(old["studies"]), dict(old["targets"])
        sessions = list(old.get("sessions") or [{"command": c, "targets": list(old["targets"]), "seeds": old["seeds"],
                                                 "wall_s": old.get("wall_s"), "load_average_start": old.get("load_average_start"),
                                                 "load_average_end": old.get("load_average_end")}
                                                for c in old.get("commands", [])])
        new = {(t, s) for t in targets for s in args.seeds}
        runs = [r for r in old["runs"] if (r["target"], r["seed"]) not in new]
    try:
        for target in targets:
            cell_path, info = _target_cell(target, tmp)
            wc = load_workcell(None, None, cell_path)
            check_reachable(wc)
            info["cell"] = str(cell_path.relative_to(ROOT)) if cell_path.is_relative_to(ROOT) else f"(temporary)/{cell_path.parent.name}/cell.yaml"
            infos[target] = info
            if target in studies:
                st = studies[target]
                print(f"{target}: the study of {args.out} (best {st['best']})", flush=True)
            else:
                print(f"{target}: study ({args.trials} trials, {args.timesteps} steps, evaluations every {args.eval_every})",
                      flush=True)
                st = run_target_study(wc, target, args, tmp / "studies" / target.replace(":", "-"))
                make = (f"seamgen tasks --family {info['family']} --seed {info['seed']} --out TASK && "
                        if info["kind"] == "task" else "")
                st["command"] = (make + f"seamgen tune --cell {'TASK/cell.yaml' if make else info['cell']} "
                                 f"--trials {args.trials} --timesteps {args.timesteps} --eval-every {args.eval_every} "
                                 "--seed 0 --out STUDY")
                studies[target] = st
                print(f"{target}: study {st['wall_s']:.0f} s, best {st['best']}", flush=True)
            settings = {"default": {}}
            if st["profile"] is not None:
                settings["tuned"] = st["profile"]
            if not args.no_transfer and target != SHIP_FROM and studies.get(SHIP_FROM, {}).get("profile") is not None:
                settings[f"{SHIP_FROM} profile"] = studies[SHIP_FROM]["profile"]
            scene = make_scene(wc)
            starts_of: dict = {}  # start configurations by env settings (a tune profile has none: one set for all)
            for seed in args.seeds:
                for rep in range(args.repeats):
                    for name, prof in settings.items():  # interleaved: the same load for every setting
                        r = {"target": target, "setting": name, "repeat": rep, **one_run(wc, scene, _starts(wc, scene, prof, starts_of), prof, seed, args)}
                        print(f"  {target} seed {seed}{f' rep {rep}' if args.repeats > 1 else ''} {name:18s}: gate {r['gate_step']} "
                              f"at {r['gate_wall_s']} s, evals {r['evals']}, final {'ok' if r['final_ok'] else r['failed_gates']}, "
                              f"q {r['q']:.3f}, {r['steps_per_s']:.0f} steps/s, load {r['load_1min']}", flush=True)
                        runs.append(r)
    finally:
        if tmp_ctx is not None:
            tmp_ctx.cleanup()
    sessions.append({"command": " ".join([".venv/bin/python benchmarks/tuning.py", *sys.argv[1:]]), "targets": targets,
                     "seeds": args.seeds, "wall_s": round(time.perf_counter() - t_start, 1),
                     "load_average_start": load_start, "load_average_end": [round(x, 2) for x in os.getloadavg()]})
    res = {"benchmark": "tuning", "quick": args.quick, "targets": infos, "trials": args.trials, "timesteps": args.timesteps,
           "eval_every": args.eval_every, "seeds": sorted({r["seed"] for r in runs}), "repeats": args.repeats, "study_seed": 0,
           "rollout_steps": TrainConfig().ppo.n_envs * TrainConfig().ppo.n_steps,
           "commands": [x["command"] for x in sessions],
           "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                       "python": platform.python_version(), "platform": platform.platform(),
                       "torch": torch.__version__, "torch_threads": 1},
           "sessions": sessions, "wall_s": round(sum(x["wall_s"] for x in sessions), 1),
           "studies": studies, "summary": summarise(runs), "runs": runs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(table(res))
    print(f"wall {sessions[-1]['wall_s']:.0f} s, load average {load_start} -> {sessions[-1]['load_average_end']}")


if __name__ == "__main__":
    main()
