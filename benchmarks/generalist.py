"""Generalists against per-task training and the planners, on bodies none of them saw (issue
10): held-out tasks of the test split (every family) and the example cells, each method side
by side in one run. Writes benchmarks/results/generalist.json.

    .venv/bin/python benchmarks/generalist.py [--per-family 10] [--cells door_inner wheel_arch roof_ditch] [--families F ...]
        [--methods zero-shot fine-tune scratch search naive] [--policies DIR] [--budget-s 60]
        [--no-check] [--ray ADDRESS] [--out FILE]
    .venv/bin/python benchmarks/generalist.py --table   # markdown tables of the last results

Items: the first --per-family reachable seeds of the test split (11 000 and up) of every
family (seamgen.tasks.pool; unreachable seeds are skipped and listed), then --cells.
Methods, each timed from the loaded workcell (scene, start configurations and, for
`search`, its graph included):
  zero-shot  `learn(..., load=G)`: the generalist G that fits the robot and tool, rolled out
  fine-tune  `learn(..., generalist=True)`: what `seamgen learn` does by default — the
             zero-shot run, and if a gate fails a fine-tune from G within --budget-s
  scratch    `learn(...)`: per-task PPO from scratch, the default budget (TrainConfig())
  scratch-joint, scratch-cartesian  the same with `--action joint` / `cartesian` (not run
             unless asked for: the residual / joint / cartesian comparison on the tasks)
  search     `plan(wc, "search")`
  naive      `plan(wc, "naive")`
Per method: the path gates (`ok`), the timed program (`check_run`, unless --no-check), the
wall seconds; per family and overall: pass rates and median wall. --ray fans the items out as
Ray tasks (seamgen.cluster.fan_out; `local` starts one on this machine): the rows are
the serial run's, in the same order; wall times then come from the workers' shared cores."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
CELLS = ("door_inner", "wheel_arch", "roof_ditch")
METHODS = ("zero-shot", "fine-tune", "scratch", "search", "naive")
ACTIONS = {"scratch-joint": "joint", "scratch-cartesian": "cartesian"}  # per-task PPO with another action


def items(per_family: int, cells: list[str], families: list[str] | None = None) -> tuple[list[dict], list[str]]:
    from seamgen.tasks import FAMILIES
    from seamgen.tasks.pool import pool

    tasks, skipped = pool(families or list(FAMILIES), "test", per_family)
    out = [{"name": t.name, "family": t.family, "cell": str(t.cell)} for t in tasks]
    out += [{"name": c, "family": "example cell", "cell": str(ROOT / "cells" / c / "cell.yaml")} for c in cells]
    return out, skipped


def run_item(job: dict) -> dict:
    """Every method on one item (a plain-data row; a Ray task when fanned out)."""
    from transfer import check, figures

    from seamgen.plan.stage import plan
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.generalist import find_generalist
    from seamgen.rl.learn import learn
    from seamgen.workcell import load_workcell

    if job.get("policies"):
        os.environ["SEAMGEN_POLICIES"] = job["policies"]
    wc = load_workcell(None, None, job["cell"])
    g, why = find_generalist(wc)
    row = {"name": job["name"], "family": job["family"], "generalist": g.path.name if g else None,
           "no_generalist": why, "seam_length_mm": round(sum(leg.length for leg in wc.legs) * 1e3, 1)}
    with tempfile.TemporaryDirectory(prefix="seamgen-generalist-") as tmp:
        folder = Path(tmp)
        for m in job["methods"]:
            if m in ("zero-shot", "fine-tune") and g is None:
                row[m] = None
                continue
            t = time.perf_counter()
            try:
                if m in ("search", "naive"):
                    res = plan(wc, m)
                    out, policy_dir, train = res, None, None
                else:
                    kw = {"zero-shot": {"load": g.path if g else None}, "fine-tune": {"generalist": True,
                                                                                       "budget_s": job["budget_s"]}
                          }.get(m, {})
                    cfg = TrainConfig()
                    if m in ACTIONS:
                        cfg = TrainConfig.model_validate({**cfg.model_dump(), "env": {**cfg.env.model_dump(),
                                                                                       "action": ACTIONS[m]}})
                    res = learn(wc, cfg, folder / f"ckpt-{m}", **kw)
                    out, policy_dir, train = res, res.bundle_dir, res.train
            except Exception as e:  # noqa: BLE001 - a method that cannot run on this task is a failure of it
                row[m] = {"ok": False, "error": f"{type(e).__name__}: {e}", "wall_s": round(time.perf_counter() - t, 2)}
                continue
            wall = time.perf_counter() - t
            r = figures(out.metrics, out.gates, wall)
            if train is not None:
                r["train"] = {k: train.get(k) for k in ("source", "timesteps", "wall_s", "stopped_at_budget",
                                                          "starts_tried", "zero_shot_starts_tried")}
            if job["check"]:
                r["check"] = check(wc, out, folder / f"run-{m}", policy_dir)
            row[m] = r
    return row


def _med(xs):
    xs = [x for x in xs if x is not None]
    return round(statistics.median(xs), 3) if xs else None


def _rates(rows: list[dict], m: str) -> dict:
    rs = [r[m] for r in rows if r.get(m) is not None]
    n = len(rs)
    s = {"n": n, "path_pass_rate": round(sum(bool(r["ok"]) for r in rs) / n, 3) if n else None,
         "median_wall_s": _med([r["wall_s"] for r in rs])}
    cs = [r.get("check") for r in rs if "check" in r]
    if cs:
        s["program_pass_rate"] = round(sum(bool(c["ok"]) for c in cs) / len(cs), 3)
    if m == "fine-tune":
        s["fine_tuned"] = sum(1 for r in rs if (r.get("train") or {}).get("source") == "fine-tune")
    return s


def summarise(rows: list[dict], methods) -> dict:
    fams = sorted({r["family"] for r in rows})
    out = {"all_tasks": {m: _rates([r for r in rows if r["family"] != "example cell"], m) for m in methods},
           "families": {f: {m: _rates([r for r in rows if r["family"] == f], m) for m in methods} for f in fams}}
    # the tasks some method made a passing timed program for: what is left is the generator's
    # (reachable, but no method seals it at the cell's speed floor)
    some = [r for r in rows if r["family"] != "example cell"
            and any(((r.get(m) or {}).get("check") or {}).get("ok") for m in methods)]
    out["sealed_by_some_method"] = {m: _rates(some, m) for m in methods}
    a = out["all_tasks"]
    if "zero-shot" in a and "search" in a and a["search"]["median_wall_s"]:
        out["zero_shot_wall_over_search"] = round(a["zero-shot"]["median_wall_s"] / a["search"]["median_wall_s"], 4) \
            if a["zero-shot"]["median_wall_s"] else None
    return out


def _f(v, nd=2):
    return "–" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))


def table(result: dict) -> str:
    methods = result["methods"]
    lines = ["| family | n | " + " | ".join(f"{m} path / program / median s" for m in methods) + " |",
             "|---|---|" + "---|" * len(methods)]
    s = result["summary"]
    blocks = [("all test tasks", s["all_tasks"])]
    if "sealed_by_some_method" in s:
        blocks.append(("test tasks some method seals", s["sealed_by_some_method"]))
    for name, block in [*blocks, *s["families"].items()]:
        n = max((block[m]["n"] for m in methods), default=0)
        cells = [f"{_f(block[m]['path_pass_rate'])} / {_f(block[m].get('program_pass_rate'))} / "
                 f"{_f(block[m]['median_wall_s'], 1)}" for m in methods]
        lines.append(f"| {name} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-family", type=int, default=10, help="test-split tasks per family")
    ap.add_argument("--cells", nargs="*", default=list(CELLS))
    ap.add_argument("--families", nargs="*", default=None, help="task families (default: all)")
    ap.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS + tuple(ACTIONS))
    ap.add_argument("--policies", type=Path, default=None, help="folder of generalists (default: the shipped ones)")
    ap.add_argument("--budget-s", type=float, default=60.0, help="fine-tune wall budget")
    ap.add_argument("--no-check", action="store_true", help="skip the timed program check")
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="fan the items out as Ray tasks (local, auto, HOST:PORT)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "generalist.json")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --out and exit")
    args = ap.parse_args()
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return
    import stable_baselines3  # noqa: F401  imported before any timing
    import torch  # noqa: F401

    t0 = time.perf_counter()
    todo, skipped = items(args.per_family, args.cells, args.families)
    jobs = [{**it, "methods": args.methods, "budget_s": args.budget_s, "check": not args.no_check,
             "policies": str(args.policies.resolve()) if args.policies else None} for it in todo]
    result = {"command": " ".join([".venv/bin/python", "benchmarks/generalist.py", *map(shlex.quote, sys.argv[1:])]),
              "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                          "python": platform.python_version()},
              "load_average_start": [round(x, 2) for x in os.getloadavg()], "methods": args.methods,
              "per_family": args.per_family, "skipped_unreachable": skipped, "rows": []}

    def save() -> None:
        result["summary"] = summarise(result["rows"], args.methods)
        result["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
        result["wall_s"] = round(time.perf_counter() - t0, 1)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")  # partial results survive an interruption

    if args.ray:
        from seamgen.cluster import fan_out

        result["ray"] = args.ray
        result["rows"] = fan_out(run_item, jobs, args.ray)
        save()
    else:
        for job in jobs:
            row = run_item(job)
            result["rows"].append(row)
            print(f"{row['name']}: " + "  ".join(
                f"{m} {'–' if row[m] is None else ('ok' if row[m]['ok'] else 'FAIL')}"
                + ("" if row[m] is None or "check" not in row[m] else f"/{'ok' if row[m]['check']['ok'] else 'FAIL'}")
                + ("" if row[m] is None else f" {row[m]['wall_s']} s") for m in args.methods), flush=True)
            save()
    print(table(result))


if __name__ == "__main__":
    main()
