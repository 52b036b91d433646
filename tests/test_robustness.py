"""benchmarks/robustness.py: the --disturb parser and the disturbances themselves on a plate
(magnitude 0 is the undisturbed evaluation exactly; a nonzero one raises the tracking error)."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import robustness as rb

from seamgen.units import DEG, MM


def test_parse_disturb_reads_every_key():
    assert rb.parse_disturb("joint_noise_deg=0.05, body_offset_mm=2,seam_noise_mm=0.3") == {
        "joint_noise_deg": 0.05, "body_offset_mm": 2.0, "seam_noise_mm": 0.3}
    assert rb.parse_disturb("body_offset_mm=0") == {"body_offset_mm": 0.0}


@pytest.mark.parametrize("text, words", [
    ("joint_noise=0.05", ["'joint_noise'", "joint_noise_deg"]),
    ("body_offset_mm=-1", ["body_offset_mm", ">= 0"]),
    ("seam_noise_mm=abc", ["seam_noise_mm", "not a number"]),
    ("seam_noise_mm", ["seam_noise_mm", "magnitude"]),
    ("seam_noise_mm=1,seam_noise_mm=2", ["twice"]),
    ("", ["empty"]),
])
def test_parse_disturb_names_the_bad_part(text, words):
    with pytest.raises(rb.DisturbError) as e:
        rb.parse_disturb(text)
    assert all(w in str(e.value) for w in words)


def test_a_bad_key_exits_2_naming_it(capsys):
    assert rb.main(["--disturb", "joint_noise_deg=0.02", "--disturb", "thermal_mm=1"]) == 2
    err = capsys.readouterr().err
    assert "'thermal_mm'" in err and "unknown disturbance" in err


@pytest.fixture
def plate(plate_cell):
    from seamgen.plan.stage import make_scene
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, plate_cell / "cell.yaml")
    scene = make_scene(wc)
    return wc, scene, rb.open_loop_paths(wc, "naive", scene)


def _tracking(wc, scene, qs):
    m, g, _ = rb.evaluate_paths(wc, scene, qs, "naive")
    return m, g


def test_zero_magnitude_is_the_undisturbed_evaluation_and_nonzero_raises_tracking(plate):
    from seamgen.plan.stage import make_scene

    wc, scene, qs = plate
    ref, ref_g = _tracking(wc, scene, qs)
    assert all(ref_g.values()) and ref["tracking_error_mm"]["max"] < 0.01

    # joint noise (vibration): the planned path plus N(0, sigma) per joint and sample
    same, _ = _tracking(wc, scene, rb.jitter(qs, 0.0, rb.rng_for(0, "joint_noise_deg", 0.0)))
    assert same == ref
    noisy, g = _tracking(wc, scene, rb.jitter(qs, 0.05 * DEG, rb.rng_for(0, "joint_noise_deg", 0.05)))
    assert noisy["tracking_error_mm"]["max"] > ref["tracking_error_mm"]["max"] + 0.3
    assert not g["tracking"]  # 0.05 deg on a 1 m arm is more than the 0.5 mm tolerance

    # body offset after planning: the path of the nominal body against the moved one
    d = 2 * MM * rb.offset_direction(rb.rng_for(0, "body_offset_mm", 2.0))
    for vec, expect in ((np.zeros(3), None), (d, 2.0)):
        wc2 = rb.offset_workcell(wc, vec)
        m, _ = _tracking(wc2, make_scene(wc2), qs)
        if expect is None:
            assert m == ref
        else:  # a pure translation: every sample misses by the offset
            assert abs(m["tracking_error_mm"]["max"] - expect) < 0.01
            assert abs(m["tracking_error_mm"]["mean"] - expect) < 0.01

    # seam noise: planned on the measured seam, evaluated on the true one
    zero = rb.noisy_seam(wc, 0.0, rb.rng_for(0, "seam_noise_mm", 0.0))
    m, _ = _tracking(wc, scene, rb.open_loop_paths(zero, "naive", scene))
    assert m == ref
    meas = rb.noisy_seam(wc, 0.3 * MM, rb.rng_for(0, "seam_noise_mm", 0.3))
    assert np.allclose(meas.legs[0].s, wc.legs[0].s)
    m, _ = _tracking(wc, scene, rb.open_loop_paths(meas, "naive", scene))
    assert m["tracking_error_mm"]["max"] > 0.3


def test_jittered_env_is_the_plain_env_at_zero_and_displaces_the_executed_path(plate):
    """The closed-loop joint noise: after every step the robot state is displaced and the
    rollout's executed path (history_q) is the displaced one; the tracker sees it and
    pulls back, so the error does not build up."""
    from seamgen.rl.config import EnvConfig
    from seamgen.rl.env import SeamEnv, start_configs
    from seamgen.rl.rollout import joint_path, run_episode, zero_policy

    wc, scene, _ = plate
    cfg = EnvConfig(clearance_backend="fcl")
    env = SeamEnv(wc, start_configs(wc, scene, cfg), cfg, scene=scene)
    leg = wc.legs[0]
    plain = joint_path(leg, run_episode(env, zero_policy, 0))
    zero = joint_path(leg, run_episode(rb.JitteredEnv(env, 0.0, rb.rng_for(0, "joint_noise_deg", 0.0)), zero_policy, 0))
    assert np.array_equal(plain, zero)
    sigma = 0.05 * DEG
    ro = run_episode(rb.JitteredEnv(env, sigma, rb.rng_for(0, "joint_noise_deg", 0.05)), zero_policy, 0)
    noisy = joint_path(leg, ro)
    ref, _ = _tracking(wc, scene, [plain])
    m, _ = _tracking(wc, scene, [noisy])
    assert m["tracking_error_mm"]["max"] > ref["tracking_error_mm"]["max"] + 0.3
    # a deadbeat tracker: each sample is off by about one step's noise (max of ~360 draws
    # ~3 sigma), not by a random walk (~sqrt(60) sigma = 7.7 sigma over the 60 steps)
    assert 1.5 * sigma < np.abs(noisy - plain).max() < 5 * sigma
