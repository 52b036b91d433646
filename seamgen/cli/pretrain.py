"""`seamgen pretrain`: train one policy on many generated tasks (seamgen.pretrain, docs/learn.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import err, line, out


def pretrain(
    out_dir: Path = typer.Option(..., "--out", help="Policy bundle folder to write (the generalist)"),
    robot: str = typer.Option("kr16", "--robot", help="Robot (the task generator places a KR 16)"),
    tool: str = typer.Option("gun", "--tool", help="gun (the default sealing gun) or lance (the cranked lance)"),
    families: Optional[str] = typer.Option(None, "--families", help="Comma-separated task families (default: every "
                                           "family of the tool; seamgen tasks --list)"),
    timesteps: Optional[int] = typer.Option(None, "--timesteps", min=1, help="Training budget in env steps (default 262144)"),
    train_tasks: Optional[int] = typer.Option(None, "--train-tasks", min=1, help="Train-split tasks per family (default 8)"),
    val_tasks: Optional[int] = typer.Option(None, "--val-tasks", min=1, help="Validation-split tasks per family (default 2)"),
    tasks_per_round: Optional[int] = typer.Option(None, "--tasks-per-round", min=1, help="Tasks trained side by side (default 4)"),
    round_steps: Optional[int] = typer.Option(None, "--round-steps", min=1, help="Steps between task draws (default 8192)"),
    eval_every_rounds: Optional[int] = typer.Option(None, "--eval-every-rounds", min=1, help="Rounds between validations (default 4)"),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default 0)"),
    config: Optional[Path] = typer.Option(None, "--config", help="YAML with training settings (seamgen.rl.config.TrainConfig keys)"),
    profile: Optional[Path] = typer.Option(None, "--profile", help="Settings laid over --config, e.g. `seamgen tune`'s best.yaml"),
    envs: Optional[int] = typer.Option(None, "--envs", min=1, help="Environments stepped in one batch (default 64)"),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted pretraining from its last checkpoint"),
):
    """Train a generalist policy for one robot and tool on generated tasks (train split),
    validated on the validation split; writes a policy bundle with its budget, curve and
    validation scores in meta.json."""
    from pydantic import ValidationError
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from seamgen.cli.learn import learn_config
    from seamgen.errors import CellError
    from seamgen.rl.config import PretrainConfig
    from seamgen.pretrain import TOOLS, check_config
    from seamgen.pretrain import pretrain as run_pretrain

    if robot != "kr16":
        raise CellError(f"the task generator places a KR 16 only, not {robot!r}", "--robot")
    if tool not in TOOLS:
        raise CellError(f"unknown tool {tool!r} (tools: {', '.join(TOOLS)})", "--tool")
    train = learn_config(config, None, envs, None, None, None, None, profile)
    data = {"robot": robot, "tool": tool, "train": train.model_dump(mode="json")}
    opts = {"timesteps": timesteps, "train_per_family": train_tasks, "val_per_family": val_tasks,
            "tasks_per_round": tasks_per_round, "round_steps": round_steps, "eval_every_rounds": eval_every_rounds,
            "seed": seed}
    data.update({k: v for k, v in opts.items() if v is not None})
    if families is not None:
        data["families"] = tuple(f.strip() for f in families.split(",") if f.strip())
    try:
        cfg = PretrainConfig.model_validate(data)
    except ValidationError as e:
        e0 = e.errors()[0]
        raise CellError(f"{'.'.join(str(x) for x in e0['loc'])}: {e0['msg']}", "options") from None
    check_config(cfg)
    ckpt = out_dir.parent / f".{out_dir.name}.ckpt"
    if not resume and ckpt.exists():
        import shutil

        shutil.rmtree(ckpt)  # a fresh run does not mix with an old interrupted one
    columns = (TextColumn("pretrain"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("eta"),
               TimeRemainingColumn(), TextColumn("{task.fields[status]}"))
    with Progress(*columns, console=err, transient=False) as bar:
        task = bar.add_task("pretrain", total=cfg.timesteps, status="")

        def progress(done: int, total: int, status: str) -> None:
            bar.update(task, completed=done, total=total, status=status)

        res = run_pretrain(cfg, out_dir, ckpt, resume=resume, log=lambda s: bar.console.print(s, markup=False,
                                                                                                 highlight=False),
                           progress=progress)
    b = res.best
    out.print(f"trained {res.timesteps} steps in {res.wall_s:.0f} s ({res.steps_per_s:.0f} steps/s); best at step "
              f"{b['step']}: validation pass rate {b['pass_rate']:.2f} ("
              + ", ".join(f"{f} {v:.2f}" for f, v in b["families"].items()) + ")",
              markup=False, highlight=False, soft_wrap=True)
    out.print(f"policy: {res.bundle}", markup=False, highlight=False, soft_wrap=True)
    if res.skipped:
        line(f"skipped (no placement reaches them): {', '.join(res.skipped)}")
