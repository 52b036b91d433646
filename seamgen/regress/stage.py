"""`seamgen regress`: replay every example cell with its shipped policy (no training) —
roll out, check, export every format, verify every export — and compare the figures with
the cell's expected.json. What CI runs after the tests.

expected.json:

    {"format_version": 1,
     "cell": "door_inner",
     "metrics": {"<key>": {"value": 18.47, "tol": 0.5}, "<key>": {"value": true}, ...}}

A number passes when |got - value| <= tol (tol 0 or absent: exactly); a bool or string
must be equal. Keys are dotted paths into the figures `regress_cell` collects (see
`collect`). `--update` rewrites the values and keeps each key's tolerance (new keys take
DEFAULT_TOL)."""

from __future__ import annotations

import json
import math
import socket
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from seamgen.errors import InputFileError, SeamgenError

EXPECTED = "expected.json"
FORMAT_VERSION = 1

# tolerance by key suffix when a key first enters expected.json (absolute, in the key's unit)
DEFAULT_TOL = (
    ("tracking_error_mm.mean", 0.02), ("tracking_error_mm.max", 0.05), ("tracking_error_mm.p95", 0.05),
    ("axis_error_deg.max", 0.1), ("axis_error_deg.mean", 0.05),
    ("clearance_mm", 0.5), ("cycle_time_s", 0.3), ("speed_deviation_pct.max", 0.1), ("speed_deviation_pct.mean", 0.05),
    ("bead_deviation_pct.max", 0.1), ("bead_deviation_pct.mean", 0.05), ("min_speed_pct", 0.5),
    ("joint_limit_margin_deg", 0.5), ("lin_points", 3), ("points_per_m", 3.0), ("max_deviation_mm", 0.05),
)


@dataclass
class Row:
    cell: str
    key: str
    expected: object
    got: object
    tol: float | None
    ok: bool


@dataclass
class CellResult:
    cell: str
    run: Path
    figures: dict
    rows: list[Row] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.rows)


def cells_in(cells_dir: Path) -> list[Path]:
    """The example cells under cells_dir: folders with cell.yaml and a shipped policy/."""
    if not cells_dir.is_dir():
        raise InputFileError("cells folder not found", cells_dir)
    from seamgen.rl.bundle import META
    from seamgen.runfolder import CELL, POLICY

    found = sorted(p.parent for p in cells_dir.glob(f"*/{CELL}") if (p.parent / POLICY / META).is_file())
    if not found:
        raise InputFileError("no example cells here (folders with cell.yaml and policy/meta.json)", cells_dir)
    return found


def _pick(m: dict, *keys: str) -> dict:
    return {k: m[k] for k in keys if k in m}


def collect(metrics: dict, exports: dict, verifies: dict) -> dict:
    """The figures that regress compares, as a flat {dotted key: value}."""
    flat: dict = {}

    def put(prefix: str, value):
        if isinstance(value, dict):
            for k, v in value.items():
                put(f"{prefix}.{k}" if prefix else k, v)
        elif isinstance(value, (bool, int, float, str)) or value is None:
            flat[prefix] = value

    gates = metrics.get("gates") or {}
    put("gates", gates)
    put("all_gates", bool(gates) and all(gates.values()))
    put("", _pick(metrics, "tracking_error_mm", "axis_error_deg", "speed_deviation_pct", "bead_deviation_pct",
                  "min_speed_pct", "min_clearance_mm", "collisions", "joint_limit_margin_deg", "cycle_time_s"))
    put("path", _pick(metrics.get("path") or {}, "tracking_error_mm", "axis_error_deg", "min_clearance_mm"))
    for fmt, st in exports.items():
        put(f"export.{fmt}", _pick(st, "lin_points", "points_per_m", "max_deviation_mm"))
    for fmt, v in verifies.items():
        put(f"verify.{fmt}", v)
    # only comparable scalars; drop the per-stat keys nobody tunes (p95 of gates etc. stay)
    return {k: v for k, v in flat.items() if not k.endswith(".p95") and v is not None}


