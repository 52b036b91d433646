"""`seamgen place`: an editable cell file for a bare body (docs/placement.md)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer

from seamgen.cli.show import metric_table, out

# roll, pitch (deg) that turn the named model axis to the world's +z
UP_RPY_DEG = {"z": (0.0, 0.0), "y": (90.0, 0.0), "x": (0.0, -90.0), "-z": (180.0, 0.0), "-y": (-90.0, 0.0),
              "-x": (0.0, 90.0)}


def place(
    body: Path = typer.Argument(..., help="Body mesh (STL/OBJ/PLY; mm, or m detected by its size)"),
    seams: List[Path] = typer.Argument(..., help="One or more seam CSV files (mm)"),
    out_file: Path = typer.Option(..., "--out", help="Cell YAML to write"),
    robot: Optional[str] = typer.Option(None, "--robot", help="Built-in robot name or URDF path (default: the template's, else kr16)"),
    template: Optional[Path] = typer.Option(None, "--template", help="Cell YAML whose robot, base, tool, process, planner and motion are kept (its body pose is not)"),
    floor_z: float = typer.Option(0.0, "--floor-z", help="Floor height in the world, mm: the body's lowest point stays above it"),
    body_z: Optional[float] = typer.Option(None, "--body-z", help="Fixed height of the body frame in the world, mm (a conveyor or fixture)"),
    riser: Optional[float] = typer.Option(None, "--riser", help="Robot base height above the world origin, mm (a riser or track; default: the template's base)"),
    keep_out: List[str] = typer.Option([], "--keep-out", help="Body-frame box x0,y0,z0,x1,y1,z1 in mm where the robot may not stand (repeatable)"),
    map_file: Optional[Path] = typer.Option(None, "--map", help="Write the reach map (per seam sample: reachable, why not, margins) as JSON"),
    up: Optional[str] = typer.Option(None, "--up", help="The model axis that points up in the cell: z, y, x, -z, -y or -x (default: the template's roll and pitch, else z)"),
):
    """Place the robot for a bare body: side from the seam normals, distance and height by a
    reach score; choose a clear home; write an editable cell file and print what binds."""
    from seamgen.cell.load import load_cell
    from seamgen.cell.models import Body, Cell, Pose, SeamRef
    from seamgen.errors import CellError
    from seamgen.files import atomic_write_json, atomic_write_text
    from seamgen.place import Box, Constraints
    from seamgen.place.cellfile import cell_text
    from seamgen.units import MM
    from seamgen.workcell import resolve_workcell

    try:
        boxes = tuple(Box.parse(b) for b in keep_out)
    except ValueError as e:
        raise CellError(str(e), "--keep-out") from None
    base = load_cell(template) if template is not None else None
    fields = {"body": Body(mesh=body.resolve()), "seams": [SeamRef(file=s.resolve()) for s in seams]}
    if base is not None:
        keep = ("robot", "base", "tool", "process", "planner", "motion")
        cell = Cell(**{k: getattr(base, k) for k in keep}, **fields, source=base.source)
    else:
        cell = Cell(**fields)
    if robot is not None:
        cell = cell.model_copy(update={"robot": robot})
    if up is not None:
        if up not in UP_RPY_DEG:
            raise CellError(f"--up {up!r}: one of {', '.join(UP_RPY_DEG)}", "--up")
        roll, pitch = UP_RPY_DEG[up]
        cell = cell.model_copy(update={"body": cell.body.model_copy(update={"rpy_deg": (roll, pitch, 0.0)})})
    if riser is not None:
        cell = cell.model_copy(update={"base": Pose(xyz_mm=(0.0, 0.0, riser), rpy_deg=cell.base.rpy_deg)})
    cons = Constraints(floor_z=floor_z * MM, body_z=None if body_z is None else body_z * MM, keep_out=boxes)
    wc = resolve_workcell(cell, place=True, constraints=cons)
    atomic_write_text(out_file, cell_text(wc, out_file, ["seamgen place", *sys.argv[2:]]))
    p = wc.setup["placement"]
    if map_file is not None:
        atomic_write_json(map_file, {"body": str(body.resolve()), "robot": str(wc.cell.robot),
                                     "body_xyz_mm": list(wc.cell.body.xyz_mm), "body_rpy_deg": list(wc.cell.body.rpy_deg),
                                     "score": p["score"], "binds": p["binds"], "samples": p["map"]})
    t = metric_table(f"placement of {body.name} for {wc.cell.robot}")
    t.add_row("body xyz mm / rpy deg", f"{list(wc.cell.body.xyz_mm)} / {list(wc.cell.body.rpy_deg)}")
    t.add_row("score", f"{p['score']:.3f}")
    t.add_row("seam samples reached", f"{100 * p['reachable']:.0f} %")
    t.add_row("binds", p["binds"])
    t.add_row("side rule", p["side"])
    t.add_row("candidates scored", f"{p['candidates']} (rejected: {p['rejected'] or 'none'})")
    t.add_row("home deg", str(wc.cell.home_deg) + (f"  ({wc.setup['home']})" if wc.setup.get("home") else ""))
    for note in wc.setup.get("mesh", []):
        t.add_row("mesh", note)
    t.add_row("wall s", f"{p['wall_s']:.1f}")
    out.print(t)
    out.print(f"cell file: {out_file}" + (f"   reach map: {map_file}" if map_file else ""))
