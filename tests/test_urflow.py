"""The URScript flow thread's look-ahead (seamgen.program.urdosing, docs/formats/urscript.md):
the thread cannot write early, so it extrapolates the signal of the target TCP speed by the
dosing lag, u = clamp(s + T (s - s_prev) / cycle); verify (seamgen.verify.bead) runs the same
law. The thread's lines round-trip byte for byte and read back as FlowSwitch.extrapolate_s;
bad look-aheads are refused naming the line; the law keeps the bead where the robot slows
down sharply and lead 0 (the old thread) does not: on the model, and end to end on the
naive plans of cells/door_full and cells/hem_corner, where writing the look-ahead as 0 makes
verify exit 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import run_cli
from hypothesis import HealthCheck, given, settings
from strategies import motion_lists

from seamgen.bead.model import Dosing, ahead_of, laid
from seamgen.errors import ProgramError
from seamgen.program import urdosing
from seamgen.program import urscript as ur
from seamgen.program.image import FlowSwitch
from seamgen.verify.bead import written_signal

THREAD = """\
  thread SEAL_FLOW():  # dosing: the flow signal follows the TCP speed (m/s) 0.0300 s ahead, clamped to 0.000 .. 1.000
    prev = 0.0000  # the signal at standstill (the first cycle's previous reading)
    while True:
      vel = get_target_tcp_speed()
      sig = 4.0000 * norm([vel[0], vel[1], vel[2]]) + 0.0000
      ahead = sig + 0.0300 * (sig - prev) / get_steptime()  # the signal 0.0300 s ahead: compensates the dosing lag
      prev = sig
      if ahead < 0.000:
        ahead = 0.000
      end
      if ahead > 1.000:
        ahead = 1.000
      end
      set_standard_analog_out(0, ahead)
      sync()
    end
  end
