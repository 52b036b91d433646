"""The policy for acting: the actor of a policy bundle's network alone, in numpy, with SB3's
deterministic `predict` (`ActorPolicy`), and the names and shapes of the state dict the
settings give (`state_shapes`, `check_state`). A rollout of a loaded policy (`learn --load`,
the zero-shot generalist, `regress`) imports neither torch (~1.5-2 s) nor stable_baselines3
(`seamgen.rl.bundle.load_policy` uses this module, with the weights read by
safetensors.numpy); training rebuilds SB3's whole policy (`bundle.build_policy`). numpy's
float32 products sum in another order than torch's: the actions agree with SB3's to float32
round-off (tests/test_policy_infer.py), not bit for bit."""

from __future__ import annotations

import numpy as np


def state_shapes(obs_shape, action_shape, ppo: dict) -> dict[str, tuple[int, ...]]:
    """The names and shapes of the state dict of the MlpPolicy `build_policy` makes: actor and
    critic MLPs of `net_arch` (pi = vf, as `train.ppo_kwargs` sets it), action_net, value_net,
    log_std. PPOConfig names no activation (SB3's default Tanh is what training builds) and no
    other network option: a setting it does not know is refused, it might change the network."""
    from seamgen.rl.config import PPOConfig

    unknown = sorted(set(ppo) - set(PPOConfig.model_fields))
    if unknown:
        raise ValueError(f"unknown PPO setting(s) {', '.join(unknown)}: cannot rebuild that network")
    arch, dim = ppo["net_arch"], int(np.prod(obs_shape))
    if not isinstance(arch, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in arch):
        raise ValueError(f"net_arch {arch!r} is not a list of layer widths")
    shapes, last = {}, dim
    for i, n in enumerate(arch):
        for net in ("policy_net", "value_net"):
            shapes[f"mlp_extractor.{net}.{2 * i}.weight"], shapes[f"mlp_extractor.{net}.{2 * i}.bias"] = (n, last), (n,)
        last = n
    A = int(np.prod(action_shape))
    return {**shapes, "action_net.weight": (A, last), "action_net.bias": (A,), "value_net.weight": (1, last),
            "value_net.bias": (1,), "log_std": (A,)}


def check_state(sd: dict, shapes: dict[str, tuple[int, ...]]) -> str | None:
    """What is wrong with a state dict for these names and shapes (None: it fits)."""
    missing, extra = sorted(set(shapes) - set(sd)), sorted(set(sd) - set(shapes))
    if missing or extra:
        return "; ".join(([f"missing {', '.join(missing)}"] if missing else []) +
                         ([f"unexpected {', '.join(extra)}"] if extra else []))
    bad = [f"{k} {list(sd[k].shape)}, not {list(v)}" for k, v in shapes.items() if tuple(sd[k].shape) != v]
    return f"size mismatch: {'; '.join(bad)}" if bad else None


class ActorPolicy:
    """The deterministic action of `build_policy`'s SB3 policy without SB3 or torch: its actor
    (mlp_extractor.policy_net: Linear + Tanh per layer) and action_net as float32 numpy
    layers (W, b), no critic. `predict` is ActorCriticPolicy.predict(deterministic=True) for a
    Box action space: the observation as float32, the Gaussian's mean action_net(latent),
    reshaped to (-1, *action_shape), clipped to [low, high]; one observation in, one action
    out."""

    def __init__(self, layers, obs_shape, action_shape, low: float, high: float):
        self.layers = [(np.ascontiguousarray(W.T, np.float32), np.asarray(b, np.float32)) for W, b in layers]
        self.obs_shape, self.action_shape = tuple(obs_shape), tuple(action_shape)
        self.low = np.full(self.action_shape, np.float32(low), np.float32)
        self.high = np.full(self.action_shape, np.float32(high), np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        if not deterministic:
            raise ValueError("ActorPolicy gives deterministic actions only")
        obs = np.array(observation)
        if obs.shape == self.obs_shape:
            vectorized = False
        elif obs.shape[1:] == self.obs_shape:
            vectorized = True
        else:
            raise ValueError(f"observation of shape {obs.shape}, not {self.obs_shape} or (n, {self.obs_shape})")
        x = obs.reshape(len(obs) if vectorized else 1, -1).astype(np.float32)
        for Wt, b in self.layers[:-1]:
            x = np.tanh(x @ Wt + b)
        Wt, b = self.layers[-1]
        actions = np.clip((x @ Wt + b).reshape((-1, *self.action_shape)), self.low, self.high)
        return (actions if vectorized else actions.squeeze(axis=0)), state


def build_actor(obs_shape, action_shape, low: float, high: float, net_arch, sd: dict) -> ActorPolicy:
    """The ActorPolicy of a policy state dict (numpy arrays or torch tensors) that fits
    `state_shapes` (`check_state`)."""
    pi = "mlp_extractor.policy_net."  # Linear layers at 0, 2, 4, ... (Tanh between them)
    names = [f"{pi}{2 * i}." for i in range(len(net_arch))] + ["action_net."]
    return ActorPolicy([(np.asarray(sd[n + "weight"]), np.asarray(sd[n + "bias"])) for n in names],
                       obs_shape, action_shape, low, high)
