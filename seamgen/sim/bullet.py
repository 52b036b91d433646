"""pybullet behind a small class. Only seamgen/sim/ uses pybullet, and within it only this
module imports it: `seamgen.sim.clearance` (the pybullet clearance simulator) works through
`BulletRobot` (tests/test_rl_env.py::test_only_seamgen_sim_imports_pybullet keeps pybullet
out of the rest of seamgen).

`BulletRobot` loads a RobotModel's resolved URDF into a private DIRECT client (fixed base at
a world pose, no self-collision, fixed links kept) and offers link-frame forward
kinematics, the geometric Jacobian of a point on the tip link, static concave body meshes,
convex shapes placed by the caller (the tool), and closest-point queries between a link or
such a shape and the bodies. It is the independent reference for the numpy kinematics and
a collision back end; it never steps dynamics.

Conventions handled here: pybullet quaternions are (x, y, z, w); the base pose and the
point of `calculateJacobian` are relative to a link's centre-of-mass (inertial) frame, so
both are converted with each link's local inertial frame; `calculateJacobian` answers in
the base frame. Joints and links are found by name: fixed links (`tool0`) shift indices.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import trimesh
from scipy.spatial.transform import Rotation

from seamgen.errors import RobotError
from seamgen.robots.model import RobotModel

_URDF_MESH_MARGIN = 0.001  # m, pybullet's margin around URDF mesh (convex hull) collision shapes


def _kinematic_urdf(text: str) -> str:
    """The URDF with every inertial made mass 1, inertia 0.01·I, unrotated, at the original
    COM position (links without one get one at the link origin: no pybullet warnings on
    stdout). calculateJacobian's inverse-dynamics tree rejects a body whose shifted inertia
    is asymmetric by 1e-15, which the real tensors of the KR 210 URDF produce."""
    root = ET.fromstring(text)
    for link in root.iter("link"):
        if link.find("inertial") is None:
            link.insert(0, ET.Element("inertial"))
    for inertial in root.iter("inertial"):
        if inertial.find("origin") is not None:
            inertial.find("origin").set("rpy", "0 0 0")
        for tag, attrs in (("mass", {"value": "1"}),
                           ("inertia", {"ixx": "0.01", "iyy": "0.01", "izz": "0.01", "ixy": "0", "ixz": "0", "iyz": "0"})):
            el = inertial.find(tag)
            el = ET.SubElement(inertial, tag) if el is None else el
            for k, v in attrs.items():
                el.set(k, v)
    return ET.tostring(root, encoding="unicode")


def _pose(pos, quat_xyzw) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.reshape(p.getMatrixFromQuaternion(quat_xyzw), (3, 3))  # double, 6x faster than scipy
    T[:3, 3] = pos
    return T


def _quat(T) -> list[float]:
    return list(Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat())  # x, y, z, w


class BulletRobot:
    """A RobotModel in its own pybullet DIRECT client, fixed at `base` (4x4 world pose)."""

    def __init__(self, robot: RobotModel, base: np.ndarray | None = None):
        self.robot = robot
        self.base = np.eye(4) if base is None else np.asarray(base, float)
        self.cid = p.connect(p.DIRECT)
        self._bodies: list[int] = []
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="seamgen-")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(_kinematic_urdf(robot.resolved_urdf))
            # no URDF_USE_SELF_COLLISION, no URDF_MERGE_FIXED_LINKS (tool0 stays a link); inertia
            # from the file, since pybullet's own from collision meshes can be asymmetric too
            self.uid = p.loadURDF(path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                                  physicsClientId=self.cid)
        except p.error as e:
            self.close()
            raise RobotError(f"pybullet cannot load the URDF: {e}", robot.urdf_path) from None
        finally:
            os.unlink(path)
        c = self.cid
        self.joint_index: dict[str, int] = {}  # joint name -> pybullet joint index
        self.link_index: dict[str, int] = {p.getBodyInfo(self.uid, physicsClientId=c)[0].decode(): -1}
        self.movable: list[int] = []  # pybullet joint indices with a DOF, in DOF order
        for i in range(p.getNumJoints(self.uid, physicsClientId=c)):
            info = p.getJointInfo(self.uid, i, physicsClientId=c)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
            if info[2] != p.JOINT_FIXED:
                self.movable.append(i)
        missing = [n for n in robot.joint_names if n not in self.joint_index]
        missing += [n for n in robot.link_names + (robot.tip_link,) if n not in self.link_index]
        if missing:
            self.close()
            raise RobotError(f"the pybullet model lacks {missing}", robot.urdf_path)
        self._q_index = [self.joint_index[n] for n in robot.joint_names]
        self._dof_col = [self.movable.index(i) for i in self._q_index]  # Jacobian columns
        # link frame -> inertial (COM) frame of every link, as pybullet holds it
        self._inertial = {n: _pose(*p.getDynamicsInfo(self.uid, i, physicsClientId=c)[3:5])
                          for n, i in self.link_index.items()}
        self._com_to_link = {n: np.linalg.inv(T) for n, T in self._inertial.items()}
        # pybullet inflates the convex hull of a URDF mesh by its 1 mm URDF collision margin
        # (measured; changeDynamics cannot reach it): closest() takes it off again
        self._margin = {n: _URDF_MESH_MARGIN if (sh := p.getCollisionShapeData(self.uid, i, physicsClientId=c))
                        and all(x[2] == p.GEOM_MESH for x in sh) else 0.0 for n, i in self.link_index.items()}
        self.root = robot.link_names[0]
        base_com = self.base @ self._inertial[self.root]
        p.resetBasePositionAndOrientation(self.uid, list(base_com[:3, 3]), _quat(base_com), physicsClientId=c)
        self.set_q(np.zeros(robot.n))

    def set_q(self, q) -> None:
        """Joint positions (n,) in the model's joint order (rad)."""
        q = np.asarray(q, float).reshape(self.robot.n)
        p.resetJointStatesMultiDof(self.uid, self._q_index, [[float(v)] for v in q], physicsClientId=self.cid)

    def link_pose(self, name: str) -> np.ndarray:
        """World pose (4x4) of the URDF frame of link `name` (not its centre of mass)."""
        i = self.link_index[name]
        if i == -1:
            com = _pose(*p.getBasePositionAndOrientation(self.uid, physicsClientId=self.cid))
        else:
            # s[4:6] (worldLinkFrame) is rounded to float32 by pybullet 3.2.7 (measured 1.1e-7 m,
            # 3.9e-7 rad off); s[0:2], the COM frame, is double: take it and undo the inertial
            s = p.getLinkState(self.uid, i, computeForwardKinematics=True, physicsClientId=self.cid)
            com = _pose(s[0], s[1])
        return com @ self._com_to_link[name]

    def tip_pose(self) -> np.ndarray:
        return self.link_pose(self.robot.tip_link)

    def jacobian(self, q, local_point=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Geometric Jacobian (6, n) in the world frame, rows vx vy vz wx wy wz, of the point
        `local_point` (tip link frame, m). Leaves the robot at q."""
        self.set_q(q)
        tip = self.robot.tip_link
        pt = (self._com_to_link[tip] @ np.append(np.asarray(local_point, float), 1.0))[:3]
        qa = [s[0] for s in p.getJointStates(self.uid, self.movable, physicsClientId=self.cid)]
        zeros = [0.0] * len(qa)
        lin, ang = p.calculateJacobian(self.uid, self.link_index[tip], list(pt), qa, zeros, zeros,
                                       physicsClientId=self.cid)
        Rb = self.link_pose(self.root)[:3, :3]  # pybullet answers in the base frame
        return np.vstack([Rb @ np.asarray(lin), Rb @ np.asarray(ang)])[:, self._dof_col]

    def add_body_mesh(self, mesh: trimesh.Trimesh, pose: np.ndarray | None = None) -> int:
        """Add a static concave triangle mesh (metres, in its own frame) placed at `pose`."""
        T = np.eye(4) if pose is None else np.asarray(pose, float)
        kw = dict(shapeType=p.GEOM_MESH, flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=self.cid)
        try:
            shape = p.createCollisionShape(vertices=np.asarray(mesh.vertices, float).tolist(),
                                           indices=np.asarray(mesh.faces, int).ravel().tolist(), **kw)
        except p.error:  # over pybullet's inline size limit (40k vertices pass, 160k fail)
            fd, path = tempfile.mkstemp(suffix=".obj", prefix="seamgen-body-")
            os.close(fd)
            try:
                mesh.export(path)
                shape = p.createCollisionShape(fileName=path, **kw)
            finally:
                os.unlink(path)
        uid = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=list(T[:3, 3]),
                                baseOrientation=_quat(T), physicsClientId=self.cid)
        # mesh shapes made here get a 1 mm collision margin: distances came out 1 mm short
        p.changeDynamics(uid, -1, collisionMargin=0.0, physicsClientId=self.cid)
        self._bodies.append(uid)
        return uid

    def add_convex_shape(self, vertices) -> int:
        """Add a convex shape (the hull of `vertices`, metres, in its own frame, no collision
        margin) that the caller places with `place`. It is not one of the bodies `closest`
        measures against."""
        c = self.cid
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=np.asarray(vertices, float).tolist(), physicsClientId=c)
        uid = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, physicsClientId=c)
        p.changeDynamics(uid, -1, collisionMargin=0.0, physicsClientId=c)
        return uid

    def place(self, uid: int, pose: np.ndarray) -> None:
        """Move a shape or body to `pose` (4x4, world)."""
        T = np.asarray(pose, float)
        p.resetBasePositionAndOrientation(uid, list(map(float, T[:3, 3])), _quat(T), physicsClientId=self.cid)

    def closest_between(self, uid: int, body: int, max_distance: float):
        """(distance, point_on_shape, point_on_body) of the nearest pair between two shapes or
        bodies within `max_distance`, else None; negative on penetration."""
        best = None
        for c in p.getClosestPoints(uid, body, max_distance, physicsClientId=self.cid):
            if best is None or c[8] < best[8]:
                best = c
        return None if best is None else (float(best[8]), np.array(best[5]), np.array(best[6]))

    def closest(self, link_name: str, max_distance: float):
        """(distance, point_on_link, point_on_body) of the nearest pair between link
        `link_name` (at the current q) and the added bodies within `max_distance`, else None;
        a negative distance is a penetration. Keep max_distance small: near a concave body
        pybullet returns hundreds of points and slows down sharply (55k/s at 5 cm, 340/s at
        0.2 m). pybullet uses the convex hull of a link's mesh."""
        i, m = self.link_index[link_name], self._margin[link_name]
        best = None
        for b in self._bodies:
            for c in p.getClosestPoints(self.uid, b, max_distance - m, linkIndexA=i, physicsClientId=self.cid):
                if best is None or c[8] < best[8]:
                    best = c
        if best is None:
            return None
        return float(best[8]) + m, np.array(best[5]) + m * np.array(best[7]), np.array(best[6])

    def close(self) -> None:
        if getattr(self, "cid", None) is not None and p.isConnected(physicsClientId=self.cid):
            p.disconnect(physicsClientId=self.cid)
        self.cid = None

    def __enter__(self) -> "BulletRobot":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):  # at interpreter exit pybullet may be gone
            self.close()
