"""`seamgen learn`: train (or --load) the PPO agent and roll it out (the rl stage)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.plan import ORDER_HELP, SeamOrder
from seamgen.cli.show import LibraryDefault, err, exit_if_seams_failed, line, out, print_metrics


class ActionName(str, Enum):
    residual = "residual"
    joint = "joint"
    cartesian = "cartesian"


def parse_clip(value: Optional[str]) -> Optional[dict]:
    """--clip: "fixed", "adaptive" or a fixed clip range (a number in (0, 1)) as ppo settings."""
    if value is None:
        return None
    from seamgen.errors import SeamgenError

    v = value.strip().lower()
    if v in ("fixed", "adaptive"):
        return {"clip_mode": v}
    try:
        x = float(v)
    except ValueError:
        x = float("nan")
    if not 0 < x < 1:
        raise SeamgenError(f"--clip: expected fixed, adaptive or a clip range in (0, 1), got {value!r}")
    return {"clip_mode": "fixed", "clip_range": x}


def learn_config(config: Optional[Path], timesteps, envs, seed, action, eval_every, checkpoint_every,
                 profile: Optional[Path] = None, clip: Optional[dict] = None):
    """TrainConfig from an optional YAML file (same keys as seamgen.rl.config.TrainConfig),
    then an optional profile (e.g. `seamgen tune`'s best.yaml) on top of it, then the
    command-line options on top of both (clip: ppo settings from `parse_clip`)."""
    import yaml
    from pydantic import ValidationError

    from seamgen.errors import CellError
    from seamgen.rl.config import TrainConfig

    data: dict = {}
    if config is not None:
        try:
            data = yaml.safe_load(config.read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            raise CellError(f"cannot read the learn config: {e}", config) from None
    if profile is not None:
        from seamgen.tune.profile import load_profile, merge

        data = merge(data, load_profile(profile))
    top = {"timesteps": timesteps, "seed": seed, "eval_every": eval_every, "checkpoint_every": checkpoint_every}
    data.update({k: v for k, v in top.items() if v is not None})
    if envs is not None:
        data["ppo"] = {**data.get("ppo", {}), "n_envs": envs}
    if clip is not None:
        data["ppo"] = {**data.get("ppo", {}), **clip}
    if action is not None:
        data["env"] = {**data.get("env", {}), "action": action.value}
    try:
        return TrainConfig.model_validate(data)
    except ValidationError as e:
        err0 = e.errors()[0]
        where = config or (profile if profile is not None else "options")
        raise CellError(f"{'.'.join(str(x) for x in err0['loc'])}: {err0['msg']}", where) from None


def learn(
    body: Optional[Path] = typer.Argument(None, help="Body mesh (STL/OBJ/PLY); default: the cell's body.mesh"),
    seam: Optional[Path] = typer.Argument(None, help="Seam CSV; default: the cell's seams"),
    cell: Optional[Path] = typer.Option(None, "--cell", help="Cell YAML"),
    robot: Optional[str] = typer.Option(None, "--robot", help="Built-in robot name or URDF path (overrides the cell)"),
    timesteps: Optional[int] = typer.Option(None, "--timesteps", min=1, help="Training budget in env steps (default 40000)"),
    envs: Optional[int] = typer.Option(None, "--envs", min=1, help="Environments stepped in one batch (default 64)"),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default 0)"),
    init_from: Optional[Path] = typer.Option(None, "--init-from", help="Warm start: fine-tune this policy (RUN or POLICY folder)"),
    load: Optional[Path] = typer.Option(None, "--load", help="Skip training: roll out this policy (RUN or POLICY folder)"),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted training from its last checkpoint"),
    force: bool = typer.Option(False, "--force", help="Use a --load policy even if it was trained on other cell inputs"),
    action: Optional[ActionName] = typer.Option(None, "--action", help="Action space (default residual)"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Run folder (default: seamgen-runs/<time>-ppo)"),
    config: Optional[Path] = typer.Option(None, "--config", help="YAML with training settings (seamgen.rl.config.TrainConfig keys)"),
    profile: Optional[Path] = typer.Option(None, "--profile", help="Settings laid over --config, e.g. `seamgen tune`'s best.yaml"),
    eval_every: Optional[int] = typer.Option(None, "--eval-every", min=1, help="Steps between evaluations (default 8192)"),
    checkpoint_every: Optional[int] = typer.Option(None, "--checkpoint-every", min=1, help="Steps between checkpoints (default 8192)"),
    tensorboard: Optional[Path] = typer.Option(None, "--tensorboard", help="Write TensorBoard logs to this folder"),
    clip: Optional[str] = typer.Option(None, "--clip", help="PPO clip range: fixed (default, 0.2), adaptive "
                                       "(steered by the KL of each update) or a fixed value, e.g. 0.15"),
    from_scratch: bool = typer.Option(False, "--from-scratch", help="Train a new policy for this cell instead of "
                                      "starting from the generalist that fits the robot and tool"),
    budget_s: float = typer.Option(LibraryDefault("seamgen.rl.learn", "FINE_TUNE_BUDGET_S"), "--budget-s", min=1,
                                   help="Wall seconds of the fine-tune when the generalist's zero-shot run fails a gate"),
    order: SeamOrder = typer.Option(SeamOrder.auto, "--order", help=ORDER_HELP),
):
    """Roll out the generalist policy that fits the robot and tool (zero-shot), fine-tune it
    if a gate fails; or train (--from-scratch) or --load a policy; several seam files are
    ordered by cycle time as by `seamgen plan`; writes RUN/cell.yaml, trajectory.npz,
    metrics.json and policy/."""
    import shutil

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from seamgen.rl.learn import checkpoint_dir
    from seamgen.rl.learn import learn as run_learn
    from seamgen.runfolder import new_run_path, write_run
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    if load is not None and (resume or init_from is not None):
        raise typer.BadParameter("--load rolls out a finished policy: it cannot be combined with --resume or --init-from")
    if resume and init_from is not None:
        raise typer.BadParameter("--resume continues its own checkpoint: drop --init-from")
    if load is not None:
        given = [n for n, v in (("--action", action), ("--config", config), ("--profile", profile),
                                ("--timesteps", timesteps), ("--envs", envs),
                                ("--eval-every", eval_every), ("--checkpoint-every", checkpoint_every),
                                ("--clip", clip)) if v is not None]
        if given:
            raise typer.BadParameter(f"--load rolls out the policy with the settings it was trained with: drop {', '.join(given)}")
    cfg = learn_config(config, timesteps, envs, seed, action, eval_every, checkpoint_every, profile, parse_clip(clip))
    wc = load_workcell(body, seam, cell, robot)
    if init_from is not None:
        from seamgen.rl.bundle import load_bundle

        load_bundle(init_from)  # a bundle it cannot open is refused before the progress bar starts
    run = out_dir or new_run_path("ppo")
    ckpt = checkpoint_dir(run, out_dir is not None, wc, cfg)
    if load is None and not resume and ckpt.exists():
        shutil.rmtree(ckpt)  # a fresh run does not mix with an old interrupted one
    columns = (TextColumn("learn"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("eta"),
               TimeRemainingColumn(), TextColumn("{task.fields[status]}"))
    with Progress(*columns, console=err, transient=False, disable=load is not None) as bar:
        task = bar.add_task("learn", total=cfg.timesteps, status="")

        def progress(done: int, total: int, status: str) -> None:
            bar.update(task, completed=done, total=total, status=status)

        generalist = not from_scratch and load is None and init_from is None and not resume
        settings = [n for n, v in (("--config", config), ("--profile", profile), ("--clip", clip),
                                   ("--action", action), ("--envs", envs)) if v is not None]
        if generalist and settings:  # training settings ask for a per-cell training
            generalist = False
            bar.console.print(f"{', '.join(settings)} given: training this cell from scratch (a generalist keeps "
                              "its own settings)", markup=False, highlight=False, soft_wrap=True)
        result = run_learn(wc, cfg, ckpt, load=load, init_from=init_from, resume=resume, force=force,
                           progress=progress, tensorboard=tensorboard, generalist=generalist, budget_s=float(budget_s),
                           note=lambda s: bar.console.print(s, markup=False, highlight=False, soft_wrap=True),
                           order=order.value)
    write_run(run, cell_to_yaml_dict(result.workcell.cell), result.trajectory, result.metrics,
              extra_dirs={"policy": result.bundle_dir}, setup=wc.setup)
    if load is None:
        shutil.rmtree(ckpt, ignore_errors=True)
    print_metrics(result.metrics)
    tr = result.train
    if tr["source"] in ("scratch", "fine-tune"):
        out.print(f"{'fine-tuned' if tr['source'] == 'fine-tune' else 'trained'} {tr['timesteps']} steps in "
                  f"{tr['wall_s']:.0f} s ({tr['steps_per_s']:.0f} steps/s), best at step {tr['best_step']}"
                  + (" (stopped at the wall budget)" if tr.get("stopped_at_budget") else ""))
    elif tr["source"] == "zero-shot":
        out.print(f"zero-shot: generalist {tr['policy']['name']}, no training")
    out.print(f"run folder: {run}")
    if not result.ok and tr["source"] == "fine-tune":
        line("the fine-tuned generalist still fails; a global search may find a path: seamgen plan BODY SEAM "
             "--planner search (or seamgen learn --from-scratch)")
    exit_if_seams_failed(result.gates, result.metrics)