def default_tol(key: str, value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    for suffix, tol in DEFAULT_TOL:
        if key.endswith(suffix):
            return tol
    if key.endswith("collisions"):
        return 0.0
    return round(max(abs(float(value)) * 0.02, 1e-3), 6)


def compare(cell: str, expected: dict, figures: dict) -> list[Row]:
    rows = []
    for key, spec in expected.items():
        want, tol = spec.get("value"), spec.get("tol")
        got = figures.get(key, "missing")
        if isinstance(want, bool) or not isinstance(want, (int, float)):
            ok = got == want
        else:
            ok = (isinstance(got, (int, float)) and not isinstance(got, bool) and math.isfinite(got)
                  and abs(got - want) <= (tol or 0.0) + 1e-9)
        rows.append(Row(cell, key, want, got, tol, ok))
    return rows


def failing_figures(figures: dict) -> list[str]:
    """The pass/fail figures that say the run failed (a gate, a verify): what `--update`
    must not quietly turn into the expectation."""
    return sorted(k for k, v in figures.items() if v is False
                  and (k == "all_gates" or k.startswith("gates.") or (k.startswith("verify.") and k.endswith(".ok"))))


def load_expected(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except OSError:
        raise InputFileError("no expected.json (create it with `seamgen regress --update`)", path) from None
    except ValueError as e:
        raise InputFileError(f"not valid JSON ({e})", path) from None
    metrics = data.get("metrics") if isinstance(data, dict) else None
    if not isinstance(metrics, dict) or not all(isinstance(v, dict) and "value" in v for v in metrics.values()):
        raise InputFileError('expected {"metrics": {key: {"value": .., "tol": ..}}}', path)
    return metrics


def updated_expected(cell: str, old: dict | None, figures: dict) -> dict:
    metrics = {}
    for key, value in sorted(figures.items()):
        tol = (old or {}).get(key, {}).get("tol", default_tol(key, value))
        metrics[key] = {"value": value, **({"tol": tol} if tol is not None else {})}
    return {"format_version": FORMAT_VERSION, "cell": cell,
            "about": "figures of `seamgen regress` on this cell with its shipped policy; "
                     "rewrite deliberately with `seamgen regress --update`", "metrics": metrics}


@contextmanager
def one_torch_thread():
    """The replay's figures must not depend on the process that runs it: a shell's Python
    starts torch with one thread per core, a Ray worker with one (OMP_NUM_THREADS=1). The
    policy is evaluated on one thread everywhere (the shipped policies were trained with
    torch_threads=1); the caller's setting is put back afterwards."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def regress_cell(cell_dir: Path, out: Path) -> CellResult:
    """Shipped policy -> rollout -> check -> export every format -> verify each; returns
    the figures (no comparison). A plain function of its two folders returning plain data:
    `regress(..., ray=ADDRESS)` runs it as a Ray task, on whichever process or machine."""
    from seamgen.check.stage import check_run
    from seamgen.program import FORMATS, export_program
    from seamgen.verify import verify_program
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.learn import learn
    from seamgen import runfolder
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    t0 = time.perf_counter()
    cell_dir, out = Path(cell_dir), Path(out)
    if not (cell_dir / runfolder.CELL).is_file():  # on a cluster: a node that does not see the folder
        raise InputFileError(f"no {runfolder.CELL} here on {socket.gethostname()} (with --ray, every node must see "
                             "CELLS_DIR and --out at the same path)", cell_dir)
    name = cell_dir.name
    with one_torch_thread():
        wc = load_workcell(None, None, cell_dir / runfolder.CELL)
        run = out / name
        res = learn(wc, TrainConfig(), out / f".{name}.ckpt", load=cell_dir / "policy")
        runfolder.write_run(run, cell_to_yaml_dict(res.workcell.cell), res.trajectory, res.metrics,
                            extra_dirs={"policy": res.bundle_dir})
        check, _ = check_run(run)
        exports, verifies = {}, {}
        for fmt in FORMATS:
            folder, _, st = export_program(run, fmt)
            exports[fmt] = st
            v = verify_program(folder, run=run)
            verifies[fmt] = {"ok": v.ok, **_pick(v.metrics, "tracking_error_mm", "axis_error_deg", "min_clearance_mm",
                                                 "collisions")}
        metrics = runfolder.read_metrics(run)
    return CellResult(name, run, collect(metrics, exports, verifies), wall_s=time.perf_counter() - t0)


def regress(cells_dir: str | Path, out: str | Path, update: bool = False, only: list[str] | None = None,
            ray: str | None = None) -> list[CellResult]:
    """Every example cell under cells_dir: figures compared with its expected.json (or,
    with update, written into it). ray: a Ray address ("local", "auto", "HOST:PORT"):
    every cell is one Ray task (seamgen.cluster.fan_out); the figures are the
    same as those of the serial run."""
    from seamgen.files import atomic_write_json

    cells = cells_in(Path(cells_dir))
    if only:
        unknown = sorted(set(only) - {c.name for c in cells})
        if unknown:
            raise SeamgenError(f"no example cell named {', '.join(unknown)} in {cells_dir}", "--cell")
        cells = [c for c in cells if c.name in only]
    expected = {}
    if not update:
        expected = {c.name: load_expected(c / EXPECTED) for c in cells}  # bad files fail before any work
    out = Path(out).resolve()  # absolute: a Ray worker's working directory is not ours
    cells = [c.resolve() for c in cells]
    if ray is None:
        out.mkdir(parents=True, exist_ok=True)
        runs = (regress_cell(c, out) for c in cells)
    else:
        from seamgen.cluster import fan_out, session

        with session(ray):  # a bad address or a missing Ray fails before the run folder is made
            out.mkdir(parents=True, exist_ok=True)
            runs = fan_out(partial(regress_cell, out=out), cells, ray)
    results = []
    for c, r in zip(cells, runs):
        if update:
            path = c / EXPECTED
            old = load_expected(path) if path.is_file() else None
            atomic_write_json(path, updated_expected(c.name, old, r.figures))
            r.rows = compare(c.name, load_expected(path), r.figures)
        else:
            r.rows = compare(c.name, expected[c.name], r.figures)
        results.append(r)
    return results
