"""seamgen pretrain: the task mix env, the curriculum draw, a tiny generalist trained,
resumed and written as a bundle, and the CLI's refusals (exit 2, one line)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import run_cli

# a tiny budget: 8 envs (4 per task) x 16 steps = 128-step rollouts, rounds of 256 steps
TINY = {"families": ("panel", "ditch"), "train_per_family": 1, "val_per_family": 1, "tasks_per_round": 2,
        "round_steps": 256, "eval_every_rounds": 1,
        "train": {"ppo": {"n_envs": 8, "n_steps": 16, "batch_size": 64, "n_epochs": 2}}}


@pytest.fixture(scope="module")
def built():
    """The tiny pool's train tasks, built with 4 envs each."""
    from seamgen.rl.config import PretrainConfig
    from seamgen.pretrain import build_task
    from seamgen.tasks.pool import pool

    cfg = PretrainConfig.model_validate({**TINY, "timesteps": 512})
    tasks, _ = pool(list(cfg.families), "train", 1)
    return cfg, [build_task(t, cfg, 4) for t in tasks]


def test_the_mix_steps_each_task_as_it_would_step_alone(built):
    """Two tasks in one TaskMixEnv give, env for env, the observations, rewards and ends of
    the two BatchSeamEnvs stepped on their own with the same seeds and actions."""
    from seamgen.rl.batch import BatchSeamEnv
    from seamgen.rl.taskmix import TaskMixEnv

    cfg, tasks = built
    alone = [BatchSeamEnv(t.wc, t.env.starts, 4, cfg.train.env, clearance=t.env.clearance) for t in tasks]
    mix = TaskMixEnv([t.env for t in tasks])
    assert mix.num_envs == 8
    mix.seed(5)
    for k, e in enumerate(alone):
        e.seed(5 + 4 * k)
    o_mix = mix.reset()
    o_alone = np.concatenate([e.reset() for e in alone])
    np.testing.assert_array_equal(o_mix, o_alone)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(400):
        a = rng.uniform(-1, 1, (8, 6)).astype(np.float32)
        o1, r1, d1, i1 = mix.step(a)
        parts = [e.step(a[4 * k:4 * k + 4]) for k, e in enumerate(alone)]
        np.testing.assert_array_equal(o1, np.concatenate([p[0] for p in parts]))
        np.testing.assert_array_equal(r1, np.concatenate([p[1] for p in parts]))
        np.testing.assert_array_equal(d1, np.concatenate([p[2] for p in parts]))
        infos = [i for p in parts for i in p[3]]
        for x, y in zip(i1, infos):
            assert ("terminal_observation" in x) == ("terminal_observation" in y)
        ends += int(d1.sum())
    assert ends > 0  # random actions end episodes: the auto-resets were compared too


def test_a_mix_refuses_tasks_of_other_spaces_or_sizes(built):
    from seamgen.rl.taskmix import TaskMixEnv

    _, tasks = built
    mix = TaskMixEnv([t.env for t in tasks])
    with pytest.raises(ValueError, match="envs"):
        mix.set_tasks([tasks[0].env])


def test_the_curriculum_starts_from_the_shortest_seams_and_is_seeded():
    from types import SimpleNamespace

    from seamgen.rl.config import PretrainConfig
    from seamgen.pretrain import draw

    pool = [SimpleNamespace(name=f"t{k}", length_m=float(k + 1)) for k in range(10)]
    cfg = PretrainConfig(tasks_per_round=2, round_steps=1000, timesteps=10_000, curriculum_start=0.3,
                         curriculum_full=0.5)
    first = [draw(pool, cfg, r) for r in range(3)]
    assert all(set(d) <= {0, 1, 2} for d in first[:1])  # round 0: the shortest 30 %
    assert draw(pool, cfg, 1) == draw(pool, cfg, 1)  # seeded by (seed, round)
    late = {k for r in range(5, 10) for k in draw(pool, cfg, r)}
    assert max(late) > 5  # after half the budget the whole pool is drawn from
    other = PretrainConfig(tasks_per_round=2, round_steps=1000, timesteps=10_000, seed=1)
    assert [draw(pool, other, r) for r in range(6)] != [draw(pool, cfg, r) for r in range(6)]


