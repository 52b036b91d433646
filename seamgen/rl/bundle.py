"""The policy bundle: RUN/policy/ = model.safetensors (the policy's weights and its Adam
state) + vecnormalize.json (the observation statistics) + meta.json (versions, seed,
action/observation spec, the environment and PPO settings, the start configuration per
leg, hashes of the cell inputs it was trained on and of the two files beside it).

Opening a bundle never runs code from it: there is no pickle on the load path. The weights
are safetensors (a JSON header + raw little-endian tensors), the statistics JSON, and the
policy network is rebuilt from meta.json (`spec` and `config.ppo`) before the weights are
loaded into it, so SB3's `PPO.load` (which unpickles model.zip's "data" entry) is never
called. A bundle of the old format (SB3's model.zip + a pickled VecNormalize) is refused
by every load path with a one-line error naming the command that converts it once,
`seamgen policy convert BUNDLE --trust` (seamgen.rl.convert, the one module that reads a
pickle; the command asks for the trust that needs).

A bundle whose input hashes differ from the cell it is used on is stale: `check_inputs`
refuses it with a message naming what changed (the CLI's --force overrides).

The network is rebuilt two ways: `build_policy` is SB3's whole ActorCriticPolicy (critic,
Adam: what training, resume and warm start continue), `load_policy` gives an `ActorPolicy`,
the actor alone in plain torch with SB3's deterministic `predict` (`seamgen.rl.actor`) (a rollout imports neither
SB3 nor the optimizer's torch._dynamo: ~1.1 s less on a zero-shot `seamgen learn`)."""

from __future__ import annotations

import hashlib
import json
import platform
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seamgen.errors import PolicyError
from seamgen.files import atomic_write_bytes, atomic_write_json, staged_dir, sha256_file

BUNDLE_FORMAT = 2
WEIGHTS = "model.safetensors"
OBSNORM = "vecnormalize.json"
META = "meta.json"
# the old format (BUNDLE_FORMAT 1): SB3's PPO.save zip and VecNormalize.save pickle
LEGACY_MODEL, LEGACY_VECNORM = "model.zip", "vecnormalize.pkl"
WEIGHTS_KIND = "seamgen policy weights"  # the safetensors header's __metadata__["format"]
OBSNORM_FORMAT = 1


