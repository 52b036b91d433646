"""The example cells' file writers; the geometry they build with lives in
seamgen/tasks/sheetmetal.py (shared with the task families, `seamgen tasks`) and is
re-exported here, so the generators keep calling ``sm.<name>``.

Writers: :func:`export_stl`, :func:`write_seam_csv` (the text of
:func:`seamgen.tasks.sheetmetal.seam_csv_text`), :func:`write_geometry_json`,
:func:`write_cell_files` (body.stl + seam.csv + geometry.json of a one-seam cell),
:func:`print_summary`, :func:`here`.
"""
from __future__ import annotations

import json
import os

import numpy as np
import trimesh

from seamgen.tasks import sheetmetal as geometry
from seamgen.tasks.sheetmetal import *  # noqa: F401,F403  (the geometry: sm.graded, sm.thicken, ...)
from seamgen.tasks.sheetmetal import check_cell, polyline_length, r3, seam_csv_text

__all__ = list(geometry.__all__) + ["export_stl", "write_seam_csv", "write_geometry_json", "write_cell_files",
                             "print_summary", "here"]


def export_stl(mesh, path):
    """Binary STL, millimetres."""
    mesh.export(path, file_type="stl")


def write_seam_csv(path, points, normals=None, seam_id=None, comments=()):
    """Seam CSV: header x,y,z[,nx,ny,nz][,seam]; '#' comment lines; 3 decimals."""
    with open(path, "w", newline="") as fh:
        fh.write(seam_csv_text(points, normals, seam_id, comments))


def write_geometry_json(path, data):
    def conv(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating,)):
            return float(o)
        if isinstance(o, (np.integer,)):
            return int(o)
        if isinstance(o, (np.bool_,)):
            return bool(o)
        raise TypeError(type(o))
    with open(path, "w") as fh:
        json.dump(data, fh, indent=2, default=conv)
        fh.write("\n")


def write_cell_files(folder, name, body, points, normals, description, body_frame,
                     comments, seam_extra=None, extra_checks=None):
    """Write body.stl + seam.csv of a cell, re-read them, check them and write
    geometry.json (the body and seam facts; the placement lives in the cell's cell.yaml)."""
    P = np.round(np.asarray(points, float), 3)
    N = None if normals is None else np.round(np.asarray(normals, float), 3)
    export_stl(body, os.path.join(folder, "body.stl"))
    write_seam_csv(os.path.join(folder, "seam.csv"), P, N, seam_id=None if N is None else 1, comments=comments)
    loaded = trimesh.load(os.path.join(folder, "body.stl"))
    chk = check_cell(loaded, P, N)
    if extra_checks is not None:
        chk.update(extra_checks(loaded, P))
    info = {
        "cell": name,
        "units": "mm",
        "files": {"body": "body.stl", "seam": "seam.csv", "placement": "cell.yaml"},
        "description": description,
        "body_frame": body_frame,
        "bbox_min_mm": r3(loaded.bounds[0]), "bbox_max_mm": r3(loaded.bounds[1]),
        "bbox_size_mm": r3(loaded.extents),
        "triangles": int(len(loaded.faces)),
        "seam": {"points": int(len(P)), "length_mm": round(polyline_length(P), 2),
                 "start_mm": r3(P[0]), "end_mm": r3(P[-1]), "normals_in_csv": N is not None,
                 **(seam_extra or {})},
        "checks": chk,
    }
    write_geometry_json(os.path.join(folder, "geometry.json"), info)
    print(f"{name}: {info['triangles']} triangles, bbox {info['bbox_size_mm']} mm, "
          f"seam {info['seam']['length_mm']} mm / {info['seam']['points']} pts")
    print(f"  checks {chk}")
    return info


def here(file):
    return os.path.dirname(os.path.abspath(file))


def print_summary(name: str, info: dict, seams: list, checks: dict) -> None:
    """The generator's report on stdout: triangles, parts, size, and per seam its length,
    points and the surface checks."""
    print(f"{name}: {info['triangles']} triangles {info['parts']}, bbox {info['bbox_size_mm']} mm")
    for s in seams:
        c = s["checks"]
        print(f"  {s['id']:12s} {s['length_mm']:8.2f} mm / {s['points']} pts, max dist {c['seam_max_dist_mm']} mm, "
              f"step {c['seam_step_min_mm']}-{c['seam_step_max_mm']} mm, normal dot {c['normal_dot_min']}")
    print(f"  checks {checks}")
