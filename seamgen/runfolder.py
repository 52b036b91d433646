"""The run folder: the one module that opens its files (docs/run-folder.md).

A run folder is written by `plan` / `learn` (cell.yaml, trajectory.npz, metrics.json, and
policy/ for learn), rewritten in place by `check` (the timed trajectory, the updated
metrics), and grown by `export` (programs/<format>/ with export.json), `verify`
(programs/<format>/verify.json) and `report` (report.html). Every write is atomic; every
read names the file it failed on. No other module opens these files: the stages hand
their data here and get frozen objects back."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import yaml

from seamgen.errors import InputFileError, RunFolderError
from seamgen.files import atomic_write_bytes, atomic_write_json, atomic_write_text, npz_bytes, sha256_file, staged_dir

RUNS_DIR = Path("seamgen-runs")
FORMAT_VERSION = 1

CELL = "cell.yaml"
TRAJECTORY = "trajectory.npz"
METRICS = "metrics.json"
POLICY = "policy"
PROGRAMS = "programs"
EXPORT = "export.json"
VERIFY = "verify.json"
REPORT = "report.html"

# the untimed joint path of a run; `check` keeps it beside the timed trajectory as path_*
PATH_KEYS = ("s", "q", "leg", "leg_ids", "tcp", "ref", "gun", "kind", "tracking_mm", "clearance_mm")


# -- where runs are ------------------------------------------------------------------------
def new_run_path(kind: str) -> Path:
    return RUNS_DIR / f"{time.strftime('%Y%m%d-%H%M%S')}-{kind}"


def point_latest(run: Path) -> None:
    """seamgen-runs/latest -> the newest run (a relative symlink, replaced atomically)."""
    link = RUNS_DIR / "latest"
    RUNS_DIR.mkdir(exist_ok=True)
    tmp = RUNS_DIR / f".latest.{os.getpid()}"
    target = os.path.relpath(run.resolve(), RUNS_DIR.resolve())
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    os.symlink(target, tmp)
    os.replace(tmp, link)


def resolve_run(run: str | Path | None) -> Path:
    path = Path(run) if run is not None else RUNS_DIR / "latest"
    if not path.is_dir():
        raise RunFolderError("run folder not found" + (" (no run yet: start with `seamgen plan`)" if run is None else ""), path)
    return path


def is_run(path: Path) -> bool:
    return (path / CELL).is_file()


# -- plan / learn ----------------------------------------------------------------------------
def write_run(out: Path, cell_dict: dict, trajectory: dict, metrics: dict,
              extra_dirs: dict[str, str | Path] | None = None, setup: dict | None = None) -> Path:
    """Write RUN/cell.yaml, RUN/trajectory.npz, RUN/metrics.json as one atomic folder;
    extra_dirs {name: source folder} are copied in as RUN/name/ in the same staging; setup
    (what seamgen chose for the cell: Workcell.setup) goes into metrics.json as "setup"."""
    out = Path(out)
    if setup:
        metrics = {**metrics, "setup": setup}
    with staged_dir(out) as tmp:
        atomic_write_text(tmp / CELL, yaml.safe_dump({"format_version": FORMAT_VERSION, **cell_dict}, sort_keys=False))
        atomic_write_bytes(tmp / TRAJECTORY, npz_bytes({"format_version": FORMAT_VERSION, **trajectory}))
        atomic_write_json(tmp / METRICS, {"format_version": FORMAT_VERSION, **metrics})
        for name, src in (extra_dirs or {}).items():
            shutil.copytree(src, tmp / name)
    if out.resolve().parent == RUNS_DIR.resolve():
        point_latest(out)
    return out


# -- reading -------------------------------------------------------------------------------
def _read_json(path: Path, error=RunFolderError) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise error(f"cannot read {path.name} ({e.strerror})", path) from None
    except ValueError:
        raise error(f"{path.name} is not valid JSON", path) from None
    if not isinstance(data, dict):
        raise error(f"{path.name} is not a JSON object", path)
    return data


def _try_json(path: Path) -> dict | None:
    try:
        return _read_json(path) if path.is_file() else None
    except RunFolderError:
        return None


def _read_yaml(path: Path) -> dict:
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise RunFolderError(f"{path.name} is not valid YAML ({getattr(e, 'problem', e)})", path) from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{path.name} is not a mapping", path)
    return data


def read_cell_dict(run: Path) -> dict:
    """RUN/cell.yaml as a mapping (the fully resolved cell the run was made with)."""
    path = Path(run) / CELL
    if not path.is_file():
        raise RunFolderError(f"the run folder has no {CELL}", run)
    return _read_yaml(path)


def load_workcell(run: Path):
    """The workcell of a run from RUN/cell.yaml, after checking that the body mesh and seam
    files still have the hashes recorded when the run was made."""
    from seamgen.workcell import load_workcell as load

    path = Path(run) / CELL
    data = read_cell_dict(run)
    body = data.get("body") or {}
    checks = [(body.get("mesh"), body.get("sha256"))]
    checks += [(s.get("file"), s.get("sha256")) for s in data.get("seams") or [] if isinstance(s, dict)]
    for f, h in checks:
        if f and h and Path(f).is_file() and sha256_file(f) != h:
            raise RunFolderError(f"{f} changed since the run was made (sha256 differs from {CELL}): "
                                 "plan the run again", path)
    return load(None, None, path, validate_home=False)  # the home was checked when the run was made


def read_metrics(run: Path, required: bool = True) -> dict:
    """RUN/metrics.json ({} when it is missing and not required)."""
    path = Path(run) / METRICS
    if not path.is_file():
        if required:
            raise RunFolderError(f"the run folder has no {METRICS}", run)
        return {}
    return _read_json(path)


def failed_gates(run: Path) -> list[str]:
    """The quality gates RUN/metrics.json records as failed (by `seamgen check`)."""
    gates = (_try_json(Path(run) / METRICS) or {}).get("gates")
    return [k for k, v in gates.items() if v is False] if isinstance(gates, dict) else []


def is_checked(metrics: dict) -> bool:
    return metrics.get("cycle_time_s") is not None and "check" in metrics


def _open_npz(run: Path, hint: str):
    path = Path(run) / TRAJECTORY
    if not path.is_file():
        raise RunFolderError(f"the run folder has no {TRAJECTORY} ({hint})", run)
    try:
        return np.load(path, allow_pickle=False), path
    except (OSError, ValueError) as e:
        raise RunFolderError(f"cannot read {TRAJECTORY} ({e})", path) from None


def read_untimed_path(run: Path) -> dict:
    """The untimed joint path of a run: `path_*` arrays once `check` has rewritten the file,
    the plan's own arrays before."""
    npz, path = _open_npz(run, "run `seamgen plan` first")
    try:
        with npz:
            if "path_q" in npz:
                return {k: npz[f"path_{k}"] for k in PATH_KEYS if f"path_{k}" in npz}
            return {k: npz[k] for k in PATH_KEYS if k in npz}
    except (OSError, ValueError) as e:
        raise RunFolderError(f"cannot read {TRAJECTORY} ({e})", path) from None


