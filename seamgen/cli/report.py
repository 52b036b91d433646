"""`seamgen report`: one self-contained HTML page of a checked run."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import out


def report(
    run: Optional[Path] = typer.Argument(None, help="Checked run folder (default: seamgen-runs/latest)"),
    out_file: Optional[Path] = typer.Option(None, "--out", help="HTML file to write (default: RUN/report.html)"),
):
    """Write one self-contained HTML page (works offline) for a checked run: gates, metrics,
    plots along the seams and over time, a 3D view of the cell, training curves, programs,
    other runs of the same cell. Prints the path written."""
    from seamgen.report import write_report

    path = write_report(run, out_file)
    out.print(str(path), markup=False, highlight=False, soft_wrap=True)
