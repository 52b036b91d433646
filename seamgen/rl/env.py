"""The moving-target environment (Klarmann et al., TUM/AUDI sealing).

An imaginary target travels along the resampled seam at the process speed: one seam sample
per step, i.e. speed·dt per step with dt = sample spacing / speed (so the rollout's joints
land exactly on the samples the evaluation compares with); the agent moves the robot so that the nozzle tip chases it, the nozzle axis along the
reference axis (rotation about the axis is free within the cell's `axis_rotation_deg`),
while the arm and the gun keep away from the car body. One episode = one seam leg (a random
leg of the cell when it has several), starting at the leg's start configuration.

Kinematics are numpy (`Chain`), stepping is kinematic (q += q̇·dt); the clearance
features come from a small simulator object (`seamgen.collision.groups.SceneClearance` on
the FCL scene by default, `seamgen.sim.clearance.BulletClearance` on pybullet), so nothing here imports pybullet.

Start: `start_configs` picks per leg a joint configuration that reaches the first
reference pose (rotation about the nozzle axis x IK branch, nearest home among the clear
ones); training adds small joint noise.

Actions (Box [-1, 1]^k, scaled by `ActionScales`):
  residual (default, 6): a bounded correction twist in the TCP frame on top of a
      feed-forward + P tracker of the reference pose: (vx, vy, vz) is added to the tracker's
      TCP velocity; (ωx, ωy) drive a tilt offset of the tracked pose (bounded by
      tilt_max_deg), ωz drives the rotation about the nozzle axis (bounded by the cell's
      range). Action 0 is the plain tracker.
  cartesian (6): a TCP twist in the TCP frame, mapped to joint velocities by damped least
      squares. Action 0 stands still.
  joint (6): joint velocities. Action 0 stands still.

Size: the scalar reference MDP in one module (the batched twin, seamgen.rl.batch, mirrors it
block by block and is tested against it), with what both share: tracks, starts, clearance groups.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from seamgen.geometry.rotations import axis_angle_matrix, rotation_log
from seamgen.geometry.seam import SeamLeg
from seamgen.rl.config import EnvConfig
from seamgen.motion.timing import Limits
from seamgen.rl.rewards import accel_use, step_reward
from seamgen.units import DEG, MM

# part groups of the clearance features: (tool parts or chain link indices, penalised by the
# clearance margin). Link i is the child of joint i (RobotModel.link_names).
GROUPS: dict[str, tuple[tuple[str | int, ...], bool]] = {
    "nozzle": (("nozzle",), False),  # works 5 mm from the sheet: only contact counts
    "gun": (("gun",), True),
    "wrist": ((5, 6), True),
    "forearm": ((3, 4), True),
}
REST_LINKS = (1, 2)  # checked within the penalty margin only (cheap), no features
POS_OBS_SCALE = 1.0 * MM  # relative target position in mm
ROT_OBS_SCALE = DEG  # rotation-matrix differences in ~degrees
OBS_CLIP = 100.0
ALT_APART_RAD = 20.0 * DEG  # start_alternatives: this far apart in some joint, or it is the same start


# single 3-vector helpers: numpy's batched cross/norm/Rodrigues cost ~10 µs a call, several
# times the arithmetic; the env calls them a dozen times per step
def _norm(v) -> float:
    return float(np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))


def _unit(v):
    return v / max(_norm(v), 1e-12)


def _cross(a, b) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rotvec_matrix(v: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation matrix of the rotation vector v."""
    a = _norm(v)
    if a < 1e-15:
        return np.eye(3)
    x, y, z = v[0] / a, v[1] / a, v[2] / a
    c, s = np.cos(a), np.sin(a)
    C = 1.0 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _angle(a, b) -> float:
    return float(np.arctan2(_norm(_cross(a, b)), float(np.dot(a, b))))


def frame_twist(R: np.ndarray) -> np.ndarray:
    """Cumulative signed rotation (rad, unwrapped) of frames R (K, 3, 3) about their z axis
    from the first one: step i adds the angle from x_i to x_{i+1} about z_{i+1}."""
    x0, x1, z1 = R[:-1, :, 0], R[1:, :, 0], R[1:, :, 2]
    step = np.arctan2(np.einsum("ij,ij->i", np.cross(x0, x1), z1), np.einsum("ij,ij->i", x0, x1))
    return np.concatenate([[0.0], np.cumsum(step)])


