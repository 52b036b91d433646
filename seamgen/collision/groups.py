"""Capped per-group clearance queries on the FCL scene, for the learning environment's
observation features (the pybullet twin is `seamgen.sim.clearance.BulletClearance`)."""

from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np


@dataclass(frozen=True)
class GroupClearance:
    """Per group (G,): distance (m, = cap when nothing is nearer, < 0 penetration), the
    nearest point on the robot part and on the body (world, NaN when ≥ cap)."""

    distance: np.ndarray
    robot_point: np.ndarray  # (G, 3)
    body_point: np.ndarray  # (G, 3)


class SceneClearance:
    """The same interface on the FCL `CollisionScene` (no pybullet): per group the exact
    distance of its parts whose cheap lower bound (body samples in a k-d tree vs spheres
    covering the part) is below the group's cap, else the cap. Parts named "nozzle" are
    tested for contact only (boolean FCL, distance 0 or cap), which is what a nozzle
    working a few mm from the sheet needs and ~10x cheaper than its distance.

    Measured on door_inner / wheel_arch (2 cores): 0.4-1.5 ms per query against 4-7 ms for
    pybullet, whose getClosestPoints returns every triangle pair within the cap (1.8k pairs
    for the nozzle at 5 cm)."""

    def __init__(self, scene, groups: dict[str, tuple[tuple[str, ...], float]]):
        self.scene = scene
        self.chain = scene.chain
        index = {p.name: k for k, p in enumerate(scene.parts)}
        self.groups = {g: (tuple(parts), float(cap)) for g, (parts, cap) in groups.items()}
        self.names = tuple(self.groups)
        # per group: part indices in scene.parts (links without collision geometry drop out)
        self._idx = [[index[n] for n in parts if n in index] for parts, _ in self.groups.values()]
        self._cap = np.array([cap for _, cap in self.groups.values()])
        self._cutoff = float(self._cap.max())
        self._P = None

    def set_state(self, q: np.ndarray, flange: np.ndarray | None = None, link_poses: np.ndarray | None = None) -> None:
        self._P = self.chain.link_poses(np.asarray(q, float)[None])[0] if link_poses is None else link_poses

    def query(self) -> GroupClearance:
        sc, P = self.scene, self._P
        LB = sc._lower_bounds(P[None], self._cutoff)[0]
        G = len(self.names)
        dist = self._cap.copy()
        pr = np.full((G, 3), np.nan)
        pb = np.full((G, 3), np.nan)
        for g, idx in enumerate(self._idx):
            cap = self._cap[g]
            for k in sorted(idx, key=lambda k: LB[k]):
                if LB[k] >= min(cap, dist[g]):
                    break
                part = sc.parts[k]
                T = P[part.parent]
                if part.name == "nozzle":
                    part.place(T)
                    if fcl.collide(part.convex, sc._body, sc._creq):
                        dist[g] = 0.0
                    continue
                d, a, b = sc._exact(part, T, True)
                if d < dist[g]:
                    dist[g], pr[g], pb[g] = d, a, b
        return GroupClearance(dist, pr, pb)

    def close(self) -> None:
        pass


def stack(rows: list[GroupClearance]) -> GroupClearance:
    """Per-configuration results (G,) stacked into one batch (N, G)."""
    return GroupClearance(np.stack([r.distance for r in rows]), np.stack([r.robot_point for r in rows]),
                          np.stack([r.body_point for r in rows]))


class ExactBatch:
    """The batched interface (query(P (N, n+1, 4, 4)) -> GroupClearance of (N, G) arrays) on
    one exact clearance object, one configuration after the other: the reference of the
    batched environment."""

    def __init__(self, single):
        self.single = single
        self.names = single.names

    def query(self, P: np.ndarray) -> GroupClearance:
        rows = []
        for Pi in P:
            self.single.set_state(None, link_poses=Pi)
            rows.append(self.single.query())
        return stack(rows)

    def close(self) -> None:
        self.single.close()


class OneOfBatch:
    """The one-configuration interface (set_state, query) of SeamEnv on a batched clearance
    object, so the reference env can observe exactly what the batched env observes."""

    def __init__(self, batch, chain):
        self.batch, self.chain = batch, chain
        self.names = batch.names
        self._P = None

    def set_state(self, q: np.ndarray, flange: np.ndarray | None = None, link_poses: np.ndarray | None = None) -> None:
        self._P = self.chain.link_poses(np.asarray(q, float)[None])[0] if link_poses is None else link_poses

    def query(self) -> GroupClearance:
        c = self.batch.query(self._P[None])
        return GroupClearance(c.distance[0], c.robot_point[0], c.body_point[0])

    def close(self) -> None:
        self.batch.close()
