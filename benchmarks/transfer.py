"""Zero-shot transfer: the shipped policy of a cell rolled out, unchanged, on body variants it
never saw (the body moved and turned a little), against re-planning each variant with
`search` and against the `naive` tracker, side by side in one run. Writes
benchmarks/results/transfer.json.

    .venv/bin/python benchmarks/transfer.py [--n 8] [--seed 0] [--cells wheel_arch door_inner]
                                            [--xyz-mm 25] [--yaw-deg 2.5] [--tilt-deg 1] [--no-check]
                                            [--smoothness-weight W] [--out FILE]
    .venv/bin/python benchmarks/transfer.py --table   # markdown tables of the last results

A variant is the cell's own cell.yaml with body.xyz_mm and body.rpy_deg offset by seeded
uniform draws (x, y, z within ±xyz-mm; roll and pitch within ±tilt-deg; yaw within
±yaw-deg), the same body.stl and seam.csv by absolute path. The seam is given in the body
frame, so it moves with the body. The same draws are used for every cell.

On each variant, with the collision scene built inside each timed call:
  policy  `learn(wc, TrainConfig(), ckpt, load=cells/<cell>/policy, force=True)`: start
          configuration + rollout of the deterministic policy + exact evaluation, no training
  search  `plan(wc, "search")`: the full re-plan
  naive   `plan(wc, "naive")`
policy and search runs are then written to a run folder and timed and checked with
`check_run` (unless --no-check): whether the timed program passes and its cycle time.
The unperturbed cell is run first as a reference (not counted in the summary)."""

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

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
CELLS = ("wheel_arch", "door_inner")
METHODS = ("policy", "search", "naive")


def perturbations(n: int, seed: int, xyz_mm: float, yaw_deg: float, tilt_deg: float) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d = rng.uniform(-xyz_mm, xyz_mm, 3)
        r = rng.uniform([-tilt_deg, -tilt_deg, -yaw_deg], [tilt_deg, tilt_deg, yaw_deg])
        out.append({"dxyz_mm": [round(float(v), 2) for v in d], "drpy_deg": [round(float(v), 3) for v in r]})
    return out


def variant_cell(cell: str, folder: Path, p: dict, smoothness_weight: float | None = None) -> tuple[Path, dict]:
    """cell.yaml of the variant in folder (planner.smoothness_weight set when given);
    returns (path, the body pose written)."""
    src = ROOT / "cells" / cell
    data = yaml.safe_load((src / "cell.yaml").read_text())
    if smoothness_weight is not None:
        data.setdefault("planner", {})["smoothness_weight"] = smoothness_weight
    body = data["body"]
    body["mesh"] = str((src / body["mesh"]).resolve())
    body["xyz_mm"] = [round(a + b, 3) for a, b in zip(body["xyz_mm"], p["dxyz_mm"])]
    body["rpy_deg"] = [round(a + b, 4) for a, b in zip(body["rpy_deg"], p["drpy_deg"])]
    data["seams"] = [{**s, "file": str((src / s["file"]).resolve())} for s in data["seams"]]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "cell.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, {"xyz_mm": body["xyz_mm"], "rpy_deg": body["rpy_deg"]}


def seam_shift_mm(wc, nominal) -> float | None:
    """How far the seam's surface samples moved against the unperturbed cell (max, mm)."""
    a = np.vstack([leg.surface for leg in wc.legs])
    b = np.vstack([leg.surface for leg in nominal.legs])
    return round(float(np.linalg.norm(a - b, axis=1).max() * 1000), 1) if a.shape == b.shape else None


def closest(evals) -> dict:
    """Which part is nearest the body where the path's clearance is smallest, and where."""
    best = min(((float(e.clearance.min()), e) for e in evals), key=lambda x: x[0], default=None)
    if best is None:
        return {}
    e = best[1]
    i = int(np.argmin(e.clearance))
    return {"closest_link": e.closest_link[i], "closest_at_mm": round(float(e.leg.s[i]) * 1000, 1),
            "closest_leg": e.leg.id}


def policy_evals(wc, trajectory: dict) -> list:
    """The exact evaluation of a rollout's joint path, per leg (learn() returns arrays only)."""
    from seamgen.plan.evaluate import evaluate_leg
    from seamgen.plan.stage import make_scene

    scene = make_scene(wc)
    legs = {leg.id: leg for leg in wc.legs}
    return [evaluate_leg(wc, scene, legs[str(lid)], trajectory["q"][trajectory["leg"] == i])
            for i, lid in enumerate(trajectory["leg_ids"])]