def load_trajectory(run: Path):
    """The timed trajectory of a checked run folder; errors name the file."""
    from seamgen.motion.trajectory import Trajectory

    npz, path = _open_npz(run, "run `seamgen plan`, then `seamgen check`")
    try:
        with npz:
            return Trajectory.from_arrays(npz, path)
    except (OSError, ValueError) as e:
        raise RunFolderError(f"cannot read {TRAJECTORY} ({e})", path) from None


def input_hashes(run: Path) -> dict:
    """sha256 of the run's trajectory and cell files (what a program was verified against)."""
    run = Path(run)
    return {"trajectory_sha256": sha256_file(run / TRAJECTORY), "cell_sha256": sha256_file(run / CELL)}


def policy_meta(run: Path) -> dict | None:
    """RUN/policy/meta.json of a learned run, or None."""
    return _try_json(Path(run) / POLICY / "meta.json")


# -- check -----------------------------------------------------------------------------------
def write_checked(run: Path, timed: dict, path: dict, metrics: dict) -> None:
    """Replace RUN/trajectory.npz by the timed trajectory (the untimed path kept as path_*)
    and RUN/metrics.json by the checked metrics."""
    run = Path(run)
    arrays = {"format_version": FORMAT_VERSION, **timed, **{f"path_{k}": v for k, v in path.items()}}
    atomic_write_bytes(run / TRAJECTORY, npz_bytes(arrays))
    m = {k: v for k, v in metrics.items() if k != "format_version"}
    atomic_write_json(run / METRICS, {"format_version": FORMAT_VERSION, **m})


