"""`seamgen export`: the robot program of a checked run (the program stage)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import LibraryDefault, line, metric_table, out
from seamgen.errors import SeamgenError


class ExportFormat(str, Enum):
    krl = "krl"
    rapid = "rapid"
    urscript = "urscript"
    csv = "csv"


MOTIONLIST = "seamgen.program.motionlist"  # where the point reduction's default tolerances are defined


def export(
    run: Optional[Path] = typer.Argument(None, help="Checked run folder (default: seamgen-runs/latest)"),
    fmt: ExportFormat = typer.Option(..., "--format", help="Program format"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: RUN/programs/<format>)"),
    tol_mm: float = typer.Option(LibraryDefault(MOTIONLIST, "TOL_POS_MM"), "--tol-mm", min=0.001,
                                 help="Position tolerance of the point reduction"),
    tol_deg: float = typer.Option(LibraryDefault(MOTIONLIST, "TOL_ANG_DEG"), "--tol-deg", min=0.001,
                                  help="Orientation tolerance of the point reduction"),
    name: str = typer.Option("SEAMGEN", "--name", help="Main program name (KRL: at most 24 characters)"),
    inline_forms: bool = typer.Option(False, "--inline-forms", help="KRL: pendant-editable inline forms"),
):
    """Write the robot program of a checked run (PTP free moves, reduced LIN passes, gun
    triggers); the folder is replaced as a whole. A run that `seamgen plan` or `learn` left
    untimed is checked first, as `seamgen check` would."""
    from seamgen import runfolder
    from seamgen.program import export_program

    options = {"inline_forms": True} if inline_forms else {}
    if inline_forms and fmt.value != "krl":
        raise SeamgenError("--inline-forms applies to --format krl only", "--inline-forms")
    run_dir = runfolder.resolve_run(run)
    if not runfolder.is_checked(runfolder.read_metrics(run_dir, required=False)):
        from seamgen.check import check_run
        from seamgen.cli.check import print_check

        line("the run is not timed yet: checking it first (as `seamgen check` does)")
        print_check(check_run(run_dir)[0].metrics)
    folder, files, st = export_program(run_dir, fmt.value, out_dir, tol_mm, tol_deg, name, **options)
    t = metric_table(f"export {fmt.value}")
    t.add_row("LIN points", f"{st['lin_points']} for {st['lin_length_m'] * 1000:.0f} mm: {st['points_per_m']:g} /m "
              f"(dense {st['dense_points_per_m']:g} /m)")
    t.add_row("  of which sealing", f"{st['seal_lin_points']} for {st['seal_length_m'] * 1000:.0f} mm: "
              f"{st['seal_points_per_m']:g} /m (dense {st['seal_dense_points_per_m']:g} /m)")
    t.add_row("max deviation", f"{st['max_deviation_mm']:g} mm / {st['max_deviation_deg']:g} deg "
              f"(tolerance {st['tolerance_mm']:g} mm / {st['tolerance_deg']:g} deg)")
    t.add_row("files", ", ".join(files))
    out.print(t)
    out.print(f"program folder: {folder}")
    if st["check_failed_gates"]:
        line(f"the run failed quality gates in `seamgen check`: {', '.join(st['check_failed_gates'])} "
             "(program written for inspection, do not run it)")
        raise typer.Exit(1)