def figures(metrics: dict, gates: dict, wall: float) -> dict:
    t, a = metrics.get("tracking_error_mm") or {}, metrics.get("axis_error_deg") or {}
    return {"ok": bool(all(gates.values())), "failed_gates": [k for k, v in gates.items() if not v],
            "collisions": metrics.get("collisions"), "min_clearance_mm": metrics.get("min_clearance_mm"),
            "tracking_max_mm": t.get("max"), "axis_max_deg": a.get("max"),
            "joint_limit_margin_deg": metrics.get("joint_limit_margin_deg"),
            "min_wrist_angle_deg": metrics.get("min_wrist_angle_deg"), "wall_s": round(wall, 2),
            # highest constant TCP speed of the planned (untimed) path, worst seam (None before issue 12)
            "feasible_speed_mm_s": min((s["feasible_speed_mm_s"] for s in metrics.get("seams", [])
                                        if s.get("feasible_speed_mm_s") is not None), default=None),
            "reasons": [s["reason"] for s in metrics.get("seams", []) if not s.get("ok", True)]}


def check(wc, outcome, folder: Path, policy_dir: Path | None) -> dict:
    from seamgen.check.stage import check_run
    from seamgen.runfolder import write_run
    from seamgen.workcell import cell_to_yaml_dict

    from seamgen.motion.assembly import MotionError

    run = write_run(folder, cell_to_yaml_dict(outcome.workcell.cell), outcome.trajectory, outcome.metrics,
                    extra_dirs={"policy": policy_dir} if policy_dir else None)
    t = time.perf_counter()
    try:
        res, _ = check_run(run)
    except MotionError as e:  # the program cannot be built or timed (e.g. a PTP from a pose that is not clear)
        return {"ok": False, "failed_gates": ["program"], "feasible_speed_mm_s": None, "feasible_limit": None,
                "cycle_time_s": None, "min_clearance_mm": None, "collisions": None,
                "wall_s": round(time.perf_counter() - t, 2), "first_failure": f"program: {e}"}
    m = res.metrics
    feas = [p["feasible_speed"] for p in m["check"]["timing"]["passes"]] if m.get("check", {}).get("timing") else []
    worst = min(feas, key=lambda f: f["speed_mm_s"], default=None)
    return {"ok": bool(res.ok), "failed_gates": [k for k, v in res.gates.items() if not v],
            "feasible_speed_mm_s": worst["speed_mm_s"] if worst else None,
            "feasible_limit": worst,  # where and why (check.timing.passes[].feasible_speed)
            "cycle_time_s": m.get("cycle_time_s"), "min_clearance_mm": m.get("min_clearance_mm"),
            "collisions": m.get("collisions"), "wall_s": round(time.perf_counter() - t, 2),
            "first_failure": (m["check"]["failures"][0]["message"] if m["check"]["failures"] else None)}


def run_variant(cell: str, cell_yaml: Path, folder: Path, nominal, do_check: bool) -> dict:
    from seamgen.plan.stage import plan
    from seamgen.rl.bundle import check_inputs, load_bundle
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.learn import learn
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, cell_yaml)
    policy = ROOT / "cells" / cell / "policy"
    row = {"seam_shift_mm": seam_shift_mm(wc, nominal) if nominal is not None else 0.0,
           "stale_inputs": check_inputs(load_bundle(policy), wc, force=True)}
    t = time.perf_counter()
    res = learn(wc, TrainConfig(), folder / "ckpt", load=policy, force=True)
    row["policy"] = figures(res.metrics, res.gates, time.perf_counter() - t)
    row["policy"].update(closest(policy_evals(wc, res.trajectory)))  # untimed
    if do_check:
        row["policy"]["check"] = check(wc, res, folder / "run-policy", res.bundle_dir)
    for planner in ("search", "naive"):
        t = time.perf_counter()
        out = plan(wc, planner)
        row[planner] = figures(out.metrics, out.gates, time.perf_counter() - t)
        row[planner].update(closest(out.evals))
        if do_check and planner == "search":
            row[planner]["check"] = check(wc, out, folder / "run-search", None)
    return row


def _med(xs):
    xs = [x for x in xs if x is not None]
    return round(statistics.median(xs), 3) if xs else None


