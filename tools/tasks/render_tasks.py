"""One picture per task family for docs/tasks.md (matplotlib Agg, the way
tools/cells/render_previews.py draws the example cells: shaded body, back faces culled,
seams in red, start green, end black, normal ticks).

    python tools/tasks/render_tasks.py [OUT_DIR] [SEED]    (default: docs/img/tasks, seed 3)

Each picture is the family's task of that seed in its body frame (mm), built with
seamgen.tasks.make_task (no placement, no files but the PNG)."""

from __future__ import annotations

import os
import sys
import textwrap

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tools", "cells"))
import render_previews as render  # noqa: E402

from seamgen.tasks import FAMILIES, make_task  # noqa: E402

# (elev, azim) per family, and the seed to draw when it shows the family better than the default
VIEWS = {"panel": (35, -60), "loop": (40, -55), "arch": (-15, 65), "ditch": (30, -35), "lprofile": (28, -35),
         "corner": (40, -120)}
SEEDS = {"ditch": 0, "lprofile": 1, "panel": 1}


def draw(name: str, seed: int, out_png: str) -> str:
    t = make_task(name, seed)
    elev, azim = VIEWS[name]
    view = render._view_dir(elev, azim)
    layers = [render.mesh_layer(t.mesh, view, max_faces=30000)]
    lines, markers = [], []
    for s in t.seams:
        P, N = s.points, s.normals
        lines.append((P, {"color": "red", "lw": 2.2, "zorder": 5}))
        markers += [(P[0], {"color": "lime"}), (P[-1], {"color": "black", "s": 12})]
        step = max(1, len(P) // 25)
        for p, n in zip(P[::step], N[::step]):
            lines.append((np.array([p, p + 25.0 * n]), {"color": "darkred", "lw": 0.8, "zorder": 5}))
    title = "\n".join(textwrap.wrap(f"{name}, seed {seed}: {t.description}", 92))
    return render.render_scene(out_png, layers, lines, markers, elev=elev, azim=azim, title=title,
                               size_px=(760, 540), max_kb=40)


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "docs", "img", "tasks")
    os.makedirs(out, exist_ok=True)
    for name in FAMILIES:
        seed = int(sys.argv[2]) if len(sys.argv) > 2 else SEEDS.get(name, 3)
        print(draw(name, seed, os.path.join(out, f"{name}.png")))
