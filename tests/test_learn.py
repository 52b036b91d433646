"""`seamgen learn` with tiny budgets: run folder + policy bundle, --load, a stale policy
refused, --init-from, kill -9 and --resume, and a learning curve that rises."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import line_seam, write_plate, write_seam, run_cli

TINY = ("ppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 2}\n"
        "eval_every: 128\ncheckpoint_every: 128\n")


def short_plate(d: Path, x1: float = 50.0) -> Path:
    """A plate 1 m in front of a KR 16 with a 100 mm seam (21 samples, 20 steps)."""
    d.mkdir(parents=True, exist_ok=True)
    write_plate(d / "body.stl")
    write_seam(d / "seam.csv", line_seam(n=11, x0=-50.0, x1=x1))
    (d / "cell.yaml").write_text(
        "robot: kr16\n"
        "body: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500]}\n"
        "tool: {tcp_mm: [0, 0, 250]}\n"
        "seams: [{file: seam.csv}]\n")
    (d / "tiny.yaml").write_text(TINY)
    return d


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny training through the CLI, shared by the tests below."""
    d = short_plate(tmp_path_factory.mktemp("learn") / "cell")
    run = d.parent / "run"
    code, out, err = _cli(["learn", "--cell", d / "cell.yaml", "--timesteps", 256, "--seed", 1,
                           "--config", d / "tiny.yaml", "--out", run])
    assert code == 0, err
    return d, run, out


def _cli(args):
    return run_cli(args)  # no capsys: module-scoped fixtures cannot use it


def test_learn_writes_the_run_folder_and_the_policy_bundle(trained):
    d, run, out = trained
    m = json.loads((run / "metrics.json").read_text())
    assert m["planner"] == "ppo"
    assert m["tracking_error_mm"]["max"] < 0.5 and m["axis_error_deg"]["max"] < 2 and m["collisions"] == 0
    assert all(m["gates"].values()) and m["seams"][0]["ok"]
    t = m["train"]
    assert t["timesteps"] == 256 and t["wall_s"] > 0 and t["steps_per_s"] > 0 and t["curve"][0][0] == 0
    tr = np.load(run / "trajectory.npz")
    assert tr["q"].shape == (21, 6)
    meta = json.loads((run / "policy" / "meta.json").read_text())
    assert {"seamgen", "stable_baselines3", "torch"} <= set(meta["versions"])
    assert meta["seed"] == 1 and meta["spec"]["action"] == "residual"
    assert meta["spec"]["action_shape"] == [6] and sum(n for _, n in meta["spec"]["observation_layout"]) == meta["spec"]["observation_shape"][0]
    assert set(meta["inputs"]) == {"body", "seams", "robot", "cell"}
    assert (run / "policy" / "model.safetensors").is_file() and (run / "policy" / "vecnormalize.json").is_file()
    assert meta["format_version"] == 2 and set(meta["files"]) == {"model.safetensors", "vecnormalize.json"}
    assert not (run / "policy" / "model.zip").exists() and not (run / "policy" / "vecnormalize.pkl").exists()
    assert not (run.parent / f".{run.name}.ckpt").exists()  # checkpoints are gone after success


def test_load_rolls_out_the_same_path_without_training(trained, tmp_path):
    d, run, _ = trained
    again = tmp_path / "again"
    code, out, err = _cli(["learn", "--cell", d / "cell.yaml", "--load", run, "--out", again])
    assert code == 0, err
    a, b = np.load(run / "trajectory.npz"), np.load(again / "trajectory.npz")
    assert np.array_equal(a["q"], b["q"])
    m = json.loads((again / "metrics.json").read_text())
    assert m["train"]["loaded"].endswith("policy")


def test_load_refuses_training_settings_it_would_ignore(trained, tmp_path):
    d, run, _ = trained
    for extra in (["--action", "joint"], ["--timesteps", "100"]):
        code, out, err = _cli(["learn", "--cell", d / "cell.yaml", "--load", run, *extra, "--out", tmp_path / "x"])
        assert code == 2 and extra[0] in err, err
    assert not (tmp_path / "x").exists()


def test_a_stale_policy_is_refused_unless_forced(trained, tmp_path):
    d, run, _ = trained
    other = short_plate(tmp_path / "other", x1=60.0)  # another seam file
    code, out, err = _cli(["learn", "--cell", other / "cell.yaml", "--load", run, "--out", tmp_path / "r1"])
    assert code == 2
    assert "stale policy" in err and "seam file" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r1").exists()
    # forced: the policy (seed 1) rolls out on the 110 mm seam. Its residual is bounded (0.1 mm
    # per step, tilt 0.5 deg) on top of the tracker, and the plate is 65 mm clear of the robot:
    # every gate passes, exit 0.
    code, out, err = _cli(["learn", "--cell", other / "cell.yaml", "--load", run, "--force", "--out", tmp_path / "r2"])
    assert code == 0, err
    m = json.loads((tmp_path / "r2" / "metrics.json").read_text())
    assert m["train"]["loaded"].endswith("policy") and all(m["gates"].values())
    assert [(s["length_mm"], s["ok"]) for s in m["seams"]] == [(110.0, True)]