def obs_size(cfg: EnvConfig, n_look: int, n_joints: int, n_groups: int) -> int:
    n = 9 + 3 + 3 * n_look + 4 + n_joints + 1 + 6 + 4 * n_groups
    return n + (3 * n_look + 1 + 2 * n_joints if cfg.observation == "v2" else 0)


class SeamTrack:
    """The reference of one leg as a function of arc length: linear position interpolation
    between the samples, re-orthonormalised frame interpolation, extrapolation along the end
    tangent past the seam end (a clamped look-ahead looks like a slowing target)."""

    def __init__(self, leg: SeamLeg):
        self.leg = leg
        self.s = leg.s
        self.length = leg.length
        self.P = leg.frames[:, :3, 3]
        self.R = leg.frames[:, :3, :3]
        self.t_end = _unit(leg.tangent[-1])
        self.t_start = _unit(leg.tangent[0])
        self.twist = frame_twist(self.R)

    def twist_left(self, s: float) -> float:
        """The frame's rotation about its z axis from arc length s to the leg's end (rad)."""
        return float(self.twist[-1] - np.interp(s, self.s, self.twist))

    def pose(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the reference at arc length s."""
        if s >= self.length:
            return self.P[-1] + (s - self.length) * self.t_end, self.R[-1]
        if s <= 0.0:
            return self.P[0] + s * self.t_start, self.R[0]
        i = min(int(np.searchsorted(self.s, s, side="right")) - 1, len(self.s) - 2)
        w = (s - self.s[i]) / (self.s[i + 1] - self.s[i])
        p = (1 - w) * self.P[i] + w * self.P[i + 1]
        Rl = (1 - w) * self.R[i] + w * self.R[i + 1]
        z = _unit(Rl[:, 2])
        x = _unit(Rl[:, 0] - np.dot(Rl[:, 0], z) * z)
        return p, np.column_stack([x, _cross(z, x), z])

    def speed(self, s: float) -> float:
        return float(np.interp(s, self.s, self.leg.speed))

    def tangent(self, s: float) -> np.ndarray:
        if s >= self.length:
            return self.t_end
        return _unit(np.array([np.interp(s, self.s, self.leg.tangent[:, k]) for k in range(3)]))


@dataclass(frozen=True)
class Start:
    """Where an episode on a leg starts: joints reaching the first reference pose rotated
    by `spin` about the nozzle axis."""

    q: np.ndarray
    spin: float


def default_dt(wc) -> float:
    """One seam sample per step at the (first leg's) process speed."""
    return float(wc.cell.process.spacing_mm * MM / wc.legs[0].speed[0])


def spin_range(wc) -> tuple[float, float]:
    lo, hi = wc.cell.planner.axis_rotation_deg
    return lo * DEG, hi * DEG


def is_full_turn(lo: float, hi: float) -> bool:
    """A rotation range of a whole turn or more has no ends: -180° and +180° are one pose."""
    return hi - lo >= 2 * np.pi - 1e-9


def limit_spin(spin, lo: float, hi: float):
    """Keep nozzle rotation(s) inside [lo, hi]: wrapped on a full turn (so a spin that
    starts at ±180° can turn either way), clipped otherwise. A float or an array."""
    if is_full_turn(lo, hi):
        return lo + np.mod(spin - lo, 2 * np.pi)
    return np.clip(spin, lo, hi)


def arm_clearance(d: np.ndarray, penalised: np.ndarray, n_groups: int, margin: float, cap: float):
    """Arm + gun clearance (m) over the last axis of the per-group distances d (feature
    groups, then the rest links), capped at the feature cap: the rest links are queried only
    within the margin, so their "nothing nearer" value is the cap too."""
    feat = np.where(penalised[:n_groups], d[..., :n_groups], np.inf)
    rest = d[..., n_groups:]
    rest = np.where(rest >= margin - 1e-12, np.inf, rest)
    return np.minimum(np.minimum(feat.min(axis=-1), rest.min(axis=-1, initial=np.inf)), cap)


def start_spins(lo: float, hi: float, step: float) -> np.ndarray:
    """The candidate start rotations, smallest first (ties go to the negative one); on a
    full turn the end that repeats the start of the range is dropped, so which of the
    two equal poses ±180° is taken cannot depend on round-off in IK."""
    spins = np.arange(lo, hi + 1e-9, step)
    if is_full_turn(lo, hi):
        spins = spins[spins < lo + 2 * np.pi - 1e-9]
    return spins[np.argsort(np.abs(spins), kind="stable")]


def start_configs(wc, scene, cfg: EnvConfig = EnvConfig()) -> list[Start]:
    """A start per leg: every rotation about the nozzle axis (the planner's step) x every
    IK branch at the first reference pose; keep those inside the joint-limit margin and away
    from the wrist singularity; among those at least `start_clearance_mm` clear (FCL
    clearance of the arm + gun) take the one nearest the home pose in joint time, else the
    clearest one. This is the first column of the `search` planner's graph without the
    search, a fraction of a second per leg."""
    chain = wc.chain
    out = []
    for leg in wc.legs:
        Q, spin = _leg_candidates(wc, cfg, leg)
        if len(Q) == 0:
            out.append(Start(chain.ik(leg.frames[0], wc.home, iters=500).q, 0.0))
            continue
        i = _nearest_clear(scene, Q, _home_cost(wc, Q), cfg.start_clearance_mm * MM)
        out.append(Start(Q[i].copy(), float(spin[i])))
    return out


def start_alternatives(wc, scene, cfg: EnvConfig, k: int, first: Start, n: int,
                       apart: float = ALT_APART_RAD) -> list[Start]:
    """Up to n other starts of leg k than `first` (its `start_configs` start): the next ones
    in its order of joint time from home, each at least `start_clearance_mm` clear and at
    least `apart` (rad, in some joint) from `first` and every start before it — another IK
    branch, another turn of A4 or A6, another nozzle rotation. What a zero-shot rollout tries
    when its start leads into a joint limit or the body (seamgen.rl.learn)."""
    Q, spin = _leg_candidates(wc, cfg, wc.legs[k])
    order = np.argsort(_home_cost(wc, Q), kind="stable")
    clear = np.asarray(scene.clearance_batch(Q[order])[0]) if len(Q) else np.zeros(0)
    kept = [first]
    for i, c in zip(order, clear):
        if len(kept) > n:
            break
        if c >= cfg.start_clearance_mm * MM and all(np.max(np.abs(Q[i] - s.q)) >= apart for s in kept):
            kept.append(Start(Q[i].copy(), float(spin[i])))
    return kept[1:]


def _home_cost(wc, Q: np.ndarray) -> np.ndarray:
    """Squared joint time (s²) from the home pose at the joints' velocity limits."""
    return np.sum(((Q - wc.home) / wc.chain.robot.velocity) ** 2, axis=1)


def _leg_candidates(wc, cfg: EnvConfig, leg) -> tuple[np.ndarray, np.ndarray]:
    """The start candidates of a leg: (Q (C, n), their nozzle rotations (C,)), every IK
    solution at the first reference pose rotated by each start spin, inside the joint-limit
    margin and away from the wrist singularity (inside the limits when none is); empty when
    no solution reaches it."""
    chain, pl = wc.chain, wc.cell.planner
    lo, hi = spin_range(wc)
    spins = start_spins(lo, hi, pl.axis_rotation_step_deg * DEG) if cfg.start_spin_deg is None \
        else np.array([cfg.start_spin_deg * DEG])
    Rz = np.broadcast_to(np.eye(4), (len(spins), 4, 4)).copy()
    Rz[:, :3, :3] = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), spins)
    sols = chain.ik_all_many(leg.frames[0][None] @ Rz)
    if not any(len(x) for x in sols):
        return np.zeros((0, chain.n)), np.zeros(0)
    Q = np.vstack([x for x in sols if len(x)])
    K = np.concatenate([np.full(len(x), k) for k, x in enumerate(sols)])
    margin = np.minimum(Q - chain.lower, chain.upper - Q).min(1)
    ok = (margin >= pl.limit_margin_deg * DEG) & (chain.wrist_angle(Q) >= pl.wrist_min_deg * DEG)
    if not ok.any():
        ok = margin >= 0
    return Q[ok], spins[K[ok]]


