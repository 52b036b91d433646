"""Resolve a cell into everything the planners need: robot chain, body in the world,
seam legs with reference frames, home pose. The default-placement rule lives here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from seamgen.cell.load import load_cell, load_mesh, load_seams
from seamgen.cell.models import Body, Cell, SeamRef
from seamgen.errors import CellError
from seamgen.geometry.seam import SeamLeg, build_legs
from seamgen.files import sha256_file
from seamgen.robots.kinematics import Chain
from seamgen.robots.library import BUILTIN_HOME_DEG, load_robot
from seamgen.robots.model import RobotModel
from seamgen.units import DEG, MM


@dataclass(frozen=True, eq=False)
class Workcell:
    cell: Cell  # fully resolved: absolute paths, hashes, body placement, home
    robot: RobotModel
    chain: Chain
    body: trimesh.Trimesh  # world frame, metres
    legs: tuple[SeamLeg, ...]
    home: np.ndarray  # rad


def robot_reach(chain: Chain) -> tuple[float, float]:
    """(horizontal reach of the stretched arm from the A1 axis, height of the A2 axis)."""
    q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    local = Chain(chain.robot)
    _, origins = local.joint_axes(q)
    flange = local.flange(q)[:3, 3]
    return float(np.hypot(flange[0], flange[1])), float(origins[1, 2])


def default_body_pose(chain: Chain, seam_points_body: np.ndarray) -> tuple[float, float, float]:
    """The placement rule without a cell file: the body keeps its orientation and is shifted
    so that the centre of the seams' bounding box lies 0.6 x reach in front of the robot
    (world +x), on its centre line (y = 0), at the height of the shoulder (A2) axis.
    Returns body xyz in mm."""
    reach, shoulder = robot_reach(chain)
    centre = (seam_points_body.min(0) + seam_points_body.max(0)) / 2
    target = chain.base[:3, :3] @ np.array([0.6 * reach, 0.0, shoulder]) + chain.base[:3, 3]
    return tuple(float(v) for v in (target - centre) / MM)


def default_home(robot_name: str, chain: Chain) -> np.ndarray:
    deg = BUILTIN_HOME_DEG.get(robot_name, [0.0, -90.0, 90.0, 0.0, 45.0, 0.0])
    return np.clip(np.asarray(deg, float) * DEG, chain.lower, chain.upper)


def load_workcell(body: str | Path | None, seam: str | Path | None, cell_path: str | Path | None = None,
                  robot: str | None = None) -> Workcell:
    """Command-line inputs win over the cell file: BODY replaces body.mesh, SEAM replaces seams."""
    if cell_path is not None:
        cell = load_cell(cell_path)
    else:
        if body is None or seam is None:
            raise CellError("give BODY and SEAM, or a --cell file that names them")
        cell = Cell(body=Body(mesh=Path(body).resolve()), seams=[SeamRef(file=Path(seam).resolve())])
    updates = {}
    if body is not None:
        updates["body"] = cell.body.model_copy(update={"mesh": Path(body).resolve()})
    if seam is not None:
        updates["seams"] = [SeamRef(file=Path(seam).resolve())]
    if robot is not None:
        updates["robot"] = robot
    cell = cell.model_copy(update=updates)
    model = load_robot(cell.robot, base_dir=cell.source.parent if cell.source else Path.cwd())
    chain = Chain(model, cell.base.matrix(), cell.tool.tcp_matrix())
    mesh_body = load_mesh(cell.body.mesh, cell.body.units)
    seams = [s for ref in cell.seams for s in load_seams(ref.file)]
    if len({s.id for s in seams}) != len(seams):
        raise CellError("two seams share one id; give each seam file distinct ids in its 'seam' column", "seams")
    body_update = {"sha256": sha256_file(cell.body.mesh)}
    if cell_path is None:
        body_update["xyz_mm"] = default_body_pose(chain, np.vstack([s.points for s in seams]))
    cell = cell.model_copy(update={
        "body": cell.body.model_copy(update=body_update),
        "seams": [r.model_copy(update={"file": r.file.resolve(), "sha256": sha256_file(r.file)}) for r in cell.seams],
    })
    home = cell.home_rad if cell.home_deg is not None else default_home(str(cell.robot), chain)
    if len(home) != chain.n:
        raise CellError(f"home_deg needs {chain.n} values, has {len(home)}", "home_deg")
    cell = cell.model_copy(update={"home_deg": [float(v) for v in np.round(home / DEG, 6)]})
    world_T_body = cell.body.matrix()
    mesh_world = mesh_body.copy()
    mesh_world.apply_transform(world_T_body)
    legs = tuple(leg for s in seams for leg in build_legs(s, mesh_world, world_T_body, cell.process))
    return Workcell(cell, model, chain, mesh_world, legs, home)


def cell_to_yaml_dict(cell: Cell) -> dict:
    """The resolved cell as plain data for RUN/cell.yaml."""
    d = cell.model_dump(mode="json", exclude_none=True)
    d.pop("source", None)
    if cell.source is not None:
        d["source"] = str(cell.source)
    return d
