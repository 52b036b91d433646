"""The dosing model (seamgen.bead): what reaches the seam per millimetre for a given speed
profile, with speed-proportional and constant dosing, the unit's lag and the controller's
lead; and the cell keys that describe it."""

from __future__ import annotations

import numpy as np
import pytest

from seamgen.bead import Dosing, simulate
from seamgen.bead.model import first_order_lag
from conftest import run_cli, write_plate, write_seam, line_seam

DT = 0.004


def slow_down(v0=0.1, v1=0.06, t_dip=1.0, width=0.3, T=3.0):
    """A smooth dip from v0 to v1 and back (raised cosine), sampled every DT: the speed
    profile of a seam stretch where the axes cannot hold the process speed."""
    t = np.arange(0.0, T, DT)
    x = np.clip((t - t_dip) / width, 0.0, 2.0)
    v = v0 - (v0 - v1) * 0.5 * (1 - np.cos(np.pi * x))
    return t, v


def judged(t, v, t_on=0.5):
    on = np.ones(len(t), bool)
    ref = np.where(t >= t_on, 0.1, np.nan)  # the gun opens once the flow has settled
    return on, ref


def test_first_order_lag_is_exact_for_a_ramp():
    tau, m = 0.03, 2.0
    t = np.linspace(0.0, 0.5, 37)  # uneven to the time constant
    y = first_order_lag(t, m * t, tau)
    exact = m * (t - tau + tau * np.exp(-t / tau))
    assert np.max(np.abs(y - exact)) < 1e-12
    assert np.array_equal(first_order_lag(t, m * t, 0.0), m * t)


def test_speed_proportional_dosing_keeps_the_bead_where_the_robot_slows_down():
    t, v = slow_down()
    on, ref = judged(t, v)
    no_lag = simulate(Dosing(lag_s=0.0, lead_s=0.0), t, v, on, ref)
    assert np.nanmax(no_lag.deviation_pct) < 1e-9  # 40 % slower, the same bead
    lag = simulate(Dosing(lag_s=0.03, lead_s=0.0), t, v, on, ref)
    led = simulate(Dosing(lag_s=0.03, lead_s=0.03), t, v, on, ref)
    # the unit's lag makes the bead thick while slowing and thin while speeding up ...
    assert 1.0 < np.nanmax(lag.deviation_pct) < 10.0
    k_slow = np.argmin(np.abs(t - 1.15))
    assert lag.ratio[k_slow] > 1.0
    # ... which writing the signal `lag` earlier takes out to second order
    assert np.nanmax(led.deviation_pct) < 0.2 * np.nanmax(lag.deviation_pct)


def test_constant_dosing_makes_the_bead_inverse_to_the_speed():
    t, v = slow_down(v1=0.085)
    on, ref = judged(t, v)
    b = simulate(Dosing(mode="constant", lag_s=0.03, lead_s=0.03, nominal_speed_m_s=0.1), t, v, on, ref)
    k = np.argmin(v)
    assert b.ratio[k] == pytest.approx(0.1 / 0.085, rel=1e-6)  # a 15 % slow-down is an 18 % thicker bead
    assert np.nanmax(b.deviation_pct) == pytest.approx(100 * (0.1 / 0.085 - 1), rel=1e-6)


def test_the_signal_clamp_and_a_wrong_factor_show_in_the_bead():
    t, v = slow_down()
    on, ref = judged(t, v)
    half = Dosing(lag_s=0.0, lead_s=0.0, factor=2.0)
    b = simulate(half, t, v, on, ref)  # judged against its own nominal: still right
    assert np.nanmax(b.deviation_pct) < 1e-9
    clamped = simulate(Dosing(lag_s=0.0, lead_s=0.0, minimum=0.3), t, v, on, ref)  # 0.3 = 75 mm/s at 4/(m/s)
    k = np.argmin(v)
    assert clamped.u[k] == pytest.approx(0.3) and clamped.ratio[k] == pytest.approx(0.3 / (4.0 * v[k]))
    off = simulate(Dosing(lag_s=0.03), t, v, np.zeros(len(t), bool), ref)
    assert np.nanmax(np.abs(off.ratio)) == 0.0  # no signal, no bead


def test_signal_and_lag_out_of_range_are_refused_naming_the_key(tmp_path, capsys):
    write_plate(tmp_path / "body.stl")
    write_seam(tmp_path / "seam.csv", line_seam())
    base = "robot: kr16\nbody: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500]}\nseams: [{file: seam.csv}]\n"
    cases = {
        "process:\n  dosing_lag_ms: -5\n": ("cell.yaml:5: process.dosing_lag_ms:", "greater than or equal to 0"),
        "process:\n  speed_mm_s: 300\n  flow_signal: {full_scale_mm_s: 250}\n": (
            "cell.yaml:6: process.flow_signal:", "needs a signal of 1.2, beyond its maximum 1"),
        "process:\n  flow_signal: {output: 0}\n": ("cell.yaml:5: process.flow_signal.output:", "greater than or equal to 1"),
        "process:\n  dosing: pulsed\n": ("cell.yaml:5: process.dosing:", "speed_proportional"),
    }
    for extra, (where, what) in cases.items():
        (tmp_path / "cell.yaml").write_text(base + extra)
        code, out, err = run_cli(["plan", "--cell", tmp_path / "cell.yaml", "--planner", "naive",
                                  "--out", tmp_path / "run"], capsys)
        assert code == 2, (extra, err)
        line = err.strip().splitlines()
        assert len(line) == 1 and where in line[0] and what in line[0], (extra, err)
        assert not (tmp_path / "run").exists()
