"""Profiles: a YAML file of training settings, keyed and nested like
seamgen.rl.config.TrainConfig (e.g. `ppo: {learning_rate: 4.1e-4, net_arch: [96, 96]}`),
that `seamgen learn --profile FILE` lays over its TrainConfig; `seamgen tune` writes its
best trial's settings as DIR/best.yaml. Comments are free; unknown keys and bad values are
errors naming the file, line and key."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import ValidationError

from seamgen.cell.load import field_line
from seamgen.errors import InputFileError
from seamgen.rl.config import TrainConfig


class ProfileError(InputFileError):
    """A profile file is missing, not YAML, or has an unknown key or a bad value."""


def load_profile(path: str | Path) -> dict:
    """The profile's settings as a nested dict (validated against TrainConfig)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ProfileError(f"cannot read the profile: {e.strerror or e}", path) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise ProfileError(f"not valid YAML ({getattr(e, 'problem', e)})", f"{path}:{mark.line + 1}" if mark else path) \
            from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ProfileError("a profile must be a YAML mapping of TrainConfig keys (ppo:, env:, ...)", path)
    try:
        TrainConfig.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = [x for x in err["loc"]]
        field = ".".join(str(x) for x in loc) or "(top level)"
        line = field_line(path, *loc)
        msg = err["msg"].replace("Extra inputs are not permitted", "unknown key").removeprefix("Value error, ")
        raise ProfileError(f"{field}: {msg}", f"{path}:{line}" if line else path) from None
    return data


def merge(base: dict, over: dict) -> dict:
    """`over` laid on `base`: mappings merged key by key, anything else replaced."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def profile_text(settings: dict, comments: list[str]) -> str:
    """The YAML text of a profile: `comments` as # lines, then the settings."""
    head = "".join(f"# {c}\n" for c in comments)
    return head + yaml.safe_dump(settings, sort_keys=True, default_flow_style=False)
