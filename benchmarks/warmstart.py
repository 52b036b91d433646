"""Brown-field warm start: steps to the quality gate on a variant of a cell, training from
scratch vs fine-tuning the cell's shipped policy (`--init-from`), side by side in one run.
Writes benchmarks/results/warmstart.json.

    .venv/bin/python benchmarks/warmstart.py [--cell wheel_arch] [--timesteps 16384]

The variant moves the body by (dx, dy) mm and turns it by dyaw degrees about z, and keeps
only the part of the seam between the given fractions of its length (a changed seam)."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import yaml

from seamgen.plan.stage import make_scene
from seamgen.rl.bundle import load_bundle
from seamgen.rl.config import TrainConfig
from seamgen.rl.env import start_configs
from seamgen.rl.train import train
from seamgen.workcell import load_workcell

ROOT = Path(__file__).resolve().parents[1]


def variant_cell(cell: str, folder: Path, dx: float, dy: float, dyaw: float, keep: tuple[float, float]) -> Path:
    src = ROOT / "cells" / cell
    data = yaml.safe_load((src / "cell.yaml").read_text())
    body = data["body"]
    body["mesh"] = str(src / body["mesh"])
    body["xyz_mm"] = [body["xyz_mm"][0] + dx, body["xyz_mm"][1] + dy, body["xyz_mm"][2]]
    body["rpy_deg"] = [body["rpy_deg"][0], body["rpy_deg"][1], body["rpy_deg"][2] + dyaw]
    lines = (src / "seam.csv").read_text().splitlines()
    rows = [ln for ln in lines if ln.strip() and not ln.startswith("#")]
    header, pts = rows[0], rows[1:]
    a, b = int(keep[0] * len(pts)), int(keep[1] * len(pts))
    (folder / "seam.csv").write_text("\n".join([header, *pts[a:b]]) + "\n")
    data["seams"] = [{"file": str(folder / "seam.csv")}]
    (folder / "cell.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return folder / "cell.yaml"


def gate(wc, h: dict) -> bool:
    p = wc.cell.process
    return (not h["failures"] and h["tracking_max_mm"] <= p.position_tolerance_mm
            and h["axis_max_deg"] <= p.axis_tolerance_deg and h["min_clearance_mm"] >= p.clearance_mm)


def run(wc, scene, starts, cfg, init) -> dict:
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as ckpt:
        res = train(wc, scene, starts, cfg, Path(ckpt), init_from=init)
    first = next((h for h in res.history if gate(wc, h)), None)
    return {"wall_s": round(time.perf_counter() - t0, 1), "timesteps": res.timesteps,
            "gate_step": first["step"] if first else None,
            "evals": [{k: h[k] for k in ("step", "tracking_max_mm", "axis_max_deg", "min_clearance_mm", "failures")}
                      for h in res.history]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell", default="wheel_arch")
    ap.add_argument("--timesteps", type=int, default=16384)
    ap.add_argument("--eval-every", type=int, default=2048)
    ap.add_argument("--dx", type=float, default=20.0)
    ap.add_argument("--dy", type=float, default=-15.0)
    ap.add_argument("--dyaw", type=float, default=2.0)
    ap.add_argument("--keep", type=float, nargs=2, default=(0.0, 0.95))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cell = variant_cell(args.cell, Path(tmp), args.dx, args.dy, args.dyaw, tuple(args.keep))
        wc = load_workcell(None, None, cell)
        scene = make_scene(wc)
        cfg = TrainConfig(timesteps=args.timesteps, eval_every=args.eval_every, checkpoint_every=10**9)
        starts = start_configs(wc, scene, cfg.env)
        rows = {"scratch": run(wc, scene, starts, cfg, None),
                "init_from_shipped": run(wc, scene, starts, cfg, load_bundle(ROOT / "cells" / args.cell / "policy"))}
    level = 0.95 * rows["scratch"]["evals"][-1]["min_clearance_mm"]
    for r in rows.values():  # the gate can hold from step 0; this level says how far learning got
        r["steps_to_95pct_final_clearance"] = next((e["step"] for e in r["evals"] if e["min_clearance_mm"] >= level), None)
    out = {"cell": args.cell, "clearance_level_mm": round(level, 2), "variant": {"dx_mm": args.dx, "dy_mm": args.dy, "dyaw_deg": args.dyaw,
                                          "seam_kept": list(args.keep)}, **rows}
    path = ROOT / "benchmarks" / "results" / "warmstart.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    for k, r in rows.items():
        print(f"{k:18s} gate at step {r['gate_step']}, {level:.1f} mm at step {r['steps_to_95pct_final_clearance']}, "
              f"wall {r['wall_s']} s  "
              + "  ".join(f"{e['step']}:{e['min_clearance_mm']:.1f}mm" for e in r["evals"]))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
