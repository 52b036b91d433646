"""`seamgen regress` serial vs `--ray local` (issue 15): the wall time of the whole command
(Python start, Ray start, every cell, the comparison) on this machine, run after run in
alternation (serial, ray, serial, ray, ...), the median of each, the speed-up, and whether
both print the same figures (the `--all` table, which has no wall times or paths).

Per cell it also records the serial wall seconds that regress prints, and from them the
bound a cluster cannot beat: one task per cell, so with enough cores the wall time is the
longest cell (plus start-up), never less.

    python benchmarks/cluster.py [--repeats 2] [--cells a,b]   -> benchmarks/results/cluster.json

`--tune` times `seamgen tune` instead: the same small study (TUNE_ARGS: wheel_arch, 4
trials of 8,192 steps, evaluations every 2,048) serially and with `--ray local --workers 2`,
each run a fresh study, in alternation as above; per run the trials' training walls and
workers from the study, and whether the start-up trials drew the same settings as the
serial run's. Written under the key "tune" of the same file (the regress figures stay).

    python benchmarks/cluster.py --tune [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "cluster.json"
SEAMGEN = Path(sys.executable).with_name("seamgen")


TUNE_ARGS = ["--cell", "cells/wheel_arch/cell.yaml", "--trials", "4", "--timesteps", "8192", "--eval-every", "2048"]
TUNE_STARTUP = 2  # random start-up trials of a 4-trial study: max(2, min(10, 4 // 2)) (seamgen.tune.study)


def timed(cmd: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    """Wall seconds of the whole command; exit 1 (a regression, a failed tune gate) is
    still a comparable run."""
    env = {**os.environ, "COLUMNS": "240", "RAY_USAGE_STATS_ENABLED": "0"}
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stderr}")
    return wall, p


def run_tune(mode: str, out: Path) -> dict:
    import optuna

    cmd = [str(SEAMGEN), "tune", *TUNE_ARGS, "--out", str(out)] + (["--ray", "local", "--workers", "2"]
                                                                  if mode == "ray" else [])
    wall, p = timed(cmd)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name="seamgen", storage=f"sqlite:///{out / 'study.db'}")
    trials = [{"number": t.number, "state": t.state.name, "worker": t.user_attrs.get("worker"),
               "seen": t.user_attrs.get("seen"), "train_wall_s": t.user_attrs.get("train_wall_s"),
               "steps": t.user_attrs.get("steps"), "gate_step": t.user_attrs.get("gate_step"), "params": t.params}
              for t in study.trials]
    return {"mode": mode, "exit": p.returncode, "wall_s": round(wall, 2), "trials": trials,
            "load_average_1min": round(os.getloadavg()[0], 2)}


def run(mode: str, cells: list[str], out: Path) -> dict:
    cmd = [str(SEAMGEN), "regress", "cells", "--all", "--out", str(out), *[x for c in cells for x in ("--cell", c)]]
    if mode == "ray":
        cmd += ["--ray", "local"]
    wall, p = timed(cmd)
    summary, figures, part = {}, [], None
    for ln in p.stdout.splitlines():
        if "seamgen regress" in ln:
            part = "summary"
        elif ln.strip() == "figures":
            part = "figures"
        cols = [c.strip() for c in ln.strip().strip("│").split("│")] if ln.startswith("│") else None
        if cols and part == "summary" and len(cols) == 5:
            summary[cols[0]] = float(cols[3])
        elif cols and part == "figures":
            figures.append(tuple(cols))
    return {"mode": mode, "exit": p.returncode, "wall_s": round(wall, 2), "cell_wall_s": summary, "figures": figures,
            "load_average_1min": round(os.getloadavg()[0], 2)}


SPIN = "import time\nt = time.perf_counter()\nx = 0\nfor i in range(20_000_000): x += i\nprint(time.perf_counter() - t)"


def two_process_throughput() -> dict:
    """What two cores give here: a pure-Python loop alone, then two copies at once. 2.0
    would be two free cores; on shared virtual cores it is less."""
    def spin(n: int) -> list[float]:
        ps = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.PIPE, text=True) for _ in range(n)]
        return [float(p.communicate()[0]) for p in ps]

    alone = spin(1)[0]
    both = spin(2)
    return {"alone_s": round(alone, 2), "two_at_once_s": [round(x, 2) for x in both],
            "throughput": round(2 * alone / max(both), 2)}


def alternate(fn, repeats: int) -> list[dict]:
    """fn(mode, folder) for serial, ray, serial, ray, ... (`repeats` of each), each in a
    fresh temporary folder."""
    runs = []
    with tempfile.TemporaryDirectory(prefix="sg-cluster-") as tmp:
        for i in range(repeats):
            for mode in ("serial", "ray"):
                r = fn(mode, Path(tmp) / f"{mode}{i}")
                print(f"{mode:6s} run {i + 1}: {r['wall_s']:.1f} s (load {r['load_average_1min']})", flush=True)
                runs.append(r)
    return runs


def write(update: dict) -> None:
    """Merge `update` into the results file (the other mode's figures stay)."""
    from seamgen.files import atomic_write_json

    old = json.loads(OUT.read_text()) if OUT.is_file() else {}
    atomic_write_json(OUT, {**old, **update})


def tune_results(runs: list[dict]) -> dict:
    serial = [r for r in runs if r["mode"] == "serial"]
    ray = [r for r in runs if r["mode"] == "ray"]
    t_serial = statistics.median(r["wall_s"] for r in serial)
    t_ray = statistics.median(r["wall_s"] for r in ray)

    def start_up(r: dict) -> dict:  # trial number -> params of the trials the sampler drew at random
        return {t["number"]: t["params"] for t in r["trials"] if t["seen"] is not None and len(t["seen"]) < TUNE_STARTUP}

    ref = start_up(serial[0])
    same = all(start_up(r).get(n, p) == p for r in runs for n, p in ref.items())
    train = [sum(t["train_wall_s"] or 0 for t in r["trials"]) for r in serial]

    def complete_wall(rs: list[dict]) -> float:  # a complete trial's training wall: its speed, alone or not
        return round(statistics.median(t["train_wall_s"] for r in rs for t in r["trials"] if t["state"] == "COMPLETE"), 2)
    return {
        "command": "seamgen tune " + " ".join(TUNE_ARGS) + " --out DIR [--ray local --workers 2]",
        "serial_wall_s": {"median": round(t_serial, 1), "runs": [r["wall_s"] for r in serial]},
        "ray_local_wall_s": {"median": round(t_ray, 1), "runs": [r["wall_s"] for r in ray]},
        "speed_up": round(t_serial / t_ray, 2),
        "start_up_trials_identical": same,
        "start_up_trials_compared": sorted(ref),
        "exit_codes": {"serial": [r["exit"] for r in serial], "ray": [r["exit"] for r in ray]},
        "finished_trials": {m: [sum(t["state"] in ("COMPLETE", "PRUNED") for t in r["trials"]) for r in rs]
                            for m, rs in (("serial", serial), ("ray", ray))},
        "complete_trial_train_wall_s": {"serial": complete_wall(serial), "ray": complete_wall(ray)},
        "serial_trials_train_wall_s": round(statistics.median(train), 1),
        "serial_outside_training_s": round(statistics.median(r["wall_s"] - t for r, t in zip(serial, train)), 1),
        "ray_trials_per_worker": [sorted(Counter(t["worker"] for t in r["trials"] if t["worker"]).values())
                                  for r in ray],
        "runs": [{**r, "trials": [[t["number"], t["state"], t["worker"], t["train_wall_s"]] for t in r["trials"]]}
                 for r in runs],  # [number, state, worker, training wall s] of every trial
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--cells", default="", help="comma-separated cell names (default: every example cell)")
    ap.add_argument("--tune", action="store_true", help="time `seamgen tune` (TUNE_ARGS) instead of regress")
    args = ap.parse_args()
    cells = [c for c in args.cells.split(",") if c]
    t_start, load0 = time.perf_counter(), os.getloadavg()[0]
    calib = two_process_throughput()
    print(f"two processes at once: {calib['throughput']:.2f}x the work of one", flush=True)
    if args.tune:
        res = tune_results(alternate(run_tune, args.repeats))
        write({"tune": {"command": "python benchmarks/cluster.py " + " ".join(sys.argv[1:]), "cores": os.cpu_count(),
                        "load_average_1min": {"start": round(load0, 2), "end": round(os.getloadavg()[0], 2)},
                        "wall_s": round(time.perf_counter() - t_start, 1), "two_process_throughput": calib, **res}})
        print(f"tune serial {res['serial_wall_s']['median']:.1f} s, --ray local --workers 2 "
              f"{res['ray_local_wall_s']['median']:.1f} s: speed-up {res['speed_up']:.2f}; start-up trials identical: "
              f"{res['start_up_trials_identical']}")
        return
    runs = alternate(lambda mode, folder: run(mode, cells, folder), args.repeats)
    serial = [r for r in runs if r["mode"] == "serial"]
    ray = [r for r in runs if r["mode"] == "ray"]
    same = all(r["figures"] == serial[0]["figures"] for r in runs)
    t_serial = statistics.median(r["wall_s"] for r in serial)
    t_ray = statistics.median(r["wall_s"] for r in ray)
    cell_s = {c: statistics.median(r["cell_wall_s"][c] for r in serial) for c in serial[0]["cell_wall_s"]}
    ray_cell_s = {c: statistics.median(r["cell_wall_s"][c] for r in ray) for c in ray[0]["cell_wall_s"]}
    longest = max(cell_s.values())
    results = {
        "cores": os.cpu_count(),
        "cells": sorted(cell_s),
        "repeats": args.repeats,
        "serial_wall_s": {"median": round(t_serial, 1), "runs": [r["wall_s"] for r in serial]},
        "ray_local_wall_s": {"median": round(t_ray, 1), "runs": [r["wall_s"] for r in ray]},
        "speed_up": round(t_serial / t_ray, 2),
        "identical_figures": same,
        "exit_codes": {"serial": [r["exit"] for r in serial], "ray": [r["exit"] for r in ray]},
        "figures_compared": len(serial[0]["figures"]),
        "serial_cell_wall_s": cell_s,
        "ray_task_wall_s": ray_cell_s,
        "two_process_throughput": calib,
        "sum_of_cells_s": round(sum(cell_s.values()), 1),
        "longest_cell_s": longest,
        "bound_many_cores_speed_up": round(t_serial / longest, 2),
        "load_average_per_run": [r["load_average_1min"] for r in runs],
    }
    doc = {"benchmark": "cluster", "command": "python benchmarks/cluster.py " + " ".join(sys.argv[1:]),
           "machine": platform.platform(), "python": platform.python_version(),
           "load_average_1min": {"start": round(load0, 2), "end": round(os.getloadavg()[0], 2)},
           "note": "2 shared cores, other work running: wall times are noisy (see load_average_per_run)",
           "wall_s": round(time.perf_counter() - t_start, 1), **results}
    write(doc)
    print(f"serial {t_serial:.1f} s, --ray local {t_ray:.1f} s: speed-up {t_serial / t_ray:.2f} on {os.cpu_count()} "
          f"cores; figures identical: {same}; longest cell {longest:.0f} s of {sum(cell_s.values()):.0f} s")


if __name__ == "__main__":
    main()