# -- export / verify -------------------------------------------------------------------------
def program_folder(run: Path, fmt: str) -> Path:
    return Path(run) / PROGRAMS / fmt


def write_program(out: Path, files: dict[str, str], stats: dict) -> None:
    """A program folder as a whole: the program files and export.json (the export's stats)."""
    with staged_dir(out) as tmp:
        for name, text in files.items():
            atomic_write_text(tmp / name, text)
        atomic_write_json(tmp / EXPORT, stats)


def read_export(folder: Path) -> dict | None:
    """export.json of a program folder, or None when the folder has none."""
    path = Path(folder) / EXPORT
    return _read_json(path, InputFileError) if path.is_file() else None


def program_run(folder: Path, run: str | Path | None) -> Path:
    """The run a program is verified against: --run; else export.json's "run" beside the
    program; else the run the folder lies in (RUN/programs/<fmt>); else seamgen-runs/latest."""
    if run is not None:
        return resolve_run(run)
    ej = Path(folder) / EXPORT
    try:
        named = (read_export(folder) or {}).get("run")
    except InputFileError:
        named = None
    if named:
        for cand in (Path(named), Path(folder) / named):
            if cand.is_dir():
                return cand
    up = Path(folder).parent.parent
    if Path(folder).parent.name == PROGRAMS and is_run(up):
        return up
    if named:
        raise RunFolderError(f"{EXPORT} names the run {named}, which does not exist here: pass --run RUN", ej)
    return resolve_run(None)


def write_verify(folder: Path, report: dict) -> None:
    atomic_write_json(Path(folder) / VERIFY, report)


def program_entries(run: Path) -> list[dict]:
    """One entry per RUN/programs/<format>/ with export.json (stats) and verify.json if present."""
    root = Path(run) / PROGRAMS
    if not root.is_dir():
        return []
    out = []
    for d in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        export, verify = _try_json(d / EXPORT), _try_json(d / VERIFY)
        if export is not None or verify is not None:
            out.append({"folder": d.name, "export": export, "verify": verify})
    return out


# -- report ----------------------------------------------------------------------------------
def neighbour_runs(run: Path) -> list[tuple[Path, dict, dict, float]]:
    """The other run folders beside `run` that can be read: (path, cell mapping, metrics,
    metrics mtime); unreadable ones are passed over."""
    here = Path(run).resolve()
    try:
        children = sorted(here.parent.iterdir())
    except OSError:
        return []
    out, seen = [], {here}
    for d in children:
        if d.name.startswith(".") or not d.is_dir():
            continue
        real = d.resolve()
        if real in seen:
            continue
        seen.add(real)
        try:
            c = read_cell_dict(real) if is_run(real) else None
        except (RunFolderError, OSError):
            c = None
        m = _try_json(real / METRICS)
        if c is not None and m is not None:
            out.append((real, c, m, (real / METRICS).stat().st_mtime))
    return out


def metrics_mtime(run: Path) -> float:
    return (Path(run) / METRICS).stat().st_mtime


def report_path(run: Path, out: str | Path | None = None) -> Path:
    """Where a report goes: `out` (a file, or a folder to put report.html in), else RUN/report.html."""
    path = Path(out) if out is not None else Path(run) / REPORT
    return path / REPORT if path.is_dir() else path


def write_report(path: Path, html: str) -> Path:
    atomic_write_text(path, html)
    return path
