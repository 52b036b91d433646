"""Hypothesis strategies: random controller-neutral motion lists (seamgen.program.motionlist)
for the post-processors' round-trip tests. Poses are random rigid transforms, joint values
random within +-180 deg (A5 away from 0 so configuration labels are well defined), speeds,
blend distances and gun delays random, the dosing (seamgen.bead.Dosing: mode, factor, lead,
clamp, signal) random or absent; names are random seam ids (sanitised by the exporters).
assert_flows checks a ProgramImage's dosing switches against the motion list."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from seamgen.bead.model import Dosing
from seamgen.program.config import kuka_status_turn
from seamgen.program.motionlist import Frame, GunEvent, Lin, MotionList, Ptp, SeamProgram

finite = dict(allow_nan=False, allow_infinity=False)


class SyntheticConfigs:
    """Configuration labels for motion lists without a robot: the KUKA/ABB rules applied
    to a made-up wrist position x = cos(A2) + wx (the labels only need to be a function
    of q for the round trips)."""

    def __init__(self, phi_a3: float, wx: float):
        self.phi_a3, self.wx = phi_a3, wx

    def _wrist_x(self, q) -> float:
        return float(np.cos(q[1]) + self.wx)

    def kuka(self, q):
        return kuka_status_turn(q, self._wrist_x(q), self.phi_a3)

    def abb(self, q):
        d = np.degrees(np.asarray(q, float))
        cf1, cf4, cf6 = (int(np.floor(d[i] / 90.0)) for i in (0, 3, 5))
        return cf1, cf4, cf6, 4 * int(self._wrist_x(q) < 0) + 2 * int(q[2] < self.phi_a3) + int(q[4] < 0)


@st.composite
def poses(draw, reach_m: float = 2.0):
    """A random 4x4 pose within reach_m of the origin."""
    T = np.eye(4)
    T[:3, 3] = draw(st.lists(st.floats(-reach_m, reach_m, **finite), min_size=3, max_size=3))
    T[:3, :3] = Rotation.from_quat(draw(st.lists(st.floats(-1, 1, **finite), min_size=4, max_size=4))
                                   + np.array([0, 0, 0, 1e-3])).as_matrix()
    return T


@st.composite
def joints(draw, n: int = 6):
    q = np.radians(draw(st.lists(st.floats(-179.0, 179.0, **finite), min_size=n, max_size=n)))
    if abs(q[4]) < np.radians(0.5):  # keep A5 clear of 0, where the S bit 2 flips
        q[4] = np.radians(0.5)
    return q


seam_ids = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789_-. ", min_size=1, max_size=30)


@st.composite
def seam_programs(draw, index: int):
    seam = draw(seam_ids) + f"_{index}"
    n_vias = draw(st.integers(0, 2))
    t = 0.0
    moves = []
    for k in range(n_vias):
        t += draw(st.floats(0.1, 5.0))
        moves.append(Ptp(f"via {seam} {k + 1}", draw(joints()), None, False, draw(st.booleans()), t, "via point"))
    t += draw(st.floats(0.1, 5.0))
    moves.append(Ptp(f"pre {seam}", draw(joints()), draw(poses()), True, False, t, "pre-point"))
    first_lin = len(moves)
    n_lin = draw(st.integers(2, 12))
    speed = draw(st.floats(0.01, 1.0))
    for k in range(n_lin):
        t += draw(st.floats(0.01, 2.0))
        role = "approach" if k == 0 else ("retreat" if k == n_lin - 1 else "seal")
        if draw(st.booleans()):
            speed = draw(st.floats(0.01, 1.0))
        approx = 0.0 if k == n_lin - 1 else draw(st.sampled_from([0.0, draw(st.floats(1e-5, 0.01))]))
        moves.append(Lin(f"{seam} {k + 1}", draw(poses()), draw(joints()), round(speed, 4), approx, t, k, role))
    on = first_lin + draw(st.integers(0, n_lin - 2))
    off = draw(st.integers(on + 1, first_lin + n_lin - 1))
    guns = (GunEvent(True, on, round(draw(st.floats(-200.0, 200.0)), 1), t),
            GunEvent(False, off, round(draw(st.floats(-200.0, 200.0)), 1), t))
    L = draw(st.floats(0.01, 5.0))
    flow = (first_lin, len(moves) - 1) if draw(st.integers(0, 4)) else None  # mostly dosed
    return SeamProgram(seam, tuple(moves), guns, L, draw(st.integers(n_lin, 5000)), draw(st.floats(0, 3e-4)),
                       draw(st.floats(0, 0.008)), L * 0.9, draw(st.integers(1, 4000)), flow)


@st.composite
def dosings(draw):
    """A random Dosing as a cell gives it (offset 0; output 1 or 2, what every controller has)."""
    lo = draw(st.sampled_from([0.0, 0.05, 0.125]))
    return Dosing(mode=draw(st.sampled_from(["speed_proportional", "constant"])), factor=draw(st.floats(0.5, 20.0)),
                  minimum=lo, maximum=draw(st.floats(lo + 0.1, 1.0)), lag_s=0.03, lead_s=draw(st.floats(0.0, 0.2)),
                  nominal_speed_m_s=draw(st.floats(0.01, 0.3)),
                  signal=draw(st.sampled_from(["SEAL_FLOW", "FLOW2", "Bead_Q"])), output=draw(st.integers(1, 2)))


@st.composite
def motion_lists(draw, max_seams: int = 3):
    """A random MotionList of 1..max_seams seams for a 6-axis robot."""
    n = draw(st.integers(1, max_seams))
    seams = tuple(draw(seam_programs(i)) for i in range(n))
    final = tuple(Ptp(f"via home {k + 1}", draw(joints()), None, False, False, 100.0 + k, "via point")
                  for k in range(draw(st.integers(0, 2))))
    phi = np.radians(draw(st.floats(-10.0, 10.0)))
    wx = draw(st.floats(-0.5, 0.5))
    return MotionList(
        robot="kr16", joint_names=tuple(f"joint_a{i + 1}" for i in range(6)), home=draw(joints()),
        tool=Frame("tool", draw(poses(0.5)), "flange"), base=Frame("base", draw(poses()), "world"),
        robroot=Frame("robroot", draw(poses()), "world"), seams=seams, final=final,
        vel_ptp_pct=draw(st.sampled_from([10.0, 25.0, 50.0, 100.0])), tol_pos_m=0.0003,
        tol_ang_rad=np.radians(0.5), configs=SyntheticConfigs(phi, wx),
        dosing=draw(st.one_of(st.none(), dosings(), dosings())),
    )


def assert_flows(ml, im, lead: bool = True, factor_tol: float = 5e-5):
    """im.flows: per dosed seam pass one on switch before its first LIN and one off switch at
    the step after its last (steps: home, the seams' moves, the vias back, home), with the
    motion list's dosing (factor per m/s, lead_s unless lead=False (0 then), clamp; constant:
    offset = the clamped value at the nominal speed), in that order."""
    want, base = [], 1
    for sp in ml.seams:
        if ml.dosing is not None and sp.flow is not None:
            want += [(True, base + sp.flow[0]), (False, base + sp.flow[1] + 1)]
        base += len(sp.moves)
    assert [(f.on, f.step) for f in im.flows] == want
    d = ml.dosing
    for f in im.flows:
        assert f.signal == d.signal and f.output == d.output
        if not f.on:
            continue
        assert f.mode == d.mode
        if d.mode == "constant":
            value = float(d.command([d.nominal_speed_m_s])[0])
            assert f.factor == 0 and abs(f.offset - value) <= 0.5e-4 + 1e-12 and f.lead_s == 0
            continue
        assert abs(f.factor - d.factor) <= factor_tol and f.offset == 0
        assert abs(f.lead_s - (d.lead_s if lead else 0.0)) <= 0.5e-3 + 1e-12
        assert abs(f.minimum - d.minimum) <= 0.5e-3 + 1e-12 and abs(f.maximum - d.maximum) <= 0.5e-3 + 1e-12
