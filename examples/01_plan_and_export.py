"""Plan, check and export the door_inner example cell from Python, without the CLI.

What it shows: the four library calls behind `seamgen plan --planner search`,
`seamgen check` and `seamgen export --format krl`:

1. `load_workcell` resolves cells/door_inner/cell.yaml into robot chain, body and seam legs;
2. `seamgen.plan.stage.plan(wc, "search")` plans the seam (nozzle rotation x IK branches,
   dynamic programming) and `write_run` stores the run folder;
3. `check_run` times the path (TOPP-RA, Ruckig) and checks it continuously for collisions
   and limits;
4. `export_program` writes the KUKA KRL program (.src/.dat) with the fewest LIN points
   within the tolerance.

    .venv/bin/python examples/01_plan_and_export.py [OUT]

OUT is the output folder (default: a new temporary folder); the run folder is OUT/run and
the program OUT/run/programs/krl. Exit code 0 when every quality gate holds, 1 otherwise.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from seamgen.check.stage import check_run
from seamgen.plan.stage import plan
from seamgen.program import export_program
from seamgen.runfolder import write_run
from seamgen.workcell import cell_to_yaml_dict, load_workcell

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "door_inner" / "cell.yaml"


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path(tempfile.mkdtemp(prefix="seamgen-example01-"))
    run = out / "run"

    wc = load_workcell(None, None, CELL)  # body and seams come from the cell file
    print(f"cell: {CELL.relative_to(ROOT)}  robot {wc.robot.name}, {len(wc.legs)} seam leg(s), "
          f"{sum(len(leg.s) for leg in wc.legs)} samples")

    planned = plan(wc, "search")
    write_run(run, cell_to_yaml_dict(wc.cell), planned.trajectory, planned.metrics)
    m = planned.metrics
    print(f"plan (search): tracking max {m['tracking_error_mm']['max']:.4f} mm, "
          f"axis max {m['axis_error_deg']['max']:.4f} deg, min clearance {m['min_clearance_mm']} mm, "
          f"collisions {m['collisions']}, wall {m['wall_s']:.1f} s")
    if not planned.ok:
        print("plan failed: " + "; ".join(f"{s['id']}: {s['reason']}" for s in m["seams"] if not s["ok"]))
        return 1

    checked, _ = check_run(run)  # rewrites run/trajectory.npz (timed) and run/metrics.json
    c = checked.metrics
    print(f"check: cycle time {c['cycle_time_s']:.2f} s, speed deviation max {c['speed_deviation_pct']['max']:.3f} %, "
          f"min clearance {c['min_clearance_mm']} mm, joint limit margin {c['joint_limit_margin_deg']} deg, "
          f"min wrist angle {c['min_wrist_angle_deg']} deg")
    if not checked.ok:
        for f in checked.failures[:5]:
            print(f"check failed: {f.message}")
        return 1

    folder, files, st = export_program(run, "krl")  # default folder: run/programs/krl
    print(f"export krl: {st['lin_points']} LIN points for {st['lin_length_m'] * 1000:.0f} mm "
          f"({st['points_per_m']:g} /m, dense {st['dense_points_per_m']:g} /m), "
          f"max deviation {st['max_deviation_mm']:g} mm / {st['max_deviation_deg']:g} deg")
    print(f"files: {', '.join(files)}")
    print(f"program folder: {folder}")
    return 0 if not st["check_failed_gates"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