def summarise(rows: list[dict]) -> dict:
    out = {}
    n = len(rows)
    for m in METHODS:
        rs = [r[m] for r in rows]
        s = {"n": n, "passed": sum(r["ok"] for r in rs), "pass_rate": round(sum(r["ok"] for r in rs) / n, 3) if n else None,
             "median_min_clearance_mm": _med([r["min_clearance_mm"] for r in rs]),
             "min_min_clearance_mm": min((r["min_clearance_mm"] for r in rs if r["min_clearance_mm"] is not None), default=None),
             "median_tracking_max_mm": _med([r["tracking_max_mm"] for r in rs]),
             "median_axis_max_deg": _med([r["axis_max_deg"] for r in rs]),
             "median_wall_s": _med([r["wall_s"] for r in rs]),
             "variants_with_collisions": sum(bool(r["collisions"]) for r in rs)}
        cs = [r["check"] for r in rs if "check" in r]
        if cs:
            s["check_passed"] = sum(c["ok"] for c in cs)
            s["median_cycle_time_s"] = _med([c["cycle_time_s"] for c in cs])
            s["median_check_min_clearance_mm"] = _med([c["min_clearance_mm"] for c in cs])
            s["median_feasible_speed_mm_s"] = _med([c.get("feasible_speed_mm_s") for c in cs])
            s["min_feasible_speed_mm_s"] = min((c["feasible_speed_mm_s"] for c in cs
                                                if c.get("feasible_speed_mm_s") is not None), default=None)
        out[m] = s
    ratios = [r["policy"]["wall_s"] / r["search"]["wall_s"] for r in rows if r["search"]["wall_s"]]
    if out["search"]["median_wall_s"]:
        out["wall_ratio_policy_over_search"] = {
            "of_medians": round(out["policy"]["median_wall_s"] / out["search"]["median_wall_s"], 4),
            "median_per_variant": round(statistics.median(ratios), 4) if ratios else None}
    out["policy_fails_search_passes"] = [r["variant"] for r in rows if not r["policy"]["ok"] and r["search"]["ok"]]
    out["policy_passes_search_fails"] = [r["variant"] for r in rows if r["policy"]["ok"] and not r["search"]["ok"]]
    if all("check" in r["policy"] and "check" in r["search"] for r in rows):
        out["program_policy_fails_search_passes"] = [r["variant"] for r in rows
                                                     if not r["policy"]["check"]["ok"] and r["search"]["check"]["ok"]]
        out["program_policy_passes_search_fails"] = [r["variant"] for r in rows
                                                     if r["policy"]["check"]["ok"] and not r["search"]["check"]["ok"]]
        out["program_neither_passes"] = [r["variant"] for r in rows
                                         if not r["policy"]["check"]["ok"] and not r["search"]["check"]["ok"]]
    out["policy_clearance_minus_search_mm"] = _med([r["policy"]["min_clearance_mm"] - r["search"]["min_clearance_mm"]
                                                   for r in rows if r["policy"]["ok"] and r["search"]["ok"]])
    return out


def _f(v, nd=2):
    return "–" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))


