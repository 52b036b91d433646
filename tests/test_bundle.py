"""Safe policy bundles (seamgen.rl.bundle): model.safetensors + vecnormalize.json, no pickle
on any load path. A round trip gives bit-identical actions; an old bundle (SB3 model.zip +
pickled VecNormalize) is refused by every load path until `seamgen policy convert --trust`
rewrites it, with bit-identical actions; planted malicious pickles never run; corrupt files
fail in one line with exit 2."""

from __future__ import annotations

import base64
import json
import os
import pickle
import re
import shlex
import shutil
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from conftest import ROOT, run_cli
from test_learn import short_plate

TINY = {"seed": 0, "eval_every": 128, "checkpoint_every": 128,
        "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2}}


class SystemCall:
    """Unpickling this runs `touch MARKER` through os.system."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {shlex.quote(str(self.marker))}",)


class OpenFile:
    """Unpickling this creates MARKER through open(MARKER, "w")."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return open, (str(self.marker), "w")


def _cell(d: Path) -> Path:
    """test_learn's plate (a 100 mm seam 1 m in front of a KR 16) with this module's settings."""
    short_plate(d)
    (d / "tiny.yaml").write_text(json.dumps({k: v for k, v in TINY.items() if k != "seed"}))
    return d


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One tiny PPO (two updates) on the plate, saved both ways: `legacy` is today's old
    format (SB3's PPO.save + VecNormalize.save + meta.json format 1), `safe` the new one."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from seamgen.plan.stage import make_scene
    from seamgen.rl.bundle import OBSNORM, WEIGHTS, make_meta, save_bundle, save_obs_stats, save_weights
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import SeamEnv, start_configs
    from seamgen.rl.train import ppo_kwargs, make_venv
    from seamgen.workcell import load_workcell

    root = tmp_path_factory.mktemp("bundle")
    cell = _cell(root / "cell")
    wc = load_workcell(None, None, cell / "cell.yaml")
    scene = make_scene(wc)
    cfg = TrainConfig.model_validate(TINY)
    starts = start_configs(wc, scene, cfg.env)
    env = SeamEnv(wc, starts, cfg.env, scene=scene)
    venv = VecNormalize(make_venv(wc, scene, starts, cfg, cfg.ppo.n_envs), gamma=cfg.ppo.gamma, clip_obs=10.0)
    model = PPO("MlpPolicy", venv, **ppo_kwargs(cfg))
    model.learn(256)  # Adam state and running statistics that are not the initial ones
    meta = make_meta(wc, env, cfg, starts, cfg.seed, {"timesteps": 256})
    legacy = root / "legacy"
    legacy.mkdir()
    model.save(legacy / "model.zip")
    venv.save(str(legacy / "vecnormalize.pkl"))
    (legacy / "meta.json").write_text(json.dumps({**meta, "format_version": 1}))
    parts = root / "parts"
    parts.mkdir()
    save_weights(parts / WEIGHTS, model.policy)
    save_obs_stats(parts / OBSNORM, venv)
    safe = save_bundle(root / "safe", parts / WEIGHTS, parts / OBSNORM, meta)
    rng = np.random.default_rng(0)
    m, s = venv.obs_rms.mean, np.sqrt(venv.obs_rms.var)
    obs = np.concatenate([m + s * rng.normal(size=(300, m.size)), m + 40 * s * rng.normal(size=(100, m.size))]).astype(np.float32)
    return SimpleNamespace(cell=cell, legacy=legacy, safe=safe, model=model, venv=venv, obs=obs, meta=meta)


def _actions(model, norm, obs):
    """(one at a time, as the rollout steps; the whole batch, as the training evaluation)."""
    from seamgen.rl.rollout import sb3_batch_policy, sb3_policy

    one = sb3_policy(model, norm)
    return np.array([one(o) for o in obs]), sb3_batch_policy(model, norm)(obs)


def _one_line(err: str) -> bool:
    """One error line and no traceback (a training command's progress bar may have drawn its
    first frame, "learn  0/64 ...", before the bundle is opened)."""
    lines = [x for x in err.strip().splitlines() if not re.match(r"learn\s+.*\d+/\d+", x)]
    return len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err


def test_round_trip_gives_the_same_actions(made):
    from seamgen.rl.bundle import load_bundle, load_policy

    bundle = load_bundle(made.safe)
    policy, norm = load_policy(bundle)
    assert type(policy).__name__ == "ActorPolicy" and type(norm).__name__ == "ObsNormalizer"
    want, got = made.model.policy.state_dict(), bundle.weights()[0]
    assert want.keys() == got.keys() and all(torch.equal(want[k], got[k]) for k in want)
    _, opt = bundle.weights()
    saved = made.model.policy.optimizer.state_dict()
    assert opt["state"].keys() == saved["state"].keys() and len(opt["state"]) > 0
    assert all(torch.equal(saved["state"][i][k], opt["state"][i][k]) for i in saved["state"] for k in saved["state"][i])
    assert np.array_equal(norm.normalize_obs(made.obs), made.venv.normalize_obs(made.obs))
    a1, b1 = _actions(made.model, made.venv, made.obs)
    a2, b2 = _actions(policy, norm, made.obs)
    assert np.allclose(a1, a2, rtol=0, atol=1e-6) and np.allclose(b1, b2, rtol=0, atol=1e-6)  # float32 round-off
    assert (np.abs(a2) >= 1.0).any() or (np.abs(norm.normalize_obs(made.obs)) >= 10.0).any()  # the clips are exercised
    assert set(bundle.meta["files"]) == {"model.safetensors", "vecnormalize.json"}


def test_convert_gives_the_same_actions(made, tmp_path, capsys):
    from stable_baselines3 import PPO

    from seamgen.rl.bundle import load_bundle, load_policy

    old = shutil.copytree(made.legacy, tmp_path / "old")
    (old / "notes.txt").write_text("kept")
    code, out, err = run_cli(["policy", "convert", old, "--trust"], capsys)
    assert code == 0, err
    assert "converted" in out
    assert sorted(p.name for p in old.iterdir()) == ["meta.json", "model.safetensors", "notes.txt", "vecnormalize.json"]
    meta = json.loads((old / "meta.json").read_text())
    assert meta["format_version"] == 2 and meta["inputs"] == made.meta["inputs"] and meta["converted"]["from"]
    policy, norm = load_policy(load_bundle(old))
    trusted = PPO.load(str(made.legacy / "model.zip"), device="cpu")  # our own file: trusted
    with open(made.legacy / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)
    a1, b1 = _actions(trusted, vn, made.obs)
    a2, b2 = _actions(policy, norm, made.obs)
    assert np.allclose(a1, a2, rtol=0, atol=1e-6) and np.allclose(b1, b2, rtol=0, atol=1e-6)  # float32 round-off
    # the converted files are those the training would have written
    assert (old / "model.safetensors").read_bytes() == (made.safe / "model.safetensors").read_bytes()
    assert (old / "vecnormalize.json").read_bytes() == (made.safe / "vecnormalize.json").read_bytes()
    code, out, err = run_cli(["policy", "convert", old, "--trust"], capsys)
    assert code == 0 and "nothing to do" in out
    elsewhere = tmp_path / "elsewhere"
    code, out, err = run_cli(["policy", "convert", made.legacy, "--trust", "--out", elsewhere], capsys)
    assert code == 0, err
    assert (made.legacy / "model.zip").is_file() and (elsewhere / "model.safetensors").is_file()


def test_convert_asks_for_trust(made, tmp_path, capsys):
    old = shutil.copytree(made.legacy, tmp_path / "old")
    code, out, err = run_cli(["policy", "convert", old], capsys)
    assert code == 2 and _one_line(err) and "--trust" in err, err
    assert sorted(p.name for p in old.iterdir()) == ["meta.json", "model.zip", "vecnormalize.pkl"]


def _poison_zip(src: Path, dst: Path, marker: Path) -> None:
    """model.zip with its "data" entry's learning-rate schedule replaced by a pickle that
    creates marker (SB3 cloudpickle-loads every ":serialized:" item of "data")."""
    with zipfile.ZipFile(src) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    data = json.loads(entries["data"])
    data["learning_rate"][":serialized:"] = base64.b64encode(pickle.dumps(OpenFile(marker))).decode()
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(dst, "w") as z:
        for n, b in entries.items():
            z.writestr(n, b)


def _plant(folder: Path, made, tmp_path: Path) -> list[Path]:
    """Malicious model.zip ("data") and vecnormalize.pkl in folder; returns their markers."""
    markers = [tmp_path / "marker-model-zip", tmp_path / "marker-vecnormalize-pkl"]
    _poison_zip(made.legacy / "model.zip", folder / "model.zip", markers[0])
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(SystemCall(markers[1])))
    return markers


def test_the_planted_payloads_are_live(made, tmp_path):
    """What the tests below plant really runs when unpickled the old way."""
    from stable_baselines3 import PPO

    bad = tmp_path / "bad"
    bad.mkdir()
    m_zip, m_pkl = _plant(bad, made, tmp_path)
    with open(bad / "vecnormalize.pkl", "rb") as f:
        pickle.load(f)
    try:
        PPO.load(str(bad / "model.zip"), device="cpu")
    except Exception:  # noqa: BLE001 - the schedule is now a file object; the harm is done before
        pass
    assert m_zip.exists() and m_pkl.exists()


def _cells_dir(made, tmp_path: Path, policy: Path) -> Path:
    cells = tmp_path / "cells"
    cell = cells / "plate"
    shutil.copytree(made.cell, cell)
    shutil.copytree(policy, cell / "policy")
    (cell / "expected.json").write_text(json.dumps({"format_version": 1, "cell": "plate", "metrics": {}}))
    return cells


@pytest.mark.parametrize("path", ["load", "init-from", "regress", "api", "convert", "relabelled"])
def test_an_old_bundle_with_planted_pickles_is_refused(path, made, tmp_path, capsys):
    """Every load path refuses the old format before opening a file of it (one line, exit
    2, naming the file and the command); `policy convert --trust` never opens model.zip's
    "data" and refuses a vecnormalize.pkl that calls anything but its own classes."""
    bad = tmp_path / "bad"
    bad.mkdir()
    markers = _plant(bad, made, tmp_path)
    meta = {**made.meta, "format_version": 2 if path == "relabelled" else 1}  # relabelled: claims the new format
    (bad / "meta.json").write_text(json.dumps(meta))
    cell = made.cell / "cell.yaml"
    run = tmp_path / "run"
    if path == "api":
        from seamgen.errors import PolicyError
        from seamgen.rl.bundle import load_bundle

        with pytest.raises(PolicyError, match="seamgen policy convert"):
            load_bundle(bad)
    else:
        args = {"load": ["learn", "--cell", cell, "--load", bad, "--out", run],
                "relabelled": ["learn", "--cell", cell, "--load", bad, "--out", run],
                "init-from": ["learn", "--cell", cell, "--init-from", bad, "--timesteps", 64,
                              "--config", made.cell / "tiny.yaml", "--out", run],
                "regress": ["regress", _cells_dir(made, tmp_path, bad), "--out", run],
                "convert": ["policy", "convert", bad, "--trust"]}[path]
        code, out, err = run_cli(args, capsys)
        assert code == 2 and _one_line(err), err
        if path == "convert":
            assert "vecnormalize.pkl" in err and "refusing posix.system" in err, err
        else:
            assert "model.zip" in err and "seamgen policy convert" in err and "--trust" in err, err
            assert not run.exists() or path == "regress"
    assert not any(m.exists() for m in markers)


def test_an_old_checkpoint_is_not_resumed(made, tmp_path, capsys):
    """--resume refuses a checkpoint of the old format (pickles) instead of opening it."""
    from seamgen.rl.config import TrainConfig

    run = tmp_path / "run"
    last = tmp_path / ".run.ckpt" / "last"
    last.mkdir(parents=True)
    markers = _plant(last, made, tmp_path)
    cfg = TrainConfig.model_validate(TINY).model_dump(mode="json")
    (last / "state.json").write_text(json.dumps({"num_timesteps": 128, "total": 256, "wall_s": 1.0, "history": [],
                                                 "best": {}, "last_eval": 128, "config": cfg}))
    code, out, err = run_cli(["learn", "--cell", made.cell / "cell.yaml", "--config", made.cell / "tiny.yaml",
                              "--timesteps", 256, "--out", run, "--resume"], capsys)
    assert code == 2 and _one_line(err) and "older seamgen" in err and "model.zip" in err, err
    assert not any(m.exists() for m in markers)


@pytest.mark.parametrize("path", ["load", "init-from", "regress"])
def test_planted_pickles_beside_a_safe_bundle_are_ignored(path, made, tmp_path, capsys):
    good = shutil.copytree(made.safe, tmp_path / "good")
    markers = _plant(good, made, tmp_path)
    cell = made.cell / "cell.yaml"
    run = tmp_path / "run"
    args = {"load": ["learn", "--cell", cell, "--load", good, "--out", run],
            "init-from": ["learn", "--cell", cell, "--init-from", good, "--timesteps", 64,
                          "--config", made.cell / "tiny.yaml", "--out", run],
            "regress": ["regress", _cells_dir(made, tmp_path, good), "--out", run]}[path]
    code, out, err = run_cli(args, capsys)
    assert code == 0, err
    assert not any(m.exists() for m in markers)
    policy = run / "plate" / "policy" if path == "regress" else run / "policy"
    assert (policy / "model.safetensors").is_file()


def _rehash(folder: Path) -> None:
    from seamgen.rl.bundle import file_hashes

    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({**meta, "files": file_hashes(folder)}))


