"""Independent check of the generated example cells (reads the files back).

    python tools/cells/check_cells.py

For every cells/<name>/ with body.stl + seam.csv: mesh loads, watertight,
winding consistent, every shell has volume > 0, <= 60k triangles, seam points
within 0.5 mm of the surface, 5-20 mm spacing, no duplicate consecutive points,
and (if the CSV has normals) dot(csv normal, face normal at closest point) > 0.5.
Exit code 1 if anything fails.
"""
import os
import sys

import trimesh

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
HERE = os.path.join(os.path.dirname(os.path.dirname(TOOLS)), "cells")  # the example cells
import render_previews as render  # noqa: E402
import sheetmetal as sm  # noqa: E402


def check(name):
    d = os.path.join(HERE, name)
    mesh = trimesh.load(os.path.join(d, "body.stl"), force="mesh")
    P, N = render.read_seam_csv(os.path.join(d, "seam.csv"))
    r = sm.check_cell(mesh, P, N)
    step_ok = 5.0 <= r["seam_step_min_mm"] and r["seam_step_max_mm"] <= 20.0
    ok = (r["watertight"] and r["winding_consistent"] and r["all_shells_positive"]
          and r["triangles_ok"] and r["seam_dist_ok"] and r["seam_no_duplicates"]
          and step_ok and len(P) >= 2 and r.get("normals_ok", True))
    print(f"{'OK  ' if ok else 'FAIL'} {name}: {r['triangles']} tris, {r['shells']} shell(s), "
          f"watertight={r['watertight']} winding={r['winding_consistent']} "
          f"seam {len(P)} pts, max dist {r['seam_max_dist_mm']} mm, "
          f"step {r['seam_step_min_mm']}-{r['seam_step_max_mm']} mm"
          + (f", normal dot min {r['normal_dot_min']}" if N is not None else ", no normals"))
    return ok


if __name__ == "__main__":
    names = sys.argv[1:] or sorted(n for n in os.listdir(HERE)
                                   if os.path.isfile(os.path.join(HERE, n, "seam.csv")))
    sys.exit(0 if all([check(n) for n in names]) else 1)
