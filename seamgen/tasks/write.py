"""A task written as a normal cell folder, atomically (files.staged_dir): body.stl (mm),
one seam CSV per seam (mm, normals, seam id; docs/seam-csv.md), the cell file and
geometry.json (the family, seed, split, the generator's parameters, the seam checks, the
placement and its reach).

The family's nominal placement is tested first (tasks.reach); where it leaves a seam
sample unreached, the placement search of `seamgen place` (seamgen.place, the same rule)
places the body instead. The home is the one seamgen chooses clear of the body. The
written cell is loaded back (seamgen.workcell.load_workcell) and checked the way
`seamgen plan` checks it (check_reachable) before the folder is moved into place."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import trimesh
import yaml

from seamgen.errors import CellError, PlacementError
from seamgen.files import atomic_write_bytes, atomic_write_text, staged_dir
from seamgen.runfolder import CELL
from seamgen.tasks import sheetmetal as sm
from seamgen.tasks.model import CRANKED_LANCE, Task
from seamgen.tasks.reach import assess
from seamgen.tasks.split import split_of

GENERATOR_VERSION = 1
BODY = "body.stl"
GEOMETRY = "geometry.json"


def flow(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=10_000).strip()
    return text.removesuffix("...").strip()


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    return mesh.export(file_type="stl")


def seam_csv(task: Task, k: int) -> str:
    s = task.seams[k]
    P, N = np.round(s.points, 3), np.round(s.normals, 3)
    comments = [f"{task.family} task, seed {task.seed}: seam {s.id!r}, body frame, mm (seamgen tasks)",
                s.comment or "seam", "normals out of the material"]
    return sm.seam_csv_text(P, N, seam_id=s.id, comments=comments)


def cell_text(task: Task, xyz, rpy, home_deg, placement: str) -> str:
    tool = "the cranked lance of cells/wheel_arch" if task.tool == CRANKED_LANCE else "the default sealing gun"
    lines = [(f"# seamgen tasks: family {task.family}, seed {task.seed} (split {split_of(task.seed)}); "
              "docs/tasks.md. Generated: edit freely."),
             f"# {task.description}",
             f"robot: {task.robot}",
             "base: {xyz_mm: [0, 0, 0], rpy_deg: [0, 0, 0]}",
             f"# placement: {placement}",
             f"body: {flow({'mesh': BODY, 'units': 'mm', 'xyz_mm': list(xyz), 'rpy_deg': list(rpy)})}",
             f"# tool: {tool}",
             f"tool: {flow(task.tool)}",
             f"process: {flow(task.process)}",
             f"planner: {flow(task.planner)}",
             f"seams: {flow([{'file': s.file} for s in task.seams])}"]
    if home_deg is not None:
        lines += ["# home: chosen clear of the body (docs/placement.md, The home pose)",
                  f"home_deg: {flow([round(float(v), 3) for v in home_deg])}"]
    return "\n".join(lines) + "\n"


def r4(v) -> list[float]:
    return [round(float(x), 4) for x in np.asarray(v).ravel()]


def write_task(task: Task, out: str | Path) -> dict:
    """Write the task's cell folder at `out` (which must not exist or be empty); returns
    its geometry.json content. A task no placement lets the robot reach is a
    PlacementError (exit 1), and nothing is written."""
    from seamgen.plan.common import check_reachable
    from seamgen.workcell import load_workcell, resolve_workcell

    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CellError("exists and is not an empty folder (give a new --out)", out)
    with staged_dir(out) as tmp:
        body = stl_bytes(task.mesh)
        atomic_write_bytes(tmp / BODY, body)
        for k, s in enumerate(task.seams):
            atomic_write_text(tmp / s.file, seam_csv(task, k))
        xyz, rpy = task.body_xyz_mm, task.body_rpy_deg
        atomic_write_text(tmp / CELL, cell_text(task, xyz, rpy, None, "the family's rule"))
        wc = load_workcell(None, None, tmp / CELL)
        reach, method = assess(wc), "family"
        if not reach.placement_ok:  # the family's pose does not do: the placement search of seamgen place
            method = "search"
            try:
                wc = resolve_workcell(wc.cell.model_copy(update={"home_deg": None}), place=True)
            except PlacementError as e:
                raise PlacementError(f"{task.family} seed {task.seed}: {e}", "tasks") from None
            xyz, rpy = wc.cell.body.xyz_mm, wc.cell.body.rpy_deg
            reach = assess(wc)
        if not reach.ok:
            raise PlacementError(f"{task.family} seed {task.seed}: robot {task.robot!r} does not reach every seam "
                                 f"sample ({reach.reached} of {reach.scored} scored, {reach.ik_ok} of {reach.samples} "
                                 f"with IK; {', '.join(reach.missed) or reach.binds})", "tasks")
        how = ("the family's rule" if method == "family" else "the placement search of `seamgen place` (the "
               "family's pose left seam samples unreached)")
        placement = f"{how}; score {reach.score:.3f}, binds: {reach.binds}"
        atomic_write_text(tmp / CELL, cell_text(task, xyz, rpy, wc.cell.home_deg, placement))
        final = load_workcell(None, None, tmp / CELL)
        check_reachable(final)
        mesh = trimesh.load(io.BytesIO(body), file_type="stl", force="mesh")
        seams = []
        for s in task.seams:
            P, N = np.round(s.points, 3), np.round(s.normals, 3)
            seams.append({"id": s.id, "file": s.file, "points": len(P), "length_mm": round(s.length_mm, 1),
                          "closed": bool(np.linalg.norm(P[-1] - P[0]) < 1e-6), "start_mm": r4(P[0]),
                          "end_mm": r4(P[-1]), "checks": sm.check_cell(mesh, P, N)})
        info = {
            "task": f"{task.family}-{task.seed}", "family": task.family, "seed": task.seed,
            "split": split_of(task.seed),
            "generator": {"module": f"seamgen.tasks.{task.family}", "version": GENERATOR_VERSION,
                          "params": task.params},
            "description": task.description, "body_frame": task.body_frame, "units": "mm",
            "files": {"body": BODY, "cell": CELL, "seams": [s.file for s in task.seams]},
            "robot": task.robot, "tool": "cranked lance" if task.tool == CRANKED_LANCE else "gun",
            "triangles": len(mesh.faces), "bbox_min_mm": r4(mesh.bounds[0]), "bbox_max_mm": r4(mesh.bounds[1]),
            "seam_length_mm": round(task.seam_length_mm, 1), "seams": seams,
            "placement": {"method": method, "nominal": {"xyz_mm": list(task.body_xyz_mm),
                                                        "rpy_deg": list(task.body_rpy_deg)},
                          "xyz_mm": list(xyz), "rpy_deg": list(rpy), "reach": reach.summary()},
            "home_deg": [round(float(v), 3) for v in wc.cell.home_deg],
        }
        atomic_write_text(tmp / GEOMETRY, json.dumps(info, indent=2) + "\n")
    return info