def _corrupt(kind: str, b: Path) -> str:
    """Damage the bundle b; returns the file name the error must name."""
    w, s, m = b / "model.safetensors", b / "vecnormalize.json", b / "meta.json"
    if kind == "truncated weights":
        w.write_bytes(w.read_bytes()[:1000])
        _rehash(b)
        return w.name
    if kind == "garbage weights":
        w.write_bytes(np.random.default_rng(0).bytes(5000))
        _rehash(b)
        return w.name
    if kind == "one byte changed":
        data = bytearray(w.read_bytes())
        data[-3] ^= 0xFF  # still a valid safetensors file: only the hash in meta.json tells
        w.write_bytes(bytes(data))
        return w.name
    if kind == "statistics not JSON":
        s.write_text("{not json")
        _rehash(b)
        return s.name
    if kind == "statistics of strings":
        d = json.loads(s.read_text())
        d["obs_rms"]["mean"]["values"] = ["__import__('os')"] * len(d["obs_rms"]["mean"]["values"])
        s.write_text(json.dumps(d))
        _rehash(b)
        return s.name
    if kind == "statistics missing":
        s.unlink()
        return b.name
    if kind == "another network":
        meta = json.loads(m.read_text())
        meta["config"]["ppo"]["net_arch"] = [32, 32]
        m.write_text(json.dumps(meta))
        return w.name
    if kind == "meta not JSON":
        m.write_text("{")
        return m.name
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["truncated weights", "garbage weights", "one byte changed", "statistics not JSON",
                                  "statistics of strings", "statistics missing", "another network", "meta not JSON"])
