"""Speed-proportional dosing and the bead it lays, as plain arrays (no robot, no program).

The model
---------
* The controller writes a flow signal u(t) to an analog output while the signal is on
  (KUKA `ANOUT ON ... = F * $VEL_ACT`, ABB `TriggSpeed`, a URScript thread):
  `speed_proportional`: u(t) = clamp(F · v(t + lead) + offset, minimum, maximum), with F in
  signal units per m/s of TCP speed and `lead` the time the controller writes it early
  (KRL `DELAY = -lead`, RAPID ScaleLag, a look-ahead in the URScript thread);
  `constant`: u = clamp(F · v_nominal + offset, ...), whatever the speed.
* The dosing unit delivers Q(t), u(t) through a first-order lag of time constant `lag_s`
  (solved exactly for u linear between samples). Q starts at 0 when the signal comes on
  and decays with the same lag when it goes off.
* The bead (volume per length) is Q / v. Its ratio to the nominal bead,
  b(t) = (Q(t) / v(t)) / (u_nom(v_ref) / v_ref), with u_nom(v) = F · v + offset the signal
  at the process speed, is 1 for a perfect bead: the bead deviation is |b - 1| in %.
  With speed-proportional dosing and no lag, b = 1 at every speed (offset 0): that is the
  point of it. With constant dosing, b = v_ref / v: a 15 % slow-down is an 18 % thicker bead.

Signal values are fractions of the output's full scale (0 .. 1 = 0 .. 10 V); the cell's
`process.flow_signal.full_scale_mm_s` is the TCP speed at full scale, so F = 1 / full scale."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODES = ("speed_proportional", "constant")
V_EPS = 1e-6  # m/s: below this the TCP stands and the bead ratio is not defined (reported as the flow it gets)


@dataclass(frozen=True)
class Dosing:
    """How the flow is commanded and delivered (SI units; signal in fractions of full scale)."""

    mode: str = "speed_proportional"
    factor: float = 4.0  # signal per m/s of TCP speed (1 / full-scale speed)
    offset: float = 0.0
    minimum: float = 0.0
    maximum: float = 1.0
    lag_s: float = 0.03  # the dosing unit's time constant
    lead_s: float = 0.03  # how much earlier the controller writes the signal
    nominal_speed_m_s: float = 0.1  # the constant-dosing speed
    signal: str = "SEAL_FLOW"
    output: int = 1

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"dosing mode {self.mode!r}: use one of {', '.join(MODES)}")

    @classmethod
    def from_process(cls, process) -> "Dosing":
        """The dosing a cell's `process` section describes (the program writes this)."""
        fs = process.flow_signal
        lag = process.dosing_lag_ms / 1000.0
        return cls(mode=process.dosing, factor=1.0 / (fs.full_scale_mm_s / 1000.0), offset=0.0,
                   minimum=fs.minimum, maximum=fs.maximum, lag_s=lag, lead_s=lag,
                   nominal_speed_m_s=process.speed_mm_s / 1000.0, signal=fs.name, output=fs.output)

    def command(self, v: np.ndarray) -> np.ndarray:
        """u for TCP speeds v (m/s), clamped."""
        v = np.asarray(v, float)
        raw = self.factor * (v if self.mode == "speed_proportional" else np.full_like(v, self.nominal_speed_m_s))
        return np.clip(raw + self.offset, self.minimum, self.maximum)

    def nominal(self, v_ref: np.ndarray) -> np.ndarray:
        """The bead per m at the process speed v_ref, in signal·s/m (unclamped, the intent)."""
        v_ref = np.asarray(v_ref, float)
        base = v_ref if self.mode == "speed_proportional" else np.full_like(v_ref, self.nominal_speed_m_s)
        return (self.factor * base + self.offset) / np.maximum(v_ref, V_EPS)


@dataclass(frozen=True, eq=False)
class BeadProfile:
    """Per sample: commanded signal u, delivered flow Q (signal units), bead ratio b (1 =
    nominal, NaN where the TCP stands) and the deviation |b - 1| in %."""

    u: np.ndarray
    flow: np.ndarray
    ratio: np.ndarray
    deviation_pct: np.ndarray


def first_order_lag(t: np.ndarray, u: np.ndarray, tau: float, y0: float = 0.0) -> np.ndarray:
    """y' = (u - y) / tau with u linear between samples (exact); tau = 0 is y = u."""
    t, u = np.asarray(t, float), np.asarray(u, float)
    if tau <= 0 or len(t) == 0:
        return u.copy()
    y = np.empty_like(u)
    y[0] = y0
    h = np.diff(t)
    a = np.exp(-h / tau)
    m = np.diff(u) / np.where(h > 0, h, 1.0)
    for k in range(len(h)):
        y[k + 1] = u[k + 1] - m[k] * tau + a[k] * (y[k] - u[k] + m[k] * tau)
    return y


def signal_spans(t: np.ndarray, spans) -> np.ndarray:
    """(K,) True where t lies inside one of the (t_on, t_off) spans."""
    t = np.asarray(t, float)
    on = np.zeros(len(t), bool)
    for a, b in spans:
        on |= (t >= a - 1e-9) & (t <= b + 1e-9)
    return on


def simulate(dosing: Dosing, t: np.ndarray, v: np.ndarray, signal_on: np.ndarray, v_ref: np.ndarray) -> BeadProfile:
    """The bead along samples at times t (s) with TCP speeds v (m/s): the signal is written
    while `signal_on` (K,) is True (off: u = 0), v_ref (K,) is the process speed where the
    bead is judged (NaN elsewhere)."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    u = np.where(np.asarray(signal_on, bool), dosing.command(ahead_of(t, v, dosing.lead_s)), 0.0)
    return laid(t, u, v, v_ref, dosing, dosing.lag_s)


def ahead_of(t: np.ndarray, v: np.ndarray, lead_s: float) -> np.ndarray:
    """v(t + lead), the speed a signal written `lead` early follows (past the end: the last)."""
    return np.interp(t + lead_s, t, v) if len(t) else v


def laid(t: np.ndarray, u: np.ndarray, v: np.ndarray, v_ref: np.ndarray, nominal: Dosing, lag_s: float) -> BeadProfile:
    """The bead of a commanded signal u (K,): delivered through the unit's lag, over the TCP
    speed v, against the nominal bead of `nominal` at v_ref (NaN: not judged)."""
    q = first_order_lag(t, u, lag_s)
    v, v_ref = np.asarray(v, float), np.asarray(v_ref, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(v > V_EPS, q / np.maximum(v, V_EPS) / nominal.nominal(np.nan_to_num(v_ref, nan=1.0)), np.nan)
    ratio = np.where(np.isfinite(v_ref), ratio, np.nan)
    return BeadProfile(u=u, flow=q, ratio=ratio, deviation_pct=np.abs(ratio - 1.0) * 100.0)