def test_init_from_fine_tunes_on_a_variant(trained, tmp_path):
    d, run, _ = trained
    other = short_plate(tmp_path / "variant", x1=60.0)
    out_run = tmp_path / "ft"
    code, out, err = _cli(["learn", "--cell", other / "cell.yaml", "--init-from", run, "--timesteps", 128,
                           "--config", d / "tiny.yaml", "--out", out_run])
    assert code == 0, err
    meta = json.loads((out_run / "policy" / "meta.json").read_text())
    assert meta["train"]["init_from"].endswith("policy") and meta["train"]["timesteps"] == 128
    code, out, err = _cli(["learn", "--cell", other / "cell.yaml", "--init-from", run, "--action", "joint",
                           "--timesteps", 128, "--out", tmp_path / "bad"])
    assert code == 2 and "action" in err


def test_kill_minus_9_then_resume(tmp_path):
    d = short_plate(tmp_path / "cell")
    run = tmp_path / "run"
    ckpt = tmp_path / ".run.ckpt"
    args = [sys.executable, "-m", "seamgen.cli.app", "learn", "--cell", str(d / "cell.yaml"), "--timesteps", "1536",
            "--config", str(d / "tiny.yaml"), "--out", str(run)]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    proc = subprocess.Popen(args, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 60
        state = ckpt / "last" / "state.json"
        while time.time() < deadline and proc.poll() is None:
            if state.is_file() and json.loads(state.read_text())["num_timesteps"] >= 256:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    from seamgen.rl.train import last_checkpoint

    last = last_checkpoint(ckpt)  # a kill between staged_dir's two renames leaves .last.old.*
    done = json.loads((last / "state.json").read_text())["num_timesteps"]
    assert 256 <= done < 1536 and not run.exists()
    code, out, err = _cli(["learn", "--cell", d / "cell.yaml", "--timesteps", 1536, "--config", d / "tiny.yaml",
                           "--out", run, "--resume"])
    assert code == 0, err
    t = json.loads((run / "metrics.json").read_text())["train"]
    assert t["resumed_from"] >= done and t["timesteps"] == 1536
    assert [c[0] for c in t["curve"]][0] == 0  # the evaluation history survived the kill
    assert not ckpt.exists()
    code, out, err = _cli(["learn", "--cell", d / "cell.yaml", "--out", tmp_path / "none", "--resume"])
    assert code == 2 and "nothing to resume" in err


def test_learning_curve_rises_on_a_short_seam(tmp_path):
    """The last 90 mm of the wheel_arch seam, started at the nozzle rotation the full seam's
    start selection picks (-130 deg): the plain tracker (residual 0) passes the wrist 5 mm
    from the fender. With a fixed seed a tiny budget learns to turn about the nozzle axis:
    the deterministic evaluation's clearance and return rise."""
    from seamgen.plan.stage import make_scene
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import start_configs
    from seamgen.rl.train import train
    from seamgen.workcell import load_workcell

    cells = Path(__file__).resolve().parents[1] / "cells" / "wheel_arch"
    rows = [r for r in (cells / "seam.csv").read_text().splitlines() if r and not r.startswith("#")]
    (tmp_path / "seam.csv").write_text("\n".join([rows[0]] + rows[-10:]) + "\n")
    wc = load_workcell(cells / "body.stl", tmp_path / "seam.csv", cells / "cell.yaml")
    scene = make_scene(wc)
    cfg = TrainConfig.model_validate({
        "timesteps": 2048, "seed": 0, "eval_every": 1024, "checkpoint_every": 10**9,
        "ppo": {"n_envs": 2, "n_steps": 256, "batch_size": 128, "n_epochs": 10, "learning_rate": 1e-3},
        "env": {"start_spin_deg": -130.0}})
    res = train(wc, scene, start_configs(wc, scene, cfg.env), cfg, tmp_path / "ckpt")
    clear = [h["min_clearance_mm"] for h in res.history]
    ret = [h["return"] for h in res.history]
    assert [h["step"] for h in res.history] == [0, 1024, 2048]
    assert clear[0] < 10.0 and clear[-1] > clear[0] + 5.0, clear
    assert max(ret[1:]) > ret[0], ret
    assert res.best["step"] > 0
