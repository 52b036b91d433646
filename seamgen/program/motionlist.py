"""The controller-neutral motion list of a checked run: PTP joint targets for the free
moves, LIN Cartesian poses (reduced, with speed and approximation) while sealing, gun
on/off events tied to path positions, the dosing signal (seamgen.bead.Dosing) and the moves of
each pass it is on over, and the tool and base frames the poses refer to.

Every post-processor (seamgen.program.krl, .rapid, .urscript, .csvout) formats this list;
nothing here is controller syntax; configuration labels (KUKA S/T, ABB confdata) live in
seamgen.program.config."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seamgen.bead.model import Dosing
from seamgen.errors import RunFolderError
from seamgen.geometry.rotations import invert
from seamgen.motion.timing import Limits
from seamgen.motion.trajectory import Trajectory
from seamgen.program.config import Configurations, kuka_status_turn  # noqa: F401 (kuka_status_turn re-exported)
from seamgen.program.reduce import blend_distance, reduce_poses
from seamgen.units import DEG, MM, to_ms

# the export tolerances' defaults, defined here only (the defaults of `seamgen export --tol-mm / --tol-deg`)
TOL_POS_MM = 0.3  # the controller's interpolation stays this close to the checked path
TOL_ANG_DEG = 0.5
REDUCTION_BUDGET = 0.8  # share of the tolerances the point reduction may use; the rest is for C_DIS
SLOW_RTOL = 0.005  # the checked speed is stated in the program where it is this far below the process speed
SPEED_STEP = 0.01  # a slowed stretch gets a LIN point wherever its speed moved by this share
REST_QD = 1e-4  # rad/s: a PTP sample this slow (inside the leg) is a via point the robot stops at


@dataclass(frozen=True, eq=False)
class Frame:
    """A frame (4x4, m) with what it is relative to."""

    name: str
    T: np.ndarray
    relative_to: str


@dataclass(frozen=True, eq=False)
class Ptp:
    """Joint-interpolated move to q (rad). `cartesian`: written as a Cartesian target (pose
    in the base frame + S/T) instead of an axis target; `approx`: blended (C_PTP)."""

    name: str
    q: np.ndarray
    pose: np.ndarray | None
    cartesian: bool
    approx: bool
    t: float
    comment: str = ""


@dataclass(frozen=True, eq=False)
class Lin:
    """Straight-line move to `pose` (base frame, m) at speed_m_s, blended by approx_m before
    its end point (0 = exact stop). q is the joint solution of the checked run there."""

    name: str
    pose: np.ndarray
    q: np.ndarray
    speed_m_s: float
    approx_m: float
    t: float
    sample: int  # index into the checked trajectory
    role: str  # approach | seal | retreat


@dataclass(frozen=True)
class GunEvent:
    """Switch the gun when the move `move` (index into the seam's moves) starts
    (distance 0), delay_ms after it (negative: earlier)."""

    on: bool
    move: int
    delay_ms: float
    t: float


@dataclass(frozen=True, eq=False)
class SeamProgram:
    seam: str
    moves: tuple  # Ptp..., then Lin...
    guns: tuple[GunEvent, ...]
    length_m: float  # path length of the LIN pass
    dense_points: int  # samples of the pass (a dense export writes one point per cycle)
    max_pos_m: float  # worst deviation of the interpolation between kept points
    max_ang_rad: float
    seal_length_m: float = 0.0  # the gun-on part of the pass
    seal_dense_points: int = 0
    # the dosing signal is on from the start of moves[a] to the end of moves[b] (the pass's
    # approach LIN .. its retreat LIN, as the check's flow_spans); None: not switched here
    flow: tuple[int, int] | None = None

    @property
    def lins(self) -> list[Lin]:
        return [m for m in self.moves if isinstance(m, Lin)]


@dataclass(frozen=True, eq=False)
class MotionList:
    robot: str
    joint_names: tuple[str, ...]
    home: np.ndarray  # rad
    tool: Frame  # TCP in the controller's flange frame
    base: Frame  # pose frame (the body) in the world
    robroot: Frame  # robot base in the world
    seams: tuple[SeamProgram, ...]
    final: tuple[Ptp, ...]  # back home after the last seam
    vel_ptp_pct: float
    tol_pos_m: float
    tol_ang_rad: float
    configs: object  # configuration labels of the robot's joint solutions (program.config.Configurations)
    joint_speed_max: float | None = None  # rad/s, the slowest axis' velocity limit (unscaled); None: unknown
    joint_acc_max: float | None = None  # rad/s^2, likewise
    dosing: Dosing | None = None  # the flow signal the program writes (seamgen.bead.Dosing); None: none

    def status_turn(self, q) -> tuple[int, int]:
        """KUKA S and T of the joint solution q (see program.config.kuka_status_turn)."""
        return self.configs.kuka(q)

    def confdata(self, q) -> tuple[int, int, int, int]:
        """ABB confdata (cf1, cf4, cf6, cfx) of the joint solution q."""
        return self.configs.abb(q)

    def stats(self) -> dict:
        kept = sum(len(s.lins) for s in self.seams)
        dense = sum(s.dense_points for s in self.seams)
        L = sum(s.length_m for s in self.seams)
        return {
            "lin_points": kept, "dense_points": dense, "lin_length_m": round(L, 4),
            "points_per_m": round(kept / L, 2) if L > 0 else 0.0,
            "dense_points_per_m": round(dense / L, 2) if L > 0 else 0.0,
            **self._seal_stats(),
            "max_deviation_mm": round(max((s.max_pos_m for s in self.seams), default=0.0) / MM, 4),
            "max_deviation_deg": round(max((s.max_ang_rad for s in self.seams), default=0.0) / DEG, 4),
            "tolerance_mm": round(self.tol_pos_m / MM, 4), "tolerance_deg": round(self.tol_ang_rad / DEG, 4),
            "approx_mm": round(float(max((m.approx_m for s in self.seams for m in s.lins), default=0.0)) / MM, 3),
        }

    def _seal_stats(self) -> dict:
        kept = sum(1 for s in self.seams for m in s.lins if m.role == "seal")
        dense = sum(s.seal_dense_points for s in self.seams)
        L = sum(s.seal_length_m for s in self.seams)
        return {"seal_lin_points": kept, "seal_length_m": round(L, 4),
                "seal_points_per_m": round(kept / L, 2) if L > 0 else 0.0,
                "seal_dense_points_per_m": round(dense / L, 2) if L > 0 else 0.0}


# -- building ------------------------------------------------------------------------------
def controller_tool(chain) -> np.ndarray:
    """The TCP in the controller's flange frame: the URDF's last link moved to the flange
    origin (for the ROS-Industrial KUKA models that is KUKA's $FLANGE; tool0 is rotated)."""
    tip = chain.robot.tip
    F = np.eye(4)
    F[:3, 3] = tip[:3, 3]
    return invert(F) @ tip @ chain.tcp


def _rest_points(traj: Trajectory, idx: np.ndarray) -> list[int]:
    """Inner samples of a PTP leg where the robot stands still (via points): the middle
    sample of each run of standing samples that does not touch the leg's ends."""
    if len(idx) < 3:
        return []
    still = np.all(np.abs(traj.qd[idx]) < REST_QD, axis=1)
    out, k = [], 1
    while k < len(idx) - 1:
        if still[k]:
            j = k
            while j + 1 < len(idx) - 1 and still[j + 1]:
                j += 1
            touches_start = k == 1 and still[0]
            touches_end = j + 1 == len(idx) - 1 and still[-1]
            if not (touches_start or touches_end):
                out.append(int(idx[(k + j) // 2]))
            k = j + 1
        else:
            k += 1
    return out


def checked_speeds(traj: Trajectory, idx: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """The LIN speed the pass's samples idx ask for, and where its LIN points must split it.

    While the gun is on the speed is the process speed (traj.v_ref), except where the checked
    timing runs slower because the axes cannot hold it (a step, a tight corner): there the
    program states the checked TCP speed itself, so the controller is commanded what `check`
    found feasible instead of being left to slow down by its own rules (which `verify` can
    only approximate), and the dosing, which follows the speed, sees the same profile. Within
    such a stretch a LIN point is kept (returned, indices into idx) wherever the speed has
    moved by SPEED_STEP since the last one, so that one constant speed per LIN stays within
    SPEED_STEP of the checked profile. Elsewhere NaN (the caller's default speed)."""
    v_ref = traj.v_ref[idx]
    p = traj.tcp[idx, :3, 3]
    v_act = np.r_[np.nan, np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(traj.t[idx])]
    with np.errstate(invalid="ignore"):
        slow = np.isfinite(v_ref) & (v_act < (1.0 - SLOW_RTOL) * v_ref)
    v = np.where(slow, v_act, v_ref)
    split, last = [], None
    for k in np.flatnonzero(slow | np.r_[False, slow[:-1]]):  # the slowed samples and the one after each stretch
        lvl = np.log(v[k] / v_ref[k]) / np.log1p(SPEED_STEP) if np.isfinite(v[k] / v_ref[k]) else 0.0
        if last is None or abs(lvl - last) >= 1.0 or not slow[k]:
            split.append(int(k) - 1)
            last = lvl
    return v, split


def build_motion_list(run: str | Path, tol_pos_mm: float = TOL_POS_MM, tol_ang_deg: float = TOL_ANG_DEG):
    """The motion list of a checked run folder (RUN/trajectory.npz from `seamgen check`).
    Returns (MotionList, Trajectory, Workcell)."""
    from seamgen import runfolder

    wc = runfolder.load_workcell(run)
    traj = runfolder.load_trajectory(run)
    if tol_pos_mm <= 0 or tol_ang_deg <= 0:
        raise RunFolderError("the export tolerances must be > 0", "--tol-mm/--tol-deg")
    chain = wc.chain
    tol_p, tol_a = tol_pos_mm * MM, tol_ang_deg * DEG
    world_T_body = wc.cell.body.matrix()
    body_T_world = invert(world_T_body)
    pose_b = body_T_world @ traj.tcp  # (K, 4, 4) in the base (body) frame
    vel_pct = round(100.0 * wc.cell.motion.limit_scale, 1)
    lim, scale = Limits.from_cell(wc.robot, wc.cell.motion), wc.cell.motion.limit_scale

    def ptp_moves(ptp_legs: list[int], target_next: int | None, label: str) -> list[Ptp]:
        """The PTP legs between two passes (or home): the check splits a move with via points
        into one leg per stretch; the robot passes a via point (C_PTP, a zone, a blend
        radius) where it does not stand still there; stops inside a leg are via points
        too. Then the target (the pre-point of the next pass), if any."""
        vias = []
        for n, lg in enumerate(ptp_legs):
            idx = np.flatnonzero(traj.leg == lg)
            vias += _rest_points(traj, idx)
            if n + 1 < len(ptp_legs):
                nxt = np.flatnonzero(traj.leg == ptp_legs[n + 1])
                if len(nxt):
                    vias.append(int(nxt[0]))
        moves = [Ptp(f"via {label} {n + 1}", traj.q[k].copy(), None, False, bool(np.any(np.abs(traj.qd[k]) >= REST_QD)),
                     float(traj.t[k]), "via point") for n, k in enumerate(vias)]
        if target_next is not None:
            k = target_next
            moves.append(Ptp(f"pre {label}", traj.q[k].copy(), pose_b[k].copy(), True, False, float(traj.t[k]), "pre-point"))
        return moves

    seams, L = [], len(traj.leg_names)
    leg = 0
    pending_ptp: list[int] = []
    while leg < L:
        if traj.leg_kinds[leg] == "ptp":
            pending_ptp.append(leg)
            leg += 1
            continue
        seam = traj.leg_seams[leg]
        legs = [leg]
        while leg + 1 < L and traj.leg_kinds[leg + 1] == "lin" and traj.leg_seams[leg + 1] == seam:
            leg += 1
            legs.append(leg)
        leg += 1
        idx = np.flatnonzero(np.isin(traj.leg, legs))
        if len(idx) < 2:
            continue
        t0, t1 = traj.t[idx[0]], traj.t[idx[-1]]
        ons = [t for t in traj.gun_on_t if t0 - 1e-9 <= t <= t1 + 1e-9]
        offs = [t for t in traj.gun_off_t if t0 - 1e-9 <= t <= t1 + 1e-9]

        def sample_before(t):
            return int(np.searchsorted(traj.t[idx], t + 1e-9, side="right") - 1)

        on_k = [max(sample_before(t), 0) for t in ons]
        off_k = [min(max(sample_before(t), 0), len(idx) - 2) for t in offs]
        v, split = checked_speeds(traj, idx)
        red = reduce_poses(pose_b[idx], tol_p, tol_a, REDUCTION_BUDGET, must_keep=on_k + off_k + split)
        keep = red.keep
        kept_pos = pose_b[idx[keep], :3, 3]
        approx = blend_distance(kept_pos, (1.0 - REDUCTION_BUDGET) * tol_p)
        v_ref = traj.v_ref[idx]
        v_default = float(np.nanmax(v_ref)) if np.any(np.isfinite(v_ref)) else wc.cell.process.speed_mm_s * MM
        moves: list = ptp_moves(pending_ptp, int(idx[0]), seam)
        pending_ptp = []
        first_lin = len(moves)
        for n, (a, b) in enumerate(zip(keep[:-1], keep[1:])):
            k = int(idx[b])
            seg_v = v[a + 1: b + 1]
            speed = float(np.nanmean(seg_v)) if np.any(np.isfinite(seg_v)) else v_default
            last = n == len(keep) - 2
            moves.append(Lin(f"{seam} {n + 1}", pose_b[k].copy(), traj.q[k].copy(), round(speed, 4),
                             0.0 if last else approx, float(traj.t[k]), k, traj.leg_roles[int(traj.leg[k])]))
        guns = []
        for on, ks, ts in ((True, on_k, ons), (False, off_k, offs)):
            for kk, tt in zip(ks, ts):
                j = int(np.flatnonzero(keep == kk)[0])  # the LIN that starts at kept point j
                guns.append(GunEvent(on, first_lin + j, round(to_ms(tt - traj.t[idx[kk]]), 1), float(tt)))
        p = pose_b[idx, :3, 3]
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        seal = np.asarray(traj.leg_roles, dtype=str)[traj.leg[idx]] == "seal"
        roles = {traj.leg_roles[lg] for lg in legs}
        flow = (first_lin, len(moves) - 1) if {"approach", "retreat"} <= roles and len(moves) > first_lin else None
        seams.append(SeamProgram(seam, tuple(moves), tuple(sorted(guns, key=lambda g: g.t)),
                                 float(step.sum()), len(idx), red.max_pos_m, red.max_ang_rad,
                                 float(step[seal[1:]].sum()), int(seal.sum()), flow))
    final = tuple(ptp_moves(pending_ptp, None, "home"))
    ml = MotionList(
        robot=str(wc.cell.robot) if not hasattr(wc.cell.robot, "name") else wc.cell.robot.name,
        joint_names=tuple(chain.robot.joint_names), home=np.asarray(wc.home, float).copy(),
        tool=Frame("tool", controller_tool(chain), "flange"), base=Frame("base", world_T_body.copy(), "world"),
        robroot=Frame("robroot", chain.base.copy(), "world"), seams=tuple(seams), final=final,
        vel_ptp_pct=vel_pct, tol_pos_m=tol_p, tol_ang_rad=tol_a, configs=Configurations(chain),
        joint_speed_max=float(lim.velocity.min()) / scale, joint_acc_max=float(lim.acceleration.min()) / scale,
        dosing=Dosing.from_process(wc.cell.process),
    )
    return ml, traj, wc
