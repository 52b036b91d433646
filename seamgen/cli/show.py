"""What the commands print: the two consoles, one-line messages on stderr, the metric
tables' rows and the failed-gates exit shared by the commands."""

from __future__ import annotations

import importlib
from typing import NoReturn

import typer
from rich.console import Console
from rich.table import Table

out = Console()
err = Console(stderr=True)

MEAN_P95_MAX = ("mean", "p95", "max")
MEAN_MAX = ("mean", "max")


def line(text: str) -> None:
    """One line on stderr, as it is: no rich markup, no highlighting, not cut at the width."""
    err.print(text, markup=False, highlight=False, soft_wrap=True)


def metric_table(title: str) -> Table:
    return Table("metric", "value", title=title)


def stat(s: dict | None, keys: tuple[str, ...] = MEAN_P95_MAX, digits: int = 4, missing: str = "-") -> str:
    """A statistics row of metrics.json, e.g. 'mean 0.0012  p95 0.0030  max 0.0041'."""
    if not s:
        return missing
    return "  ".join(f"{k} {s[k]:.{digits}f}" for k in keys)


def exit_gates_failed(gates: dict, details: list[str], total: int | None = None, more_in: str = "") -> NoReturn:
    """Exit 1: 'quality gates failed: NAMES' on stderr, one indented line per detail, and
    '... N more in WHERE' when `total` counts more details than are given."""
    line(f"quality gates failed: {', '.join(k for k, v in gates.items() if not v)}")
    for d in details:
        line(f"  {d}")
    if total is not None and total > len(details):
        line(f"  ... {total - len(details)} more in {more_in}")
    raise typer.Exit(1)


def exit_if_seams_failed(gates: dict, metrics: dict) -> None:
    """Exit 1 (plan, learn) naming the failed gates and each failing seam's first failure."""
    if not all(gates.values()):
        exit_gates_failed(gates, [f"seam {s['id']}: {s['reason']}" for s in metrics["seams"] if not s["ok"]])


def print_metrics(m: dict) -> None:
    """The metrics table of a planned or learned run."""
    t = metric_table(f"planner: {m['planner']}")
    for key in ("tracking_error_mm", "axis_error_deg"):
        if key in m:
            t.add_row(key, stat(m[key]))
    for key in ("min_clearance_mm", "min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg", "min_wrist_angle_deg", "wall_s"):
        if key in m:
            t.add_row(key, str(m[key]))
    for s in m["seams"]:
        t.add_row(f"seam {s['id']} ({s['length_mm']:.0f} mm)", "ok" if s["ok"] else f"FAIL: {s['reason']}")
    out.print(t)


class LibraryDefault:
    """An option default that is a constant of a library module, read when it is used (by
    parsing or by --help), so that starting the command line does not import that module."""

    def __init__(self, module: str, name: str):
        self.module, self.name = module, name

    def __call__(self):
        return getattr(importlib.import_module(self.module), self.name)

    def __str__(self) -> str:
        return str(self())