def table(result: dict) -> str:
    lines = [("| cell | method | pass (gates) | median min clearance mm (worst) | median tracking max mm | "
              "median axis max ° | variants with collisions | median wall s | timed program passes | median cycle s |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for cell, c in result["cells"].items():
        for m in METHODS:
            s = c["summary"][m]
            chk = f"{s['check_passed']}/{s['n']}" if "check_passed" in s else "–"
            lines.append(f"| {cell} | {m} | {s['passed']}/{s['n']} | {_f(s['median_min_clearance_mm'])} "
                         f"({_f(s['min_min_clearance_mm'])}) | {_f(s['median_tracking_max_mm'], 4)} | "
                         f"{_f(s['median_axis_max_deg'], 3)} | {s['variants_with_collisions']} | {_f(s['median_wall_s'])} | "
                         f"{chk} | {_f(s.get('median_cycle_time_s'))} |")
    lines += ["", ("| cell | policy / search wall (median per variant) | path passes: policy only / search only | "
                   "program passes: policy only / search only / neither |"), "|---|---|---|---|"]
    for cell, c in result["cells"].items():
        s = c["summary"]
        r = s.get("wall_ratio_policy_over_search") or {}
        a, b, c1, c2, c3 = (", ".join(s.get(k, [])) or "none" for k in (
            "policy_passes_search_fails", "policy_fails_search_passes", "program_policy_passes_search_fails",
            "program_policy_fails_search_passes", "program_neither_passes"))
        lines.append(f"| {cell} | {_f(r.get('median_per_variant'), 3)} | {a} / {b} | {c1} / {c2} / {c3} |")
    lines += ["", ("| cell | variant | dxyz mm | drpy ° | seam moved mm | policy: path, clearance mm (part), wall s | "
                   "search: path, clearance mm (part), wall s | naive: path, clearance mm | "
                   "program policy / search: cycle s, feasible speed |"),
              "|---|---|---|---|---|---|---|---|---|"]

    def ck(x):
        k = x.get("check")
        if k is None:
            return "–"
        feas = f", {_f(k['feasible_speed_mm_s'], 1)} mm/s" if k.get("feasible_speed_mm_s") is not None else ""
        if k["ok"]:
            return _f(k["cycle_time_s"]) + feas
        where = (k["first_failure"] or "").split(", ", 1)[-1].split(":", 1)[0]
        return f"fails ({', '.join(k['failed_gates'])}; {where}){feas}"

    def ok(x):
        return "pass" if x["ok"] else "FAIL " + ",".join(g for g in x["failed_gates"] if g != "all_seams_ok")

    for cell, c in result["cells"].items():
        for r in ([c["nominal"]] if c.get("nominal") else []) + c["variants"]:
            p, s, nv = r["policy"], r["search"], r["naive"]
            lines.append(f"| {cell} | {r['variant']} | {', '.join(_f(v, 1) for v in r['perturbation']['dxyz_mm'])} | "
                         f"{', '.join(_f(v, 2) for v in r['perturbation']['drpy_deg'])} | {_f(r['seam_shift_mm'], 1)} | "
                         f"{ok(p)}, {_f(p['min_clearance_mm'])} ({p.get('closest_link', '?')}), {_f(p['wall_s'])} | "
                         f"{ok(s)}, {_f(s['min_clearance_mm'])} ({s.get('closest_link', '?')}), {_f(s['wall_s'])} | "
                         f"{ok(nv)}, {_f(nv['min_clearance_mm'])} | {ck(p)} / {ck(s)} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=8, help="variants per cell")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cells", nargs="*", default=list(CELLS))
    ap.add_argument("--xyz-mm", type=float, default=25.0, help="translation bound per axis")
    ap.add_argument("--yaw-deg", type=float, default=2.5, help="bound of the turn about z")
    ap.add_argument("--tilt-deg", type=float, default=1.0, help="bound of roll and pitch")
    ap.add_argument("--no-check", action="store_true", help="skip check_run of the policy and search runs")
    ap.add_argument("--smoothness-weight", type=float, default=None,
                    help="planner.smoothness_weight of every variant (default: the cell's)")
    ap.add_argument("--no-nominal", action="store_true", help="skip the unperturbed reference run")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "transfer.json")
    ap.add_argument("--table", action="store_true", help="print the markdown tables of --out and exit")
    args = ap.parse_args()
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return

    import stable_baselines3  # noqa: F401  imported before any timing: the first rollout must not pay for it
    import torch  # noqa: F401

    from seamgen.workcell import load_workcell

    t_start = time.perf_counter()
    perts = perturbations(args.n, args.seed, args.xyz_mm, args.yaw_deg, args.tilt_deg)
    result = {"command": " ".join([".venv/bin/python", "benchmarks/transfer.py", *map(shlex.quote, sys.argv[1:])]),
              "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                          "python": platform.python_version()},
              "load_average_start": [round(x, 2) for x in os.getloadavg()], "seed": args.seed, "n": args.n,
              "bounds": {"xyz_mm": args.xyz_mm, "yaw_deg": args.yaw_deg, "roll_pitch_deg": args.tilt_deg},
              "perturbations": perts, "check": not args.no_check, "smoothness_weight": args.smoothness_weight,
              "cells": {}}
    with tempfile.TemporaryDirectory(prefix="seamgen-transfer-") as tmp:
        for cell in args.cells:
            src = ROOT / "cells" / cell / "cell.yaml"
            nominal = load_workcell(None, None, src)
            c = {"body": yaml.safe_load(src.read_text())["body"], "nominal": None, "variants": []}
            result["cells"][cell] = c
            todo = ([] if args.no_nominal else [("nominal", {"dxyz_mm": [0.0] * 3, "drpy_deg": [0.0] * 3})])
            todo += [(f"v{i}", p) for i, p in enumerate(perts)]
            for name, p in todo:
                folder = Path(tmp) / cell / name
                cell_yaml, pose = variant_cell(cell, folder, p, args.smoothness_weight)
                row = {"variant": name, "perturbation": p, "body_pose": pose,
                       **run_variant(cell, cell_yaml, folder, None if name == "nominal" else nominal, not args.no_check)}
                if name == "nominal":
                    c["nominal"] = row
                else:
                    c["variants"].append(row)
                print(f"{cell} {name} moved {row['seam_shift_mm']} mm: " + "  ".join(
                    f"{m} {'ok' if row[m]['ok'] else 'FAIL'} {row[m]['min_clearance_mm']} mm {row[m]['wall_s']} s"
                    + (f" (check {'ok' if row[m]['check']['ok'] else 'FAIL'} {row[m]['check']['cycle_time_s']} s)"
                       if "check" in row[m] else "") for m in METHODS), flush=True)
                if c["variants"]:
                    c["summary"] = summarise(c["variants"])
                result["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
                result["wall_s"] = round(time.perf_counter() - t_start, 1)
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(result, indent=2) + "\n")  # partial results survive an interruption
    print(table(result))
    for cell, c in result["cells"].items():
        s = c["summary"]
        print(f"{cell}: policy/search wall ratio {s.get('wall_ratio_policy_over_search')}; policy fails where search "
              f"passes: {s['policy_fails_search_passes']}; clearance policy - search (median) "
              f"{s['policy_clearance_minus_search_mm']} mm")
    print(f"wrote {args.out} in {result['wall_s']} s")


if __name__ == "__main__":
    main()
