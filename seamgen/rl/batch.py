"""The moving-target environment stepped for N envs at once: an SB3 `VecEnv` whose state is
arrays (N, …) and whose step is one batch of numpy operations, with no per-env Python
loop except the clearance query's exact fallbacks and the info dicts SB3 needs.

The MDP is the one of `seamgen.rl.env.SeamEnv` (the reference: same tracks, starts,
actions, tracker, rewards, termination and observation; tests/test_rl_batch.py steps both
with the same actions and gets the same observations and rewards to 1e-9). What is batched:
the track lookups, FK and the Jacobian (`Chain._walk`/`_jac` are batched already), the
damped-least-squares tracker and its Newton refinement, the reward terms, the per-env
auto-reset (with `terminal_observation` in the info, as SB3's DummyVecEnv does) and the
clearance features (`query(P (N, n+1, 4, 4))` of a batch clearance object:
`seamgen.collision.sdf.BatchClearance` for "sdf", a loop over the exact FCL groups for
"fcl").

Per-env random streams are seeded like a gymnasium env's `reset(seed=...)`, so env i of
`BatchSeamEnv` with seed k draws the same legs and start noise as `SeamEnv.reset(seed=k)`.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from seamgen.geometry.rotations import axis_angle_matrix, rotation_log
from seamgen.rl.config import EnvConfig
from seamgen.rl.env import GROUPS, OBS_CLIP, POS_OBS_SCALE, REST_LINKS, ROT_OBS_SCALE, arm_clearance, limit_spin, \
    SeamEnv, frame_twist, make_batch_clearance, obs_size, spin_range
from seamgen.motion.timing import Limits
from seamgen.rl.rewards import accel_use, clearance_penalty, joint_accel_term, saturating
from seamgen.units import DEG, MM

TERMS = ("alive", "distance", "axis", "clearance", "action_rate", "joint_accel", "terminal")


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(v * v, axis=-1))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(_norm(v), 1e-12)[..., None]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (..., 3) arrays (np.cross's axis handling costs more than the arithmetic)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _mv(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R (N, a, b) @ v (N, b) -> (N, a)."""
    return np.einsum("nij,nj->ni", R, v)