def test_a_corrupt_bundle_fails_in_one_line(kind, made, tmp_path, capsys):
    b = shutil.copytree(made.safe, tmp_path / "b")
    name = _corrupt(kind, b)
    run = tmp_path / "run"
    code, out, err = run_cli(["learn", "--cell", made.cell / "cell.yaml", "--load", b, "--out", run], capsys)
    assert code == 2 and _one_line(err) and name in err, err
    assert not run.exists()


def test_no_pickle_on_the_load_path():
    """No module of seamgen unpickles: no pickle.load(s), no SB3 .load of a model or a
    VecNormalize (both unpickle), torch.load only with weights_only=True. The one
    unpickler is the restricted one of seamgen.rl.convert (seamgen policy convert --trust)."""
    bad = re.compile(r"\bpickle\.loads?\(|\bcloudpickle\b|\b(PPO|algo|AdaptiveClipPPO|VecNormalize)\.load\(|"
                     r"\bset_parameters\(\s*str\(|\bjoblib\b|allow_pickle\s*=\s*True")
    hits = []
    for f in sorted((ROOT / "seamgen").rglob("*.py")):
        for i, text in enumerate(f.read_text().splitlines(), 1):
            if bad.search(text) or ("torch.load(" in text and "weights_only=True" not in text):
                hits.append(f"{f.relative_to(ROOT)}:{i}: {text.strip()}")
    assert not hits, hits
    unpicklers = [f.relative_to(ROOT).as_posix() for f in (ROOT / "seamgen").rglob("*.py") if "Unpickler" in f.read_text()]
    assert unpicklers == ["seamgen/rl/convert.py"]
    importers = [f.relative_to(ROOT).as_posix() for f in (ROOT / "seamgen").rglob("*.py")
                 if re.search(r"^\s*(import|from) (pickle|cloudpickle|dill)\b", f.read_text(), re.M)]
    assert importers == ["seamgen/rl/convert.py"]  # the load path cannot unpickle: it does not import pickle
