"""The example cells are reproducible: their generator scripts, run in a fresh folder,
write byte-identical body.stl and seam.csv."""

from __future__ import annotations

import hashlib
import subprocess
import sys

import pytest

from conftest import ROOT


@pytest.mark.parametrize("cell", ["door_inner", "wheel_arch", "roof_ditch", "hem_corner", "sill_step"])
def test_generator_reproduces_the_committed_files(cell, tmp_path):
    out = tmp_path / cell
    out.mkdir()
    subprocess.run([sys.executable, str(ROOT / "tools" / "cells" / f"make_{cell}.py"), str(out)], check=True,
                   capture_output=True, timeout=120)
    for name in ("body.stl", "seam.csv"):
        new = hashlib.sha256((out / name).read_bytes()).hexdigest()
        old = hashlib.sha256((ROOT / "cells" / cell / name).read_bytes()).hexdigest()
        assert new == old, f"{cell}/{name} differs from its generator's output"
