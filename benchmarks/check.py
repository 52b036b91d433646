"""Check benchmark: the continuous collision check of a timed sealing trajectory and the wall
time of `seamgen check` on the example cells.

1. Synthetic: a KR 16 seals a 1 m S-shaped seam on a ~50k-triangle curved sheet at 30 mm/s
   (about 3000 samples of 12 ms). Measured on the timed trajectory: the continuous
   clearance check (`certify`, branch and bound with motion bounds; configurations/s =
   samples / wall time), next to `clearance_batch` on every sample (exact near the body,
   no guarantee between samples) and the naive exact distance of every part on a subset.
2. Example cells: `check_run` on a run of each example cell (planned with `--planner search`
   unless --runs DIR holds <cell>/ runs made by `seamgen plan`, which are copied first).

Writes benchmarks/results/check.json and prints markdown tables.

    python benchmarks/check.py [--quick] [--runs DIR]
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from collision import curved_sheet  # noqa: E402  (the same 49,928-triangle benchmark body)
OUT = ROOT / "benchmarks" / "results" / "check.json"
CELLS = ("door_inner", "wheel_arch", "roof_ditch")


def synthetic_cell(d: Path, speed_mm_s: float) -> Path:
    """The sheet as an STL (mm, world = body frame) and a 1 m S-shaped seam on it."""
    sheet = curved_sheet()
    sheet.apply_scale(1000.0)
    sheet.export(d / "body.stl")
    u = np.linspace(0, 1, 201)
    x = 1050 + 400 * u
    y = 250 * np.sin(2 * np.pi * u) * (1 - 0.3 * u)
    X, Y = (x - 1250) / 1000, y / 1000
    z = (0.08 * np.cos(2.5 * X) * np.cos(2.0 * Y) - 0.05 * X + 0.55) * 1000
    (d / "seam.csv").write_text("x,y,z\n" + "\n".join(f"{a:.3f},{b:.3f},{c:.3f}" for a, b, c in zip(x, y, z)) + "\n")
    (d / "cell.yaml").write_text(
        "robot: kr16\nbody: {mesh: body.stl, units: mm}\ntool: {tcp_mm: [0, 0, 250]}\n"
        f"process: {{speed_mm_s: {speed_mm_s}, corner_deg: 90}}\nseams: [{{file: seam.csv}}]\n")
    return d / "cell.yaml"


def synthetic(quick: bool) -> dict:
    from seamgen.check.stage import check_run
    from seamgen.collision.certify import MotionBound, certify
    from seamgen.plan.stage import plan
    from seamgen.runfolder import write_run
    from seamgen.units import MM
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    d = Path(tempfile.mkdtemp(prefix="seamgen-bench-check-"))
    try:
        cell = synthetic_cell(d, 60.0 if quick else 30.0)
        wc = load_workcell(None, None, cell)
        res = plan(wc, "naive")
        run = d / "run"
        write_run(run, cell_to_yaml_dict(wc.cell), res.trajectory, res.metrics)
        t0 = time.perf_counter()
        result, _ = check_run(run)
        check_s = time.perf_counter() - t0
        m = result.metrics
        traj = result.trajectory
        from seamgen.collision.scene import CUTOFF_M, CollisionScene

        scene = CollisionScene(wc.chain, wc.body, wc.cell.tool, cutoff=CUTOFF_M)
        parts = scene.parts
        arm = [k for k, p in enumerate(parts) if p.name != "nozzle"]
        noz = [k for k, p in enumerate(parts) if p.name == "nozzle"]
        res_m = wc.cell.motion.check_resolution_mm * MM
        from seamgen.collision.certify import body_measure

        reps = 1 if quick else 3
        ts, ev = [], 0
        for _ in range(reps):
            t0 = time.perf_counter()
            c = certify(traj, body_measure(scene), MotionBound(wc.chain, parts, [arm, noz]),
                        np.array([wc.cell.process.clearance_mm * MM, res_m]), np.array([True, False]), res_m)
            ts.append(time.perf_counter() - t0)
            ev = c["evaluations"]
        cert_s = float(np.median(ts))
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            cb = scene.clearance_batch(traj.q)
            ts.append(time.perf_counter() - t0)
        batch_s = float(np.median(ts))
        sub = traj.q[:: max(1, len(traj.q) // 40)]
        t0 = time.perf_counter()
        for q in sub:
            scene.exact_distances(q)
        naive_rate = len(sub) / (time.perf_counter() - t0)
        return {
            "body_triangles": int(len(wc.body.faces)), "samples": int(traj.n_samples),
            "cycle_time_s": m["cycle_time_s"], "seam_mm": round(float(wc.legs[0].length) / MM, 1),
            "speed_deviation_pct": m["speed_deviation_pct"], "min_clearance_mm": m["min_clearance_mm"],
            "min_clearance_all_samples_mm": round(float(cb.distance.min()) / MM, 3),
            "min_nozzle_clearance_mm": m["min_nozzle_clearance_mm"], "collisions": m["collisions"],
            "certify_s": round(cert_s, 4), "certify_evaluations": int(ev),
            "certify_configs_per_s": round(traj.n_samples / cert_s, 1),
            "clearance_batch_all_samples_s": round(batch_s, 4),
            "clearance_batch_configs_per_s": round(traj.n_samples / batch_s, 1),
            "naive_exact_configs_per_s": round(naive_rate, 1),
            "self_check_s": m["check"]["collision_check"]["self_s"],
            "self_evaluations": m["check"]["collision_check"]["self_evaluations"],
            "check_run_s": round(check_s, 3), "check_wall_s": m["check"]["wall_s"], "gates": result.gates,
        }
    finally:
        shutil.rmtree(d, ignore_errors=True)


def example_cells(runs_dir: Path | None) -> dict:
    from seamgen.check.stage import check_run

    out = {}
    for name in CELLS:
        d = Path(tempfile.mkdtemp(prefix=f"seamgen-bench-{name}-"))
        try:
            run = d / "run"
            plan_s = None
            if runs_dir is not None and (runs_dir / name / "trajectory.npz").is_file():
                shutil.copytree(runs_dir / name, run)
            else:
                import subprocess

                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "seamgen.cli.app", "plan", "--cell", str(ROOT / "cells" / name / "cell.yaml"),
                                "--planner", "search", "--out", str(run)], check=False, capture_output=True)
                plan_s = round(time.perf_counter() - t0, 2)
            t0 = time.perf_counter()
            result, _ = check_run(run)
            wall = time.perf_counter() - t0
            m = result.metrics
            c = m["check"]
            out[name] = {
                "plan_s": plan_s, "check_s": round(wall, 3), "check_wall_s": c["wall_s"], "samples": c["samples"],
                "cycle_time_s": m["cycle_time_s"], "speed_deviation_pct": m["speed_deviation_pct"],
                "min_clearance_mm": m["min_clearance_mm"], "min_nozzle_clearance_mm": m["min_nozzle_clearance_mm"],
                "collisions": m["collisions"], "joint_limit_margin_deg": m["joint_limit_margin_deg"],
                "min_wrist_angle_deg": m["min_wrist_angle_deg"], "tracking_error_mm": m["tracking_error_mm"],
                "axis_error_deg": m["axis_error_deg"], "limit_utilisation": c["limit_utilisation"],
                "feasible_speed_mm_s": [p["feasible_speed"]["speed_mm_s"] for p in c["timing"]["passes"]],
                "body_evaluations": c["collision_check"]["body_evaluations"],
                "failed_gates": [k for k, v in result.gates.items() if not v],
                "first_failure": c["failures"][0]["message"] if c["failures"] else "",
            }
        finally:
            shutil.rmtree(d, ignore_errors=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="shorter synthetic trajectory, no example cells, no JSON")
    ap.add_argument("--runs", type=Path, default=None, help="folder with <cell>/ run folders made by `seamgen plan`")
    args = ap.parse_args()
    syn = synthetic(args.quick)
    cells = {} if args.quick else example_cells(args.runs)
    out = {"benchmark": "check", "machine": platform.platform(), "synthetic": syn, "cells": cells}
    if not args.quick:
        OUT.parent.mkdir(parents=True, exist_ok=True)
        OUT.write_text(json.dumps(out, indent=2) + "\n")
    s = syn
    print(f"synthetic: KR 16 vs {s['body_triangles']}-triangle sheet, {s['samples']} samples "
          f"({s['cycle_time_s']} s program), seam {s['seam_mm']} mm")
    print("| measurement | wall s | configs/s |\n|---|---|---|")
    print(f"| continuous check (`certify`, {s['certify_evaluations']} evaluations) | {s['certify_s']} | {s['certify_configs_per_s']:,.0f} |")
    print(f"| `clearance_batch` on every sample (no guarantee between samples) | {s['clearance_batch_all_samples_s']} | {s['clearance_batch_configs_per_s']:,.0f} |")
    print(f"| naive exact distance of every part | - | {s['naive_exact_configs_per_s']:,.0f} |")
    print(f"| whole `check_run` (load, scene, program, timing, all checks) | {s['check_run_s']} | - |")
    if cells:
        print("\n| cell | samples | cycle s | speed dev. max % | min clearance mm | collisions | check wall s (scene / program / timing / checks) | failed gates |")
        print("|---|---|---|---|---|---|---|---|")
        for name, r in cells.items():
            w = r["check_wall_s"]
            sd = r["speed_deviation_pct"]["max"] if r["speed_deviation_pct"] else "-"
            print(f"| {name} | {r['samples']} | {r['cycle_time_s']} | {sd} | {r['min_clearance_mm']} | {r['collisions']} | "
                  f"{r['check_s']} ({w['scene']} / {w['program']} / {w['timing']} / {w['check']}) | {', '.join(r['failed_gates']) or '-'} |")
    if not args.quick:
        print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
