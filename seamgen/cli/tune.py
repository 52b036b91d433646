"""`seamgen tune`: an Optuna study of the PPO settings (seamgen.tune, docs/tune.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import line, out


def tune(
    body: Optional[Path] = typer.Argument(None, help="Body mesh (STL/OBJ/PLY); default: the cell's body.mesh"),
    seam: Optional[Path] = typer.Argument(None, help="Seam CSV; default: the cell's seams"),
    cell: Optional[Path] = typer.Option(None, "--cell", help="Cell YAML"),
    trials: int = typer.Option(..., "--trials", min=1, help="Finished trials the study should hold (resumes a study)"),
    storage: Optional[str] = typer.Option(None, "--storage", help="Study storage URL (default sqlite:///DIR/study.db; "
                                          "postgresql://USER:PASSWORD@HOST:PORT/DB shares it between machines)"),
    study: str = typer.Option("seamgen", "--study", help="Study name inside the storage"),
    timesteps: Optional[int] = typer.Option(None, "--timesteps", min=1, help="Training budget of a trial (default 40000)"),
    seed: int = typer.Option(0, "--seed", help="Training seed of every trial and the sampler's seed"),
    eval_every: Optional[int] = typer.Option(None, "--eval-every", min=1, help="Steps between evaluations (default 8192)"),
    out_dir: Path = typer.Option(..., "--out", help="Folder of study.db (SQLite), best.yaml and study.html"),
    ray: Optional[str] = typer.Option(None, "--ray", metavar="ADDRESS",
                                      help="Run the workers as Ray tasks: 'local' (a Ray on this machine), 'auto' or "
                                           "HEAD:6379 (a cluster, with a PostgreSQL --storage; docs/cluster.md)"),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Ray tasks of the study (default: the "
                                          "cluster's CPUs); needs --ray"),
    heartbeat_s: int = typer.Option(10, "--heartbeat-s", min=1, hidden=True, help="Seconds between heartbeats"),
):
    """Tune the PPO settings on a cell: TPE sampler, median pruner, objective = training wall
    seconds to the gates (then quality); writes DIR/best.yaml (for `learn --profile`) and
    DIR/study.html."""
    from seamgen.errors import SeamgenError
    from seamgen.tune.study import fan_out_study, run_study
    from seamgen.workcell import load_workcell

    if workers is not None and ray is None:
        raise SeamgenError("needs --ray (use --ray local on one machine)", "--workers")
    wc = load_workcell(body, seam, cell)
    opts = dict(storage=storage, study_name=study, timesteps=timesteps, seed=seed, eval_every=eval_every,
                heartbeat_s=heartbeat_s, log=line)
    res = (run_study(wc, out_dir, trials, **opts) if ray is None
           else fan_out_study(wc, out_dir, trials, ray, workers, **opts))
    counts = ", ".join(f"{n} {k.lower()}" for k, n in sorted(res.counts.items()))
    out.print(f"study {study!r} ({res.storage}): {counts}", markup=False, highlight=False, soft_wrap=True)
    if res.best is None:
        line("quality gate failed: no trial of the study has completed (all pruned or failed)")
        raise typer.Exit(1)
    b = res.best
    gate = (f"gate at step {b.user_attrs.get('gate_step')} after {b.user_attrs.get('gate_wall_s')} s"
            if b.user_attrs.get("gate_step") is not None else "no gate")
    out.print(f"best: trial {b.number}, J {b.value:.3f} s ({gate}), "
              + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in sorted(b.params.items())),
              markup=False, highlight=False, soft_wrap=True)
    if res.default_value is not None:
        out.print(f"default settings: J {res.default_value:.3f} s", markup=False, highlight=False, soft_wrap=True)
    out.print(f"profile: {res.best_yaml}  (seamgen learn ... --profile {res.best_yaml})", markup=False, highlight=False, soft_wrap=True)
    out.print(f"plots: {res.html}", markup=False, highlight=False, soft_wrap=True)
    if b.user_attrs.get("gate_step") is None:
        line("quality gate failed: no trial passed the gates within its budget")
        raise typer.Exit(1)
