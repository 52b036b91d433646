"""CSV export: the timed joint trajectory (joints.csv, one row per interpolation cycle), the
Cartesian path in the base (body) frame with the kept program points marked (path.csv), the
motion list itself (points.csv, one row per PTP/LIN target) and the frames its poses refer
to (frames.csv: tool, base, robroot) and, when the run doses, the dosing law (dosing.csv, one
row: signal, output, mode, factor per mm/s, offset, lead, clamp) with points.csv's columns
flow (on: the signal is switched on before the row's move, off: off before it) and
flow_value (the signal at the row's programmed speed while it is on). '.' decimals, comma separated, one header row, fields
quoted only when they hold a comma or a quote (csv module, QUOTE_MINIMAL).

The module protocol (see image.py): lower(ml, name, traj) -> Doc, format(doc) -> {file: text},
render = format . lower, parse(files) -> Doc (ProgramError "FILE:LINE" for a malformed row),
image(doc) -> ProgramImage of points.csv + frames.csv. Without a trajectory only points.csv
and frames.csv are written."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np

from seamgen.bead.model import MODES
from seamgen.errors import ProgramError
from seamgen.motion.trajectory import Trajectory
from seamgen.program.fmt import ang, frame_matrix, frame_values, num, pos
from seamgen.program.image import FlowSwitch, GunSwitch, ProgramImage, Step
from seamgen.program.motionlist import Lin, MotionList, Ptp
from seamgen.units import from_deg, from_mm, from_ms, to_mm

POSE = ("x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg")
FRAMES = ("tool", "base", "robroot")
FRAME_HEADER = ("frame", *POSE, "relative_to")
RELATIVE_TO = {"tool": "flange", "base": "world", "robroot": "world"}
KNOWN = ("joints.csv", "path.csv", "points.csv", "frames.csv", "dosing.csv")
DOSING_HEADER = ("signal", "output", "mode", "factor_per_mm_s", "offset", "lead_ms", "minimum", "maximum")
FLOW_DIGITS = 4  # signal values (fractions of full scale)


# -- the syntax tree -------------------------------------------------------------------------
@dataclass(frozen=True)
class Table:
    """One CSV file: header and rows as written (strings); lines[i] is the file line of
    rows[i] (the header is line 1)."""

    file: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    lines: tuple[int, ...] = field(default=(), compare=False)

    def col(self, name: str) -> int:
        return self.header.index(name)


@dataclass(frozen=True)
class Doc:
    """The CSV files of an export, in file-name order."""

    tables: tuple[Table, ...]

    def get(self, file: str) -> Table | None:
        return next((t for t in self.tables if t.file == file), None)


def _table(file: str, header, rows) -> Table:
    rows = tuple(tuple(r) for r in rows)
    return Table(file, tuple(header), rows, tuple(range(2, len(rows) + 2)))


# -- lower: motion list (+ trajectory) -> Doc ------------------------------------------------
def _frame_row(name: str, T) -> list[str]:
    x, y, z, a, b, c = frame_values(T)
    return [name, pos(x), pos(y), pos(z), ang(a), ang(b), ang(c), RELATIVE_TO[name]]


def _points(ml: MotionList) -> Table:
    n = len(ml.home)
    head = ["seam", "move", "type", *POSE, "s", "t", *[f"a{i + 1}_deg" for i in range(n)],
            "speed_mm_s", "vel_ptp_pct", "approx_mm", "gun", "gun_delay_ms", "t_s", "flow", "flow_value"]
    vel = num(ml.vel_ptp_pct, 1)
    d = ml.dosing

    def row(seam, i, m, gun="", delay=""):
        if isinstance(m, Lin) or (isinstance(m, Ptp) and m.cartesian):
            x, y, z, a, b, c = frame_values(m.pose)
            s, t = ml.status_turn(m.q)
            cart = [pos(x), pos(y), pos(z), ang(a), ang(b), ang(c), str(s), str(t)]
        else:
            cart = [""] * 8
        lin = isinstance(m, Lin)
        return [seam, str(i), "LIN" if lin else "PTP", *cart, *[ang(v) for v in m.q],
                num(to_mm(m.speed_m_s), 1) if lin else "", "" if lin else vel,
                num(to_mm(m.approx_m), 3) if lin else "", gun, delay, num(m.t, 3), "", ""]

    home = lambda i: ["", str(i), "PTP", *[""] * 8, *[ang(v) for v in ml.home], "", vel, "", "", "", "", "", ""]  # noqa: E731
    rows, off_next = [home(0)], False
    for sp in ml.seams:
        g = {e.move: e for e in sp.guns}
        span = sp.flow if d is not None else None
        for i, m in enumerate(sp.moves):
            e = g.get(i)
            rows.append(row(sp.seam, i, m, "" if e is None else ("on" if e.on else "off"),
                            "" if e is None else num(e.delay_ms, 1)))
            if off_next:
                rows[-1][-2], off_next = "off", False
            if span is not None and span[0] <= i <= span[1]:
                if i == span[0]:
                    if rows[-1][-2]:
                        raise ValueError(f"seam {sp.seam}: the flow switches off and on before the same move")
                    rows[-1][-2] = "on"
                rows[-1][-1] = num(_signal(d, m.speed_m_s), FLOW_DIGITS)
                off_next = i == span[1]
    for i, m in enumerate(ml.final):
        rows.append(row("", i, m))
        if off_next:
            rows[-1][-2], off_next = "off", False
    rows.append(home(len(ml.final)))
    if off_next:
        rows[-1][-2] = "off"
    return _table("points.csv", head, rows)


def _signal(d, v: float) -> float:
    """The signal the dosing writes at TCP speed v (m/s)."""
    return float(d.command([v])[0])


def _dosing(d) -> Table:
    const = d.mode == "constant"
    row = [d.signal, str(d.output), d.mode, num(0.0 if const else d.factor / 1000.0, 8),
           num(_signal(d, d.nominal_speed_m_s) if const else d.offset, FLOW_DIGITS),
           num(0.0 if const else d.lead_s * 1000.0, 1), num(0.0 if const else d.minimum, 3),
           num(1.0 if const else d.maximum, 3)]
    return _table("dosing.csv", DOSING_HEADER, [row])


def lower(ml: MotionList, name: str = "SEAMGEN", traj: Trajectory | None = None) -> Doc:
    """The Doc of a motion list; with the checked trajectory also joints.csv and path.csv
    (name: unused, the CSV files have fixed names)."""
    tables = [_table("frames.csv", FRAME_HEADER, [_frame_row(f, getattr(ml, f).T) for f in FRAMES]),
              _points(ml)]
    if ml.dosing is not None and any(sp.flow is not None for sp in ml.seams):
        tables.append(_dosing(ml.dosing))
    if traj is not None:
        tables += _trajectory_tables(ml, traj)
    return Doc(tuple(sorted(tables, key=lambda t: t.file)))


def _trajectory_tables(ml: MotionList, traj: Trajectory) -> list[Table]:
    n = traj.q.shape[1]
    names = np.asarray(traj.leg_names, dtype=str)[traj.leg] if traj.n_samples else []
    kinds = traj.kind
    head = ["t_s", *[f"a{i + 1}_deg" for i in range(n)], *[f"a{i + 1}_deg_s" for i in range(n)], "gun", "kind", "leg"]
    rows = [[num(traj.t[k], 3), *[ang(v) for v in traj.q[k]], *[ang(v) for v in traj.qd[k]],
             "1" if traj.gun[k] else "0", kinds[k], names[k]] for k in range(traj.n_samples)]
    joints = _table("joints.csv", head, rows)
    body_T_world = np.linalg.inv(ml.base.T)
    kept = {m.sample for s in ml.seams for m in s.lins}
    speed = np.zeros(traj.n_samples)
    p = traj.tcp[:, :3, 3]
    if traj.n_samples > 1:
        speed[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(traj.t)
    head = ["t_s", *POSE, "speed_mm_s", "gun", "kind", "leg", "program_point"]
    rows = []
    for k in range(traj.n_samples):
        x, y, z, a, b, c = frame_values(body_T_world @ traj.tcp[k])
        rows.append([num(traj.t[k], 3), pos(x), pos(y), pos(z), ang(a), ang(b), ang(c), num(to_mm(speed[k]), 2),
                     "1" if traj.gun[k] else "0", kinds[k], names[k], "1" if k in kept else "0"])
    return [joints, _table("path.csv", head, rows)]


# -- format: Doc -> text ---------------------------------------------------------------------
def _text(t: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(t.header)
    w.writerows(t.rows)
    return buf.getvalue()


def format(doc: Doc) -> dict[str, str]:  # noqa: A001 (the module protocol's name)
    return {t.file: _text(t) for t in doc.tables}


def render(ml: MotionList, name: str = "SEAMGEN", traj: Trajectory | None = None) -> dict[str, str]:
    """{file name: text}: frames.csv, points.csv and, with the trajectory, joints.csv, path.csv."""
    return format(lower(ml, name, traj))


# -- parse: text -> Doc ----------------------------------------------------------------------
def _read(file: str, text: str) -> Table:
    if not text.strip():
        raise ProgramError("empty file (expected a header row)", f"{file}:1")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    rows, lines = [], []
    start = 1  # the line the row being read starts on (a quoted field may span lines)
    try:
        header = tuple(next(reader))
        while True:
            start = reader.line_num + 1
            try:
                r = next(reader)
            except StopIteration:
                break
            rows.append(tuple(r))
            lines.append(start)
    except csv.Error as e:
        raise ProgramError(f"not CSV ({e}; an unclosed quote?)", f"{file}:{start}") from None
    if len(set(header)) != len(header) or "" in header:
        raise ProgramError("the header row has empty or repeated column names", f"{file}:1")
    for r, ln in zip(rows, lines):
        if len(r) != len(header):
            raise ProgramError(f"{len(r)} fields, the header has {len(header)}", f"{file}:{ln}")
    return Table(file, header, tuple(rows), tuple(lines))


class _Row:
    """Field access with errors naming the file, line and column."""

    def __init__(self, t: Table, i: int):
        self.t, self.r, self.where = t, t.rows[i], f"{t.file}:{t.lines[i]}"

    def s(self, col: str) -> str:
        return self.r[self.t.col(col)]

    def f(self, col: str, required: bool = False, positive: bool = False, nonneg: bool = False) -> float | None:
        v = self.s(col)
        if v == "":
            if required:
                raise ProgramError(f"{col} is empty", self.where)
            return None
        try:
            x = float(v)
            if not math.isfinite(x):
                raise ValueError
        except ValueError:
            raise ProgramError(f"{col} {v!r} is not a number", self.where) from None
        if positive and x <= 0:
            raise ProgramError(f"{col} must be > 0, not {v}", self.where)
        if nonneg and x < 0:
            raise ProgramError(f"{col} must be >= 0, not {v}", self.where)
        return x

    def group(self, cols, what: str) -> list[float] | None:
        """All of cols filled (floats) or all empty (None)."""
        vals = [self.s(c) for c in cols]
        if all(v == "" for v in vals):
            return None
        if any(v == "" for v in vals):
            missing = [c for c, v in zip(cols, vals) if v == ""]
            raise ProgramError(f"{what} incomplete: {', '.join(missing)} empty", self.where)
        return [self.f(c) for c in cols]

    def choice(self, col: str, allowed) -> str:
        v = self.s(col)
        if v not in allowed:
            raise ProgramError(f"{col} {v!r}: expected {' or '.join(repr(a) for a in allowed)}", self.where)
        return v


def _need(t: Table, cols) -> None:
    missing = [c for c in cols if c not in t.header]
    if missing:
        raise ProgramError(f"missing column(s) {', '.join(missing)}", f"{t.file}:1")


def _joint_cols(t: Table, suffix: str) -> list[str]:
    cols = []
    while f"a{len(cols) + 1}_{suffix}" in t.header:
        cols.append(f"a{len(cols) + 1}_{suffix}")
    if not cols:
        raise ProgramError(f"missing joint columns a1_{suffix} ...", f"{t.file}:1")
    return cols


def _check_points(t: Table) -> None:
    _need(t, ("seam", "move", "type", *POSE, "s", "t", "speed_mm_s", "vel_ptp_pct", "approx_mm", "gun",
              "gun_delay_ms", "t_s"))
    jc = _joint_cols(t, "deg")
    for i in range(len(t.rows)):
        r = _Row(t, i)
        typ = r.choice("type", ("PTP", "LIN"))
        pose = r.group(POSE, "pose")
        joints = r.group(jc, "joints")
        st = r.group(("s", "t"), "configuration s, t")
        if st is not None and not all(v.isdigit() for v in (r.s("s"), r.s("t"))):
            raise ProgramError("s and t must be non-negative integers", r.where)
        if typ == "LIN":
            if pose is None:
                raise ProgramError("a LIN row needs the pose x_mm .. c_deg", r.where)
            r.f("speed_mm_s", required=True, positive=True)
            r.f("approx_mm", required=True, nonneg=True)
        else:
            if pose is None and joints is None:
                raise ProgramError("a PTP row needs the joints a1_deg .. or the pose x_mm .. c_deg", r.where)
            r.f("vel_ptp_pct", required=True, positive=True)
            if r.s("speed_mm_s") or r.s("approx_mm"):
                raise ProgramError("speed_mm_s and approx_mm apply to LIN rows (PTP: vel_ptp_pct)", r.where)
        gun = r.choice("gun", ("", "on", "off"))
        delay = r.f("gun_delay_ms")
        if gun and delay is None:
            raise ProgramError("gun_delay_ms is empty (0 for no delay)", r.where)
        if not gun and delay is not None:
            raise ProgramError("gun_delay_ms without gun on/off", r.where)
        r.f("t_s")
        if "flow" in t.header:
            r.choice("flow", ("", "on", "off"))
            r.f("flow_value", nonneg=True)


def _check_dosing(t: Table) -> None:
    _need(t, DOSING_HEADER)
    if len(t.rows) != 1:
        raise ProgramError(f"dosing.csv has {len(t.rows)} rows; one row states the dosing", f"{t.file}:2")
    r = _Row(t, 0)
    if not r.s("signal"):
        raise ProgramError("signal is empty (the analog output's name)", r.where)
    if not r.s("output").isdigit() or int(r.s("output")) < 1:
        raise ProgramError(f"output {r.s('output')!r}: the analog output's number (>= 1)", r.where)
    r.choice("mode", MODES)
    r.f("factor_per_mm_s", required=True, nonneg=True)
    r.f("offset", required=True)
    r.f("lead_ms", required=True, nonneg=True)
    lo, hi = r.f("minimum", required=True), r.f("maximum", required=True)
    if not 0 <= lo < hi <= 1:
        raise ProgramError(f"the clamp minimum {r.s('minimum')} .. maximum {r.s('maximum')} must lie within 0 .. 1",
                           r.where)


def _flow(r: _Row, dosing: Table | None, step: int) -> FlowSwitch:
    """The FlowSwitch of a points.csv row with flow on/off, the law from dosing.csv."""
    if dosing is None:
        raise ProgramError(f"flow {r.s('flow')} without dosing.csv (the signal and its law)", r.where)
    d = _Row(dosing, 0)
    file, line = r.where.rsplit(":", 1)
    sig, out = d.s("signal"), int(d.s("output"))
    if r.s("flow") == "off":
        return FlowSwitch(file, int(line), False, step, sig, out)
    return FlowSwitch(file, int(line), True, step, sig, out, d.s("mode"), d.f("factor_per_mm_s") * 1000.0,
                      d.f("offset"), from_ms(d.f("lead_ms")), d.f("minimum"), d.f("maximum"))


def _check_frames(t: Table) -> None:
    _need(t, FRAME_HEADER)
    seen = {}
    for i in range(len(t.rows)):
        r = _Row(t, i)
        name = r.choice("frame", FRAMES)
        if name in seen:
            raise ProgramError(f"frame {name} given twice (first on line {seen[name]})", r.where)
        seen[name] = t.lines[i]
        if r.group(POSE, "pose") is None:
            raise ProgramError(f"frame {name} has no pose", r.where)
        r.choice("relative_to", (RELATIVE_TO[name],))
    missing = [f for f in FRAMES if f not in seen]
    if missing:
        raise ProgramError(f"no row for frame(s) {', '.join(missing)}", f"{t.file}:{(t.lines[-1] if t.lines else 1) + 1}")


def _check_samples(t: Table, cols: list[str], extra: dict) -> None:
    _need(t, ("t_s", *cols, *extra, "kind", "leg"))
    for i in range(len(t.rows)):
        r = _Row(t, i)
        r.f("t_s", required=True)
        for c in cols:
            r.f(c, required=True)
        for c, allowed in extra.items():
            r.choice(c, allowed)
        r.choice("kind", ("ptp", "lin"))


def _check(t: Table) -> None:
    if t.file == "points.csv":
        _check_points(t)
    elif t.file == "frames.csv":
        _check_frames(t)
    elif t.file == "dosing.csv":
        _check_dosing(t)
    elif t.file == "joints.csv":
        _check_samples(t, _joint_cols(t, "deg") + _joint_cols(t, "deg_s"), {"gun": ("0", "1")})
    elif t.file == "path.csv":
        _check_samples(t, [*POSE, "speed_mm_s"], {"gun": ("0", "1"), "program_point": ("0", "1")})


def parse(files: dict[str, str]) -> Doc:
    """The Doc of the .csv files in files (others, e.g. export.json, are ignored); the four
    files of the export are checked row by row. Raises ProgramError('...', 'FILE:LINE')."""
    names = sorted(f for f in files if f.endswith(".csv"))
    if not names:
        raise ProgramError("no .csv file", ", ".join(sorted(files)) or "(no files)")
    tables = []
    for f in names:
        t = _read(f, files[f])
        _check(t)
        tables.append(t)
    return Doc(tuple(tables))


# -- image: Doc -> ProgramImage --------------------------------------------------------------
def image(doc: Doc) -> ProgramImage:
    """points.csv as steps (LIN: the pose; PTP: the joints, or the pose + s/t when the
    joints are empty), the gun switches of its gun/gun_delay_ms columns, the dosing switches of
    its flow column (with dosing.csv's law: FlowSwitch at the row's step), tool/base/robroot
    from frames.csv. config_kind 'kuka' (the s/t columns are KUKA Status/Turn);
    meta['q'] holds the joint columns of every step (the checked solution) or None."""
    pts, frs = doc.get("points.csv"), doc.get("frames.csv")
    for name, t in (("points.csv", pts), ("frames.csv", frs)):
        if t is None:
            raise ProgramError("the CSV program needs points.csv and frames.csv", name)
    _check_points(pts)
    _check_frames(frs)
    dosing = doc.get("dosing.csv")
    if dosing is not None:
        _check_dosing(dosing)
    flows = []
    frames = {}
    for i in range(len(frs.rows)):
        r = _Row(frs, i)
        frames[r.s("frame")] = frame_matrix(*r.group(POSE, "pose"))
    jc = _joint_cols(pts, "deg")
    steps, guns, qs, times = [], [], [], []
    for i in range(len(pts.rows)):
        r = _Row(pts, i)
        line = pts.lines[i]
        pose = r.group(POSE, "pose")
        joints = r.group(jc, "joints")
        st = r.group(("s", "t"), "configuration")
        config = None if st is None else (int(r.s("s")), int(r.s("t")))
        q = None if joints is None else from_deg(joints)
        if r.s("type") == "LIN":
            steps.append(Step(pts.file, line, "lin", pose=frame_matrix(*pose), config=config,
                              speed_m_s=from_mm(r.f("speed_mm_s")), approx_m=from_mm(r.f("approx_mm"))))
        elif q is not None:
            steps.append(Step(pts.file, line, "ptp", q=q, vel_scale=r.f("vel_ptp_pct") / 100.0))
        else:
            steps.append(Step(pts.file, line, "ptp", pose=frame_matrix(*pose), config=config,
                              vel_scale=r.f("vel_ptp_pct") / 100.0))
        qs.append(q)
        times.append(r.f("t_s"))
        if r.s("gun"):
            guns.append(GunSwitch(pts.file, line, r.s("gun") == "on", len(steps) - 1, from_ms(r.f("gun_delay_ms"))))
        if "flow" in pts.header and r.s("flow"):
            flows.append(_flow(r, dosing, len(steps) - 1))
    return ProgramImage("csv", frames["tool"], frames["base"], frames["robroot"], "kuka", tuple(steps), tuple(guns),
                        tuple(flows), {"q": qs, "t_s": times, "seam": [r[pts.col("seam")] for r in pts.rows]})
