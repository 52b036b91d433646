"""`seamgen verify`: read a program back, run it like the controller, compare it with its run."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import MEAN_MAX, exit_gates_failed, line, metric_table, out, stat


def verify(
    program: Path = typer.Argument(..., help="Program folder (e.g. RUN/programs/krl) or a file in it"),
    run: Optional[Path] = typer.Option(None, "--run", help="Checked run to compare with (default: export.json's "
                                       "run, else the run the folder is in, else seamgen-runs/latest)"),
):
    """Read a robot program back, run it as the controller would (PTP, LIN, gun), check it
    (collisions, clearance, joint limits and velocities) and compare it with the checked
    trajectory of its run (tracking, nozzle axis, coverage, sealing speed). Writes
    verify.json next to the program."""
    from seamgen.runfolder import VERIFY
    from seamgen.verify import MAX_PRINTED, verify_program

    r = verify_program(program, run)
    m = r.metrics
    t = metric_table(f"verify {r.fmt}")
    for key in ("tracking_error_mm", "axis_error_deg"):
        t.add_row(key, stat(m[key], missing="- (gun never on)"))
    c = m["coverage"]
    t.add_row("coverage", f"{c['checked_samples'] - c['uncovered_samples']} / {c['checked_samples']} checked gun-on "
              f"samples, max gap {c['max_gap_mm'] if c['max_gap_mm'] is not None else '-'} mm")
    t.add_row("speed_deviation_pct", stat(m["speed_deviation_pct"], MEAN_MAX, 3))
    t.add_row("min_clearance_mm", f"{m['min_clearance_mm']} ({m['min_clearance_link']})")
    for key in ("min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg", "velocity_use"):
        t.add_row(key, str(m[key]))
    t.add_row("cycle_time_s", f"{m['cycle_time_s']} (checked run {m['reference_cycle_time_s']})")
    st = m["steps"]
    t.add_row("steps", f"{st['ptp']} PTP, {st['lin']} LIN, {st['gun_switches']} gun switches; "
              f"{m['samples']} samples every <= {m['ipo_cycle_ms']:g} ms")
    t.add_row("wall_s", f"{r.wall_s:.3f}")
    out.print(t)
    out.print(f"program folder: {r.folder}", markup=False, highlight=False, soft_wrap=True)
    out.print(f"checked run: {r.run}", markup=False, highlight=False, soft_wrap=True)
    if r.report["reference"]["check_failed_gates"]:
        line(f"note: the run failed quality gates in `seamgen check`: "
             f"{', '.join(r.report['reference']['check_failed_gates'])} (compared with it all the same)")
    if not r.ok:
        exit_gates_failed(r.gates, [v.message for v in r.violations[:MAX_PRINTED]], len(r.violations),
                          str(r.folder / VERIFY))