@pytest.fixture(scope="module")
def generalist(tmp_path_factory):
    """A tiny generalist: 512 steps, then resumed to 768 (both results), in a folder that
    $SEAMGEN_POLICIES can name."""
    from seamgen.rl.config import PretrainConfig
    from seamgen.pretrain import pretrain

    root = tmp_path_factory.mktemp("policies")
    out, ckpt = root / "tiny-gun", root.parent / ".tiny-gun.ckpt"
    first = pretrain(PretrainConfig.model_validate({**TINY, "timesteps": 512}), out, ckpt)
    meta1 = json.loads((out / "meta.json").read_text())
    second = pretrain(PretrainConfig.model_validate({**TINY, "timesteps": 768}), out, ckpt, resume=True)
    return root, out, first, meta1, second


def test_pretrain_writes_a_generalist_bundle_and_resumes(generalist):
    """The bundle's meta.json holds the generalist block (robot, tool, families, tasks,
    budget, curve, best scores); the resumed run continues from the checkpoint's step
    instead of starting again; the bundle loads and acts."""
    from seamgen.rl.bundle import load_bundle, load_policy

    _, out, first, meta, second = generalist
    assert first.timesteps == 512
    g = meta["generalist"]
    assert g["robot"] == "kr16" and g["tool"] == "gun" and g["families"] == ["panel", "ditch"]
    assert sorted(g["train_tasks"]) == ["ditch-0", "panel-0"] and sorted(g["validation_tasks"]) == ["ditch-10000",
                                                                                                    "panel-10000"]
    assert [c[0] for c in g["curve"]] == [0, 256, 512]  # validated at the start and every round
    assert set(g["best"]["tasks"]) == {"ditch-10000", "panel-10000"}
    assert g["budget"]["timesteps"] == 512 and meta["inputs"] == {}
    assert 0.0 <= g["best"]["pass_rate"] <= 1.0
    assert second.timesteps == 768
    g2 = json.loads((out / "meta.json").read_text())["generalist"]
    assert [c[0] for c in g2["curve"]] == [0, 256, 512, 768]  # the first run's curve kept, no step repeated
    b = load_bundle(out)
    policy, norm = load_policy(b)
    obs = np.zeros((1, b.meta["spec"]["observation_shape"][0]), np.float32)
    a, _ = policy.predict(norm.normalize_obs(obs), deterministic=True)
    assert a.shape == (1, 6)


def _plate(d, extra: str = "", tool: str = "{tcp_mm: [0, 0, 250]}", robot: str = "kr16"):
    from tests.test_learn import short_plate

    short_plate(d)
    text = (d / "cell.yaml").read_text().replace("tool: {tcp_mm: [0, 0, 250]}", f"tool: {tool}")
    (d / "cell.yaml").write_text(text.replace("robot: kr16", f"robot: {robot}") + extra)
    return d / "cell.yaml"


def test_learn_rolls_the_fitting_generalist_out_zero_shot(generalist, tmp_path, monkeypatch):
    root, out, *_ = generalist
    monkeypatch.setenv("SEAMGEN_POLICIES", str(root))
    code, so, err = run_cli(["learn", "--cell", _plate(tmp_path / "c"), "--out", tmp_path / "run"])
    assert code == 0, err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["train"]["source"] == "zero-shot" and m["train"]["timesteps"] == 0
    assert m["train"]["policy"]["name"] == "tiny-gun"
    assert m["train"]["policy"]["sha256"] == json.loads((out / "meta.json").read_text())["files"]["model.safetensors"]
    assert "zero-shot: generalist 'tiny-gun' passed every gate" in err
    assert (tmp_path / "run" / "policy" / "meta.json").is_file()


def test_a_failing_zero_shot_is_fine_tuned_within_its_budget_then_exit_1(generalist, tmp_path, monkeypatch):
    """A clearance the plate cannot give (400 mm): the zero-shot run fails, the fine-tune
    stops at its 3 s wall budget long before its 40,960 steps, and learn exits 1 pointing
    to the search planner."""
    root, *_ = generalist
    monkeypatch.setenv("SEAMGEN_POLICIES", str(root))
    cell = _plate(tmp_path / "c", extra="process: {clearance_mm: 400}\n")
    code, so, err = run_cli(["learn", "--cell", cell, "--budget-s", 3, "--out", tmp_path / "run"])
    assert code == 1, err
    assert "zero-shot: generalist 'tiny-gun' failed" in err and "--planner search" in err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    t = m["train"]
    assert t["source"] == "fine-tune" and t["stopped_at_budget"] and t["budget_s"] == 3.0
    assert 0 < t["timesteps"] < 40_960 and t["zero_shot_failed"]
    assert t["zero_shot_starts_tried"] and all(n >= 1 for n in t["zero_shot_starts_tried"].values())  # other starts first
    assert t["policy"]["name"] == "tiny-gun"


