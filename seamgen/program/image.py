"""What a robot program means, independent of its syntax: the ProgramImage a parser makes
of a program text and `seamgen verify` interprets as a controller would.

Every post-processor module (krl, rapid, urscript, csvout) offers the same four functions:

    render(ml: MotionList, name: str) -> dict[str, str]    # == format(lower(ml, name))
    parse(files: dict[str, str]) -> Doc                      # raises ProgramError("..", "FILE:LINE")
    format(doc: Doc) -> dict[str, str]                       # format(parse(files)) == files, byte for byte
    image(doc: Doc) -> ProgramImage

`Doc` is the module's own syntax tree holding the numbers exactly as written (so the round
trip is byte-identical); `image` turns it into SI units and 4x4 poses. Steps are in the
order the controller executes them (subprogram calls expanded)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Step:
    """One motion instruction.

    file, line: where it is written (1-based line of the motion statement itself).
    kind: 'ptp' (joint interpolated) or 'lin' (straight line, orientation slerp).
    q: axis target (rad) when the target is written as joint values, else None.
    pose: Cartesian target (4x4, m) in the program's base frame (ProgramImage.base) when
      written as a pose, else None. Exactly one of q and pose is set.
    config: the configuration label written with a Cartesian target in the convention of
      ProgramImage.config_kind (KUKA (S, T); ABB (cf1, cf4, cf6, cfx)), or None.
    speed_m_s: programmed TCP speed of a LIN (m/s); None for PTP.
    vel_scale: PTP speed as a fraction of the axes' maximum velocity (KRL BAS #VEL_PTP %,
      ...), or None when the program states an absolute joint speed in joint_speed.
    joint_speed: PTP joint speed (rad/s, URScript movej v) or None.
    approx_m: blending distance before the end point (m; 0 = exact stop).
    label: the point's name as written (XP12, p20, ...) or '' for an inline target."""

    file: str
    line: int
    kind: str
    q: np.ndarray | None = None
    pose: np.ndarray | None = None
    config: tuple[int, ...] | None = None
    speed_m_s: float | None = None
    vel_scale: float | None = None
    joint_speed: float | None = None
    approx_m: float = 0.0
    label: str = ""

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


@dataclass(frozen=True)
class GunSwitch:
    """Open (on=True) or close the gun `delay_s` after step `step` (index into
    ProgramImage.steps) starts; negative delay: before it starts. file/line: the statement
    that switches it."""

    file: str
    line: int
    on: bool
    step: int
    delay_s: float = 0.0


@dataclass(frozen=True)
class FlowSwitch:
    """The dosing signal written on (on=True) or off when step `step` (index into
    ProgramImage.steps) starts, as the program states it (seamgen.bead.Dosing's terms):
    mode 'speed_proportional' (signal = factor x TCP speed in m/s + offset) or 'constant'
    (signal = offset); lead_s: how much earlier than the speed it follows the controller
    writes it (KRL DELAY = -lead, RAPID ScaleLag); cycle_s > 0: a controller that cannot write
    early (the URScript flow thread) extrapolates instead, once per control cycle of cycle_s:
    it writes s + extrapolate_s * (s - s_prev) / cycle_s, s = factor x speed + offset of this
    cycle, s_prev of the previous one (prev_signal in its first cycle); cycle_s 0: no such law
    (extrapolate_s, prev_signal 0); minimum/maximum: the clamp (last); signal, output:
    the analog output's name and number. An off switch carries only file, line, step, signal
    (and output). A constant write (KRL `$ANOUT[n]=v`, RAPID `SetAO`, URScript
    `set_standard_analog_out(n, v)`) is mode 'constant' with offset = v, factor 0, lead 0 and
    the clamp 0 .. 1 (the output's range); writing 0 is an off switch.
    step: the step the switch precedes in execution order (the program writes the signal on
    just before the first LIN of a seam pass: step = that LIN; off after its last LIN:
    step = the step after it, len(steps) if nothing follows).
    file/line: the statement that switches it."""

    file: str
    line: int
    on: bool
    step: int
    signal: str = ""
    output: int = 0
    mode: str = "speed_proportional"
    factor: float = 0.0
    offset: float = 0.0
    lead_s: float = 0.0
    minimum: float = 0.0
    maximum: float = 1.0
    extrapolate_s: float = 0.0
    cycle_s: float = 0.0
    prev_signal: float = 0.0


@dataclass(frozen=True, eq=False)
class ProgramImage:
    """A program's motion in SI units.

    fmt: 'krl' | 'rapid' | 'urscript' | 'csv'.
    tool: TCP in the flange frame (4x4, m) as the program states or assumes it.
    base: the frame Cartesian targets are written in, in the world (4x4, m).
    robroot: the robot base in the world (4x4, m), when the program states it (else None:
      verify takes the run's).
    config_kind: 'kuka' | 'abb' | None (how Step.config is to be read).
    guns / flows: the gun switches and the dosing-signal switches, in program order.
    meta: free-form facts the parser kept (comments, folds, program names)."""

    fmt: str
    tool: np.ndarray
    base: np.ndarray
    robroot: np.ndarray | None
    config_kind: str | None
    steps: tuple[Step, ...]
    guns: tuple[GunSwitch, ...] = ()
    flows: tuple[FlowSwitch, ...] = ()
    meta: dict = field(default_factory=dict)
