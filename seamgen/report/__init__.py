"""`seamgen report`: one self-contained HTML page for a checked run (RUN/report.html).

data.py gathers and computes what is shown (no plotting), figures.py builds the plotly
figures (the only plotly import of seamgen), html.py lays out the page. plotly.js is
embedded once in the page's head, so the file opens offline (docs/report.md)."""

from __future__ import annotations

import time
from pathlib import Path

from seamgen.runfolder import REPORT as REPORT_NAME


def build_report(run: str | Path | None = None) -> tuple[str, Path]:
    """(HTML text, resolved run folder) of the report of a checked run."""
    from seamgen.report import data, figures, html
    from seamgen.runfolder import resolve_run

    t0 = time.perf_counter()
    run = resolve_run(run)
    d = data.load(run)
    figs = {"view3d": figures.fragment(figures.view_3d(d), "view3d"),
            "along-seam": figures.fragment(figures.along_seam(d), "along-seam"),
            "clearance-time": figures.fragment(figures.clearance_time(d), "clearance-time"),
            "joints": figures.fragment(figures.joints(d), "joints")}
    tr = figures.training(d)
    if tr is not None:
        figs["training"] = figures.fragment(tr, "training")
    return html.page(d, figures.plotly_js(), figs, time.perf_counter() - t0), run


def write_report(run: str | Path | None = None, out: str | Path | None = None) -> Path:
    """Write the report of a checked run (RUN defaults to seamgen-runs/latest) to `out`
    (a file, or a folder to put report.html in; default RUN/report.html), atomically.
    Returns the path written."""
    from seamgen import runfolder

    text, run = build_report(run)
    return runfolder.write_report(runfolder.report_path(run, out), text)


__all__ = ["build_report", "write_report", "REPORT_NAME"]