def test_no_fitting_generalist_trains_from_scratch_and_says_so(generalist, tmp_path, monkeypatch):
    root, *_ = generalist
    monkeypatch.setenv("SEAMGEN_POLICIES", str(root))
    cell = _plate(tmp_path / "c", tool="{tcp_mm: [0, 0, 200]}")
    code, so, err = run_cli(["learn", "--cell", cell, "--timesteps", 256, "--out", tmp_path / "run"])
    assert code == 0, err
    assert "no shipped generalist fits this robot and tool" in err and "tcp_mm" not in err
    assert "training from scratch" in err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["train"]["source"] == "scratch" and m["train"]["timesteps"] >= 256


def test_training_settings_ask_for_a_per_cell_training(generalist, tmp_path, monkeypatch):
    """--config (like --profile, --clip, --action, --envs) trains the cell from scratch even
    where a generalist fits, and says so."""
    root, *_ = generalist
    monkeypatch.setenv("SEAMGEN_POLICIES", str(root))
    cell = _plate(tmp_path / "c")
    code, so, err = run_cli(["learn", "--cell", cell, "--timesteps", 256, "--config", tmp_path / "c" / "tiny.yaml",
                             "--out", tmp_path / "run"])
    assert code == 0, err
    assert "--config given: training this cell from scratch" in err and "zero-shot" not in err
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["train"]["source"] == "scratch"


@pytest.mark.parametrize("tool, robot, words", [
    ("{tcp_mm: [0, 0, 200]}", "kr16", ["gun", "TCP [0.0, 0.0, 250.0]", "TCP [0.0, 0.0, 200.0]"]),
    ("{tcp_mm: [0, 0, 250]}", "irb140", ["'kr16'", "'irb140'"]),
])
def test_a_generalist_for_another_robot_or_tool_is_refused_naming_both(generalist, tmp_path, tool, robot, words):
    _, out, *_ = generalist
    code, _, err = run_cli(["learn", "--cell", _plate(tmp_path / "c", tool=tool, robot=robot), "--load", out,
                            "--out", tmp_path / "run"])
    assert code == 2, err
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and "does not fit this cell" in lines[0], err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("args, what", [
    (["--robot", "kr210"], "--robot"),
    (["--tool", "brush"], "--tool"),
    (["--tool", "gun", "--families", "arch"], "--families"),
    (["--families", "panel,hoop"], "--families"),
    (["--tasks-per-round", "3"], "--tasks-per-round"),
])
def test_bad_pretrain_options_are_one_line_exit_2(tmp_path, args, what):
    code, _, err = run_cli(["pretrain", "--out", tmp_path / "p", "--timesteps", 256, *args])
    assert code == 2, err
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and what in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "p").exists()


def test_until_gate_stops_the_training_at_the_first_passing_best_evaluation(tmp_path):
    """A fine-tune trains only until its best evaluation passes the env-side gate
    (`train(..., until_gate=True)`, what learn's fine-tune uses, bounded by its wall budget
    otherwise). On the plate the untrained residual tracker passes at step 0: with
    until_gate the run stops in its first rollout, without it the same run uses its steps."""
    from seamgen.plan.stage import make_scene
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.env import start_configs
    from seamgen.rl.rollout import passes
    from seamgen.rl.train import train
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, _plate(tmp_path / "c"))
    scene = make_scene(wc)
    cfg = TrainConfig.model_validate({"timesteps": 2048, "eval_every": 512, "checkpoint_every": 2048,
                                      "ppo": {"n_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 1}})
    starts = start_configs(wc, scene, cfg.env)
    stop = train(wc, scene, starts, cfg, tmp_path / "a", until_gate=True)
    full = train(wc, scene, starts, cfg, tmp_path / "b")
    assert passes(stop.history[0], wc.cell.process) and stop.best["step"] == 0
    assert stop.stopped_at_gate and stop.timesteps <= cfg.ppo.n_envs * cfg.ppo.n_steps
    assert stop.figures()["stopped_at_gate"] is True
    assert not full.stopped_at_gate and full.timesteps >= cfg.timesteps and "stopped_at_gate" not in full.figures()
