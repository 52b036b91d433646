"""`seamgen check`: time a run and check the timed trajectory (the motion/check stage). A run
whose paths cannot be timed (MotionError) is reported by main() as `check failed: ...`."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import MEAN_MAX, exit_gates_failed, metric_table, out, stat

PRINTED = 20  # failures listed on stderr; metrics.json holds more


def check(
    run: Optional[Path] = typer.Argument(None, help="Run folder (default: seamgen-runs/latest)"),
):
    """Time the run's joint paths (TOPP-RA seams, Ruckig PTP), check the timed trajectory
    (limits, speed, collisions, wrist) and update RUN/trajectory.npz and RUN/metrics.json."""
    from seamgen.check import check_run
    from seamgen.runfolder import METRICS

    result, run_dir = check_run(run)
    print_check(result.metrics)
    out.print(f"run folder: {run_dir}")
    if not result.ok:
        c = result.metrics["check"]
        exit_gates_failed(result.gates, [f["message"] for f in c["failures"][:PRINTED]], c["n_failures"],
                          f"{run_dir / METRICS} (check.failures)")


def print_check(m: dict) -> None:
    c = m["check"]
    t = metric_table("check")
    t.add_row("speed_deviation_pct", stat(m.get("speed_deviation_pct"), MEAN_MAX, 3))
    if m.get("bead_deviation_pct"):
        t.add_row("bead_deviation_pct", stat(m["bead_deviation_pct"], MEAN_MAX, 3))
        t.add_row("min_speed_pct", f"{m['min_speed_pct']:g} (of the process speed)")
    for key in ("min_clearance_mm", "min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg",
                "min_wrist_angle_deg", "cycle_time_s"):
        t.add_row(key, str(m.get(key)))
    for key in ("tracking_error_mm", "axis_error_deg"):
        if m.get(key):
            t.add_row(key, stat(m[key], MEAN_MAX))
    u = c["limit_utilisation"]
    t.add_row("limit use (v / a / j)", f"{u['velocity']:.2f} / {u['acceleration']:.2f} / {u['jerk']:.2f} of x{c['limits']['limit_scale']:g}")
    for p in c["timing"]["passes"]:
        f = p["feasible_speed"]
        t.add_row(f"seam {p['name']}", f"{p['duration_s']:.2f} s, feasible constant speed {f['speed_mm_s']:g} mm/s "
                  f"(process {p['process_speed_mm_s']:g})")
    t.add_row("samples", f"{c['samples']} every {c['ipo_cycle_ms']:g} ms, {c['collision_check']['body_evaluations']} "
              f"body / {c['collision_check']['self_evaluations']} self evaluations")
    t.add_row("wall_s", str(c["wall_s"]["total"]))
    out.print(t)
