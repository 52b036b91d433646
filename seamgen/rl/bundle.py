"""The policy bundle: RUN/policy/ = model.zip (SB3 PPO) + vecnormalize.pkl (observation
statistics) + meta.json (versions, seed, action/observation spec, the environment and PPO
settings, the start configuration per leg, and hashes of the cell inputs it was trained on).

A bundle whose input hashes differ from the cell it is used on is stale: `check_inputs`
refuses it with a message naming what changed (the CLI's --force overrides)."""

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
from seamgen.files import atomic_write_json, staged_dir, sha256_file

BUNDLE_FORMAT = 1
MODEL = "model.zip"
VECNORM = "vecnormalize.pkl"
META = "meta.json"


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
        "seams": hashlib.sha256("|".join(str(s.sha256) for s in cell.seams).encode()).hexdigest(),
        "robot": robot_hash(wc.robot.resolved_urdf),
        "cell": _sha(settings),
    }


_WHAT = {"body": "body mesh", "seams": "seam file(s)", "robot": "robot model", "cell": "cell settings"}


def versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    from importlib.metadata import PackageNotFoundError, version

    try:
        own = version("seamgen")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        own = "unknown"
    return {"seamgen": own, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


@dataclass(frozen=True)
class Bundle:
    path: Path
    meta: dict

    @property
    def model_path(self) -> Path:
        return self.path / MODEL

    @property
    def vecnorm_path(self) -> Path:
        return self.path / VECNORM


def resolve_bundle(path: str | Path) -> Path:
    """A policy folder, a run folder holding policy/, or a model.zip inside a bundle."""
    p = Path(path)
    if p.is_file() and p.name == MODEL:
        p = p.parent
    if (p / "policy" / META).is_file():
        p = p / "policy"
    if not (p / META).is_file() or not (p / MODEL).is_file():
        raise PolicyError("not a policy bundle (needs meta.json and model.zip, or a run folder with policy/)", path)
    return p


def load_bundle(path: str | Path) -> Bundle:
    p = resolve_bundle(path)
    try:
        meta = json.loads((p / META).read_text())
    except (OSError, ValueError) as e:
        raise PolicyError(f"unreadable meta.json: {e}", p / META) from None
    if meta.get("format_version") != BUNDLE_FORMAT:
        raise PolicyError(f"policy bundle format {meta.get('format_version')!r} is not {BUNDLE_FORMAT}", p / META)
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


def save_bundle(dest: Path, model_zip: Path, vecnorm_pkl: Path, meta: dict) -> Path:
    """Write a bundle folder atomically from a saved model zip and VecNormalize pickle."""
    with staged_dir(dest) as tmp:
        shutil.copy2(model_zip, tmp / MODEL)
        shutil.copy2(vecnorm_pkl, tmp / VECNORM)
        atomic_write_json(tmp / META, meta)
    return dest


def load_policy(bundle: Bundle):
    """(SB3 model, frozen VecNormalize statistics) of a bundle, on the CPU."""
    import pickle

    from stable_baselines3 import PPO

    try:
        model = PPO.load(str(bundle.model_path), device="cpu")
        with open(bundle.vecnorm_path, "rb") as f:
            vecnorm = pickle.load(f)
    except Exception as e:  # corrupt zip, missing file, incompatible pickle
        raise PolicyError(f"cannot load the policy: {type(e).__name__}: {e}", bundle.path) from None
    vecnorm.training = False
    vecnorm.norm_reward = False
    return model, vecnorm
