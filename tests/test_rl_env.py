"""The moving-target environment: checkers, seeded replay, the tracker behind the residual
action, reward terms, look-ahead extrapolation, clearance back ends."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from seamgen.rl.config import EnvConfig, RewardWeights
from seamgen.rl.env import SeamEnv, SeamTrack, make_clearance_sim, start_configs
from seamgen.rl.rewards import accel_use, action_rate_term, clearance_penalty, joint_accel_term, saturating, \
    step_reward
from seamgen.units import DEG, MM
from seamgen.workcell import load_workcell

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    from conftest import line_seam, write_plate, write_seam

    d = tmp_path_factory.mktemp("rlplate")
    write_plate(d / "body.stl")
    write_seam(d / "seam.csv", line_seam(n=11, x0=-50.0, x1=50.0))  # 100 mm, 21 samples
    (d / "cell.yaml").write_text(
        "robot: kr16\n"
        "body: {mesh: body.stl, units: mm, xyz_mm: [1000, 0, 500]}\n"
        "tool: {tcp_mm: [0, 0, 250]}\n"
        "seams: [{file: seam.csv}]\n")
    from seamgen.plan.stage import make_scene

    wc = load_workcell(None, None, d / "cell.yaml")
    scene = make_scene(wc)
    return wc, scene, start_configs(wc, scene)


def make_env(plate, **cfg):
    wc, scene, starts = plate
    return SeamEnv(wc, starts, EnvConfig(**cfg), scene=scene)


def test_env_passes_the_gymnasium_and_sb3_checkers(plate):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    for action in ("residual", "cartesian", "joint"):
        env = make_env(plate, action=action)
        gym_check(env, skip_render_check=True)
        sb3_check(env, warn=False)


def test_seeded_replay_is_identical(plate):
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (25, 6)).astype(np.float32)

    def run(seed):
        env = make_env(plate)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rewards = []
        for a in actions:
            obs, r, term, _, _ = env.step(a)
            out.append(obs)
            rewards.append(r)
            if term:
                obs, _ = env.reset()
                out.append(obs)
        return np.array(out), np.array(rewards)

    o1, r1 = run(7)
    o2, r2 = run(7)
    o3, _ = run(8)
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert not np.array_equal(o1[0], o3[0])  # the start noise follows the seed


def test_zero_residual_is_the_tracker_and_steps_one_sample(plate):
    env = make_env(plate)
    leg = env.wc.legs[0]
    obs, _ = env.reset(options={"noise": False})
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    dist, axis, total = [], [], 0.0
    while True:
        obs, r, term, trunc, info = env.step(np.zeros(6))
        dist.append(info["distance"])
        axis.append(info["axis_error"])
        total += r
        if term:
            break
    assert info["is_success"] and info["failure"] == ""
    assert len(dist) == len(leg.s) - 1
    assert np.allclose(env.history_s, leg.s)
    assert max(dist) < 1e-3 * MM and max(axis) < 1e-3 * DEG
    assert total == pytest.approx(len(dist) * RewardWeights().alive, abs=0.05)


def test_residual_spin_turns_about_the_nozzle_axis_only(plate):
    env = make_env(plate)
    env.reset(options={"noise": False})
    spin0 = env.spin
    a = np.zeros(6)
    a[5] = 1.0
    for _ in range(5):
        _, _, term, _, info = env.step(a)
    assert not term
    assert env.spin - spin0 == pytest.approx(5 * env.cfg.scales.residual_spin_rad_s * env.dt, rel=1e-6)
    assert info["distance"] < 1e-3 * MM and info["axis_error"] < 1e-3 * DEG
    _, R = env.track.pose(env.s)
    assert env._measured_spin(R) == pytest.approx(np.arctan2(np.sin(env.spin), np.cos(env.spin)), abs=1e-5)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_a_start_at_half_a_turn_can_spin_either_way(plate, direction):
    """On the full-turn range -180°..180° a start at +180° is the pose at -180°: the
    residual spin wraps instead of being clipped at the end it happens to land on."""
    env = make_env(plate, start_spin_deg=180.0)
    env.reset(options={"noise": False})
    spin0 = env.spin
    a = np.zeros(6)
    a[5] = direction
    for _ in range(5):
        env.step(a)
    turned = np.angle(np.exp(1j * (env.spin - spin0)))
    assert turned == pytest.approx(direction * 5 * env.cfg.scales.residual_spin_rad_s * env.dt, rel=1e-6)


def test_start_spins_hold_half_a_turn_once():
    from seamgen.rl.env import start_spins

    full = start_spins(-np.pi, np.pi, 10 * DEG)
    assert len(full) == 36 and np.isclose(np.abs(full), np.pi).sum() == 1 and abs(full[0]) < 1e-9
    part = start_spins(-90 * DEG, 90 * DEG, 10 * DEG)
    assert len(part) == 19 and np.isclose(part, 90 * DEG).any() and np.isclose(part, -90 * DEG).any()


def test_start_alternatives_are_other_clear_starts_apart_from_each_other_in_cost_order(plate):
    """What a failed zero-shot rollout tries: reaching the first reference pose at their
    nozzle rotation, clear, none within ALT_APART_RAD of the default start or of one before
    it, in order of joint time from home (the default start being the cheapest)."""
    from seamgen.rl.env import ALT_APART_RAD, Start, _home_cost, start_alternatives

    wc, scene, starts = plate
    cfg = EnvConfig()
    alts = start_alternatives(wc, scene, cfg, 0, starts[0], 6)
    assert 2 <= len(alts) <= 6 and all(isinstance(a, Start) for a in alts)
    Q = np.array([starts[0].q] + [a.q for a in alts])
    for i in range(len(Q)):
        assert all(np.max(np.abs(Q[i] - Q[j])) >= ALT_APART_RAD - 1e-12 for j in range(i))
    cost = _home_cost(wc, Q)
    assert np.all(np.diff(cost) >= -1e-12)
    assert np.all(np.asarray(scene.clearance_batch(Q)[0]) >= cfg.start_clearance_mm * MM)
    leg = wc.legs[0]
    for a in alts:
        T = wc.chain.fk(a.q)
        R = leg.frames[0][:3, :3] @ np.array([[np.cos(a.spin), -np.sin(a.spin), 0], [np.sin(a.spin), np.cos(a.spin), 0],
                                              [0, 0, 1.0]])
        assert np.linalg.norm(T[:3, 3] - leg.frames[0][:3, 3]) < 1e-5 and np.abs(T[:3, :3] - R).max() < 1e-5
    assert len(start_alternatives(wc, scene, cfg, 0, starts[0], 1)) == 1


def test_tilt_residual_is_bounded(plate):
    env = make_env(plate)
    env.reset(options={"noise": False})
    a = np.array([0, 0, 0, 1.0, 1.0, 0])
    for _ in range(12):
        _, _, term, _, info = env.step(a)
    tmax = env.cfg.scales.tilt_max_deg * DEG
    assert np.linalg.norm(env.tilt) == pytest.approx(tmax)
    assert info["axis_error"] == pytest.approx(tmax, abs=0.01 * DEG)


def test_cartesian_zero_action_stands_still_and_drifts_out(plate):
    env = make_env(plate, action="cartesian")
    env.reset(options={"noise": False})
    q0 = env.q.copy()
    for k in range(10):
        _, r, term, _, info = env.step(np.zeros(6))
        if term:
            break
    assert np.allclose(env.q, q0)
    assert info["failure"] == "drift" and info["terms"]["terminal"] == RewardWeights().terminal
    assert info["distance"] > env.cfg.drift_mm * MM


def test_joint_action_is_a_joint_velocity(plate):
    env = make_env(plate, action="joint")
    env.reset(options={"noise": False})
    q0 = env.q.copy()
    a = np.array([0.5, -0.5, 0, 0, 0, 1.0])
    env.step(a)
    dt = (env.track.s[1] - env.track.s[0]) / env.track.speed(0.0)
    assert np.allclose(env.q - q0, a * env.cfg.scales.joint_rad_s * dt)


def test_lookahead_extrapolates_past_the_seam_end(plate):
    tr = SeamTrack(plate[0].legs[0])
    p, R = tr.pose(tr.length + 0.01)
    assert np.allclose(p, tr.P[-1] + 0.01 * tr.t_end) and np.allclose(R, tr.R[-1])
    mid = 0.5 * (tr.s[3] + tr.s[4])
    p, R = tr.pose(mid)
    assert np.allclose(p, 0.5 * (tr.P[3] + tr.P[4]))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_reward_terms_are_pure_functions():
    w = RewardWeights()
    assert clearance_penalty(np.array([0.02, 0.0075, 0.0, -0.003]), 0.015).tolist() == pytest.approx([0, 0.25, 1.0, 1.44])
    assert action_rate_term(np.ones(6), np.zeros(6), 0.1) == pytest.approx(-0.6)
    r, terms = step_reward(w, 0.5 * MM, 1.0 * DEG, np.array([0.0075]), 0.015, np.zeros(6), np.zeros(6), False)
    assert saturating(0.5, 1.0) == pytest.approx(1 / 3) and saturating(1e6, 1.0) < 1.0 and saturating(3.0, 0) == 3.0
    assert terms == pytest.approx({"alive": w.alive, "distance": -w.distance * saturating(0.5, w.distance_knee_mm),
                                   "axis": -w.axis * saturating(1.0, w.axis_knee_deg),
                                   "clearance": -0.25 * w.clearance, "action_rate": 0.0, "joint_accel": 0.0,
                                   "terminal": 0.0})
    assert r == pytest.approx(sum(terms.values()))
    r, terms = step_reward(w, 0.0, 0.0, np.array([1.0]), 0.015, np.zeros(6), np.zeros(6), True)
    assert terms["alive"] == 0 and r == w.terminal


def test_clearance_backends_agree(plate):
    wc, scene, starts = plate
    env = make_env(plate)
    bullet = make_clearance_sim(wc, env.cap, env.margin, "bullet")
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(8):
            env.step(rng.uniform(-1, 1, 6))
            bullet.set_state(env.q, env.flange)
            a, b = bullet.query(), env.clear
            # the nozzle is contact-only on the FCL side; everything else is a distance
            assert np.allclose(a.distance[1:], b.distance[1:], atol=0.05 * MM)
    finally:
        bullet.close()


def test_only_seamgen_sim_imports_pybullet():
    for path in (ROOT / "seamgen").rglob("*.py"):
        if path.parent.name == "sim":
            continue
        tree = ast.parse(path.read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not any(n.split(".")[0] == "pybullet" for n in names), path


def test_joint_accel_term_is_the_acceleration_use_at_the_process_speed():
    """q''(s) = 2 rad/m² on joint 1 at 0.1 m/s against 0.04 rad/s²: use 0.5; a step that keeps
    the last step's q'(s) costs nothing, one that reverses it costs more than one that bends."""
    acc = np.full(6, 0.04)
    prev = np.zeros(6)
    now = np.zeros(6)
    now[0] = 0.01  # q'(s) changed by 0.01 rad/m over 5 mm
    use = accel_use(prev, now, 0.005, 0.1, acc)
    assert use[0] == pytest.approx(0.5) and np.all(use[1:] == 0)
    w = RewardWeights().joint_accel
    assert joint_accel_term(use, w) == pytest.approx(-w * 0.25)
    d = np.full(6, 0.2)
    smooth, bend, reverse = (joint_accel_term(accel_use(d, x, 0.005, 0.1, acc), 1.0) for x in (d, 0.5 * d, -d))
    assert smooth == 0.0 and reverse < bend < 0
    r0, t0 = step_reward(RewardWeights(), 0.0, 0.0, np.array([1.0]), 0.015, np.zeros(6), np.zeros(6), False, use)
    assert t0["joint_accel"] == pytest.approx(-w * 0.25) and r0 == pytest.approx(sum(t0.values()))
