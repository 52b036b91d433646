"""The timed program: joint states sampled at the interpolation cycle, with the TCP pose,
gun state and the leg each sample belongs to. Frozen; converts to and from the arrays of
RUN/trajectory.npz (see `to_arrays` for the keys)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.errors import RunFolderError

KINDS = ("ptp", "lin")  # how a leg moves: joint interpolated, or along a Cartesian path
ROLES = ("ptp", "approach", "seal", "retreat")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """K samples every `dt` seconds over L legs (SI units, world frame).

    t (K,) s; q, qd, qdd (K, n) rad, rad/s, rad/s^2; tcp (K, 4, 4) world TCP poses;
    gun (K,) True while the sealing gun is open; leg (K,) index into the per-leg arrays;
    seam_s (K,) arc length along the sealed seam leg (m, NaN off the seam); v_ref (K,) process
    speed at gun-on samples (m/s, NaN elsewhere). Per leg: leg_names, leg_kinds (ptp|lin),
    leg_roles (ptp|approach|seal|retreat), leg_seams (seam leg id or ""), leg_t (L, 2) start
    and end time. Gun switching times (gun_on_t/gun_off_t) are exact, not rounded to dt."""

    dt: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tcp: np.ndarray
    gun: np.ndarray
    leg: np.ndarray
    seam_s: np.ndarray
    v_ref: np.ndarray
    leg_names: tuple[str, ...]
    leg_kinds: tuple[str, ...]
    leg_roles: tuple[str, ...]
    leg_seams: tuple[str, ...]
    leg_t: np.ndarray
    gun_on_t: np.ndarray
    gun_off_t: np.ndarray

    def __post_init__(self):
        K = len(self.t)
        for name in ("q", "qd", "qdd", "tcp", "gun", "leg", "seam_s", "v_ref"):
            if len(getattr(self, name)) != K:
                raise ValueError(f"Trajectory.{name} has {len(getattr(self, name))} rows, t has {K}")
        L = len(self.leg_names)
        if not (len(self.leg_kinds) == len(self.leg_roles) == len(self.leg_seams) == len(self.leg_t) == L):
            raise ValueError("Trajectory: per-leg arrays differ in length")
        for a in (self.t, self.q, self.qd, self.qdd, self.tcp, self.seam_s, self.v_ref, self.leg_t):
            a.setflags(write=False)

    @property
    def n_samples(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def kind(self) -> np.ndarray:
        """(K,) 'ptp' or 'lin' per sample."""
        return np.asarray(self.leg_kinds, dtype=str)[self.leg] if len(self.t) else np.zeros(0, str)

    @property
    def role(self) -> np.ndarray:
        return np.asarray(self.leg_roles, dtype=str)[self.leg] if len(self.t) else np.zeros(0, str)

    def to_arrays(self) -> dict:
        """The npz keys: t, q, qd, qdd, tcp, gun, kind (per sample), leg, seam_s, v_ref,
        leg_names, leg_kinds, leg_roles, leg_seams, leg_t, gun_on_t, gun_off_t, dt."""
        return {
            "dt": np.float64(self.dt), "t": self.t, "q": self.q, "qd": self.qd, "qdd": self.qdd,
            "tcp": self.tcp, "gun": self.gun, "kind": self.kind, "leg": self.leg,
            "seam_s": self.seam_s, "v_ref": self.v_ref,
            "leg_names": np.asarray(self.leg_names, dtype=str), "leg_kinds": np.asarray(self.leg_kinds, dtype=str),
            "leg_roles": np.asarray(self.leg_roles, dtype=str), "leg_seams": np.asarray(self.leg_seams, dtype=str),
            "leg_t": self.leg_t, "gun_on_t": self.gun_on_t, "gun_off_t": self.gun_off_t,
        }

    @classmethod
    def from_arrays(cls, a, where=None) -> "Trajectory":
        """From a dict or an NpzFile holding the keys of `to_arrays` (where: the file, for errors)."""
        need = ("dt", "t", "q", "qd", "qdd", "tcp", "gun", "leg", "seam_s", "v_ref", "leg_names",
                "leg_kinds", "leg_roles", "leg_seams", "leg_t", "gun_on_t", "gun_off_t")
        missing = [k for k in need if k not in a]
        if missing:
            raise RunFolderError(f"not a timed trajectory yet (missing {', '.join(missing)}): run `seamgen check` "
                                 "on the run first", where)
        f = lambda k: np.array(a[k], dtype=float)  # noqa: E731
        names = lambda k: tuple(str(x) for x in np.asarray(a[k]))  # noqa: E731
        return cls(float(a["dt"]), f("t"), f("q"), f("qd"), f("qdd"), f("tcp"), np.array(a["gun"], bool),
                   np.array(a["leg"], int), f("seam_s"), f("v_ref"), names("leg_names"), names("leg_kinds"),
                   names("leg_roles"), names("leg_seams"), f("leg_t").reshape(-1, 2), f("gun_on_t"), f("gun_off_t"))

