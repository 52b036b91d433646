"""Built-in robots (ROS-Industrial URDFs shipped by the PyPI package rtb-data), URDF paths
and DH-table robots, all turned into a RobotModel."""

from __future__ import annotations

import functools
import hashlib
import tempfile
from pathlib import Path

from seamgen.errors import RobotError
from seamgen.robots.model import RobotModel, robot_from_urdf

# name -> (description, path below the rtbdata package)
BUILTINS: dict[str, tuple[str, str]] = {
    "kr16": ("KUKA KR 16-2 (16 kg, reach 1.61 m)", "xacro/kuka_description/kuka_kr16/urdf/kr16_2.urdf"),
    "kr120": ("KUKA KR 120 R2500 pro (120 kg, reach 2.5 m)", "xacro/kuka_description/kuka_kr120/urdf/kr120r2500pro.urdf"),
    "kr210": ("KUKA KR 210 L150 (150 kg, reach 3.1 m)", "xacro/kuka_description/kuka_kr210/urdf/kr210l150.urdf"),
    "irb140": ("ABB IRB 140 (rtb-data URDF, its own dimensions)", "xacro/abb_irb140_description/urdf/irb140.urdf"),
}


# home poses of the built-ins (deg): arm up and forward, wrist bent, away from singularities
BUILTIN_HOME_DEG: dict[str, list[float]] = {
    "kr16": [0.0, -90.0, 90.0, 0.0, 45.0, 0.0],
    "kr120": [0.0, -90.0, 90.0, 0.0, 45.0, 0.0],
    "kr210": [0.0, -90.0, 90.0, 0.0, 45.0, 0.0],
    "irb140": [0.0, 0.0, 0.0, 0.0, 45.0, 0.0],
}


def rtbdata_root() -> Path:
    try:
        import rtbdata
    except ImportError:  # pragma: no cover - a dependency
        raise RobotError("the package rtb-data is not installed (pip install rtb-data)") from None
    return Path(rtbdata.__file__).parent


def builtin_urdf(name: str) -> Path:
    if name not in BUILTINS:
        raise RobotError(f"unknown robot {name!r}; built-ins: {', '.join(BUILTINS)} (or a path to a .urdf)", "robot")
    return rtbdata_root() / BUILTINS[name][1]


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, name: str | None) -> RobotModel:
    return robot_from_urdf(path, name=name)


def load_robot(spec, base_dir: Path | None = None) -> RobotModel:
    """`spec`: a built-in name, a path to a URDF (relative to base_dir), or a DHRobot."""
    from seamgen.cell.models import DHRobot

    if isinstance(spec, DHRobot):
        return _load_cached(str(write_dh_urdf(spec)), spec.name)
    spec = str(spec)
    if spec in BUILTINS:
        return _load_cached(str(builtin_urdf(spec)), spec)
    if spec.lower().endswith(".urdf"):
        p = Path(spec)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise RobotError(f"URDF file not found: {p}", "robot")
        return _load_cached(str(p.resolve()), None)
    raise RobotError(f"unknown robot {spec!r}; built-ins: {', '.join(BUILTINS)} (or a path to a .urdf)", "robot")


def write_dh_urdf(robot) -> Path:
    """Generate (once, content-addressed) the URDF of a DH-table robot."""
    from seamgen.robots.dh import dh_to_urdf

    text = dh_to_urdf(robot)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    out = Path(tempfile.gettempdir()) / "seamgen-urdf" / f"{robot.name}-{digest}.urdf"
    if not out.is_file():
        from seamgen.files import atomic_write_text

        atomic_write_text(out, text)
    return out