def _sha(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


_FILENAME = re.compile(r'filename="([^"]*)"')


def _file_ref(m: re.Match) -> str:
    p = Path(m.group(1))
    try:
        return f'filename="sha256:{sha256_file(p)}"'
    except OSError:
        return f'filename="{p.name}"'


def robot_hash(urdf: str) -> str:
    """The robot model's hash, independent of where it is installed: the resolved URDF holds
    absolute mesh paths (site-packages, clone folder), so each mesh file name is replaced by
    the sha256 of its content before hashing."""
    return hashlib.sha256(_FILENAME.sub(_file_ref, urdf).encode()).hexdigest()


# cell settings that do not change what the policy sees or is rewarded for: how the bead is
# dosed and judged (seamgen.bead) and the search planner's own cost weight
NOT_THE_TASK = {"process": {"dosing", "dosing_lag_ms", "min_speed_pct", "bead_tolerance_pct", "flow_signal"},
                "planner": {"smoothness_weight"}}


def input_hashes(wc) -> dict[str, str]:
    """What a policy depends on: the body mesh and seam files (content hashes), the robot
    model (its resolved URDF, mesh paths replaced by mesh content hashes: `robot_hash`), and
    the cell settings that shape the task (placement, tool, process, planner limits, home;
    not NOT_THE_TASK)."""
    cell = wc.cell
    settings = cell.model_dump(mode="json", include={"base", "tool", "process", "planner", "home_deg"},
                               exclude=NOT_THE_TASK)
    settings["body"] = cell.body.model_dump(mode="json", include={"units", "xyz_mm", "rpy_deg"})
    return {
        "body": str(cell.body.sha256),
        # sorted: a run's cell lists its seams in the order learn/plan chose, the same files
        "seams": hashlib.sha256("|".join(sorted(str(s.sha256) for s in cell.seams)).encode()).hexdigest(),
        "robot": robot_hash(wc.robot.resolved_urdf),
        "cell": _sha(settings),
    }


_WHAT = {"body": "body mesh", "seams": "seam file(s)", "robot": "robot model", "cell": "cell settings"}


def versions() -> dict[str, str]:
    import gymnasium
    import safetensors
    import stable_baselines3
    import torch

    from importlib.metadata import PackageNotFoundError, version

    try:
        own = version("seamgen")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        own = "unknown"
    return {"seamgen": own, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__,
            "safetensors": safetensors.__version__, "python": platform.python_version()}


@dataclass(frozen=True)
class Bundle:
    path: Path
    meta: dict

    @property
    def weights_path(self) -> Path:
        return self.path / WEIGHTS

    @property
    def obsnorm_path(self) -> Path:
        return self.path / OBSNORM

    def _expected_sha(self, name: str) -> str | None:
        return (self.meta.get("files") or {}).get(name)

    def weights(self, arrays: bool = False) -> tuple[dict, dict | None]:
        """(policy state dict, optimizer state dict or None), checked against meta.json
        (`read_weights`; arrays: numpy instead of torch)."""
        return read_weights(self.weights_path, self._expected_sha(WEIGHTS), arrays)

    def obs_stats(self) -> dict:
        """The VecNormalize statistics (`read_obs_stats`), checked against meta.json."""
        return read_obs_stats(self.obsnorm_path, self._expected_sha(OBSNORM))


def _legacy_error(p: Path) -> PolicyError:
    f = p / LEGACY_VECNORM if (p / LEGACY_VECNORM).is_file() and not (p / LEGACY_MODEL).is_file() else p / LEGACY_MODEL
    return PolicyError(f"policy bundle in the old pickle format ({LEGACY_MODEL} + {LEGACY_VECNORM}), which can run "
                       f"code when opened: refused; if you trust where it came from, convert it once with "
                       f"`seamgen policy convert {p} --trust`", f)


def resolve_bundle(path: str | Path) -> Path:
    """A policy folder, a run folder holding policy/, or the weights file inside a bundle."""
    p = Path(path)
    if p.is_file() and p.name in (WEIGHTS, LEGACY_MODEL):
        p = p.parent
    if (p / "policy" / META).is_file():
        p = p / "policy"
    if not (p / META).is_file() or not ((p / WEIGHTS).is_file() or (p / LEGACY_MODEL).is_file()):
        raise PolicyError(f"not a policy bundle (needs {META} and {WEIGHTS}, or a run folder with policy/)", path)
    return p


def read_meta(p: Path) -> dict:
    try:
        meta = json.loads((p / META).read_text())
    except (OSError, ValueError) as e:
        raise PolicyError(f"unreadable meta.json: {e}", p / META) from None
    if not isinstance(meta, dict):
        raise PolicyError("unreadable meta.json: not a JSON object", p / META)
    return meta


def load_bundle(path: str | Path) -> Bundle:
    """The bundle's folder and meta.json. An old-format bundle (pickles) is refused here, so
    that no load path (--load, --init-from, regress) gets as far as opening its files."""
    p = resolve_bundle(path)
    meta = read_meta(p)
    version = meta.get("format_version")
    if version == 1 or not (p / WEIGHTS).is_file():
        raise _legacy_error(p)
    if version != BUNDLE_FORMAT:
        raise PolicyError(f"policy bundle format {version!r} is not {BUNDLE_FORMAT}", p / META)
    if not (p / OBSNORM).is_file():
        raise PolicyError(f"incomplete policy bundle: no {OBSNORM}", p)
    return Bundle(p, meta)


def check_inputs(bundle: Bundle, wc, force: bool = False) -> list[str]:
    """The names of the inputs that differ (empty: the policy matches the cell). Raises
    PolicyError on a mismatch unless `force`."""
    have = bundle.meta.get("inputs", {})
    now = input_hashes(wc)
    diff = [k for k in now if have.get(k) != now[k]]
    if "robot" in diff and have.get("robot") == hashlib.sha256(wc.robot.resolved_urdf.encode()).hexdigest():
        diff.remove("robot")  # a bundle from before robot_hash (raw URDF text, absolute paths), same install
    if diff and not force:
        what = ", ".join(_WHAT[k] for k in diff)
        raise PolicyError(f"stale policy: trained on other cell inputs ({what} differ); retrain, "
                          f"or pass --force to use it anyway", bundle.path)
    return diff


def check_spaces(bundle: Bundle, env) -> None:
    spec = bundle.meta.get("spec", {})
    obs, act = list(env.observation_space.shape), list(env.action_space.shape)
    if spec.get("observation_shape") != obs or spec.get("action_shape") != act:
        raise PolicyError(f"policy spaces obs {spec.get('observation_shape')} / action {spec.get('action_shape')} "
                          f"do not fit this environment (obs {obs} / action {act})", bundle.path)


def make_meta(wc, env, train_cfg, starts, seed: int, train: dict) -> dict:
    return {
        "format_version": BUNDLE_FORMAT,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "versions": versions(),
        "seed": int(seed),
        "spec": {
            "action": train_cfg.env.action,
            "action_shape": list(env.action_space.shape),
            "action_low": float(env.action_space.low.min()), "action_high": float(env.action_space.high.max()),
            "observation_shape": list(env.observation_space.shape),
            "observation_layout": env.observation_layout(),
        },
        "config": train_cfg.model_dump(mode="json"),
        "inputs": input_hashes(wc),
        "legs": [leg.id for leg in wc.legs],
        "starts": [{"q": [float(v) for v in s.q], "spin": float(s.spin)} for s in starts],
        "train": train,
    }


def file_hashes(folder: Path) -> dict[str, str]:
    """meta.json's `files`: the sha256 of the weights and the statistics beside it."""
    return {name: sha256_file(Path(folder) / name) for name in (WEIGHTS, OBSNORM)}


def save_bundle(dest: Path, weights: Path, obs_stats: Path, meta: dict) -> Path:
    """Write a bundle folder atomically from saved weights (`save_weights`) and statistics
    (`save_obs_stats`), e.g. a training checkpoint's; meta.json gets their hashes."""
    with staged_dir(dest) as tmp:
        shutil.copy2(weights, tmp / WEIGHTS)
        shutil.copy2(obs_stats, tmp / OBSNORM)
        atomic_write_json(tmp / META, {**meta, "format_version": BUNDLE_FORMAT, "files": file_hashes(tmp)})
    return dest


# -- the weights: safetensors ----------------------------------------------------------------
def weight_tensors(policy) -> tuple[dict, dict[str, str]]:
    """The tensors and header metadata of a policy's weights file: `policy.<name>` for its
    state dict, `optimizer.state.<i>.<name>` for the Adam moments and steps (what a warm
    start or a resumed run continues from); the header's metadata "seamgen" is JSON: the
    format name and the optimizer's param_groups."""
    import torch

    tensors = {f"policy.{k}": v.detach().cpu().contiguous().clone() for k, v in policy.state_dict().items()}
    opt = policy.optimizer.state_dict()
    for i, st in opt["state"].items():
        for k, v in st.items():
            if not torch.is_tensor(v):
                raise TypeError(f"optimizer state {i}.{k} is not a tensor")
            tensors[f"optimizer.state.{int(i)}.{k}"] = v.detach().cpu().contiguous().clone()
    # one metadata entry: safetensors writes several in no fixed order (the file would differ run to run)
    return tensors, {"seamgen": json.dumps({"format": WEIGHTS_KIND, "optimizer_param_groups": opt["param_groups"]},
                                           sort_keys=True)}


def save_weights(path: Path, policy) -> None:
    from safetensors.torch import save

    tensors, header = weight_tensors(policy)
    atomic_write_bytes(path, save(tensors, metadata=header))


def _corrupt(path: Path, why: str) -> PolicyError:
    return PolicyError(f"corrupt {Path(path).name}: {why}", path)


def _read_checked(path: Path, sha: str | None) -> bytes:
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise PolicyError(f"cannot read {Path(path).name}: {e.strerror or e}", path) from None
    if sha is not None and hashlib.sha256(data).hexdigest() != sha:
        raise _corrupt(path, f"its sha256 differs from the one in {META}")
    return data


def read_weights(path: Path, sha: str | None = None, arrays: bool = False) -> tuple[dict, dict | None]:
    """(policy state dict, optimizer state dict or None) of a weights file, as torch tensors
    or with `arrays` as numpy arrays (no torch import: acting). Only parses: safetensors'
    header is JSON and its tensors raw numbers."""
    if arrays:
        from safetensors.numpy import load
    else:
        from safetensors.torch import load

    data = _read_checked(path, sha)
    try:
        n = int.from_bytes(data[:8], "little")
        if len(data) < 8 or n > len(data) - 8:
            raise ValueError("truncated header")
        header = json.loads(data[8:8 + n])
        meta = json.loads((header.get("__metadata__") or {}).get("seamgen", "{}"))
        if not isinstance(meta, dict) or meta.get("format") != WEIGHTS_KIND:
            raise ValueError("not a seamgen weights file (no seamgen format in its header)")
        tensors = load(data)
        policy = {k[len("policy."):]: v for k, v in tensors.items() if k.startswith("policy.")}
        if not policy:
            raise ValueError("no policy tensors")
        state: dict = {}
        for k, v in tensors.items():
            if k.startswith("optimizer.state."):
                i, name = k[len("optimizer.state."):].split(".", 1)
                state.setdefault(int(i), {})[name] = v
        opt = None
        groups = meta.get("optimizer_param_groups")
        if groups:
            for g in groups:  # JSON made Adam's betas a list
                for key, val in g.items():
                    if key != "params" and isinstance(val, list):
                        g[key] = tuple(val)
            opt = {"state": dict(sorted(state.items())), "param_groups": groups}
    except Exception as e:  # noqa: BLE001 - bad header, bad tensor table, bad keys
        raise _corrupt(path, f"{type(e).__name__}: {e}") from None
    return policy, opt


# -- the observation statistics: JSON --------------------------------------------------------
def _array(a) -> dict:
    a = np.asarray(a)
    if a.dtype.kind != "f":
        raise TypeError(f"statistics of dtype {a.dtype}")
    return {"dtype": str(a.dtype), "shape": list(a.shape), "values": a.reshape(-1).tolist()}  # repr: exact


def _rms(r) -> dict:
    return {"mean": _array(r.mean), "var": _array(r.var), "count": float(r.count)}


def obs_stats_of(vecnorm) -> dict:
    """What VecNormalize.save pickles that matters: its settings and both running
    statistics (observations, returns). Floats in JSON round-trip exactly (repr)."""
    if isinstance(vecnorm.obs_rms, dict):
        raise TypeError("dict observations are not supported")
    return {"format_version": OBSNORM_FORMAT, "kind": "stable_baselines3 VecNormalize statistics",
            "norm_obs": bool(vecnorm.norm_obs), "norm_reward": bool(vecnorm.norm_reward),
            "training": bool(vecnorm.training), "clip_obs": float(vecnorm.clip_obs),
            "clip_reward": float(vecnorm.clip_reward), "gamma": float(vecnorm.gamma),
            "epsilon": float(vecnorm.epsilon), "obs_rms": _rms(vecnorm.obs_rms), "ret_rms": _rms(vecnorm.ret_rms)}


def save_obs_stats(path: Path, vecnorm) -> None:
    atomic_write_json(path, obs_stats_of(vecnorm))


def _from_array(d: dict) -> np.ndarray:
    dtype = np.dtype(d["dtype"])
    if dtype.kind != "f":
        raise ValueError(f"dtype {dtype}")
    shape = tuple(int(x) for x in d["shape"])
    vals = d["values"]
    if not isinstance(vals, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        raise ValueError("values must be numbers")
    return np.array(vals, dtype=dtype).reshape(shape)


def read_obs_stats(path: Path, sha: str | None = None) -> dict:
    """The statistics of `obs_stats_of`, arrays as numpy (validated: numbers only)."""
    data = _read_checked(path, sha)
    try:
        d = json.loads(data)
        if d.get("format_version") != OBSNORM_FORMAT:
            raise ValueError(f"format_version {d.get('format_version')!r} is not {OBSNORM_FORMAT}")
        out = {k: bool(d[k]) for k in ("norm_obs", "norm_reward", "training")}
        out.update({k: float(d[k]) for k in ("clip_obs", "clip_reward", "gamma", "epsilon")})
        for name in ("obs_rms", "ret_rms"):
            r = d[name]
            out[name] = {"mean": _from_array(r["mean"]), "var": _from_array(r["var"]), "count": float(r["count"])}
        if out["obs_rms"]["mean"].shape != out["obs_rms"]["var"].shape:
            raise ValueError("obs_rms mean and var differ in shape")
    except Exception as e:  # noqa: BLE001 - bad JSON, missing keys, wrong types
        raise _corrupt(path, f"{type(e).__name__}: {e}") from None
    return out


class ObsNormalizer:
    """A frozen VecNormalize at use: `normalize_obs` is SB3's, the same float64 arithmetic
    on the same statistics (so the policy sees bit-identical inputs)."""

    def __init__(self, stats: dict):
        self.norm_obs = stats["norm_obs"]
        self.clip_obs, self.epsilon = stats["clip_obs"], stats["epsilon"]
        self.mean, self.var = stats["obs_rms"]["mean"], stats["obs_rms"]["var"]
        self.count = stats["obs_rms"]["count"]
        self.training = self.norm_reward = False

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if not self.norm_obs:
            return np.array(obs, copy=True)
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs, self.clip_obs).astype(np.float32)


def vecnormalize_from_stats(stats: dict, venv, where: Path | str | None = None):
    """A training VecNormalize around venv with the given statistics (what
    unpickling a VecNormalize and set_venv gave): a warm start or a resumed run."""
    from stable_baselines3.common.vec_env import VecNormalize

    shape = tuple(venv.observation_space.shape)
    if stats["obs_rms"]["mean"].shape != shape:
        raise PolicyError(f"observation statistics of shape {list(stats['obs_rms']['mean'].shape)} do not fit this "
                          f"environment (obs {list(shape)})", where)
    v = VecNormalize(venv, training=stats["training"], norm_obs=stats["norm_obs"], norm_reward=stats["norm_reward"],
                     clip_obs=stats["clip_obs"], clip_reward=stats["clip_reward"], gamma=stats["gamma"],
                     epsilon=stats["epsilon"])
    for name in ("obs_rms", "ret_rms"):
        rms, r = getattr(v, name), stats[name]
        rms.mean, rms.var, rms.count = r["mean"].copy(), r["var"].copy(), r["count"]
    return v


# -- the policy network, rebuilt ---------------------------------------------------------------
def build_policy(obs_shape, action_shape, action_low, action_high, ppo: dict):
    """SB3's ActorCriticPolicy ("MlpPolicy") as `train.ppo_kwargs` makes it, from the shapes
    and bounds of the spaces and the PPO settings (net_arch, log_std_init); on the CPU."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    obs_space = spaces.Box(-np.inf, np.inf, shape=tuple(obs_shape), dtype=np.float32)
    act_space = spaces.Box(np.float32(action_low), np.float32(action_high), shape=tuple(action_shape), dtype=np.float32)
    arch = [int(n) for n in ppo["net_arch"]]
    lr = float(ppo.get("learning_rate", 3e-4))
    return ActorCriticPolicy(obs_space, act_space, lambda _: lr, net_arch=dict(pi=arch, vf=arch),
                             log_std_init=float(ppo["log_std_init"])).to("cpu")


def load_weights_into(policy, weights: tuple[dict, dict | None], where) -> None:
    sd, opt = weights
    try:
        policy.load_state_dict(sd, strict=True)
        if opt is not None:
            policy.optimizer.load_state_dict(opt)
    except Exception as e:  # noqa: BLE001 - other names or shapes than the rebuilt network
        raise PolicyError(f"the weights do not fit the network rebuilt from the settings: {type(e).__name__}: "
                          f"{str(e).splitlines()[0] if str(e) else ''}", where) from None
    policy.set_training_mode(False)


def load_policy(bundle: Bundle):
    """(policy, frozen observation normaliser) of a bundle, on the CPU: an `ActorPolicy`
    rebuilt from meta.json, its weights checked against the names and shapes the settings give
    (the critic's and log_std too, though acting needs neither) and loaded. Neither torch, SB3
    nor an optimizer: training code rebuilds SB3's policy with `build_policy` + `load_weights_into`.
    Both have what `rollout.sb3_policy` calls (`predict`, `normalize_obs`); no pickle is read."""
    from seamgen.rl.actor import build_actor, check_state, state_shapes

    spec, cfg = bundle.meta.get("spec", {}), bundle.meta.get("config", {})
    try:
        obs_shape, action_shape, ppo = spec["observation_shape"], spec["action_shape"], cfg["ppo"]
        bounds = float(spec["action_low"]), float(spec["action_high"])
        shapes = state_shapes(obs_shape, action_shape, ppo)
    except Exception as e:  # noqa: BLE001 - missing or malformed keys
        raise PolicyError(f"meta.json cannot rebuild the policy: {type(e).__name__}: {e}", bundle.path / META) from None
    sd = bundle.weights(arrays=True)[0]
    why = check_state(sd, shapes)
    if why:
        raise PolicyError(f"the weights do not fit the network rebuilt from the settings: {why}", bundle.weights_path)
    policy = build_actor(obs_shape, action_shape, *bounds, ppo["net_arch"], sd)
    stats = bundle.obs_stats()
    if list(stats["obs_rms"]["mean"].shape) != list(spec["observation_shape"]):
        raise _corrupt(bundle.obsnorm_path, f"statistics of shape {list(stats['obs_rms']['mean'].shape)}, "
                                            f"observations {spec['observation_shape']}")
    return policy, ObsNormalizer(stats)
