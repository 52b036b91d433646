"""The batched environment against the scalar reference: same observations, rewards,
terminations and resets for the same seeds and actions; SB3 trains on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from seamgen.rl.batch import BatchSeamEnv, Tracks
from seamgen.rl.config import EnvConfig
from seamgen.rl.env import SeamEnv, SeamTrack, start_configs
from seamgen.workcell import load_workcell

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """wheel_arch with a second, shorter seam (the last half of the arch, reversed): two
    legs, so resets draw a leg from each env's random stream; a lance near the lip keeps the
    clearance terms live."""
    from seamgen.plan.stage import make_scene

    src = ROOT / "cells" / "wheel_arch"
    d = tmp_path_factory.mktemp("wheel2")
    lines = (src / "seam.csv").read_text().splitlines()
    head = [i for i, line in enumerate(lines) if line.startswith("x,")][0]
    rows = lines[head + 1:]
    half = [r.rsplit(",", 1)[0] + ",2" for r in rows[len(rows) // 2:][::-1]]
    (d / "seam2.csv").write_text("\n".join([lines[head]] + half) + "\n")
    text = (src / "cell.yaml").read_text()
    text = text.replace("mesh: body.stl", f"mesh: {src / 'body.stl'}")
    text = text.replace("seams: [{file: seam.csv}]", f"seams: [{{file: {src / 'seam.csv'}}}, {{file: seam2.csv}}]")
    (d / "cell.yaml").write_text(text)
    wc = load_workcell(None, None, d / "cell.yaml")
    scene = make_scene(wc)
    return wc, scene, start_configs(wc, scene)


def reference_run(wc, scene, starts, cfg, seeds, actions):
    """What SB3's DummyVecEnv does with SeamEnvs: reset(seed) once, reset() after each end."""
    envs = [SeamEnv(wc, starts, cfg, scene=scene) for _ in seeds]
    obs = [env.reset(seed=int(s))[0] for env, s in zip(envs, seeds)]
    O, R, D, T = [np.array(obs)], [], [], []
    for a in actions:
        row_o, row_r, row_d, row_t = [], [], [], []
        for e, env in enumerate(envs):
            o, r, term, trunc, _ = env.step(a[e])
            done = term or trunc
            row_t.append(o if done else None)
            if done:
                o, _ = env.reset()
            row_o.append(o)
            row_r.append(r)
            row_d.append(done)
        O.append(np.array(row_o))
        R.append(row_r)
        D.append(row_d)
        T.append(row_t)
    return np.array(O), np.array(R), np.array(D), T


def batch_run(wc, scene, starts, cfg, seeds, actions):
    venv = BatchSeamEnv(wc, starts, len(seeds), cfg, scene=scene)
    venv.seed(int(seeds[0]))
    O, R, D, T = [venv.reset()], [], [], []
    for a in actions:
        o, r, d, infos = venv.step(a)
        O.append(o)
        R.append(r)
        D.append(d)
        T.append([info.get("terminal_observation") for info in infos])
    return np.array(O), np.array(R), np.array(D), T


@pytest.mark.parametrize("action,backend,obs", [("residual", "sdf", "v1"), ("cartesian", "sdf", "v1"),
                                                ("residual", "fcl", "v1"), ("residual", "sdf", "v2")])
def test_batched_env_matches_the_scalar_env_for_500_steps(wheel, action, backend, obs):
    """Clearance included: both envs query the same back end (the batched one N
    configurations at a time, the scalar one a single one); v2: the long-seam blocks too."""
    wc, scene, starts = wheel
    assert len(wc.legs) > 1  # resets draw a leg: the per-env random streams are compared too
    cfg = EnvConfig(action=action, start_noise_rad=2e-3, clearance_backend=backend, observation=obs)
    n = 4
    rng = np.random.default_rng(7)
    # small actions keep most episodes alive for a while, with a few failing ones mixed in
    actions = np.clip(rng.normal(0.0, 0.35, (500, n, 6)), -1, 1).astype(np.float32)
    seeds = np.arange(n) + 11
    Or, Rr, Dr, Tr = reference_run(wc, scene, starts, cfg, seeds, actions)
    Ob, Rb, Db, Tb = batch_run(wc, scene, starts, cfg, seeds, actions)
    assert Dr.sum() >= 4, "the run should contain episode ends (resets are part of the comparison)"
    np.testing.assert_array_equal(Db, Dr)
    np.testing.assert_allclose(Rb, Rr.astype(np.float32), rtol=0, atol=1e-9)
    # float32 observations: compare to 1e-9 relative to their float32 resolution
    np.testing.assert_allclose(Ob, Or, rtol=1e-6, atol=1e-9)
    for tr_row, tb_row in zip(Tr, Tb):
        for t_ref, t_b in zip(tr_row, tb_row):
            assert (t_ref is None) == (t_b is None)
            if t_ref is not None:
                np.testing.assert_allclose(t_b, t_ref, rtol=1e-6, atol=1e-9)