def _nearest_clear(scene, Q: np.ndarray, cost: np.ndarray, clearance: float, chunk: int = 8) -> int:
    """Index of the cheapest configuration of Q at least `clearance` clear (FCL, arm + gun),
    else of the clearest one. Clearances are computed in order of cost, `chunk` at a time,
    until one is clear: the answer of computing them all, at a fraction of the FCL calls."""
    order = np.argsort(cost, kind="stable")
    clear = np.full(len(Q), -np.inf)
    for a in range(0, len(order), chunk):
        idx = order[a:a + chunk]
        clear[idx] = np.asarray(scene.clearance_batch(Q[idx])[0])
        good = idx[clear[idx] >= clearance]
        if len(good):
            return int(good[0])
    return int(np.argmax(clear))


class SeamEnv(gym.Env):
    """wc: Workcell; starts: one Start per leg (from `start_configs`); sim: a clearance
    simulator with set_state(q, flange, link_poses) and query() -> GroupClearance over
    `GROUPS` then REST_LINKS (default: `make_clearance_sim` with the config's backend;
    `scene`: a CollisionScene to share between envs stepped in one thread).

    reset(options={"leg": k, "noise": False}) picks the leg and turns the start noise off
    (deterministic evaluation). info per step: the reward terms, distance, axis_error,
    clearance (arm + gun, capped), nozzle_clearance, s, leg, failure, is_success."""

    metadata = {"render_modes": []}

    def __init__(self, wc, starts: list[Start], config: EnvConfig = EnvConfig(), sim=None, scene=None):
        super().__init__()
        self.wc, self.cfg, self.starts = wc, config, starts
        self.chain = wc.chain
        self.tracks = [SeamTrack(leg) for leg in wc.legs]
        self.dt = default_dt(wc)  # nominal; each step takes (sample spacing / speed)
        self.spin_lo, self.spin_hi = spin_range(wc)
        p = wc.cell.process
        self.margin = (p.clearance_mm + config.weights.clearance_buffer_mm) * MM
        self.cap = config.query_cap_mm * MM
        self.sim = sim if sim is not None else make_clearance_sim(wc, self.cap, self.margin, config.clearance_backend, scene)
        self.penalised = np.array([GROUPS[g][1] for g in GROUPS] + [True] * len(REST_LINKS))
        self.n_groups = len(GROUPS)
        self.mid = (self.chain.lower + self.chain.upper) / 2
        self.half = (self.chain.upper - self.chain.lower) / 2
        self.ref_speed = float(np.mean([leg.speed.mean() for leg in wc.legs]))
        self.look = np.asarray(config.lookahead_mm, float) * MM
        self.look_scale = float(max(self.look.max(), 1e-3)) if len(self.look) else 1.0
        self.action_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
        n_obs = obs_size(config, len(self.look), self.chain.n, self.n_groups)
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (n_obs,), np.float32)
        self.accel = Limits.from_cell(wc.robot, wc.cell.motion).acceleration  # the limits check times with
        self.leg_index = 0
        self._reset_state(0, noise=False)

    # -- kinematics ---------------------------------------------------------------------
    def _set_q(self, q: np.ndarray) -> None:
        pre, frames, tcp, _ = self.chain._walk(q[None])
        self.q = q
        self.tcp = tcp[0]
        self.J = self.chain._jac(pre, tcp)[0]
        self.flange = frames[0, -1] @ self.chain.robot.tip
        P = np.concatenate([self.chain.base[None], frames[0]])
        self.sim.set_state(q, self.flange, link_poses=P)
        self.clear = self.sim.query()

    def _offset_rotation(self, spin: float, tilt: np.ndarray) -> np.ndarray:
        return _rotvec_matrix(np.array([tilt[0], tilt[1], 0.0])) @ _rot_z(spin)

    def _measured_spin(self, R_ref: np.ndarray) -> float:
        x = self.tcp[:3, 0]
        return float(np.arctan2(np.dot(x, R_ref[:, 1]), np.dot(x, R_ref[:, 0])))

    def _dls(self, twist: np.ndarray) -> np.ndarray:
        J = self.J
        lam2 = self.cfg.scales.damping ** 2
        return J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), twist)

    def _refine(self, dq: np.ndarray, twist: np.ndarray, iters: int, dt: float) -> np.ndarray:
        """Newton steps on the pose the twist reaches in one period (p + v·dt, exp(ω·dt)·R):
        the first-order map of the twist misses it by ~θ²·r/2 at fast frame rotations
        (0.35 mm at the door's 4°/step corner exit); one more step removes that."""
        p_goal = self.tcp[:3, 3] + twist[:3] * dt
        w = twist[3:] * dt
        R_goal = _rotvec_matrix(w) @ self.tcp[:3, :3]
        q = self.q + dq * dt
        lam2 = self.cfg.scales.damping ** 2
        for _ in range(iters):
            pre, _, tcp, _ = self.chain._walk(q[None])
            J = self.chain._jac(pre, tcp)[0]
            e = np.concatenate([p_goal - tcp[0, :3, 3], rotation_log(R_goal @ tcp[0, :3, :3].T)])
            q = q + J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
        return (q - self.q) / dt

    # -- gym API ------------------------------------------------------------------------
    def _reset_state(self, leg: int, noise: bool) -> None:
        self.leg_index = leg
        self.track = self.tracks[leg]
        st = self.starts[leg]
        q = st.q.copy()
        if noise and self.cfg.start_noise_rad > 0:
            q = q + self.np_random.normal(0.0, self.cfg.start_noise_rad, q.shape)
        q = np.clip(q, self.chain.lower, self.chain.upper)
        self.s = 0.0
        self.spin = float(limit_spin(st.spin, self.spin_lo, self.spin_hi))
        self.tilt = np.zeros(2)
        self.prev_action = np.zeros(6)
        self.prev_dqds, self.prev_ds = None, 0.0  # q'(s) and arc length of the last step
        self.steps = 0
        self._set_q(q)
        self.history_s = [0.0]
        self.history_q = [self.q.copy()]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        leg = options.get("leg")
        if leg is None:
            leg = int(self.np_random.integers(len(self.tracks))) if len(self.tracks) > 1 else 0
        self._reset_state(int(leg), noise=bool(options.get("noise", True)))
        return self._obs(), {"leg": self.track.leg.id}

    def step(self, action):
        a = np.clip(np.asarray(action, float).reshape(6), -1.0, 1.0)
        sc, tr = self.cfg.scales, self.track
        # the target moves one seam sample per step: dt = sample spacing / process speed
        s_next = float(tr.s[self.steps + 1])
        speed = tr.speed(self.s)
        dt = (s_next - self.s) / speed
        p0, R0 = tr.pose(self.s)
        p1, R1 = tr.pose(s_next)
        kind = self.cfg.action
        if kind == "joint":
            dq = a * sc.joint_rad_s
        else:
            Rt = self.tcp[:3, :3]
            if kind == "cartesian":
                twist = np.concatenate([Rt @ (a[:3] * sc.twist_lin_m_s), Rt @ (a[3:] * sc.twist_ang_rad_s)])
            else:  # residual: feed-forward + P tracker of the offset reference, plus the correction
                Ra = R0 @ self._offset_rotation(self.spin, self.tilt)
                self.spin = float(limit_spin(self.spin + a[5] * sc.residual_spin_rad_s * dt, self.spin_lo, self.spin_hi))
                tilt = self.tilt + a[3:5] * sc.residual_tilt_rad_s * dt
                tmax = sc.tilt_max_deg * DEG
                nt = float(np.linalg.norm(tilt))
                self.tilt = tilt * (tmax / nt) if nt > tmax else tilt
                Rb = R1 @ self._offset_rotation(self.spin, self.tilt)
                k = sc.tracker_gain / dt
                v_ff = np.concatenate([(p1 - p0) / dt, rotation_log(Rb @ Ra.T) / dt])
                err = np.concatenate([p0 - self.tcp[:3, 3], rotation_log(Ra @ Rt.T)])
                twist = v_ff + k * err
                twist[:3] += Rt @ (a[:3] * sc.residual_lin_m_s)
            dq = self._dls(twist)
            if kind == "residual" and sc.tracker_iters > 1:
                dq = self._refine(dq, twist, sc.tracker_iters - 1, dt)
        vel = self.chain.robot.velocity
        over = float(np.max(np.abs(dq) / vel))
        if over > 1.0:
            dq = dq / over
        q = self.q + dq * dt
        at_limit = bool(np.any(q < self.chain.lower) or np.any(q > self.chain.upper))
        q = np.clip(q, self.chain.lower, self.chain.upper)
        ds = s_next - self.s
        dqds = (q - self.q) / ds
        use = None if self.prev_dqds is None else accel_use(self.prev_dqds, dqds, 0.5 * (ds + self.prev_ds), speed,
                                                            self.accel)
        self.prev_dqds, self.prev_ds = dqds, ds
        self.s = s_next
        self._set_q(q)
        self.steps += 1
        self.history_s.append(self.s)
        self.history_q.append(self.q.copy())

        distance = float(np.linalg.norm(self.tcp[:3, 3] - p1))
        axis_err = _angle(self.tcp[:3, 2], R1[:, 2])
        d = self.clear.distance
        collision = bool(np.any(d <= 0.0))
        drift = distance > self.cfg.drift_mm * MM or axis_err > self.cfg.axis_drift_deg * DEG
        failed = collision or at_limit or drift
        pen = np.where(self.penalised, d, np.inf)
        reward, terms = step_reward(self.cfg.weights, distance, axis_err, pen[np.isfinite(pen)], self.margin,
                                    a, self.prev_action, failed, use)
        self.prev_action = a
        done = self.steps >= len(tr.s) - 1
        reason = "collision" if collision else "joint limit" if at_limit else "drift" if drift else ""
        info = {"terms": terms, "distance": distance, "axis_error": axis_err,
                "clearance": float(arm_clearance(d, self.penalised, self.n_groups, self.margin, self.cap)),
                "nozzle_clearance": float(d[0]), "s": self.s, "leg": tr.leg.id,
                "failure": reason, "is_success": bool(done and not failed)}
        return self._obs(), reward, bool(failed or done), False, info

    # -- observation --------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        tr = self.track
        Rt, pt = self.tcp[:3, :3], self.tcp[:3, 3]
        p, R = tr.pose(self.s)
        if self.cfg.action == "residual":
            spin, tilt = self.spin, self.tilt
        else:
            spin, tilt = self._measured_spin(R), np.zeros(2)
        Rd = R @ self._offset_rotation(spin, tilt)
        rel_p = Rt.T @ (p - pt) / POS_OBS_SCALE
        rel_R = (Rt.T @ Rd)[:, :2] - np.eye(3)[:, :2]
        vel = Rt.T @ (tr.speed(self.s) * tr.tangent(self.s)) / self.ref_speed
        look = [Rt.T @ (tr.pose(self.s + ds)[0] - pt) / self.look_scale for ds in self.look]
        tmax = max(self.cfg.scales.tilt_max_deg * DEG, 1e-9)
        offset = [np.sin(spin), np.cos(spin), tilt[0] / tmax, tilt[1] / tmax]
        joints = (self.q - self.mid) / self.half
        progress = [self.s / tr.length]
        G = self.n_groups
        c = self.clear
        dist = c.distance[:G]
        direction = np.nan_to_num(c.body_point[:G] - c.robot_point[:G])
        norm = np.linalg.norm(direction, axis=1, keepdims=True)
        direction = np.where(norm > 1e-12, direction / np.maximum(norm, 1e-12), 0.0) @ Rt
        blocks = [rel_p, rel_R.T.ravel() / ROT_OBS_SCALE, vel, np.ravel(look), offset, joints, progress,
                  self.prev_action, dist / self.cap, direction.ravel()]
        if self.cfg.observation == "v2":
            axes = [Rt.T @ tr.pose(self.s + ds)[1][:, 2] for ds in self.look]
            blocks += [np.ravel(axes), [tr.twist_left(self.s) / np.pi], (self.chain.upper - self.q) / np.pi,
                       (self.q - self.chain.lower) / np.pi]
        return np.clip(np.concatenate(blocks), -OBS_CLIP, OBS_CLIP).astype(np.float32)

    def observation_layout(self) -> list[list]:
        """[name, size] of the observation blocks, in order (for the policy bundle)."""
        G = self.n_groups
        return [["target_position_tcp_mm", 3], ["target_rotation_6d", 6], ["target_velocity_tcp", 3],
                ["lookahead_tcp", 3 * len(self.look)], ["spin_sin_cos_tilt", 4], ["joints_normalised", self.chain.n],
                ["progress", 1], ["previous_action", 6], ["clearance_distance_" + "_".join(GROUPS), G],
                ["clearance_direction_tcp", 3 * G]] + (
            [["lookahead_axis_tcp", 3 * len(self.look)], ["twist_left_pi", 1],
             ["joint_margin_upper_pi", self.chain.n], ["joint_margin_lower_pi", self.chain.n]]
            if self.cfg.observation == "v2" else [])

    def close(self):
        close = getattr(self.sim, "close", None)
        if close is not None:
            close()


