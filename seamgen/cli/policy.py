"""`seamgen policy convert`: rewrite an old policy bundle (SB3 model.zip + pickled
VecNormalize) in the safe format (model.safetensors + vecnormalize.json), once. Every
other command refuses the old format, because opening its pickles can run code."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from seamgen.cli.show import out

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Policy bundles: convert an old (pickle) bundle into the safe format.")


@app.command()
def convert(
    bundle: Path = typer.Argument(..., help="Old-format policy bundle (POLICY folder or RUN folder with policy/)"),
    trust: bool = typer.Option(False, "--trust", help="Confirm that the bundle comes from a source you trust: "
                               "converting reads its pickles, which can run code"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="Write the converted bundle here (default: in place)"),
):
    """Convert an old policy bundle (model.zip + vecnormalize.pkl) into model.safetensors +
    vecnormalize.json, in place (the pickles are removed) or into --out. Reading the old
    files unpickles them, so only a bundle you trust: --trust says you do."""
    from seamgen.errors import PolicyError
    from seamgen.rl.bundle import LEGACY_MODEL, LEGACY_VECNORM, OBSNORM, WEIGHTS
    from seamgen.rl.convert import convert_bundle

    if not trust:
        raise PolicyError(f"converting reads {LEGACY_MODEL} and {LEGACY_VECNORM} with pickle, which can run code "
                          "hidden in them: pass --trust if you trust where this bundle came from", bundle)
    dest, converted = convert_bundle(bundle, out_dir)
    if converted:
        out.print(f"converted {dest}: {WEIGHTS} + {OBSNORM} (safe to open); {LEGACY_MODEL} + {LEGACY_VECNORM} "
                  + ("left in the source" if out_dir is not None else "removed"))
    else:
        out.print(f"{dest}: already in the safe format, nothing to do")