def test_float64_state_agrees_to_1e9(wheel):
    """The float32 cast of the observation hides differences below ~1e-7: the joint states
    and the rewards of both envs agree to 1e-9 in float64."""
    wc, scene, starts = wheel
    cfg = EnvConfig(start_noise_rad=0.0)
    env = SeamEnv(wc, starts, cfg, scene=scene)
    env.reset(seed=0, options={"leg": 1, "noise": False})
    venv = BatchSeamEnv(wc, starts, 1, cfg, scene=scene)
    venv.set_options({"leg": 1, "noise": False})
    venv.reset()
    assert venv.leg[0] == 1
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(min(500, len(wc.legs[1].s) - 2)):
        a = np.clip(rng.normal(0, 0.2, 6), -1, 1)
        _, r, term, _, _ = env.step(a)
        venv.step_async(a[None])
        _, rb, _, _ = _raw_step(venv)
        worst = max(worst, float(np.abs(venv.q[0] - env.q).max()))
        assert abs(rb[0] - r) <= 1e-9
        if term:
            break
    assert worst <= 1e-9


def test_joint_accel_term_penalises_a_jerky_step_in_both_envs(wheel):
    """Joint actions: repeating a joint velocity keeps q'(s) (only the spacing of the
    samples varies), reversing it is a jerk: the term is larger for the reversal, 0 on the
    first step, and equal in both envs to 1e-9."""
    wc, scene, starts = wheel
    cfg = EnvConfig(action="joint", start_noise_rad=0.0)
    a = np.array([0.3, -0.2, 0.1, 0.2, -0.1, 0.2])
    got = {}
    for name, second in (("smooth", a), ("jerky", -a)):
        env = SeamEnv(wc, starts, cfg, scene=scene)
        env.reset(seed=0, options={"leg": 0, "noise": False})
        venv = BatchSeamEnv(wc, starts, 1, cfg, scene=scene)
        venv.set_options({"leg": 0, "noise": False})
        venv.reset()
        terms = []
        for act in (a, second):
            info = env.step(act)[4]
            vinfo = venv.step(act[None])[3][0]
            assert abs(info["terms"]["joint_accel"] - vinfo["terms"]["joint_accel"]) <= 1e-9
            terms.append(info["terms"]["joint_accel"])
        assert terms[0] == 0.0
        got[name] = terms[1]
    assert got["jerky"] < 100 * got["smooth"] <= 0.0


def _raw_step(venv):
    """step_wait without the auto-reset's float32 reward cast: the float64 reward."""
    captured = {}
    orig = venv._terms

    def spy(*args):
        t = orig(*args)
        captured["r"] = sum((t[k] for k in t), np.zeros(venv.num_envs))
        return t

    venv._terms = spy
    try:
        out = venv.step_wait()
    finally:
        venv._terms = orig
    return out[0], captured["r"], out[2], out[3]


def test_tracks_match_seam_track_lookups(wheel):
    wc, _, _ = wheel
    tracks = Tracks(wc.legs)
    rng = np.random.default_rng(0)
    for k, leg in enumerate(wc.legs):
        ref = SeamTrack(leg)
        s = np.concatenate([rng.uniform(-0.02, leg.length + 0.06, 50), leg.s[:5], [0.0, leg.length]])
        legs = np.full(len(s), k)
        p, R = tracks.pose(legs, s)
        for j, sj in enumerate(s):
            pr, Rr = ref.pose(float(sj))
            np.testing.assert_allclose(p[j], pr, atol=1e-12)
            np.testing.assert_allclose(R[j], Rr, atol=1e-12)
            v, t = tracks.speed_tangent(legs[j:j + 1], s[j:j + 1])
            assert abs(v[0] - ref.speed(float(sj))) <= 1e-12
            np.testing.assert_allclose(t[0], ref.tangent(float(sj)), atol=1e-12)


