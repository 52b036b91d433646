"""Atomic outputs (seamgen.files) are readable like any file the user writes: the umask
decides, not the private modes of mkstemp / mkdtemp."""

from __future__ import annotations

import os
import stat

from seamgen.files import atomic_write_json, staged_dir


def test_atomic_outputs_get_the_modes_of_plain_files_and_folders(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_json(tmp_path / "a.json", {"x": 1})
        with staged_dir(tmp_path / "run") as d:
            atomic_write_json(d / "metrics.json", {})
        os.umask(0o077)
        atomic_write_json(tmp_path / "private.json", {})
    finally:
        os.umask(old)
    mode = lambda p: stat.S_IMODE(os.stat(p).st_mode)  # noqa: E731
    assert mode(tmp_path / "a.json") == 0o644
    assert mode(tmp_path / "run") == 0o755 and mode(tmp_path / "run" / "metrics.json") == 0o644
    assert mode(tmp_path / "private.json") == 0o600