def clearance_groups(wc, cap: float, margin: float) -> dict[str, tuple[tuple[str, ...], float]]:
    """{group: (part names, cap m)}: the feature groups of `GROUPS` capped at `cap`, then the
    remaining arm links (`REST_LINKS`) queried only within the penalty `margin` (cheap)."""
    from seamgen.collision.shapes import tool_meshes

    tm = tool_meshes(wc.cell.tool, wc.chain.tcp)
    names = wc.robot.link_names

    def resolve(parts):
        return tuple(p if isinstance(p, str) else names[p] for p in parts
                     if (p in tm if isinstance(p, str) else p < len(names)))

    groups = {name: (resolve(parts), cap) for name, (parts, _) in GROUPS.items()}
    for i in REST_LINKS:
        groups[f"rest{i}"] = (resolve((i,)), margin)
    return groups


def make_clearance_sim(wc, cap: float, margin: float, backend: str = "fcl", scene=None):
    """The clearance simulator of one SeamEnv (set_state, query) on `clearance_groups`.
    backend "fcl": exact FCL distances on the CollisionScene (`scene`, built when None; one
    scene may serve several envs stepped in one thread); "sdf": the body distance field
    with exact FCL near contact (`make_batch_clearance` for one configuration); "bullet":
    pybullet."""
    from seamgen.collision.groups import OneOfBatch, SceneClearance
    from seamgen.collision.shapes import tool_meshes

    groups = clearance_groups(wc, cap, margin)
    if backend == "bullet":
        from seamgen.sim.clearance import BulletClearance

        return BulletClearance(wc.robot, wc.chain.base, wc.body, tool_meshes(wc.cell.tool, wc.chain.tcp), groups)
    if backend == "sdf":
        return OneOfBatch(make_batch_clearance(wc, cap, margin, backend, scene), wc.chain)
    return SceneClearance(_scene(wc, scene), groups)


