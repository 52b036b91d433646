"""Capped clearance queries for the learning environment, on pybullet (the FCL twin with
the same interface is `seamgen.collision.groups.SceneClearance`).

`BulletClearance` wraps a `BulletRobot` with the car body added and the sealing gun's two
collision cylinders (gun body, nozzle) as extra static bodies that follow the flange.
Parts are grouped (e.g. "wrist" = link_5 + link_6); a query returns per group the smallest
distance to the body and the pair of nearest points, capped at the query distance (pybullet
getClosestPoints returns every triangle pair within the cap: measured ≈ 55k queries/s at
5 cm near a 50k-triangle body, ≈ 340/s at 0.2 m — keep the caps small). Every pybullet
call goes through `seamgen.sim.bullet.BulletRobot`.

Geometry matches `seamgen.collision.scene` (convex link hulls, circumscribed tool prisms):
distances agree with the FCL scene to pybullet's contact tolerance (tests/test_rl_env.py).
"""

from __future__ import annotations

import numpy as np
import trimesh

from seamgen.collision.groups import GroupClearance


class BulletClearance:
    """robot: RobotModel; base: world pose of the robot base; body: trimesh in the world
    (metres); tool_meshes: {"gun"|"nozzle": trimesh in the FLANGE frame}; groups: ordered
    {group name: (part names, cap m)}, part names being chain link names or tool parts."""

    def __init__(self, robot, base: np.ndarray, body: trimesh.Trimesh, tool_meshes: dict[str, trimesh.Trimesh],
                 groups: dict[str, tuple[tuple[str, ...], float]]):
        from seamgen.sim.bullet import BulletRobot  # here, not at import: pybullet prints its build date on import

        self.sim = BulletRobot(robot, base)
        self.body_uid = self.sim.add_body_mesh(body)
        self._tool: dict[str, int] = {name: self.sim.add_convex_shape(mesh.convex_hull.vertices)
                                      for name, mesh in tool_meshes.items()}
        self.groups = {g: (tuple(parts), float(cap)) for g, (parts, cap) in groups.items()}
        unknown = [n for parts, _ in self.groups.values() for n in parts
                   if n not in self._tool and n not in self.sim.link_index]
        if unknown:
            self.close()
            raise ValueError(f"unknown clearance parts {unknown}")
        self.names = tuple(self.groups)

    def set_state(self, q: np.ndarray, flange: np.ndarray, link_poses: np.ndarray | None = None) -> None:
        """Joint positions (n,) and the world flange pose (4x4) that places the tool
        (`link_poses` is accepted for interface parity and unused: pybullet has its own FK)."""
        self.sim.set_q(q)
        for uid in self._tool.values():
            self.sim.place(uid, flange)

    def _part(self, name: str, cap: float):
        if name in self._tool:
            return self.sim.closest_between(self._tool[name], self.body_uid, cap)
        return self.sim.closest(name, cap)

    def query(self) -> GroupClearance:
        """Clearance of every group at the state last set."""
        G = len(self.names)
        dist = np.empty(G)
        pr = np.full((G, 3), np.nan)
        pb = np.full((G, 3), np.nan)
        for g, name in enumerate(self.names):
            parts, cap = self.groups[name]
            dist[g] = cap
            for part in parts:
                hit = self._part(part, cap)
                if hit is not None and hit[0] < dist[g]:
                    dist[g], pr[g], pb[g] = hit
        return GroupClearance(dist, pr, pb)

    def close(self) -> None:
        self.sim.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # pragma: no cover - interpreter shutdown
            pass
