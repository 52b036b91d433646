"""`seamgen regress --ray`: on a real local Ray (started and shut down by the fixture; the
test fails, saying why, if it cannot start) two example cells give exactly the figures of
the serial run; a task whose worker is killed mid-run is run again and still gives them;
a bad address or a missing Ray is one line and exit 2, before any run is written."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from functools import partial
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

import seamgen.regress
from seamgen.regress import regress, regress_cell
from seamgen.cluster import ClusterError, connect, fan_out

CELLS = ["door_inner", "hem_corner"]  # the two quickest of the example cells
SEAMGEN = Path(sys.executable).with_name("seamgen")


@pytest.fixture(scope="module")
def local_ray():
    try:
        import ray
    except ImportError as e:
        pytest.fail(f"Ray is not installed ({e}): pip install -e '.[cluster]' (make install does)")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", logging_level="error",
                 log_to_driver=False)
    except Exception as e:
        pytest.fail(f"cannot start a local Ray for the cluster tests: {type(e).__name__}: {e}")
    # this module's helpers travel by value: the workers cannot import tests/
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    return {r.cell: r for r in regress(ROOT / "cells", tmp_path_factory.mktemp("serial"), only=CELLS)}


def test_ray_fan_out_gives_the_serial_figures(local_ray, serial, tmp_path, monkeypatch, capsys):
    seen = []
    real = seamgen.regress.regress
    monkeypatch.setattr(seamgen.regress, "regress", lambda *a, **k: seen.extend(real(*a, **k)) or seen)
    args = ["regress", ROOT / "cells", *[x for c in CELLS for x in ("--cell", c)], "--out", tmp_path, "--ray", "local"]
    code, out, err = run_cli(args, capsys)
    assert code == 0, err
    assert "seamgen regress --ray local" in out and "Traceback" not in err
    assert [r.cell for r in seen] == CELLS == sorted(serial)
    for r in seen:
        s = serial[r.cell]
        assert len(r.figures) == 69 and r.figures == s.figures  # equal, not approximately
        assert [(x.key, x.got, x.ok) for x in r.rows] == [(x.key, x.got, x.ok) for x in s.rows]
        assert r.run == tmp_path / r.cell and (r.run / "programs" / "krl" / "verify.json").is_file()
    assert local_ray.is_initialized()  # the fixture's Ray was used, not shut down


def _killed_once(marker: str, after_s: float, cell: Path, out: Path):
    """The first attempt's worker dies (os._exit) in the middle of the replay."""
    m = Path(marker)
    if not m.exists():
        m.write_text(str(os.getpid()))
        threading.Timer(after_s, os._exit, args=(9,)).start()
    return regress_cell(cell, out), os.getpid()


def test_a_killed_task_is_run_again_and_gives_the_same_figures(local_ray, serial, tmp_path):
    marker = tmp_path / "first-attempt.pid"
    cell = (ROOT / "cells" / "hem_corner").resolve()
    [(res, pid)] = fan_out(partial(_killed_once, str(marker), 4.0, out=tmp_path / "runs"), [cell], "local")
    assert marker.is_file() and int(marker.read_text()) != pid  # the second attempt ran in another worker
    assert res.figures == serial["hem_corner"].figures


def _square(x):
    return x * x


def _fails(x):
    raise ClusterError(f"planted {x}")


def test_fan_out_keeps_item_order_and_raises_a_task_error_as_itself(local_ray):
    assert fan_out(_square, range(7), "local") == [x * x for x in range(7)]
    with pytest.raises(ClusterError, match="planted 3"):
        fan_out(_fails, [3], "local")


@pytest.mark.parametrize("address, says", [("127.0.0.1:1", "cannot reach the Ray head at 127.0.0.1:1"),
                                           ("nonsense", "'nonsense' is not an address")])
def test_a_bad_address_is_one_line_and_exit_2(tmp_path, address, says):
    # a fresh process: this one is attached to the fixture's Ray (or none)
    p = subprocess.run([SEAMGEN, "regress", ROOT / "cells", "--cell", "hem_corner", "--out", tmp_path / "r",
                        "--ray", address], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith(f"error: --ray: {says}") and p.stderr.count("\n") == 1, p.stderr
    assert not (tmp_path / "r").exists()


def test_no_ray_installed_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ClusterError) as e:
        connect("local")
    assert e.value.exit_code == 2 and str(e.value).startswith("--ray: Ray is not installed: pip install 'seamgen[cluster]'")