_SHARED: dict = {}  # the BatchClearance of the last scene (training, evaluation and rollout share it)


def make_batch_clearance(wc, cap: float, margin: float, backend: str = "fcl", scene=None):
    """The batched clearance of BatchSeamEnv: query(P (N, n+1, 4, 4)) -> GroupClearance of
    (N, G) arrays. "fcl": the exact SceneClearance, one configuration after the other;
    "sdf": `seamgen.collision.sdf.BatchClearance`."""
    from seamgen.collision.groups import ExactBatch, SceneClearance

    groups = clearance_groups(wc, cap, margin)
    if backend == "sdf":
        from seamgen.collision.sdf import BatchClearance

        scene = _scene(wc, scene)
        key = (scene, repr(groups))  # one per scene and groups: its set-up takes seconds
        if key not in _SHARED:
            _SHARED.clear()  # the last scene's only: a process trains one cell at a time
            _SHARED[key] = BatchClearance(scene, groups)
        return _SHARED[key]
    if backend != "fcl":
        raise ValueError(f"the batched environment has no {backend!r} clearance backend (fcl or sdf)")
    return ExactBatch(SceneClearance(_scene(wc, scene), groups))


def _scene(wc, scene):
    if scene is not None:
        return scene
    from seamgen.collision.scene import CollisionScene

    return CollisionScene(wc.chain, wc.body, wc.cell.tool)
