"""Configuration labels of joint solutions: which of a robot's inverse-kinematics solutions
a Cartesian target means. KUKA Status/Turn (E6POS S, T) and ABB confdata (cf1, cf4, cf6,
cfx). Exporters write them from the checked joint solution; `seamgen verify` picks the IK
solution whose label matches. This module is the one place to correct a convention.
The conventions as written: docs/formats/krl.md (Status and Turn) and docs/formats/rapid.md
(confdata)."""

from __future__ import annotations

import numpy as np

from seamgen.geometry.rotations import invert
from seamgen.units import to_deg


ZERO_RAD = 1e-6  # an angle this close to a label boundary counts as on it: below the 1e-4 deg a program writes
ZERO_M = 1e-9  # likewise for the wrist centre's distance from the A1 plane


def _snap(x, eps: float):
    """x with values within eps of 0 set to 0: a joint at 0 computed as -1e-13 (IK, FK round
    off) must get the label of 0, or the written label picks no solution when read back."""
    x = np.asarray(x, float)
    return np.where(np.abs(x) < eps, 0.0, x)


def kuka_status_turn(q, wrist_x_a1: float, phi_a3: float) -> tuple[int, int]:
    """KUKA E6POS Status S and Turn T of a joint solution q (rad, KUKA axis convention:
    the ROS-Industrial KUKA URDFs use the controller's signs and zeros).

    S bit 0: 1 when the wrist centre lies behind A1 (x < 0 in the A1-rotated frame,
    "overhead area"); bit 1: 1 when A3 >= phi (phi: A3 angle of the stretched arm);
    bit 2: 1 when A5 is in [-180 deg, 0) or >= 180 deg.
    T bit i: 1 when joint i+1 < 0 (A1 -> bit 0 ... A6 -> bit 5).
    Values within ZERO_RAD / ZERO_M of a boundary count as on it.
    See docs/formats/krl.md (Status and Turn); this is the one place to correct the convention."""
    q = _snap(q, ZERO_RAD)
    a5 = float(to_deg(q[4]))
    above = float(_snap(q[2] - phi_a3, ZERO_RAD)) >= 0
    s = (1 if float(_snap(wrist_x_a1, ZERO_M)) < 0 else 0) | (2 if above else 0) | (4 if (-180.0 <= a5 < 0.0 or a5 >= 180.0) else 0)
    t = 0
    for i, qi in enumerate(q[:6]):
        if qi < 0:
            t |= 1 << i
    return s, t


def wrist_x_in_a1(chain, q) -> float:
    """x of the wrist centre (origin of A5) in the frame of link 1 (after the A1 rotation)."""
    _, origins = chain.joint_axes(np.asarray(q, float))
    L1 = chain.link_poses(np.asarray(q, float))[1]
    return float((invert(L1) @ np.append(origins[4], 1.0))[0])


def stretched_a3(chain) -> float:
    """phi: the A3 angle at which upper arm and forearm are stretched (wrist centre
    farthest from the A2 axis), other joints at 0 (clipped to the limits)."""
    def dist(q3):
        q = np.zeros((len(q3), chain.n))
        q[:, 2] = q3
        _, o = chain.joint_axes(q)
        return np.linalg.norm(o[:, 4] - o[:, 1], axis=-1)

    grid = np.linspace(-np.pi, np.pi, 3601)
    g = grid[int(np.argmax(dist(grid)))]
    fine = np.linspace(g - 0.002, g + 0.002, 2001)
    return float(fine[int(np.argmax(dist(fine)))])


class Configurations:
    """The configuration labels of one kinematic chain's joint solutions."""

    def __init__(self, chain):
        self.chain = chain
        self.phi_a3 = stretched_a3(chain)

    def kuka(self, q) -> tuple[int, int]:
        """(S, T) of q (see kuka_status_turn)."""
        return kuka_status_turn(q, wrist_x_in_a1(self.chain, q), self.phi_a3)

    def abb(self, q) -> tuple[int, int, int, int]:
        """ABB confdata (cf1, cf4, cf6, cfx) of q (rad, the robot model's joint signs).

        cf1, cf4, cf6: quadrant floor(angle / 90 deg) of axes 1, 4 and 6.
        cfx = 4 * (wrist centre behind axis 1: x < 0 in the A1-rotated frame, as
        wrist_x_in_a1) + 2 * (wrist centre behind the lower arm) + (axis 5 < 0).
        "Behind the lower arm": the wrist centre (origin of axis 5) lies on the other side
        of the line from axis 2 to axis 3 (seen along axis 2) than the forward direction of
        the A1-rotated frame lies from the robot's up direction (base z): with the lower arm
        pointing up, a wrist centre ahead of it is "in front" (0)."""
        q = np.asarray(q, float)
        quarter = np.pi / 2  # quadrant boundaries snapped like kuka_status_turn's zeros
        quad = np.round(q / quarter) * quarter + _snap(q - np.round(q / quarter) * quarter, ZERO_RAD)
        cf1, cf4, cf6 = (int(np.floor(quad[i] / quarter + 1e-12)) for i in (0, 3, 5))
        axes, origins = self.chain.joint_axes(q)
        L1 = self.chain.link_poses(q)[1]
        w = origins[4]
        behind_a1 = float(_snap((invert(L1) @ np.append(w, 1.0))[0], ZERO_M)) < 0.0
        a2 = axes[1]
        side = float(np.cross(origins[2] - origins[1], w - origins[1]) @ a2)
        ref = float(np.cross(self.chain.base[:3, 2], L1[:3, 0]) @ a2)
        behind_arm = side * ref < 0.0
        return cf1, cf4, cf6, 4 * int(behind_a1) + 2 * int(behind_arm) + int(float(_snap(q[4], ZERO_RAD)) < 0.0)

    def of(self, kind: str | None, q) -> tuple[int, ...] | None:
        """The label of q in a program's convention: 'kuka' -> (S, T); 'abb' -> (cf1, cf4,
        cf6, cfx); None -> None."""
        if kind is None:
            return None
        if kind == "kuka":
            return self.kuka(q)
        if kind == "abb":
            return self.abb(q)
        raise ValueError(f"unknown configuration convention {kind!r}")
