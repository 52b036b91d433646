"""Generalist policies (made by `seamgen pretrain`) and which one fits a cell.

A generalist is a policy bundle whose meta.json has a `generalist` block: the robot (name
and model hash) and the tool (name and geometry) it was trained for. It fits a cell with
the same robot model and the same tool geometry (TCP and collision cylinders, to 1e-6 mm
and degrees); the body, seams and placement are what it generalises over.

The shipped generalists are the bundles in seamgen/policies/<name>/ (docs/learn.md,
"Generalists"); $SEAMGEN_POLICIES names another folder to look in instead (tests, a
plant's own)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from seamgen.errors import PolicyError

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
TOOL_KEYS = ("tcp_mm", "tcp_rpy_deg", "nozzle_radius_mm", "nozzle_length_mm", "body_radius_mm")


def policies_dir() -> Path:
    return Path(os.environ.get("SEAMGEN_POLICIES") or SHIPPED)


def is_generalist(bundle) -> bool:
    return isinstance(bundle.meta.get("generalist"), dict)


def _tool_of(wc) -> dict:
    return wc.cell.tool.model_dump(mode="json", include=set(TOOL_KEYS))


def _same_tool(a: dict, b: dict) -> bool:
    try:
        return all(np.allclose(np.asarray(a[k], float), np.asarray(b[k], float), rtol=0, atol=1e-6) for k in TOOL_KEYS)
    except (KeyError, TypeError, ValueError):
        return False


def _describe_tool(t: dict) -> str:
    return (f"TCP {list(t.get('tcp_mm', []))} mm / {list(t.get('tcp_rpy_deg', []))} deg, nozzle "
            f"{t.get('nozzle_radius_mm')} x {t.get('nozzle_length_mm')} mm, gun body {t.get('body_radius_mm')} mm")


def mismatch(bundle, wc) -> str | None:
    """Why the generalist `bundle` does not fit the cell (robot or tool, naming both), or None."""
    from seamgen.rl.bundle import robot_hash

    g = bundle.meta["generalist"]
    robot = wc.cell.robot if isinstance(wc.cell.robot, str) else str(wc.cell.robot)
    if g.get("robot_hash") != robot_hash(wc.robot.resolved_urdf):
        return f"it is for the robot {g.get('robot')!r}, this cell has {robot!r}"
    if not _same_tool(g.get("tool_geometry", {}), _tool_of(wc)):
        return (f"it is for the {g.get('tool')} ({_describe_tool(g.get('tool_geometry', {}))}), this cell's tool is "
                f"{_describe_tool(_tool_of(wc))}")
    return None


def check_generalist(bundle, wc) -> None:
    """PolicyError (exit 2) when the generalist does not fit the cell's robot and tool."""
    why = mismatch(bundle, wc)
    if why is not None:
        raise PolicyError(f"generalist {bundle.path.name!r} does not fit this cell: {why}", bundle.path)


def find_generalist(wc):
    """(bundle, None) of the first generalist in policies_dir() (by name) that fits the cell,
    or (None, why none does) — one line for `learn` to print."""
    from seamgen.rl.bundle import load_bundle

    root = policies_dir()
    found = sorted(p for p in root.glob("*/meta.json")) if root.is_dir() else []
    whys = []
    for meta in found:
        b = load_bundle(meta.parent)
        if not is_generalist(b):
            continue
        why = mismatch(b, wc)
        if why is None:
            return b, None
        whys.append(f"{meta.parent.name}: {why}")
    if not whys:
        return None, f"no generalist policy in {root}"
    return None, "no shipped generalist fits this robot and tool (" + "; ".join(whys) + ")"
