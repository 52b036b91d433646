"""Forward kinematics, geometric Jacobian and damped-least-squares IK for a robot placed in
the world with a tool: world_T_tcp(q) = base · chain(q) · tip · tcp.

Everything is batched over leading axes of q (structure of arrays), so planners and checks
evaluate thousands of configurations per call."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.geometry.rotations import angle_between, axis_angle_matrix, rotation_log
from seamgen.robots.model import RobotModel


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # (..., n)
    ok: np.ndarray  # (...,) converged within tolerance and inside the limits
    pos_err: np.ndarray  # (...,) m
    rot_err: np.ndarray  # (...,) rad


class Chain:
    """A robot in a cell: base pose in the world and the tool's TCP in the flange frame."""

    def __init__(self, robot: RobotModel, base: np.ndarray | None = None, tcp: np.ndarray | None = None):
        self.robot = robot
        self.base = np.eye(4) if base is None else np.asarray(base, float)
        self.tcp = np.eye(4) if tcp is None else np.asarray(tcp, float)
        self.tip_tcp = robot.tip @ self.tcp
        self.n = robot.n
        self.lower, self.upper = robot.lower, robot.upper

    # -- forward kinematics -------------------------------------------------------------
    def _walk(self, q):
        """Joint frames (N, n, 4, 4) (rotation about the axis applied) and the TCP (N, 4, 4)."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, self.n)
        N = flat.shape[0]
        T = np.broadcast_to(self.base, (N, 4, 4)).copy()
        frames = np.empty((N, self.n, 4, 4))
        joint_pre = np.empty((N, self.n, 4, 4))
        R = axis_angle_matrix(self.robot.axes[None, :, :], flat)  # (N, n, 3, 3)
        for i in range(self.n):
            T = T @ self.robot.origins[i]
            joint_pre[:, i] = T
            M = np.zeros((N, 4, 4))
            M[:, :3, :3] = R[:, i]
            M[:, 3, 3] = 1.0
            T = T @ M
            frames[:, i] = T
        tcp = T @ self.tip_tcp
        return joint_pre, frames, tcp, q.shape[:-1]

    def fk(self, q) -> np.ndarray:
        """World TCP pose(s) (..., 4, 4)."""
        _, _, tcp, lead = self._walk(q)
        return tcp.reshape(lead + (4, 4))

    def flange(self, q) -> np.ndarray:
        _, frames, _, lead = self._walk(q)
        return (frames[:, -1] @ self.robot.tip).reshape(lead + (4, 4))

    def link_poses(self, q) -> np.ndarray:
        """World poses of the chain links (..., n+1, 4, 4): root link, then link 1..n."""
        _, frames, _, lead = self._walk(q)
        N = frames.shape[0]
        out = np.empty((N, self.n + 1, 4, 4))
        out[:, 0] = self.base
        out[:, 1:] = frames
        return out.reshape(lead + (self.n + 1, 4, 4))

    def joint_axes(self, q):
        """World joint axes (..., n, 3) and joint origins (..., n, 3)."""
        pre, _, _, lead = self._walk(q)
        z = np.einsum("nkij,kj->nki", pre[..., :3, :3], self.robot.axes)
        return z.reshape(lead + (self.n, 3)), pre[..., :3, 3].reshape(lead + (self.n, 3))

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the TCP in the world frame (..., 6, n): rows vx vy vz wx wy wz."""
        pre, _, tcp, lead = self._walk(q)
        return self._jac(pre, tcp).reshape(lead + (6, self.n))

    def _jac(self, pre, tcp) -> np.ndarray:
        z = np.einsum("nkij,kj->nki", pre[..., :3, :3], self.robot.axes)
        d = tcp[:, None, :3, 3] - pre[..., :3, 3]
        return np.swapaxes(np.concatenate([np.cross(z, d), z], axis=-1), -1, -2)  # (N, 6, n)

    def wrist_angle(self, q) -> np.ndarray:
        """Angle (rad, 0..pi/2) between the lines of axes 4 and 6: 0 is the wrist singularity."""
        z, _ = self.joint_axes(q)
        a = angle_between(z[..., 3, :], z[..., 5, :])
        return np.minimum(a, np.pi - a)

    # -- inverse kinematics -------------------------------------------------------------
    def ik(self, target, seed, iters: int = 100, tol_pos: float = 1e-6, tol_rot: float = 1e-6,
           max_step: float = 0.35, free_axis: bool = False, until_any: bool = False) -> IKResult:
        """Damped least squares from `seed` (..., n) towards `target` (..., 4, 4), clamped to
        the joint limits. With free_axis=True only the TCP z axis is matched (rotation about
        the nozzle axis left free, 5-D task). until_any: stop as soon as one solve has
        converged (the others keep their last iterate): "is there a solution"."""
        target = np.asarray(target, float)
        q = np.array(np.broadcast_to(seed, target.shape[:-2] + (self.n,)), dtype=float).reshape(-1, self.n)
        Tt = target.reshape(-1, 4, 4)
        N = q.shape[0]
        active = np.ones(N, bool)
        pos_err = np.full(N, np.inf)
        rot_err = np.full(N, np.inf)
        for it in range(iters + 1):  # the last pass only measures the returned q
            idx = np.nonzero(active)[0]
            if idx.size == 0:
                break
            qa = q[idx]
            pre, _, tcp, _ = self._walk(qa)
            J = self._jac(pre, tcp)
            ep = Tt[idx, :3, 3] - tcp[:, :3, 3]
            if free_axis:
                za, zt = tcp[:, :3, 2], Tt[idx, :3, 2]
                er = np.cross(za, zt)
                ang = angle_between(za, zt)
                s = np.linalg.norm(er, axis=-1)
                er = er * np.where(s > 1e-12, ang / np.maximum(s, 1e-12), 0.0)[:, None]
            else:
                er = rotation_log(Tt[idx, :3, :3] @ np.swapaxes(tcp[:, :3, :3], -1, -2))
            e = np.concatenate([ep, er], -1)
            pe, re = np.linalg.norm(ep, axis=-1), np.linalg.norm(er, axis=-1)
            pos_err[idx], rot_err[idx] = pe, re
            done = (pe < tol_pos) & (re < tol_rot)
            active[idx[done]] = False
            go = ~done
            if not np.any(go) or it == iters or (until_any and np.any(done)):
                break
            idx, J, e, qa = idx[go], J[go], e[go], qa[go]
            if free_axis:  # remove the component along the TCP z axis from the task
                za = tcp[go][:, :3, 2]
                P = np.eye(3) - za[:, :, None] * za[:, None, :]
                J = J.copy()
                J[:, 3:] = P @ J[:, 3:]
            err = np.linalg.norm(e, axis=-1)
            lam2 = np.clip(err, 1e-4, 0.05)[:, None, None] ** 2 * 0.1
            JJt = J @ np.swapaxes(J, -1, -2) + lam2 * np.eye(6)
            dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, e[..., None])[..., 0])
            m = np.max(np.abs(dq), axis=-1, keepdims=True)
            dq *= np.minimum(1.0, max_step / np.maximum(m, 1e-12))
            q[idx] = np.clip(qa + dq, self.lower, self.upper)
        ok = (pos_err < max(tol_pos * 10, 1e-5)) & (rot_err < max(tol_rot * 10, 1e-5))
        lead = target.shape[:-2]
        return IKResult(q.reshape(lead + (self.n,)), ok.reshape(lead), pos_err.reshape(lead), rot_err.reshape(lead))

    def seeds(self, target: np.ndarray) -> np.ndarray:
        """A fixed set of configurations spread over the arm's solution branches (shoulder
        front/back, elbow up/down, wrist flip), the first joint aimed at the target."""
        p = np.linalg.solve(self.base, np.append(target[:3, 3], 1.0))[:3]
        a1 = np.arctan2(p[1], p[0])
        a1 = a1 * np.sign(self.robot.axes[0, 2]) if abs(self.robot.axes[0, 2]) > 0.5 else a1
        mid = (self.lower + self.upper) / 2
        span = self.upper - self.lower
        out = []
        for j1 in (a1, a1 + np.pi, a1 - np.pi):
            for f2 in (0.35, 0.7):
                for f3 in (0.3, 0.7):
                    for j4, j5 in ((0.0, 0.9), (0.0, -0.9), (np.pi / 2, 0.9), (-np.pi / 2, 0.9)):
                        q = mid.copy()
                        q[0] = j1
                        q[1] = self.lower[1] + f2 * span[1]
                        q[2] = self.lower[2] + f3 * span[2]
                        q[3], q[4], q[5] = j4, j5, 0.0
                        out.append(np.clip(q, self.lower, self.upper))
        return np.unique(np.round(np.array(out), 9), axis=0)

    def ik_all(self, target: np.ndarray, tol: float = 1e-6, iters: int = 100, dedupe: float = 1e-3) -> np.ndarray:
        """All distinct joint solutions (k, n) found from `seeds` for one target pose."""
        return self.ik_all_many(target[None], tol, iters, dedupe)[0]

    def ik_all_many(self, targets: np.ndarray, tol: float = 1e-6, iters: int = 100,
                    dedupe: float = 1e-3) -> list[np.ndarray]:
        """ik_all for many targets (K, 4, 4) in one batched solve."""
        S = [self.seeds(T) for T in targets]
        sizes = [len(x) for x in S]
        T_rep = np.repeat(targets, sizes, axis=0)
        res = self.ik(T_rep, np.vstack(S), iters=iters, tol_pos=tol, tol_rot=tol)
        out = []
        start = 0
        for k, size in enumerate(sizes):
            sl = slice(start, start + size)
            start += size
            sols = res.q[sl][res.ok[sl]]
            sols = sols[np.argsort(np.linalg.norm(sols - S[k][0], axis=-1))]
            keep: list[np.ndarray] = []
            for sol in sols:
                if all(np.max(np.abs(sol - o)) > dedupe for o in keep):
                    keep.append(sol)
            out.append(np.array(keep).reshape(-1, self.n))
        return out
