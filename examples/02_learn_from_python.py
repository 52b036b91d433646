"""Train the PPO moving-target agent from Python on a small cell and compare it with `naive`.

What it shows:

* building a cell from scratch in a folder: a flat plate STL written with trimesh, a
  200 mm straight seam CSV (x,y,z in mm, body frame) and a cell.yaml placing the plate
  1 m in front of a KUKA KR 16, 0.5 m up;
* `seamgen.rl.learn.learn(wc, TrainConfig(...), ckpt_dir)`: the function behind
  `seamgen learn`, here with a tiny budget (2,048 steps, 2 environments), so the numbers
  show the mechanics, not a trained agent (the residual action starts from an accurate
  tracker, so even an untrained policy tracks well on a free plate);
* writing the run folder with the policy bundle as RUN/policy/, then rolling that saved
  bundle out again with `learn(..., load=RUN/policy)` (no training) and getting the same path;
* the `naive` tracker planned on the same workcell and evaluated by the same code.

    .venv/bin/python examples/02_learn_from_python.py [OUT]

OUT (default: a new temporary folder) receives cell/ (the generated cell) and run/ (the
run folder: cell.yaml, trajectory.npz, metrics.json, policy/). Exit code 0 when the learned
path passes every quality gate of the cell, 1 otherwise.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from seamgen.plan.stage import plan
from seamgen.rl.config import PPOConfig, TrainConfig
from seamgen.rl.learn import checkpoint_dir, learn
from seamgen.runfolder import write_run
from seamgen.workcell import cell_to_yaml_dict, load_workcell

SEAM_MM = 200.0  # straight seam length
BUDGET = 2048  # PPO env steps: seconds on 2 cores; `seamgen learn` defaults to 40,000


def write_plate_cell(folder: Path) -> Path:
    """A 600 x 400 x 2 mm plate (top face at z = 0 in its own frame), a straight seam along
    x on the top face, and a cell file. Returns the cell file."""
    folder.mkdir(parents=True, exist_ok=True)
    plate = trimesh.creation.box(extents=(600.0, 400.0, 2.0))  # mm, like most CAD exports
    plate.apply_translation([0.0, 0.0, -1.0])
    plate.export(folder / "body.stl")
    xs = np.linspace(-SEAM_MM / 2, SEAM_MM / 2, 21)  # a point every 10 mm; seamgen resamples to 5 mm
    rows = ["# straight seam on the plate's top face, mm in the body frame", "x,y,z"]
    rows += [f"{x:.3f},0.000,0.000" for x in xs]
    (folder / "seam.csv").write_text("\n".join(rows) + "\n")
    (folder / "cell.yaml").write_text(
        "robot: kr16\n"
        "body: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500], rpy_deg: [0, 0, 0]}\n"
        "tool: {tcp_mm: [0, 0, 250]}\n"
        "process: {speed_mm_s: 100, standoff_mm: 5, clearance_mm: 10}\n"
        "seams: [{file: seam.csv}]\n"
    )
    return folder / "cell.yaml"


def summary(m: dict) -> str:
    return (f"tracking mean {m['tracking_error_mm']['mean']:.4f} max {m['tracking_error_mm']['max']:.4f} mm, "
            f"axis max {m['axis_error_deg']['max']:.4f} deg, min clearance {m['min_clearance_mm']} mm, "
            f"collisions {m['collisions']}")


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path(tempfile.mkdtemp(prefix="seamgen-example02-"))
    cell = write_plate_cell(out / "cell")
    run = out / "run"
    wc = load_workcell(None, None, cell)
    print(f"cell: {cell}  ({len(wc.legs)} leg, {wc.legs[0].length * 1000:.0f} mm, {len(wc.legs[0].s)} samples)")

    # 2 envs x 256 steps per PPO update: 4 updates in the budget, an evaluation every 1,024 steps
    cfg = TrainConfig(timesteps=BUDGET, seed=0, eval_every=1024, checkpoint_every=BUDGET,
                      ppo=PPOConfig(n_envs=2, n_steps=256, batch_size=128, n_epochs=4))
    ckpt = checkpoint_dir(run, True, wc, cfg)  # OUT/.run.ckpt, as `seamgen learn --out OUT/run` uses
    result = learn(wc, cfg, ckpt)
    write_run(run, cell_to_yaml_dict(result.workcell.cell), result.trajectory, result.metrics,
              extra_dirs={"policy": result.bundle_dir})
    shutil.rmtree(ckpt, ignore_errors=True)
    tr = result.train
    print(f"trained {tr['timesteps']} steps in {tr['wall_s']:.1f} s ({tr['steps_per_s']:.0f} steps/s), "
          f"best evaluation at step {tr['best_step']}")
    ppo_m = result.metrics
    print(f"ppo:   {summary(ppo_m)}")

    reloaded = learn(wc, cfg, ckpt, load=run / "policy")  # roll the saved bundle out again
    same = np.allclose(reloaded.trajectory["q"], result.trajectory["q"], atol=1e-9)
    print(f"reloaded policy/: same joint path {same}")

    naive = plan(wc, "naive")
    naive_m = naive.metrics
    print(f"naive: {summary(naive_m)}")
    d_track = ppo_m["tracking_error_mm"]["max"] - naive_m["tracking_error_mm"]["max"]
    d_clear = ppo_m["min_clearance_mm"] - naive_m["min_clearance_mm"]
    print(f"ppo - naive: tracking max {d_track:+.4f} mm, min clearance {d_clear:+.3f} mm")
    print(f"gates: ppo {'pass' if result.ok else 'FAIL'}, naive {'pass' if naive.ok else 'FAIL'}")
    print(f"policy folder: {run / 'policy'}")
    print(f"run folder: {run}")
    return 0 if result.ok and same else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
