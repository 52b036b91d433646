"""Converting an old policy bundle (BUNDLE_FORMAT 1: SB3's model.zip + a pickled
VecNormalize) into the safe format of seamgen.rl.bundle, once: `seamgen policy convert
BUNDLE --trust`. The only module of seamgen that reads a pickle, and only here, for a
bundle its user vouches for. It reads as little as it can: model.zip's policy.pth and
policy.optimizer.pth with torch.load(weights_only=True), never its cloudpickled "data"
entry; vecnormalize.pkl with an unpickler that resolves only the classes such a file
refers to (a second line of defence, not a sandbox)."""

from __future__ import annotations

import io
import pickle
import shutil
import time
import zipfile
from pathlib import Path

from seamgen.errors import PolicyError
from seamgen.files import atomic_write_json, staged_dir
from seamgen.rl.bundle import (BUNDLE_FORMAT, LEGACY_MODEL, LEGACY_VECNORM, META, OBSNORM, WEIGHTS, build_policy,
                               file_hashes, load_weights_into, obs_stats_of, read_meta, resolve_bundle, save_weights,
                               versions)

# what a VecNormalize.save pickle of a Box observation space refers to, and nothing else
_PICKLE_GLOBALS = {
    ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
    ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
    ("gymnasium.spaces.box", "Box"),
    ("numpy", "dtype"), ("numpy", "ndarray"),
    ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"), ("numpy.core.multiarray", "scalar"),
    ("numpy.random._pickle", "__generator_ctor"), ("numpy.random._pickle", "__bit_generator_ctor"),
    ("numpy.random._pcg64", "PCG64"), ("numpy.random.bit_generator", "SeedSequence"),
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
}


class _VecNormUnpickler(pickle.Unpickler):
    """Unpickles a VecNormalize.save file referring only to _PICKLE_GLOBALS: a second line
    of defence for `convert_bundle`, not a sandbox (the command still asks for trust)."""

    def find_class(self, module: str, name: str):
        if (module, name) not in _PICKLE_GLOBALS:
            raise pickle.UnpicklingError(f"refusing {module}.{name}: not part of a VecNormalize file")
        return super().find_class(module, name)


def _legacy_obs_stats(path: Path) -> dict:
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with open(path, "rb") as f:
            v = _VecNormUnpickler(f).load()
        if not isinstance(v, VecNormalize) or not all(isinstance(getattr(v, n, None), RunningMeanStd)
                                                      for n in ("obs_rms", "ret_rms")):
            raise TypeError(f"a {type(v).__name__}, not a VecNormalize of one observation array")
        return obs_stats_of(v)
    except Exception as e:  # noqa: BLE001
        raise PolicyError(f"cannot convert {path.name}: {type(e).__name__}: {e}", path) from None


def _legacy_weights(path: Path) -> tuple[dict, dict | None]:
    """The policy and optimizer state dicts of an SB3 model.zip: its policy.pth and
    policy.optimizer.pth, read with torch.load(weights_only=True); the zip's "data" entry
    (cloudpickled schedules and spaces) is never opened."""
    import torch

    try:
        with zipfile.ZipFile(path) as z:
            sd = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)
            opt = None
            if "policy.optimizer.pth" in z.namelist():
                opt = torch.load(io.BytesIO(z.read("policy.optimizer.pth")), map_location="cpu", weights_only=True)
        if not isinstance(sd, dict) or not all(torch.is_tensor(v) for v in sd.values()):
            raise TypeError("policy.pth is not a state dict of tensors")
    except Exception as e:  # noqa: BLE001 - not a zip, no policy.pth, refused by weights_only
        raise PolicyError(f"cannot convert {path.name}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
                          path) from None
    return dict(sd), opt


def convert_bundle(path: str | Path, out: str | Path | None = None) -> tuple[Path, bool]:
    """Rewrite an old-format bundle (model.zip + vecnormalize.pkl) in the safe format, in
    place or into `out`; the other files of the folder (e.g. shipped_metrics.json) are
    kept, the pickles dropped, meta.json gets format_version 2 and the new files' hashes
    (its input hashes are unchanged). Returns (bundle folder, whether anything was
    converted: False for a bundle already in the safe format). Reads the pickle: only for
    bundles from a trusted source."""
    p = resolve_bundle(path)
    meta = read_meta(p)
    if meta.get("format_version") == BUNDLE_FORMAT and (p / WEIGHTS).is_file():
        if out is None:
            return p, False
        raise PolicyError("already in the safe format: copy the folder instead", p)
    for f in (LEGACY_MODEL, LEGACY_VECNORM):
        if not (p / f).is_file():
            raise PolicyError(f"cannot convert: no {f}", p)
    weights = _legacy_weights(p / LEGACY_MODEL)
    stats = _legacy_obs_stats(p / LEGACY_VECNORM)
    spec, cfg = meta.get("spec", {}), meta.get("config", {})
    try:
        policy = build_policy(spec["observation_shape"], spec["action_shape"], spec["action_low"],
                              spec["action_high"], cfg["ppo"])
    except Exception as e:  # noqa: BLE001
        raise PolicyError(f"meta.json cannot rebuild the policy: {type(e).__name__}: {e}", p / META) from None
    load_weights_into(policy, weights, p / LEGACY_MODEL)
    if list(stats["obs_rms"]["mean"]["shape"]) != list(spec["observation_shape"]):
        raise PolicyError(f"statistics of shape {stats['obs_rms']['mean']['shape']}, observations "
                          f"{spec['observation_shape']}", p / LEGACY_VECNORM)
    dest = Path(out) if out is not None else p
    new_meta = {**meta, "format_version": BUNDLE_FORMAT,
                "converted": {"from": [LEGACY_MODEL, LEGACY_VECNORM], "at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                              "by": versions()}}
    with staged_dir(dest) as tmp:
        for f in p.iterdir():
            if f.name not in (LEGACY_MODEL, LEGACY_VECNORM, META, WEIGHTS, OBSNORM) and f.is_file():
                shutil.copy2(f, tmp / f.name)
        save_weights(tmp / WEIGHTS, policy)
        atomic_write_json(tmp / OBSNORM, stats)
        new_meta["files"] = file_hashes(tmp)
        atomic_write_json(tmp / META, new_meta)
    return dest, True
