"""`seamgen tasks`: seeded, procedural sealing tasks written as cell folders (docs/tasks.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from seamgen.cli.show import metric_table, out


def tasks(
    family: Optional[str] = typer.Option(None, "--family", help="Task family (see --list)"),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed, an integer >= 0: 0-9999 train, 10000-10999 validation, 11000 and up test"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Cell folder to write (must not exist, or be empty)"),
    list_families: bool = typer.Option(False, "--list", help="List the task families and exit"),
):
    """Write a seeded, procedural sealing task as a cell folder (--list: the families).

    The folder holds cell.yaml, body.stl, the seam CSV(s) and geometry.json (the
    generator's parameters, the seed and its split); docs/tasks.md."""
    from seamgen.errors import CellError
    from seamgen.tasks import FAMILIES, make_task, split_of, write_task

    if list_families:
        t = Table("family", "tool", "what", title="task families (seamgen tasks --family F --seed S --out DIR)")
        for f in FAMILIES.values():
            t.add_row(f.name, f.tool, f.summary)
        out.print(t)
        return
    missing = [name for name, v in (("--family", family), ("--seed", seed), ("--out", out_dir)) if v is None]
    if missing:
        raise CellError(f"give {', '.join(missing)} (or --list for the families)", "seamgen tasks")
    split = split_of(seed)  # a negative seed is bad input before anything is built
    task = make_task(family, seed)
    info = write_task(task, out_dir)
    p = info["placement"]
    t = metric_table(f"task {info['task']} ({split})")
    t.add_row("body", f"{info['description']}")
    for s in info["seams"]:
        closed = ", closed" if s["closed"] else ""
        t.add_row(f"seam {s['id']}", f"{s['length_mm']:.0f} mm, {s['points']} points{closed}")
    t.add_row("robot / tool", f"{info['robot']} / {info['tool']}")
    t.add_row("placement", f"{p['method']}: xyz {p['xyz_mm']} mm, rpy {p['rpy_deg']} deg")
    t.add_row("reach", f"score {p['reach']['score']:.3f}, binds {p['reach']['binds']}")
    out.print(t)
    out.print(f"cell folder: {out_dir}")
