"""`seamgen plan`: a classical baseline planner."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import exit_if_seams_failed, out, print_metrics


class PlannerName(str, Enum):
    naive = "naive"
    search = "search"


class SeamOrder(str, Enum):
    auto = "auto"
    exact = "exact"
    heuristic = "heuristic"
    as_given = "as-given"


ORDER_HELP = ("Seam order and directions by cycle time (several seam files): auto (exact up to 8, heuristic above), "
              "exact, heuristic, or as-given (the file order)")  # plan's and learn's --order


def plan(
    body: Optional[Path] = typer.Argument(None, help="Body mesh (STL/OBJ/PLY); default: the cell's body.mesh"),
    seam: Optional[Path] = typer.Argument(None, help="Seam CSV (x,y,z mm [,nx,ny,nz][,seam][,speed]); default: the cell's seams"),
    cell: Optional[Path] = typer.Option(None, "--cell", help="Cell YAML"),
    planner: PlannerName = typer.Option(PlannerName.search, "--planner", help="Classical baseline"),
    robot: Optional[str] = typer.Option(None, "--robot", help="Built-in robot name or URDF path (overrides the cell)"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Run folder (default: seamgen-runs/<time>-<planner>)"),
    order: SeamOrder = typer.Option(SeamOrder.auto, "--order", help=ORDER_HELP),
):
    """Plan the seams with a classical baseline; writes RUN/cell.yaml, trajectory.npz, metrics.json."""
    from seamgen.plan.stage import plan as run_plan
    from seamgen.runfolder import new_run_path, write_run
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    wc = load_workcell(body, seam, cell, robot)
    result = run_plan(wc, planner.value, order=order.value)
    run = out_dir or new_run_path(planner.value)
    write_run(run, cell_to_yaml_dict(result.workcell.cell), result.trajectory, result.metrics, setup=wc.setup)
    print_metrics(result.metrics)
    out.print(f"run folder: {run}")
    exit_if_seams_failed(result.gates, result.metrics)
