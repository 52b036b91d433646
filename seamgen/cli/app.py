"""The seamgen command line: a thin shell over the library functions, one module per
command in seamgen/cli/, what they print in seamgen/cli/show.py.

Exit codes: 0 success, 1 a quality gate failed, 2 bad input or usage, 3 internal error
(a bug), 130 interrupted (Ctrl-C)."""

from __future__ import annotations

import sys

import typer

from seamgen.cli import check, export, learn, place, plan, policy, pretrain, regress, report, robots, tasks, tune, verify
from seamgen.cli.show import line
from seamgen.errors import SeamgenError

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Brown-field sealing programs from a car-body mesh and seam polylines.")
for _command in (robots.robots, place.place, plan.plan, learn.learn, check.check, export.export, verify.verify,
                 report.report, regress.regress, tune.tune, tasks.tasks, pretrain.pretrain):
    app.command()(_command)
app.add_typer(policy.app, name="policy")  # seamgen policy convert

# what a SeamgenError of exit code 1 (a failed gate, e.g. a MotionError) is called on stderr
GATE_ERROR_LABEL = {"check": "check failed"}  # check: the run's paths cannot be made into a timed program
_state = {"debug": False, "command": None}


@app.callback()
def _main(ctx: typer.Context, debug: bool = typer.Option(False, "--debug", help="Show tracebacks.")):
    _state.update(debug=debug, command=ctx.invoked_subcommand)


def main() -> None:
    """Console entry point. Click (inside typer) turns usage errors into exit 2 and
    typer.Exit into SystemExit; seamgen's own errors become one line and their exit code:
    "error: ..." for bad input (2), "quality gate failed: ..." for an error that is a failed
    gate of the run (exit_code 1, e.g. a MotionError; "check failed: ..." in `seamgen check`).
    Anything else is a bug: "internal error: ..." and exit 3. Ctrl-C exits 130 (typer does
    that silently inside a command; "aborted" is printed for one outside it)."""
    _state.update(debug=False, command=None)
    try:
        app()
    except SeamgenError as e:
        if _state["debug"]:
            raise
        label = GATE_ERROR_LABEL.get(_state["command"], "quality gate failed") if e.exit_code == 1 else "error"
        line(f"{label}: {e}")
        sys.exit(e.exit_code)
    except KeyboardInterrupt:
        line("aborted")
        sys.exit(130)
    except Exception as e:
        if _state["debug"]:
            raise
        line(f"internal error: {type(e).__name__}: {e} (run with --debug for the traceback)")
        sys.exit(3)


if __name__ == "__main__":
    main()
