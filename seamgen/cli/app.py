"""The seamgen command line: a thin shell over the library functions.

Exit codes: 0 success, 1 a quality gate failed, 2 bad input or usage."""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from seamgen.errors import SeamgenError

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Brown-field sealing programs from a car-body mesh and seam polylines.")
out = Console()
err = Console(stderr=True)
_debug = False


@app.callback()
def _main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks.")):
    global _debug
    _debug = debug


class PlannerName(str, Enum):
    naive = "naive"
    search = "search"


@app.command()
def robots():
    """List the built-in robot names."""
    from seamgen.robots.library import BUILTINS

    t = Table("name", "robot")
    for name, (desc, _) in BUILTINS.items():
        t.add_row(name, desc)
    out.print(t)
    out.print("Also: a path to any 6-axis URDF, or a DH table in the cell file (robot: {dh: [...]}).")


@app.command()
def plan(
    body: Optional[Path] = typer.Argument(None, help="Body mesh (STL/OBJ/PLY); default: the cell's body.mesh"),
    seam: Optional[Path] = typer.Argument(None, help="Seam CSV (x,y,z mm [,nx,ny,nz][,seam][,speed]); default: the cell's seams"),
    cell: Optional[Path] = typer.Option(None, "--cell", help="Cell YAML"),
    planner: PlannerName = typer.Option(PlannerName.search, "--planner", help="Classical baseline"),
    robot: Optional[str] = typer.Option(None, "--robot", help="Built-in robot name or URDF path (overrides the cell)"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Run folder (default: seamgen-runs/<time>-<planner>)"),
):
    """Plan the seams with a classical baseline; writes RUN/cell.yaml, trajectory.npz, metrics.json."""
    from seamgen.plan.stage import plan as run_plan
    from seamgen.runfolder import new_run_path, write_run
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    wc = load_workcell(body, seam, cell, robot)
    result = run_plan(wc, planner.value)
    run = out_dir or new_run_path(planner.value)
    write_run(run, cell_to_yaml_dict(wc.cell), result.trajectory, result.metrics)
    _print_metrics(result.metrics)
    out.print(f"run folder: {run}")
    _exit_if_gates_failed(result.gates, result.metrics)


def _exit_if_gates_failed(gates: dict, metrics: dict) -> None:
    """Exit 1 naming the failed gates and each failing seam's first failure."""
    if all(gates.values()):
        return
    err.print(f"quality gates failed: {', '.join(k for k, v in gates.items() if not v)}")
    for s in metrics["seams"]:
        if not s["ok"]:
            err.print(f"  seam {s['id']}: {s['reason']}")
    raise typer.Exit(1)


def _print_metrics(m: dict) -> None:
    t = Table("metric", "value", title=f"planner: {m['planner']}")
    for key in ("tracking_error_mm", "axis_error_deg"):
        if key in m:
            v = m[key]
            t.add_row(key, f"mean {v['mean']:.4f}  p95 {v['p95']:.4f}  max {v['max']:.4f}")
    for key in ("min_clearance_mm", "min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg", "min_wrist_angle_deg", "wall_s"):
        if key in m:
            t.add_row(key, str(m[key]))
    for s in m["seams"]:
        t.add_row(f"seam {s['id']} ({s['length_mm']:.0f} mm)", "ok" if s["ok"] else f"FAIL: {s['reason']}")
    out.print(t)


# --- learn command (rl stage) ---
class ActionName(str, Enum):
    residual = "residual"
    joint = "joint"
    cartesian = "cartesian"


def _learn_config(config: Optional[Path], timesteps, envs, seed, action, eval_every, checkpoint_every):
    """TrainConfig from an optional YAML file (same keys as seamgen.rl.config.TrainConfig),
    then the command-line options on top."""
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
    top = {"timesteps": timesteps, "seed": seed, "eval_every": eval_every, "checkpoint_every": checkpoint_every}
    data.update({k: v for k, v in top.items() if v is not None})
    if envs is not None:
        data["ppo"] = {**data.get("ppo", {}), "n_envs": envs}
    if action is not None:
        data["env"] = {**data.get("env", {}), "action": action.value}
    try:
        return TrainConfig.model_validate(data)
    except ValidationError as e:
        err0 = e.errors()[0]
        raise CellError(f"{'.'.join(str(x) for x in err0['loc'])}: {err0['msg']}", config or "options") from None


@app.command()
def learn(
    body: Optional[Path] = typer.Argument(None, help="Body mesh (STL/OBJ/PLY); default: the cell's body.mesh"),
    seam: Optional[Path] = typer.Argument(None, help="Seam CSV; default: the cell's seams"),
    cell: Optional[Path] = typer.Option(None, "--cell", help="Cell YAML"),
    robot: Optional[str] = typer.Option(None, "--robot", help="Built-in robot name or URDF path (overrides the cell)"),
    timesteps: Optional[int] = typer.Option(None, "--timesteps", min=1, help="Training budget in env steps (default 40000)"),
    envs: Optional[int] = typer.Option(None, "--envs", min=1, help="Parallel environments (default 4)"),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default 0)"),
    init_from: Optional[Path] = typer.Option(None, "--init-from", help="Warm start: fine-tune this policy (RUN or POLICY folder)"),
    load: Optional[Path] = typer.Option(None, "--load", help="Skip training: roll out this policy (RUN or POLICY folder)"),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted training from its last checkpoint"),
    force: bool = typer.Option(False, "--force", help="Use a --load policy even if it was trained on other cell inputs"),
    action: Optional[ActionName] = typer.Option(None, "--action", help="Action space (default residual)"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Run folder (default: seamgen-runs/<time>-ppo)"),
    config: Optional[Path] = typer.Option(None, "--config", help="YAML with training settings (seamgen.rl.config.TrainConfig keys)"),
    eval_every: Optional[int] = typer.Option(None, "--eval-every", min=1, help="Steps between evaluations (default 8192)"),
    checkpoint_every: Optional[int] = typer.Option(None, "--checkpoint-every", min=1, help="Steps between checkpoints (default 8192)"),
    tensorboard: Optional[Path] = typer.Option(None, "--tensorboard", help="Write TensorBoard logs to this folder"),
):
    """Train (or --load) the moving-target PPO agent and roll it out into the joint path;
    writes RUN/cell.yaml, trajectory.npz, metrics.json and policy/."""
    import shutil

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from seamgen.rl.train import checkpoint_dir
    from seamgen.rl.train import learn as run_learn
    from seamgen.runfolder import new_run_path, write_run
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    if load is not None and (resume or init_from is not None):
        raise typer.BadParameter("--load rolls out a finished policy: it cannot be combined with --resume or --init-from")
    if resume and init_from is not None:
        raise typer.BadParameter("--resume continues its own checkpoint: drop --init-from")
    if load is not None:
        given = [n for n, v in (("--action", action), ("--config", config), ("--timesteps", timesteps), ("--envs", envs),
                                ("--eval-every", eval_every), ("--checkpoint-every", checkpoint_every)) if v is not None]
        if given:
            raise typer.BadParameter(f"--load rolls out the policy with the settings it was trained with: drop {', '.join(given)}")
    cfg = _learn_config(config, timesteps, envs, seed, action, eval_every, checkpoint_every)
    wc = load_workcell(body, seam, cell, robot)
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

        result = run_learn(wc, cfg, ckpt, load=load, init_from=init_from, resume=resume, force=force,
                           progress=progress, tensorboard=tensorboard)
    write_run(run, cell_to_yaml_dict(wc.cell), result.trajectory, result.metrics, extra_dirs={"policy": result.bundle_dir})
    if load is None:
        shutil.rmtree(ckpt, ignore_errors=True)
    _print_metrics(result.metrics)
    tr = result.train
    if load is None:
        out.print(f"trained {tr['timesteps']} steps in {tr['wall_s']:.0f} s ({tr['steps_per_s']:.0f} steps/s), "
                  f"best at step {tr['best_step']}")
    out.print(f"run folder: {run}")
    _exit_if_gates_failed(result.gates, result.metrics)
# --- end learn command ---


# --- check command (motion/check stage) ---
@app.command()
def check(
    run: Optional[Path] = typer.Argument(None, help="Run folder (default: seamgen-runs/latest)"),
):
    """Time the run's joint paths (TOPP-RA seams, Ruckig PTP), check the timed trajectory
    (limits, speed, collisions, wrist) and update RUN/trajectory.npz and RUN/metrics.json."""
    from seamgen.check.stage import check_run
    from seamgen.motion.assembly import MotionError

    try:
        result, run_dir = check_run(run)
    except MotionError as e:  # the run's paths cannot be made into a timed program: a failed check
        if _debug:
            raise
        err.print(f"check failed: {e}", markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(1) from None
    _print_check(result.metrics)
    out.print(f"run folder: {run_dir}")
    if not result.ok:
        failed = [k for k, v in result.gates.items() if not v]
        err.print(f"quality gates failed: {', '.join(failed)}", markup=False, highlight=False)
        c = result.metrics["check"]
        for f in c["failures"][:20]:
            err.print(f"  {f['message']}", markup=False, highlight=False, soft_wrap=True)
        if c["n_failures"] > 20:
            err.print(f"  ... {c['n_failures'] - 20} more in {run_dir / 'metrics.json'} (check.failures)", markup=False)
        raise typer.Exit(1)


def _print_check(m: dict) -> None:
    c = m["check"]
    t = Table("metric", "value", title="check")
    sd = m.get("speed_deviation_pct")
    t.add_row("speed_deviation_pct", f"mean {sd['mean']:.3f}  max {sd['max']:.3f}" if sd else "-")
    for key in ("min_clearance_mm", "min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg",
                "min_wrist_angle_deg", "cycle_time_s"):
        t.add_row(key, str(m.get(key)))
    for key in ("tracking_error_mm", "axis_error_deg"):
        if m.get(key):
            t.add_row(key, f"mean {m[key]['mean']:.4f}  max {m[key]['max']:.4f}")
    u = c["limit_utilisation"]
    t.add_row("limit use (v / a / j)", f"{u['velocity']:.2f} / {u['acceleration']:.2f} / {u['jerk']:.2f} of x{c['limits']['limit_scale']:g}")
    for p in c["timing"]["passes"]:
        f = p["feasible_speed"]
        t.add_row(f"seam {p['name']}", f"{p['duration_s']:.2f} s, feasible constant speed {f['speed_mm_s']:g} mm/s "
                  f"(process {p['process_speed_mm_s']:g})")
    t.add_row("samples", f"{c['samples']} every {c['ipo_cycle_ms']:g} ms, {c['collision_check']['body_evaluations']} "
              f"body / {c['collision_check']['self_evaluations']} self evaluations")
    t.add_row("wall_s", str(c["wall_s"]["total"]))
    out.print(t)


# --- end check command ---


# --- export command (program stage) ---
class ExportFormat(str, Enum):
    krl = "krl"
    rapid = "rapid"
    urscript = "urscript"
    csv = "csv"


@app.command()
def export(
    run: Optional[Path] = typer.Argument(None, help="Checked run folder (default: seamgen-runs/latest)"),
    fmt: ExportFormat = typer.Option(..., "--format", help="Program format"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: RUN/programs/<format>)"),
    tol_mm: float = typer.Option(0.3, "--tol-mm", min=0.001, help="Position tolerance of the point reduction"),
    tol_deg: float = typer.Option(0.5, "--tol-deg", min=0.001, help="Orientation tolerance of the point reduction"),
    name: str = typer.Option("SEAMGEN", "--name", help="Main program name (KRL: at most 24 characters)"),
    inline_forms: bool = typer.Option(False, "--inline-forms", help="KRL: pendant-editable inline forms"),
):
    """Write the robot program of a checked run (PTP free moves, reduced LIN passes, gun
    triggers); the folder is replaced as a whole."""
    from seamgen.program import export_program

    options = {"inline_forms": True} if inline_forms else {}
    if inline_forms and fmt.value != "krl":
        raise SeamgenError("--inline-forms applies to --format krl only", "--inline-forms")
    folder, files, st = export_program(run, fmt.value, out_dir, tol_mm, tol_deg, name, **options)
    t = Table("metric", "value", title=f"export {fmt.value}")
    t.add_row("LIN points", f"{st['lin_points']} for {st['lin_length_m'] * 1000:.0f} mm: {st['points_per_m']:g} /m "
              f"(dense {st['dense_points_per_m']:g} /m)")
    t.add_row("  of which sealing", f"{st['seal_lin_points']} for {st['seal_length_m'] * 1000:.0f} mm: "
              f"{st['seal_points_per_m']:g} /m (dense {st['seal_dense_points_per_m']:g} /m)")
    t.add_row("max deviation", f"{st['max_deviation_mm']:g} mm / {st['max_deviation_deg']:g} deg "
              f"(tolerance {st['tolerance_mm']:g} mm / {st['tolerance_deg']:g} deg)")
    t.add_row("files", ", ".join(files))
    out.print(t)
    out.print(f"program folder: {folder}")
    if st["check_failed_gates"]:
        err.print(f"the run failed quality gates in `seamgen check`: {', '.join(st['check_failed_gates'])} "
                  "(program written for inspection, do not run it)", markup=False, highlight=False)
        raise typer.Exit(1)


# --- end export command ---


# --- verify command (program stage) ---
@app.command()
def verify(
    program: Path = typer.Argument(..., help="Program folder (e.g. RUN/programs/krl) or a file in it"),
    run: Optional[Path] = typer.Option(None, "--run", help="Checked run to compare with (default: export.json's "
                                       "run, else the run the folder is in, else seamgen-runs/latest)"),
):
    """Read a robot program back, run it as the controller would (PTP, LIN, gun), check it
    (collisions, clearance, joint limits and velocities) and compare it with the checked
    trajectory of its run (tracking, nozzle axis, coverage, sealing speed). Writes
    verify.json next to the program."""
    from seamgen.verify import MAX_PRINTED, verify_program

    r = verify_program(program, run)
    m = r.metrics
    t = Table("metric", "value", title=f"verify {r.fmt}")
    for key in ("tracking_error_mm", "axis_error_deg"):
        s = m[key]
        t.add_row(key, f"mean {s['mean']:.4f}  p95 {s['p95']:.4f}  max {s['max']:.4f}" if s else "- (gun never on)")
    c = m["coverage"]
    t.add_row("coverage", f"{c['checked_samples'] - c['uncovered_samples']} / {c['checked_samples']} checked gun-on "
              f"samples, max gap {c['max_gap_mm'] if c['max_gap_mm'] is not None else '-'} mm")
    sd = m["speed_deviation_pct"]
    t.add_row("speed_deviation_pct", f"mean {sd['mean']:.3f}  max {sd['max']:.3f}" if sd else "-")
    t.add_row("min_clearance_mm", f"{m['min_clearance_mm']} ({m['min_clearance_link']})")
    for key in ("min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg", "velocity_use"):
        t.add_row(key, str(m[key]))
    t.add_row("cycle_time_s", f"{m['cycle_time_s']} (checked run {m['reference_cycle_time_s']})")
    st = m["steps"]
    t.add_row("steps", f"{st['ptp']} PTP, {st['lin']} LIN, {st['gun_switches']} gun switches; "
              f"{m['samples']} samples every <= {m['ipo_cycle_ms']:g} ms")
    t.add_row("wall_s", f"{r.wall_s:.3f}")
    out.print(t)
    out.print(f"program folder: {r.folder}", markup=False, highlight=False, soft_wrap=True)
    out.print(f"checked run: {r.run}", markup=False, highlight=False, soft_wrap=True)
    if r.report["reference"]["check_failed_gates"]:
        err.print(f"note: the run failed quality gates in `seamgen check`: "
                  f"{', '.join(r.report['reference']['check_failed_gates'])} (compared with it all the same)",
                  markup=False, highlight=False, soft_wrap=True)
    if not r.ok:
        err.print(f"quality gates failed: {', '.join(k for k, v in r.gates.items() if not v)}", markup=False,
                  highlight=False, soft_wrap=True)
        for v in r.violations[:MAX_PRINTED]:
            err.print(f"  {v.message}", markup=False, highlight=False, soft_wrap=True)
        if len(r.violations) > MAX_PRINTED:
            err.print(f"  ... {len(r.violations) - MAX_PRINTED} more in {r.folder / 'verify.json'}", markup=False,
                      highlight=False, soft_wrap=True)
        raise typer.Exit(1)


# --- end verify command ---


# --- report command (report stage) ---
@app.command()
def report(
    run: Optional[Path] = typer.Argument(None, help="Checked run folder (default: seamgen-runs/latest)"),
    out_file: Optional[Path] = typer.Option(None, "--out", help="HTML file to write (default: RUN/report.html)"),
):
    """Write one self-contained HTML page (works offline) for a checked run: gates, metrics,
    plots along the seams and over time, a 3D view of the cell, training curves, programs,
    other runs of the same cell. Prints the path written."""
    from seamgen.report import write_report

    path = write_report(run, out_file)
    out.print(str(path), markup=False, highlight=False, soft_wrap=True)


# --- end report command ---


# --- regress command (regression stage) ---
def _fmt_value(v) -> str:
    return repr(v) if isinstance(v, float) else str(v)  # all digits: a value at its tolerance edge shows as it is


@app.command()
def regress(
    cells_dir: Path = typer.Argument(Path("cells"), help="Folder of example cells (each with cell.yaml, policy/, expected.json)"),
    update: bool = typer.Option(False, "--update", help="Rewrite each cell's expected.json with today's figures (keeps tolerances)"),
    cell: Optional[list[str]] = typer.Option(None, "--cell", help="Only this cell (repeatable)"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Where the runs go (default: seamgen-runs/<time>-regress)"),
    show_all: bool = typer.Option(False, "--all", help="List every compared figure, not only regressions"),
):
    """Replay every example cell with its shipped policy (no training): roll out, check,
    export every format, verify each, and compare with cells/<name>/expected.json."""
    from seamgen.regress import regress as run_regress
    from seamgen.runfolder import new_run_path

    results = run_regress(cells_dir, out_dir or new_run_path("regress"), update=update, only=cell)
    t = Table("cell", "compared", "regressions", "wall s", "run", title="seamgen regress" + (" --update" if update else ""))
    for r in results:
        bad = [x for x in r.rows if not x.ok]
        t.add_row(r.cell, str(len(r.rows)), str(len(bad)) if bad else "0", f"{r.wall_s:.0f}", str(r.run))
    out.print(t)
    rows = [x for r in results for x in r.rows if show_all or not x.ok]
    if rows:
        d = Table("cell", "metric", "expected", "tol", "got", "", title="figures" if show_all else "regressions")
        for x in rows:
            d.add_row(x.cell, x.key, _fmt_value(x.expected), _fmt_value(x.tol) if x.tol is not None else "=",
                      _fmt_value(x.got), "ok" if x.ok else "REGRESSION")
        out.print(d)
    failed = [x for r in results for x in r.rows if not x.ok]
    if update:
        out.print(f"wrote {len(results)} expected.json file(s)")
        from seamgen.regress import failing_figures

        bad = [f"{r.cell} {k}" for r in results for k in failing_figures(r.figures)]
        if bad:
            err.print(f"the new expectations record failures: {', '.join(bad)} (fix them, or commit this on purpose)",
                      markup=False, highlight=False)
            raise typer.Exit(1)
    if failed:
        for x in failed:
            err.print(f"{x.cell}: {x.key} = {_fmt_value(x.got)}, expected {_fmt_value(x.expected)}"
                      + (f" +- {_fmt_value(x.tol)}" if x.tol else ""), markup=False, highlight=False)
        raise typer.Exit(1)
# --- end regress command ---


def main() -> None:
    """Console entry point. Click (inside typer) turns usage errors into exit 2 and
    typer.Exit into SystemExit; seamgen's own errors become one line and their exit code:
    "error: ..." for bad input (2), "quality gate failed: ..." for an error that is a failed
    gate of the run (exit_code 1, e.g. a MotionError outside `seamgen check`)."""
    try:
        app()
    except SeamgenError as e:
        if _debug:
            raise
        label = "quality gate failed" if e.exit_code == 1 else "error"
        err.print(f"{label}: {e}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(e.exit_code)
    except KeyboardInterrupt:
        err.print("aborted")
        sys.exit(130)
    except Exception as e:
        if _debug:
            raise
        err.print(f"internal error: {type(e).__name__}: {e} (run with --debug for the traceback)", markup=False)
        sys.exit(3)


if __name__ == "__main__":
    main()