def test_ppo_learns_on_the_batched_env(wheel):
    """SB3 sees a VecEnv like any other: a short PPO run goes through rollouts, the
    auto-reset infos and VecNormalize without error and counts every step."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    wc, scene, starts = wheel
    venv = VecNormalize(VecMonitor(BatchSeamEnv(wc, starts, 4, EnvConfig(), scene=scene)))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(512)
    assert model.num_timesteps == 512
    assert len(model.ep_info_buffer) > 0  # episodes ended and were reported by VecMonitor


def test_batch_eval_gives_the_scalar_evaluation(wheel):
    """The training's periodic evaluation on the batched env (all legs at once) reports what
    quick_eval on the scalar env reports."""
    from seamgen.rl.rollout import batch_eval, quick_eval

    wc, scene, starts = wheel
    cfg = EnvConfig()
    gain = np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.5])

    def policy(obs):  # a fixed, state-dependent policy (the first observation block)
        return np.clip(np.tanh(obs[..., :6] * 0.01) + gain, -1, 1).astype(np.float32)

    ref = quick_eval(SeamEnv(wc, starts, cfg, scene=scene), policy)
    got = batch_eval(BatchSeamEnv(wc, starts, len(wc.legs), cfg, scene=scene), policy)
    assert got["failures"] == ref["failures"] and got["complete"] == ref["complete"]
    for k in ("return", "tracking_mean_mm", "tracking_max_mm", "axis_max_deg", "min_clearance_mm"):
        assert abs(got[k] - ref[k]) <= 1e-6 * max(1.0, abs(ref[k])), k
    for k, v in ref["terms"].items():
        assert abs(got["terms"][k] - v) <= 1e-6 * max(1.0, abs(v)), k


def test_v2_observes_the_twist_left_and_the_joint_margins(wheel):
    """The v2 blocks: the twist left equals the frames' own rotation about their axis from
    here to the end (a half-turn frame sequence gives pi), zero at the end; the margins add
    up to each joint's range; the v1 prefix is unchanged."""
    from seamgen.rl.env import SeamEnv, frame_twist
    from seamgen.geometry.rotations import axis_angle_matrix

    R = np.stack([axis_angle_matrix(np.array([0.0, 0.0, 1.0]), a) for a in np.linspace(0, np.pi, 19)])
    np.testing.assert_allclose(frame_twist(R)[-1], np.pi, atol=1e-12)
    np.testing.assert_allclose(frame_twist(R[::-1])[-1], -np.pi, atol=1e-12)
    wc, scene, starts = wheel
    e1 = SeamEnv(wc, starts, EnvConfig(start_noise_rad=0.0), scene=scene)
    e2 = SeamEnv(wc, starts, EnvConfig(start_noise_rad=0.0, observation="v2"), scene=scene)
    o1, _ = e1.reset(seed=3)
    o2, _ = e2.reset(seed=3)
    n, L = wc.chain.n, len(e2.look)
    assert o2.shape[0] == o1.shape[0] + 3 * L + 1 + 2 * n and e2.observation_space.shape == o2.shape
    np.testing.assert_array_equal(o2[:o1.shape[0]], o1)
    tail = o2[o1.shape[0]:]
    axes, left, up, low = tail[:3 * L], tail[3 * L], tail[3 * L + 1:3 * L + 1 + n], tail[3 * L + 1 + n:]
    np.testing.assert_allclose(np.linalg.norm(axes.reshape(L, 3), axis=1), 1.0, atol=1e-5)
    tr = e2.track
    assert left == pytest.approx(np.float32((tr.twist[-1] - tr.twist[0]) / np.pi), abs=1e-6)
    np.testing.assert_allclose(up + low, (wc.chain.upper - wc.chain.lower) / np.pi, rtol=1e-5)
    assert tr.twist_left(tr.length + 0.01) == 0.0
    names = [b[0] for b in e2.observation_layout()]
    assert names[-4:] == ["lookahead_axis_tcp", "twist_left_pi", "joint_margin_upper_pi", "joint_margin_lower_pi"]
