"""The editable cell file `seamgen place` writes: the sections of docs/cell.md in the order
a person reads them, mesh and seam paths relative to the file, the placement's score and
what binds as comments above the body line."""

from __future__ import annotations

import os
from pathlib import Path

import yaml


def _flow(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=10_000).strip()
    return text.removesuffix("...").strip()  # a plain scalar ends its document with '...'


def _rel(path: Path, folder: Path) -> str:
    """The path relative to the cell file's folder when it lies in or below it, else absolute."""
    try:
        rel = os.path.relpath(Path(path).resolve(), folder.resolve())
    except ValueError:  # another drive
        return str(Path(path).resolve())
    return str(Path(path).resolve()) if rel.startswith("..") else rel


def cell_text(wc, out: Path, argv: list[str] | None = None) -> str:
    """The cell YAML of a placed workcell, to be written at `out`."""
    c, folder = wc.cell, Path(out).parent
    p = wc.setup.get("placement") or {}
    body = {"mesh": _rel(c.body.mesh, folder), "units": c.body.units, "xyz_mm": list(c.body.xyz_mm),
            "rpy_deg": list(c.body.rpy_deg)}
    robot = c.robot if isinstance(c.robot, str) else c.robot.model_dump(mode="json")
    if isinstance(robot, str) and robot.lower().endswith(".urdf"):
        robot = _rel((c.source.parent if c.source else Path.cwd()) / robot, folder)
    lines = ["# Written by `seamgen place`" + (f": {' '.join(argv)}" if argv else "") + ". Edit freely.",
             f"robot: {_flow(robot)}",
             f"base: {_flow({'xyz_mm': list(c.base.xyz_mm), 'rpy_deg': list(c.base.rpy_deg)})}"]
    if p:
        lines.append(f"# placement: score {p['score']:.3f}, {100 * p['reachable']:.0f} % of the scored seam samples "
                     f"reached, binds: {p['binds']}; side rule: {p['side']} (docs/placement.md)")
    for note in wc.setup.get("mesh", []):
        lines.append(f"# mesh: {note}")
    lines.append(f"body: {_flow(body)}")
    lines.append(f"tool: {_flow(c.tool.model_dump(mode='json', exclude_none=True))}")
    lines.append(f"process: {_flow(c.process.model_dump(mode='json', exclude_none=True))}")
    lines.append(f"planner: {_flow(c.planner.model_dump(mode='json', exclude_none=True))}")
    lines.append(f"motion: {_flow(c.motion.model_dump(mode='json', exclude_none=True))}")
    lines.append(f"seams: {_flow([{'file': _rel(s.file, folder)} for s in c.seams])}")
    if wc.setup.get("home"):
        lines.append(f"# home: chosen clear of the body ({wc.setup['home']})")
    lines.append(f"home_deg: {_flow([round(v, 3) for v in c.home_deg])}")
    return "\n".join(lines) + "\n"