def _mtv(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R^T (N, b, a) @ v (N, b) -> (N, a)."""
    return np.einsum("nji,nj->ni", R, v)


def rotvec_matrices(v: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of rotation vectors (N, 3) (identity below 1e-15 rad)."""
    a = _norm(v)
    axis = np.where(a[:, None] < 1e-15, np.array([0.0, 0.0, 1.0]), v / np.where(a < 1e-15, 1.0, a)[:, None])
    return axis_angle_matrix(axis, np.where(a < 1e-15, 0.0, a))


def offset_rotations(spin: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """R(tilt about x, y) @ Rz(spin): the residual action's offset of the tracked frame."""
    tv = np.zeros((len(spin), 3))
    tv[:, :2] = tilt
    return rotvec_matrices(tv) @ axis_angle_matrix(np.array([0.0, 0.0, 1.0]), spin)


class Tracks:
    """The references of all legs, padded into arrays (L, K, …): pose, speed and tangent of
    env n at arc length s[n] on leg leg[n], with the rules of `SeamTrack` (linear
    interpolation, re-orthonormalised frames, extrapolation along the end tangents)."""

    def __init__(self, legs):
        self.n_legs = len(legs)
        self.K = np.array([len(leg.s) for leg in legs])
        K = int(self.K.max())
        self.length = np.array([leg.length for leg in legs])
        self.S = np.full((len(legs), K), np.inf)
        self.P = np.zeros((len(legs), K, 3))
        self.R = np.tile(np.eye(3), (len(legs), K, 1, 1))
        self.V = np.zeros((len(legs), K))
        self.T = np.zeros((len(legs), K, 3))
        self.W = np.zeros((len(legs), K))  # the frames' cumulative twist (env.frame_twist)
        for k, leg in enumerate(legs):
            n = len(leg.s)
            self.S[k, :n], self.P[k, :n], self.R[k, :n] = leg.s, leg.frames[:, :3, 3], leg.frames[:, :3, :3]
            self.V[k, :n], self.T[k, :n] = leg.speed, leg.tangent
            self.V[k, n:], self.T[k, n:] = leg.speed[-1], leg.tangent[-1]
            self.W[k, :n] = frame_twist(leg.frames[:, :3, :3])
            self.W[k, n:] = self.W[k, n - 1]
        self.W_end = self.W[np.arange(len(legs)), self.K - 1]
        self.t_start = _unit(self.T[:, 0])
        self.t_end = _unit(np.array([leg.tangent[-1] for leg in legs]))

    def _segment(self, leg: np.ndarray, s: np.ndarray):
        """Interval index i (of samples i, i+1) and weight w of s on each env's leg."""
        if self.n_legs == 1:
            n = int(self.K[0])
            i = np.minimum(np.searchsorted(self.S[0, :n], s, side="right") - 1, n - 2)
        else:
            i = np.zeros(len(s), int)
            for k in np.unique(leg):
                m = leg == k
                n = int(self.K[k])
                i[m] = np.minimum(np.searchsorted(self.S[k, :n], s[m], side="right") - 1, n - 2)
        i = np.maximum(i, 0)
        s0, s1 = self.S[leg, i], self.S[leg, i + 1]
        return i, (s - s0) / (s1 - s0)

    def pose(self, leg: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, 3) and rotations (N, 3, 3) of the references at arc lengths s."""
        i, w = self._segment(leg, s)
        p = (1 - w)[:, None] * self.P[leg, i] + w[:, None] * self.P[leg, i + 1]
        Rl = (1 - w)[:, None, None] * self.R[leg, i] + w[:, None, None] * self.R[leg, i + 1]
        z = _unit(Rl[:, :, 2])
        x0 = Rl[:, :, 0]
        x = _unit(x0 - np.sum(x0 * z, axis=1, keepdims=True) * z)
        R = np.stack([x, _cross(z, x), z], axis=2)
        K = self.K[leg]
        end, start = s >= self.length[leg], s <= 0.0
        if end.any():
            le = leg[end]
            p[end] = self.P[le, K[end] - 1] + (s[end] - self.length[le])[:, None] * self.t_end[le]
            R[end] = self.R[le, K[end] - 1]
        if start.any():
            ls = leg[start]
            p[start] = self.P[ls, 0] + s[start, None] * self.t_start[ls]
            R[start] = self.R[ls, 0]
        return p, R

    def twist_left(self, leg: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The frames' rotation about their z axis from s to each leg's end (N,), rad
        (np.interp of the cumulative twist: clamped at the ends)."""
        i, w = self._segment(leg, s)
        w = np.clip(w, 0.0, 1.0)
        return self.W_end[leg] - (self.W[leg, i] + w * (self.W[leg, i + 1] - self.W[leg, i]))

    def speed_tangent(self, leg: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Process speed (N,) and unit tangent (N, 3): np.interp of the samples (clamped at
        the ends), the end tangent past the end."""
        i, w = self._segment(leg, s)
        w = np.clip(w, 0.0, 1.0)
        v = self.V[leg, i] + w * (self.V[leg, i + 1] - self.V[leg, i])
        a = self.T[leg, i]
        t = _unit(a + w[:, None] * (self.T[leg, i + 1] - a))
        end = s >= self.length[leg]
        t[end] = self.t_end[leg[end]]
        return v, t


class BatchSeamEnv(VecEnv):
    """N moving-target envs on one workcell (see module docstring). wc, starts, config as for
    SeamEnv; clearance: a batch clearance object (default `make_batch_clearance` with the
    config's backend on `scene`). Infos carry what SeamEnv's do, plus "terminal_observation"
    and "TimeLimit.truncated" (always False: episodes end at the seam end) on episode ends."""

    def __init__(self, wc, starts, n_envs: int, config: EnvConfig = EnvConfig(), scene=None, clearance=None):
        import gymnasium as gym

        self.wc, self.cfg, self.starts = wc, config, starts
        self.chain = chain = wc.chain
        self.tracks = Tracks(wc.legs)
        self.leg_ids = [leg.id for leg in wc.legs]
        self.spin_lo, self.spin_hi = spin_range(wc)
        p = wc.cell.process
        self.margin = (p.clearance_mm + config.weights.clearance_buffer_mm) * MM
        self.cap = config.query_cap_mm * MM
        self.clearance = clearance if clearance is not None else make_batch_clearance(
            wc, self.cap, self.margin, config.clearance_backend, scene)
        self.n_groups = len(GROUPS)
        self.penalised = np.array([GROUPS[g][1] for g in GROUPS] + [True] * len(REST_LINKS))
        self.mid, self.half = (chain.lower + chain.upper) / 2, (chain.upper - chain.lower) / 2
        self.ref_speed = float(np.mean([leg.speed.mean() for leg in wc.legs]))
        self.look = np.asarray(config.lookahead_mm, float) * MM
        self.look_scale = float(max(self.look.max(), 1e-3)) if len(self.look) else 1.0
        self.accel = Limits.from_cell(wc.robot, wc.cell.motion).acceleration
        self.start_q = np.array([st.q for st in starts])
        self.start_spin = np.array([st.spin for st in starts])
        n_obs = obs_size(config, len(self.look), chain.n, self.n_groups)
        self.render_mode = None
        super().__init__(n_envs, gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (n_obs,), np.float32),
                         gym.spaces.Box(-1.0, 1.0, (6,), np.float32))
        N, n = n_envs, chain.n
        self.rngs = [seeding.np_random(None)[0] for _ in range(N)]
        self.q = np.zeros((N, n))
        self.s = np.zeros(N)
        self.leg = np.zeros(N, int)
        self.steps = np.zeros(N, int)
        self.spin = np.zeros(N)
        self.tilt = np.zeros((N, 2))
        self.prev_action = np.zeros((N, 6))
        self.prev_dqds = np.zeros((N, n))  # q'(s) of the last step
        self.prev_ds = np.full(N, np.nan)  # its arc length; NaN before an episode's first step
        self.actions = np.zeros((N, 6))
        self._Rd = np.tile(np.eye(3), (N, 1, 1))
        self._set_q(np.arange(N), np.repeat(self.start_q[:1], N, axis=0))
        self._reference(np.arange(N), self.s)

    # -- state ----------------------------------------------------------------------------
    def _set_q(self, idx: np.ndarray, q: np.ndarray) -> None:
        """Joints of envs idx, their TCP, Jacobian and clearance features."""
        ch = self.chain
        pre, frames, tcp, _ = ch._walk(q)
        if len(idx) == self.num_envs:
            self.tcp, self.J = tcp, ch._jac(pre, tcp)
        else:
            self.tcp[idx], self.J[idx] = tcp, ch._jac(pre, tcp)
        self.q[idx] = q
        P = np.concatenate([np.broadcast_to(ch.base, (len(idx), 1, 4, 4)), frames], axis=1)
        c = self.clearance.query(P)
        if len(idx) == self.num_envs:
            self.dist, self.rpt, self.bpt = c.distance, c.robot_point, c.body_point
        else:
            self.dist[idx], self.rpt[idx], self.bpt[idx] = c.distance, c.robot_point, c.body_point

    def _reference(self, idx: np.ndarray, s: np.ndarray) -> None:
        """The reference of envs idx at arc lengths s: pose, look-ahead points, speed and
        tangent, from one batched track lookup (the next step's start pose, too)."""
        tr, n, L = self.tracks, len(idx), len(self.look)
        leg = self.leg[idx]
        p, R = tr.pose(np.tile(leg, 1 + L), np.concatenate([s] + [s + ds for ds in self.look]))
        look = p[n:].reshape(L, n, 3).swapaxes(0, 1)
        look_z = R[n:, :, 2].reshape(L, n, 3).swapaxes(0, 1)
        v, t = tr.speed_tangent(leg, s)
        if n == self.num_envs:
            self._p, self._R, self._look, self._look_z, self._v, self._t = p[:n], R[:n], look, look_z, v, t
        else:
            self._p[idx], self._R[idx], self._look[idx], self._v[idx], self._t[idx] = p[:n], R[:n], look, v, t
            self._look_z[idx] = look_z

    def _reset_envs(self, idx: np.ndarray, options: list[dict] | None = None) -> None:
        """Start envs idx on a leg drawn from their own stream (or options' "leg"), with the
        start noise (off with options' "noise": False), as SeamEnv.reset does."""
        q = np.empty((len(idx), self.chain.n))
        for j, e in enumerate(idx):
            rng, opt = self.rngs[e], (options[e] if options else {}) or {}
            leg = opt.get("leg")
            if leg is None:
                leg = int(rng.integers(self.tracks.n_legs)) if self.tracks.n_legs > 1 else 0
            leg = int(leg)
            qe = self.start_q[leg].copy()
            if opt.get("noise", True) and self.cfg.start_noise_rad > 0:
                qe = qe + rng.normal(0.0, self.cfg.start_noise_rad, qe.shape)
            q[j] = qe
            self.leg[e] = leg
        q = np.clip(q, self.chain.lower, self.chain.upper)
        self.s[idx] = 0.0
        self.spin[idx] = self._limit_spin(self.start_spin[self.leg[idx]])
        self.tilt[idx] = 0.0
        self.prev_action[idx] = 0.0
        self.prev_ds[idx] = np.nan
        self.steps[idx] = 0
        self._set_q(idx, q)
        self._reference(idx, self.s[idx])
        self._Rd[idx] = self._R[idx] @ offset_rotations(self.spin[idx], self.tilt[idx])

    def _limit_spin(self, spin: np.ndarray) -> np.ndarray:
        return limit_spin(spin, self.spin_lo, self.spin_hi)

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self):
        for e, seed in enumerate(self._seeds):
            if seed is not None:
                self.rngs[e] = seeding.np_random(seed)[0]
        options = self._options
        self._reset_seeds()
        self._reset_options()
        self._reset_envs(np.arange(self.num_envs), options)
        return self._observe()

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, float).reshape(self.num_envs, 6)

    def step_wait(self):
        a = np.clip(self.actions, -1.0, 1.0)
        sc, tr, ch = self.cfg.scales, self.tracks, self.chain
        N = self.num_envs
        everyone = np.arange(N)
        s_next = tr.S[self.leg, self.steps + 1]
        speed = self._v.copy()
        dt = (s_next - self.s) / speed  # the target moves one seam sample per step
        p0, Ra = self._p, self._Rd
        self._reference(everyone, s_next)
        p1, R1 = self._p, self._R
        kind = self.cfg.action
        if kind == "joint":
            dq = a * sc.joint_rad_s
        else:
            Rt = self.tcp[:, :3, :3]
            if kind == "cartesian":
                twist = np.concatenate([_mv(Rt, a[:, :3] * sc.twist_lin_m_s), _mv(Rt, a[:, 3:] * sc.twist_ang_rad_s)], 1)
            else:  # residual: feed-forward + P tracker of the offset reference, plus the correction
                self.spin = self._limit_spin(self.spin + a[:, 5] * sc.residual_spin_rad_s * dt)
                tilt = self.tilt + a[:, 3:5] * sc.residual_tilt_rad_s * dt[:, None]
                tmax = sc.tilt_max_deg * DEG
                nt = _norm(tilt)
                self.tilt = np.where((nt > tmax)[:, None], tilt * (tmax / np.where(nt > 0, nt, 1.0))[:, None], tilt)
                Rb = R1 @ offset_rotations(self.spin, self.tilt)
                k = sc.tracker_gain / dt
                v_ff = np.concatenate([(p1 - p0) / dt[:, None], rotation_log(Rb @ np.swapaxes(Ra, 1, 2)) / dt[:, None]], 1)
                err = np.concatenate([p0 - self.tcp[:, :3, 3], rotation_log(Ra @ np.swapaxes(Rt, 1, 2))], 1)
                twist = v_ff + k[:, None] * err
                twist[:, :3] += _mv(Rt, a[:, :3] * sc.residual_lin_m_s)
                self._Rd = Rb  # the offset reference at the new state: the next observation's
            dq = self._dls(self.J, twist)
            if kind == "residual" and sc.tracker_iters > 1:
                dq = self._refine(dq, twist, sc.tracker_iters - 1, dt)
        over = np.max(np.abs(dq) / ch.robot.velocity, axis=1)
        dq = np.where((over > 1.0)[:, None], dq / np.where(over > 1.0, over, 1.0)[:, None], dq)
        q = self.q + dq * dt[:, None]
        at_limit = np.any(q < ch.lower, axis=1) | np.any(q > ch.upper, axis=1)
        q = np.clip(q, ch.lower, ch.upper)
        ds = s_next - self.s
        dqds = (q - self.q) / ds[:, None]
        first = np.isnan(self.prev_ds)
        use = accel_use(self.prev_dqds, dqds, 0.5 * (ds + np.where(first, ds, self.prev_ds)), speed, self.accel)
        accel_term = np.where(first, 0.0, joint_accel_term(use, self.cfg.weights.joint_accel))
        self.prev_dqds, self.prev_ds = dqds, ds
        self.s = s_next
        self._set_q(everyone, q)
        self.steps = self.steps + 1

        distance = _norm(self.tcp[:, :3, 3] - p1)
        z, zr = self.tcp[:, :3, 2], R1[:, :, 2]
        axis_err = np.arctan2(_norm(_cross(z, zr)), np.sum(z * zr, axis=1))
        d = self.dist
        collision = np.any(d <= 0.0, axis=1)
        drift = (distance > self.cfg.drift_mm * MM) | (axis_err > self.cfg.axis_drift_deg * DEG)
        failed = collision | at_limit | drift
        terms = self._terms(distance, axis_err, d, a, failed, accel_term)
        reward = np.zeros(N)
        for t in TERMS:
            reward = reward + terms[t]
        self.prev_action = a
        done = self.steps >= tr.K[self.leg] - 1
        ended = failed | done
        clear = arm_clearance(d, self.penalised, self.n_groups, self.margin, self.cap)
        infos = []
        for e in range(N):
            reason = "collision" if collision[e] else "joint limit" if at_limit[e] else "drift" if drift[e] else ""
            infos.append({"terms": {t: float(terms[t][e]) for t in TERMS}, "distance": float(distance[e]),
                          "axis_error": float(axis_err[e]), "clearance": float(clear[e]),
                          "nozzle_clearance": float(d[e, 0]), "s": float(self.s[e]), "leg": self.leg_ids[self.leg[e]],
                          "failure": reason, "is_success": bool(done[e] and not failed[e])})
        obs = self._observe()
        idx = np.nonzero(ended)[0]
        if len(idx):
            for e in idx:
                infos[e]["terminal_observation"] = obs[e].copy()
                infos[e]["TimeLimit.truncated"] = False
            self._reset_envs(idx)
            obs[idx] = self._observe(idx)
        return obs, reward.astype(np.float32), ended, infos

    def _terms(self, distance, axis_err, d, a, failed, joint_accel) -> dict[str, np.ndarray]:
        """The reward terms of every env (joint_accel: the term, computed in step_wait from
        the state before the step)."""
        w = self.cfg.weights
        pen = np.where(self.penalised, d, np.inf)
        return {
            "alive": np.where(failed, 0.0, float(w.alive)),
            "distance": -w.distance * saturating(distance / MM, w.distance_knee_mm),
            "axis": -w.axis * saturating(axis_err / DEG, w.axis_knee_deg),
            "clearance": -w.clearance * np.sum(clearance_penalty(pen, self.margin), axis=1),
            "action_rate": -w.action_rate * np.sum(np.square(a - self.prev_action), axis=1),
            "joint_accel": joint_accel,
            "terminal": np.where(failed, float(w.terminal), 0.0),
        }

    # -- tracker ----------------------------------------------------------------------------
    def _dls(self, J: np.ndarray, twist: np.ndarray) -> np.ndarray:
        lam2 = self.cfg.scales.damping ** 2
        A = J @ np.swapaxes(J, 1, 2) + lam2 * np.eye(6)
        return _mtv(J, np.linalg.solve(A, twist[:, :, None])[:, :, 0])

    def _refine(self, dq, twist, iters: int, dt) -> np.ndarray:
        """SeamEnv._refine for every env: Newton steps on the pose the twist reaches in dt."""
        p_goal = self.tcp[:, :3, 3] + twist[:, :3] * dt[:, None]
        R_goal = rotvec_matrices(twist[:, 3:] * dt[:, None]) @ self.tcp[:, :3, :3]
        q = self.q + dq * dt[:, None]
        for _ in range(iters):
            pre, _, tcp, _ = self.chain._walk(q)
            J = self.chain._jac(pre, tcp)
            e = np.concatenate([p_goal - tcp[:, :3, 3], rotation_log(R_goal @ np.swapaxes(tcp[:, :3, :3], 1, 2))], 1)
            q = q + self._dls(J, e)
        return (q - self.q) / dt[:, None]

    # -- observation --------------------------------------------------------------------------
    def _observe(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Observations (n, D) of envs idx (all when None), the blocks of SeamEnv._obs."""
        I = slice(None) if idx is None else idx
        Rt, pt = self.tcp[I, :3, :3], self.tcp[I, :3, 3]
        n = len(pt)
        if self.cfg.action == "residual":
            spin, tilt, Rd = self.spin[I], self.tilt[I], self._Rd[I]
        else:
            R, x = self._R[I], Rt[:, :, 0]
            spin = np.arctan2(np.sum(x * R[:, :, 1], 1), np.sum(x * R[:, :, 0], 1))
            tilt = np.zeros((n, 2))
            Rd = R @ offset_rotations(spin, tilt)
        RtT = np.swapaxes(Rt, 1, 2)
        rel_p = _mv(RtT, self._p[I] - pt) / POS_OBS_SCALE
        rel_R = (RtT @ Rd)[:, :, :2] - np.eye(3)[:, :2]
        vel = _mv(RtT, self._v[I][:, None] * self._t[I]) / self.ref_speed
        look = ((self._look[I] - pt[:, None, :]) @ Rt) / self.look_scale
        tmax = max(self.cfg.scales.tilt_max_deg * DEG, 1e-9)
        offset = np.stack([np.sin(spin), np.cos(spin), tilt[:, 0] / tmax, tilt[:, 1] / tmax], 1)
        joints = (self.q[I] - self.mid) / self.half
        progress = (self.s[I] / self.tracks.length[self.leg[I]])[:, None]
        G = self.n_groups
        direction = np.nan_to_num(self.bpt[I, :G] - self.rpt[I, :G])
        norm = _norm(direction)[..., None]
        direction = np.where(norm > 1e-12, direction / np.maximum(norm, 1e-12), 0.0) @ Rt
        blocks = [rel_p, np.swapaxes(rel_R, 1, 2).reshape(n, 6) / ROT_OBS_SCALE, vel, look.reshape(n, -1), offset,
                  joints, progress, self.prev_action[I], self.dist[I, :G] / self.cap, direction.reshape(n, 3 * G)]
        if self.cfg.observation == "v2":
            q = self.q[I]
            blocks += [(self._look_z[I] @ Rt).reshape(n, -1),
                       (self.tracks.twist_left(self.leg[I], self.s[I]) / np.pi)[:, None],
                       (self.chain.upper - q) / np.pi, (q - self.chain.lower) / np.pi]
        return np.clip(np.concatenate(blocks, axis=1), -OBS_CLIP, OBS_CLIP).astype(np.float32)

    observation_layout = SeamEnv.observation_layout  # the same blocks (self.look, chain, n_groups)

    # -- the rest of the VecEnv interface -----------------------------------------------------
    def close(self) -> None:
        close = getattr(self.clearance, "close", None)
        if close is not None:
            close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        raise NotImplementedError("BatchSeamEnv has no sub-env objects")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]