"""


def dosed_program() -> str:
    """A one-seam program (test_urscript's) with the cell's default dosing: 4 /(m/s), lag 30 ms."""
    from test_urscript import _door_like

    ml = _door_like()
    sp = dataclasses.replace(ml.seams[0], flow=(1, 2))
    return ur.render(dataclasses.replace(ml, seams=(sp,), dosing=Dosing()), name="P")["P.script"]


# -- the written thread ----------------------------------------------------------------------
def test_the_thread_is_written_and_round_trips():
    text = dosed_program()
    assert THREAD in text
    files = {"P.script": text}
    doc = ur.parse(files)
    assert ur.format(doc) == files
    on, off = ur.image(doc).flows
    assert on.on and not off.on and on.lead_s == 0.0  # it cannot write early ...
    assert on.extrapolate_s == 0.03 and on.cycle_s == urdosing.STEP_S and on.prev_signal == 0.0  # ... it extrapolates
    assert (on.factor, on.offset, on.minimum, on.maximum) == (4.0, 0.0, 0.0, 1.0)


def test_edited_look_ahead_and_first_reading_are_read():
    text = dosed_program().replace("ahead = sig + 0.0300 *", "ahead = sig + 0.045 *")
    text = text.replace("    prev = 0.0000  # the signal", "    prev = 0.125  # the signal")
    doc = ur.parse({"P.script": text})
    assert ur.format(doc) == {"P.script": text}  # numbers as written
    on = ur.image(doc).flows[0]
    assert on.extrapolate_s == 0.045 and on.prev_signal == 0.125


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(motion_lists())
def test_random_dosings_write_their_lead_as_the_look_ahead(ml):
    files = ur.render(ml)
    doc = ur.parse(files)
    assert ur.format(doc) == files
    d = ml.dosing
    for f in ur.image(doc).flows:
        if f.on and f.mode == "speed_proportional":
            assert f.lead_s == 0 and abs(f.extrapolate_s - d.lead_s) <= 0.5e-4 + 1e-12
            assert f.cycle_s == urdosing.STEP_S and f.prev_signal == d.offset
        else:
            assert f.extrapolate_s == 0


BAD = [  # (what, old text, new text, line of the thread (0: the thread line), message part)
    ("negative look-ahead", "sig + 0.0300 *", "sig + -0.0300 *", 5, "must be 0 .. 1 s"),
    ("look-ahead too long", "sig + 0.0300 *", "sig + 1.5000 *", 5, "must be 0 .. 1 s"),
    ("extrapolates the speed", "* (sig - prev)", "* (sig - vel)", 5, "extrapolate the signal"),
    ("extrapolates itself", "ahead = sig + 0.0300", "ahead = ahead + 0.0300", 5, "extrapolate the signal"),
    ("one variable for two", "      prev = sig\n", "      prev = vel\n", 6, "must follow the look-ahead"),
    ("look-ahead into sig", "ahead = sig + 0.0300", "sig = sig + 0.0300", 5, "four different variables"),
    ("clamps the raw signal", "if ahead < 0.000:", "if sig < 0.000:", 7, "clamps and writes ahead"),
    ("writes the raw signal", "set_standard_analog_out(0, ahead)", "set_standard_analog_out(0, sig)", 13,
     "clamps and writes ahead"),
]


@pytest.mark.parametrize("what,old,new,k,msg", BAD, ids=[b[0] for b in BAD])
def test_bad_look_ahead_names_the_line(what, old, new, k, msg):
    text = dosed_program()
    assert old in text
    first = text.splitlines().index(next(ln for ln in text.splitlines() if ln.strip().startswith("thread "))) + 1
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": text.replace(old, new, 1)})
    assert e.value.where == f"P.script:{first + k}" and msg in e.value.message, str(e.value)


OLD_THREAD = """\
  thread SEAL_FLOW():  # dosing: the flow signal follows the TCP speed (m/s), clamped to 0.000 .. 1.000
    while True:
      vel = get_actual_tcp_speed()
      sig = 4.0000 * norm([vel[0], vel[1], vel[2]]) + 0.0000
      if sig < 0.000:
        sig = 0.000
      end
      if sig > 1.000:
        sig = 1.000
      end
      set_standard_analog_out(0, sig)
      sync()
    end
  end
"""


def test_the_thread_without_look_ahead_is_refused_naming_the_line():
    """The thread seamgen wrote before (measured speed, no look-ahead) is not read as lead 0:
    the parser stops at its first line that differs."""
    text = dosed_program()
    first = text[:text.index(THREAD)].count("\n") + 1
    with pytest.raises(ProgramError) as e:
        ur.parse({"P.script": text.replace(THREAD, OLD_THREAD)})
    assert e.value.where == f"P.script:{first + 1}" and "unexpected" in e.value.message, str(e.value)


@pytest.mark.parametrize("lead", [-0.01, 1.5])
def test_a_lead_the_thread_cannot_write_is_refused_when_exporting(lead):
    with pytest.raises(ValueError, match="looks 0 .. 1 s ahead"):
        urdosing.thread_lines(Dosing(lead_s=lead))


# -- the law ---------------------------------------------------------------------------------
def sharp_slow_down(dt: float = 0.012):
    """t, v: 100 mm/s, down to 72 % within 80 ms (a cosine step: 0.35 m/s^2 on average, 0.55
    at most), held, back up, on verify's sampling of 12 ms."""
    t = np.arange(0.0, 1.2, dt)

    def step(t0, dur):
        x = np.clip((t - t0) / dur, 0, 1)
        return 0.5 - 0.5 * np.cos(np.pi * x)
    v = 0.1 * (1 - 0.28 * step(0.4, 0.08) + 0.28 * step(0.8, 0.08))
    return t, v


def bead_max(fs: FlowSwitch, t, v) -> float:
    cell = Dosing()  # 4 /(m/s), clamp 0 .. 1, lag 30 ms
    u = written_signal(fs, dataclasses.replace(cell, lead_s=fs.lead_s), t, v, 0.0)
    judged = t > 0.2  # after the start-up transient
    b = laid(t, u, v, np.where(judged, 0.1, np.nan), cell, cell.lag_s)
    return float(np.nanmax(b.deviation_pct))


D0 = Dosing(lead_s=0.0)  # the Dosing verify makes of a URScript switch (seamgen.verify.bead.switch_dosing)


def switch(**kw) -> FlowSwitch:
    return FlowSwitch("P.script", 1, True, 0, "SEAL_FLOW", 1, "speed_proportional", 4.0, 0.0, **kw)


def test_the_look_ahead_keeps_the_bead_where_lead_0_misses_it():
    t, v = sharp_slow_down()
    lead0 = bead_max(switch(extrapolate_s=0.0), t, v)  # the thread as it was: the measured speed as it is
    ahead = bead_max(switch(extrapolate_s=0.03, cycle_s=urdosing.STEP_S), t, v)
    krl = bead_max(switch(lead_s=0.03), t, v)  # KRL DELAY=-0.030: the speed 30 ms later
    assert lead0 > 10.0  # the gate (process.bead_tolerance_pct) is 5 %
    assert ahead < 4.0 and ahead < krl < lead0, (lead0, ahead, krl)  # the time shift is exact to first order only


def test_the_look_ahead_inverts_the_lag():
    """u = s + tau ds/dt through the lag tau is s itself: on a ramp (once the kink's transient
    has died out) the delivered flow is the signal of the speed half a cycle late (the output
    holds each cycle's value), not one lag late as with lead 0."""
    t = np.arange(0.0, 0.5, 0.001)
    v = np.clip(0.1 - 0.2 * (t - 0.1), 0.04, 0.1)  # 0.2 m/s^2 down from 0.1 s to 0.4 s
    c = urdosing.STEP_S
    inside = (t > 0.3) & (t < 0.4)
    u = written_signal(switch(extrapolate_s=0.03, cycle_s=c, prev_signal=0.4), D0, t, v, 0.0)
    q = laid(t, u, v, np.full(len(t), 0.1), D0, 0.03).flow
    assert np.allclose(q[inside], 4 * ahead_of(t, v, -c / 2)[inside], atol=1e-4)
    u0 = written_signal(switch(), D0, t, v, 0.0)  # lead 0: the flow is one lag late
    q0 = laid(t, u0, v, np.full(len(t), 0.1), D0, 0.03).flow
    assert np.allclose(q0[inside], 4 * ahead_of(t, v, -0.03)[inside], atol=1e-4)


def test_the_first_cycle_starts_from_the_written_reading():
    t = np.arange(0.0, 0.1, 0.002)
    v = np.full(len(t), 0.1)  # already moving when the thread starts: s = 0.4
    c = 0.008
    u = written_signal(switch(extrapolate_s=0.03, cycle_s=c, prev_signal=0.4), D0, t, v, 0.0)
    assert np.allclose(u, 0.4)
    u = written_signal(switch(extrapolate_s=0.03, cycle_s=c, prev_signal=0.0), D0, t, v, 0.0)
    assert np.allclose(u[t < c / 2], 1.0) and np.allclose(u[t > 1.5 * c + 1e-9], 0.4)  # a jump, clamped for a cycle


# -- end to end: naive plans with sharp slow-downs -----------------------------------------------
# door_full: the lock seam's R21 plate corners (72 % within ~40 ms; lead 0 missed the gate by
# about 1 %, after the motion list started to state the checked speed: by 4 % before);
# hem_corner: its corner (lead 0 about twice the gate)
CELLS = ["door_full", "hem_corner"]


@pytest.fixture(scope="module", params=CELLS)
def exported(request, checked_run, tmp_path_factory):
    run = checked_run(request.param, "naive")
    out = tmp_path_factory.mktemp(f"urflow-{request.param}") / "urscript"
    code, _, err = run_cli(["export", run, "--format", "urscript", "--out", out])
    assert code == 0, err
    return run, out


def test_the_urscript_bead_passes_verify(exported):
    import json

    run, out = exported
    code, _, err = run_cli(["verify", out, "--run", run])
    assert code == 0, err
    v = json.loads((out / "verify.json").read_text())
    assert v["ok"] and v["metrics"]["bead_deviation_pct"]["max"] < 5.0


def test_look_ahead_0_fails_verify_naming_the_line(exported, tmp_path):
    """The mutation: the thread's look-ahead written as 0 (the old law: the speed as it is)
    makes verify exit 1 with a bead violation where the robot slows down, named at a movel
    or at the run of the thread."""
    import re
    import shutil

    run, out = exported
    bad = tmp_path / "urscript"
    shutil.copytree(out, bad)
    script = bad / "SEAMGEN.script"
    text = script.read_text()
    assert text.count("ahead = sig + 0.0300 *") == 1
    script.write_text(text.replace("ahead = sig + 0.0300 *", "ahead = sig + 0.0000 *"))
    code, _, err = run_cli(["verify", bad, "--run", run])
    assert code == 1, err
    hits = re.findall(r"SEAMGEN\.script:(\d+): .*bead \d+\.\d % of nominal", err)
    assert hits, err
    rows = text.splitlines()
    for line in hits:
        stmt = rows[int(line) - 1].strip()
        assert stmt.startswith(("movel(", "SEAL_FLOW_h = run SEAL_FLOW()")), stmt
