"""Planner benchmark: wall time and quality of `naive` and `search` on every example cell,
measured side by side in one run. Writes benchmarks/results/plan.json.

    .venv/bin/python benchmarks/plan.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

from seamgen.plan.stage import make_scene, plan
from seamgen.workcell import load_workcell

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("tracking_error_mm", "axis_error_deg", "min_clearance_mm", "min_nozzle_clearance_mm",
        "collisions", "joint_limit_margin_deg", "min_wrist_angle_deg")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows = []
    for cell in sorted((ROOT / "cells").glob("*/cell.yaml")):
        t0 = time.perf_counter()
        wc = load_workcell(None, None, cell)
        scene = make_scene(wc)
        setup = time.perf_counter() - t0
        for planner in ("naive", "search"):
            times, out = [], None
            for _ in range(args.repeats):
                t = time.perf_counter()
                out = plan(wc, planner, scene)
                times.append(time.perf_counter() - t)
            m = out.metrics
            rows.append({
                "cell": cell.parent.name, "planner": planner, "ok": out.ok,
                "samples": int(sum(len(leg.s) for leg in wc.legs)),
                "seam_mm": round(sum(leg.length for leg in wc.legs) * 1000, 1),
                "setup_s": round(setup, 3), "wall_s_median": round(statistics.median(times), 3),
                "wall_s_all": [round(x, 3) for x in times],
                **{k: m.get(k) for k in KEYS},
                "reason": "; ".join(s["reason"] for s in m["seams"] if s["reason"]),
            })
            print(f"{cell.parent.name:11s} {planner:6s} ok={out.ok!s:5s} median {rows[-1]['wall_s_median']:7.2f} s "
                  f"clearance {m.get('min_clearance_mm')} mm  {rows[-1]['reason'][:60]}", flush=True)
    out_path = ROOT / "benchmarks" / "results" / "plan.json"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps({"machine": platform.processor() or platform.machine(), "repeats": args.repeats,
                                    "rows": rows}, indent=2) + "\n")
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
