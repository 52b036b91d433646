"""The acting policy of a bundle (seamgen.rl.bundle.load_policy -> ActorPolicy): the actor
alone in numpy gives the actions of SB3's rebuilt ActorCriticPolicy (`build_policy` +
`load_weights_into`, what training uses) to float32 round-off (ACT_TOL) on every shipped
bundle, one row at a time and batched, and the same actions for a row whatever the batch;
loading it imports neither torch nor stable_baselines3; the weights are checked against what
meta.json describes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import ROOT

ACT_TOL = 1e-6  # numpy's float32 products sum in another order than torch's (measured: <= 2.4e-7)
SHIPPED = sorted(p.parent for p in [*ROOT.glob("seamgen/policies/*/meta.json"), *ROOT.glob("cells/*/policy/meta.json")])


def _both(path: Path):
    """(ActorPolicy, SB3 policy, normaliser, bundle) of one bundle."""
    from seamgen.rl.bundle import build_policy, load_bundle, load_policy, load_weights_into

    b = load_bundle(path)
    actor, norm = load_policy(b)
    s = b.meta["spec"]
    sb3 = build_policy(s["observation_shape"], s["action_shape"], s["action_low"], s["action_high"],
                       b.meta["config"]["ppo"])
    load_weights_into(sb3, b.weights(), b.weights_path)
    return actor, sb3, norm, b


def _observations(norm, D: int, seed: int) -> np.ndarray:
    """300 policy inputs: raw observations around the statistics normalised as the rollout
    does (float64 in, float32 out), plus float32 draws over the whole clipped range ±10."""
    rng = np.random.default_rng(seed)
    raw = norm.mean + np.sqrt(norm.var) * rng.normal(0.0, 2.0, (150, D))
    wide = rng.uniform(-10.0, 10.0, (150, D)).astype(np.float32)
    return np.concatenate([norm.normalize_obs(raw), wide])


def test_there_are_shipped_bundles():
    names = {p.relative_to(ROOT).as_posix() for p in SHIPPED}
    assert {"seamgen/policies/kr16-gun", "seamgen/policies/kr16-lance", "cells/door_inner/policy"} <= names
    assert len(SHIPPED) >= 7


@pytest.mark.parametrize("path", SHIPPED, ids=[p.relative_to(ROOT).as_posix() for p in SHIPPED])
@pytest.mark.parametrize("threads", [1, None])
def test_actions_are_those_of_sb3(path, threads):
    from seamgen.rl.rollout import sb3_batch_policy, sb3_policy

    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        actor, sb3, norm, b = _both(path)
        assert type(actor).__name__ == "ActorPolicy" and not isinstance(actor, torch.nn.Module)
        D, A = b.meta["spec"]["observation_shape"][0], tuple(b.meta["spec"]["action_shape"])
        obs = _observations(norm, D, seed=len(str(path)))
        want, _ = sb3.predict(obs, deterministic=True)
        got, state = actor.predict(obs, deterministic=True)
        assert state is None and got.shape == want.shape == (len(obs), *A) and got.dtype == want.dtype == np.float32
        np.testing.assert_allclose(got, want, rtol=0, atol=ACT_TOL)
        assert np.abs(want).max() > 1e4 * ACT_TOL  # the tolerance is small against the actions
        for o in obs[::3]:  # one row: (D,) -> (A,), (1, D) -> (1, A)
            for x in (o, o[None], o.astype(np.float64)):
                w, g = sb3.predict(x, deterministic=True)[0], actor.predict(x, deterministic=True)[0]
                assert g.shape == w.shape and g.dtype == w.dtype
                np.testing.assert_allclose(g, w, rtol=0, atol=ACT_TOL)
        np.testing.assert_allclose(got[:7], actor.predict(obs[:7], deterministic=True)[0], rtol=0, atol=ACT_TOL)
        # the rollout's wrappers, on raw observations
        raw = norm.mean + np.sqrt(norm.var) * np.random.default_rng(1).normal(0.0, 1.0, (20, D))
        np.testing.assert_allclose(sb3_batch_policy(actor, norm)(raw), sb3_batch_policy(sb3, norm)(raw),
                                   rtol=0, atol=ACT_TOL)
        np.testing.assert_allclose(np.array([sb3_policy(actor, norm)(r) for r in raw]),
                                   np.array([sb3_policy(sb3, norm)(r) for r in raw]), rtol=0, atol=ACT_TOL)
    finally:
        torch.set_num_threads(before)


def test_actions_beyond_the_bounds_are_clipped_like_sb3(tmp_path):
    """The shipped policies act well inside [-1, 1]: an action_net pushed out of it shows
    the clip (in numpy, after the mean, as SB3's predict) is the same."""
    def push(sd):
        return {**sd, "action_net.bias": torch.tensor([3.0, -3.0, 0.9, -0.9, 1.0, 0.0])}

    actor, sb3, norm, _ = _both(_copy(tmp_path, tensors=push))
    obs = _observations(norm, 54, seed=2)
    got, want = actor.predict(obs, deterministic=True)[0], sb3.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(got, want, rtol=0, atol=ACT_TOL)
    assert (got[:, 0] == 1.0).all() and (got[:, 1] == -1.0).all() and (np.abs(got[:, 2:]) < 1.0).any()
    for o in obs[:50]:
        np.testing.assert_allclose(actor.predict(o, deterministic=True)[0], sb3.predict(o, deterministic=True)[0],
                                   rtol=0, atol=ACT_TOL)


def test_loading_and_acting_imports_neither_torch_nor_sb3():
    code = f"""
import sys
import numpy as np
import seamgen.rl.learn, seamgen.rl.rollout, seamgen.rl.env
from seamgen.rl.bundle import load_bundle, load_policy
from seamgen.rl.rollout import sb3_policy
b = load_bundle({str(ROOT / "seamgen/policies/kr16-gun")!r})
policy, norm = load_policy(b)
a = sb3_policy(policy, norm)(np.zeros(b.meta["spec"]["observation_shape"]))
assert a.shape == (6,), a.shape
print(sorted(m for m in ("stable_baselines3", "torch") if m in sys.modules))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_stochastic_actions_are_refused():
    actor = _both(ROOT / "seamgen/policies/kr16-gun")[0]
    with pytest.raises(ValueError, match="deterministic"):
        actor.predict(np.zeros(54, np.float32))
    with pytest.raises(ValueError, match="shape"):
        actor.predict(np.zeros(53, np.float32), deterministic=True)


def _copy(tmp_path: Path, meta=None, tensors=None) -> Path:
    """The gun generalist copied, meta.json's config.ppo and/or the policy tensors edited
    (meta.json's file hashes updated so only the edit is at fault)."""
    from safetensors.torch import save

    from seamgen.rl.bundle import WEIGHTS_KIND, file_hashes, read_weights

    d = shutil.copytree(ROOT / "seamgen/policies/kr16-gun", tmp_path / "b")
    m = json.loads((d / "meta.json").read_text())
    if tensors is not None:
        sd, _ = read_weights(d / "model.safetensors")
        sd = tensors(dict(sd))
        (d / "model.safetensors").write_bytes(save({f"policy.{k}": v.contiguous() for k, v in sd.items()},
                                                   metadata={"seamgen": json.dumps({"format": WEIGHTS_KIND})}))
    if meta is not None:
        meta(m["config"]["ppo"])
    m["files"] = file_hashes(d)
    (d / "meta.json").write_text(json.dumps(m))
    return d


def _refusal(d: Path) -> str:
    from seamgen.errors import PolicyError
    from seamgen.rl.bundle import load_bundle, load_policy

    with pytest.raises(PolicyError) as e:
        load_policy(load_bundle(d))
    msg = str(e.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def test_weights_that_do_not_fit_meta_are_refused(tmp_path):
    def arch(ppo):
        ppo["net_arch"] = [32, 32]

    msg = _refusal(_copy(tmp_path / "1", meta=arch))
    assert "do not fit the network rebuilt from the settings: size mismatch: mlp_extractor.policy_net.0.weight" in msg
    msg = _refusal(_copy(tmp_path / "2", tensors=lambda sd: {k: v for k, v in sd.items() if k != "value_net.bias"}))
    assert msg.endswith("do not fit the network rebuilt from the settings: missing value_net.bias")
    msg = _refusal(_copy(tmp_path / "3", tensors=lambda sd: {**sd, "extra.weight": torch.zeros(2)}))
    assert msg.endswith("unexpected extra.weight")
    msg = _refusal(_copy(tmp_path / "4", tensors=lambda sd: {**sd, "log_std": torch.zeros(5)}))
    assert msg.endswith("size mismatch: log_std [5], not [6]")


def test_settings_that_cannot_be_rebuilt_are_refused(tmp_path):
    def relu(ppo):
        ppo["activation_fn"] = "relu"

    def shared(ppo):
        ppo["net_arch"] = {"pi": [64, 64], "vf": [64, 64]}

    assert "meta.json cannot rebuild the policy: ValueError: unknown PPO setting(s) activation_fn" in \
        _refusal(_copy(tmp_path / "1", meta=relu))
    assert "net_arch {'pi': [64, 64], 'vf': [64, 64]} is not a list of layer widths" in \
        _refusal(_copy(tmp_path / "2", meta=shared))
