"""Draw a placed cell from above and from the side: the body, the robot's A1 axis with its
horizontal reach, the home pose's arm, and the seam samples of a reach map coloured by
their rating (red: not reached).

    python tools/place/render_placement.py CELL.yaml MAP.json OUT.png [--title TEXT]

CELL.yaml and MAP.json as `seamgen place --out CELL.yaml --map MAP.json` writes them.
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from seamgen.place.search import robot_frame  # noqa: E402
from seamgen.report.data import reach_points  # noqa: E402
from seamgen.units import MM  # noqa: E402
from seamgen.workcell import load_workcell  # noqa: E402

MAX_FACES = 6000


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cell")
    ap.add_argument("map")
    ap.add_argument("out")
    ap.add_argument("--title", default=None)
    a = ap.parse_args(argv)
    wc = load_workcell(None, None, a.cell)
    rows = json.loads(open(a.map, encoding="utf-8").read())["samples"]
    reach, shoulder, base = robot_frame(wc.chain)
    V, F = np.asarray(wc.body.vertices) / MM, np.asarray(wc.body.faces)
    if len(F) > MAX_FACES:
        F = F[np.linspace(0, len(F) - 1, MAX_FACES).astype(int)]
    arm = np.vstack([base[None, :3, 3], wc.chain.link_poses(wc.home[None])[0][:, :3, 3]]) / MM
    pts, col, _ = reach_points(wc, rows)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4))
    for ax, (i, j), name in zip(axes, ((0, 1), (0, 2)), ("from above (x, y)", "from the side (x, z)")):
        ax.add_collection(PolyCollection(V[F][:, :, [i, j]], facecolor=(0.55, 0.58, 0.64), edgecolor="none", alpha=0.7))
        if j == 1:
            t = np.linspace(0, 2 * np.pi, 200)
            c = base[:3, 3] / MM
            ax.plot(c[0] + reach / MM * np.cos(t), c[1] + reach / MM * np.sin(t), "--", color="0.5", lw=0.8,
                    label="horizontal reach")
        ax.plot(arm[:, i], arm[:, j], "-o", color="tab:orange", lw=2.5, ms=3, label="arm at home")
        bad = col < 0
        sc = ax.scatter(pts[~bad, i], pts[~bad, j], c=col[~bad], cmap="viridis", vmin=0, vmax=1, s=18, zorder=3)
        if bad.any():
            ax.scatter(pts[bad, i], pts[bad, j], c="red", marker="x", s=30, zorder=4, label="not reached")
        ax.plot(*(base[:3, 3][[i, j]] / MM), "ks", ms=9, label="robot base (A1)")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_title(name)
        ax.set_xlabel("x mm")
        ax.set_ylabel("y mm" if j == 1 else "z mm")
        ax.grid(alpha=0.3)
    fig.colorbar(sc, ax=axes, shrink=0.8, label="mean rating of the best solution (0..1)")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(a.title or f"{wc.cell.body.mesh.name}: body at {list(wc.cell.body.xyz_mm)} mm, "
                 f"yaw {wc.cell.body.rpy_deg[2]:g}°")
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
