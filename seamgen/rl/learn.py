"""`seamgen learn` as a function: roll out a generalist zero-shot and fine-tune it, train a
cell from scratch, or load a policy; then roll out and evaluate (docs/learn.md). A cell with
several `seams:` entries is then ordered as `seamgen plan` orders it (docs/order.md): the
final policy is rolled out again on the reversed seams and plan.sequence.sequence_seams
chooses the order and directions with the shortest cycle."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from seamgen.errors import PolicyError
from seamgen.plan.sequence import ORDERS
from seamgen.rl.config import TrainConfig
from seamgen.rl.env import SeamEnv, start_configs
from seamgen.rl.rollout import sb3_policy
from seamgen.rl.train import MODEL, VECNORM, Progress, train

FINE_TUNE_BUDGET_S = 60.0  # wall seconds of a fine-tune from a generalist (seamgen learn --budget-s)
FINE_TUNE_STEPS_PER_S = 20_000  # above what 2 cores train (~4-7k steps/s): the wall budget binds first
# the clearance features of a generalist's zero-shot rollout: FCL's exact distances (~2 ms a
# step) instead of the body's distance field, which takes 2-7 s to build on a body never seen
# and pays off only for training's batches (docs/learn.md "Zero-shot")
ZERO_SHOT_CLEARANCE = "fcl"
# other starts a failed zero-shot rollout tries per leg (another IK branch, turn of A4 / A6 or
# nozzle rotation: a start that runs into a joint limit is the generalist's commonest miss;
# each try is one rollout, ~0.2-0.6 s) before the fine-tune
ZERO_SHOT_STARTS = 8


@dataclass
class LearnOutcome:
    metrics: dict
    gates: dict[str, bool]
    trajectory: dict
    bundle_dir: Path  # the policy bundle to copy into RUN/policy
    train: dict
    workcell: object = None  # the workcell with its seams in the chosen order (write its cell into the run)

    @property
    def ok(self) -> bool:
        return all(self.gates.values())


def checkpoint_dir(out: Path, explicit_out: bool, wc, cfg: TrainConfig) -> Path:
    """Where a run keeps its checkpoints: next to an explicit --out folder (.NAME.ckpt), or
    for the default timestamped run folder under seamgen-runs/ keyed by the cell inputs and
    the settings, so that `--resume` finds it without knowing the run's name."""
    import hashlib

    from seamgen.rl.bundle import input_hashes

    if explicit_out:
        return out.parent / f".{out.name}.ckpt"
    key = hashlib.sha256(json.dumps([input_hashes(wc), cfg.model_dump(mode="json", exclude={"timesteps"})],
                                    sort_keys=True).encode()).hexdigest()[:16]
    return out.parent / f".learn-{key}.ckpt"


def learn(wc, cfg: TrainConfig, ckpt_dir: Path, load=None, init_from=None, resume: bool = False,
          force: bool = False, progress: Progress | None = None, tensorboard=None, generalist: bool = False,
          budget_s: float = FINE_TUNE_BUDGET_S, note: Callable[[str], None] = lambda s: None,
          order: str = "auto") -> LearnOutcome:
    """`seamgen learn` as a function. load / init_from: paths of policy bundles or run
    folders. generalist (the CLI's default, without load / init_from / resume): first a
    zero-shot rollout of the generalist that fits the robot and tool, then, if a gate
    fails, a fine-tune from it bounded by budget_s wall seconds; no generalist fits: from
    scratch (`note` says why). The caller writes the run folder (with bundle_dir as
    policy/) and may then remove ckpt_dir. metrics["train"]["source"] is zero-shot,
    fine-tune, scratch or load. order (plan.sequence.ORDERS): the seam order and directions
    of a cell with several `seams:` entries, chosen as `seamgen plan` chooses them with the
    final policy rolled out on the reversed seams ("as-given": the file order); the
    outcome's `workcell` has the seams in that order."""
    from seamgen.plan.common import check_reachable
    from seamgen.plan.stage import make_scene
    from seamgen.rl.bundle import check_inputs, load_bundle
    from seamgen.rl.generalist import check_generalist, find_generalist, is_generalist

    if order not in ORDERS:
        raise ValueError(f"unknown seam order {order!r} (one of {', '.join(ORDERS)})")
    bundle = load_bundle(load) if load is not None else None
    if bundle is not None:  # a policy that does not fit is refused before anything is built
        if is_generalist(bundle):
            check_generalist(bundle, wc)
        else:
            check_inputs(bundle, wc, force)
    check_reachable(wc)
    scene = make_scene(wc)
    if bundle is not None:
        out, figures, roll = _zero_shot(wc, scene, bundle)
        figures.update(source="load", loaded=str(bundle.path), timesteps=0 if is_generalist(bundle)
                       else figures.get("timesteps"))
        return _outcome(wc, scene, out, roll, order, figures, bundle.path)
    if generalist and init_from is None and not resume:
        g, why = find_generalist(wc)
        if g is None:
            note(f"{why}: training from scratch")
        else:
            out, figures, roll = _zero_shot(wc, scene, g)
            if out.ok:
                note(f"zero-shot: generalist {g.path.name!r} passed every gate without training")
                return _outcome(wc, scene, out, roll, order, {**figures, "source": "zero-shot", "timesteps": 0},
                                g.path)
            failed = [f"seam {s['id']}: {s['reason']}" for s in out.metrics["seams"] if not s["ok"]]
            tried = figures.get("starts_tried")
            note(f"zero-shot: generalist {g.path.name!r} failed ({'; '.join(failed) or 'gates'}); fine-tuning it "
                 f"for at most {budget_s:g} s")
            # the wall budget bounds it, not a step count: it stops at the first evaluation that
            # passes the gate (until_gate) or at budget_s, whichever comes first
            steps = max(cfg.timesteps, int(budget_s * FINE_TUNE_STEPS_PER_S))
            ft = TrainConfig.model_validate({**g.meta["config"], "timesteps": steps, "seed": cfg.seed,
                                             "eval_every": cfg.eval_every, "checkpoint_every": cfg.checkpoint_every})
            out, figures, bundle_dir, roll = _train_and_roll(wc, scene, ft, ckpt_dir, g, False, progress,
                                                             tensorboard, budget_s, until_gate=True)
            figures.update(source="fine-tune", policy=_policy_ref(g), zero_shot_failed=failed,
                           zero_shot_starts_tried=tried)
            return _outcome(wc, scene, out, roll, order, figures, bundle_dir)
    init = None
    if init_from is not None:
        init = load_bundle(init_from)
        if init.meta["spec"]["action"] != cfg.env.action:
            raise PolicyError(f"--init-from policy uses the {init.meta['spec']['action']!r} action, this run "
                              f"{cfg.env.action!r}", init.path)
    out, figures, bundle_dir, roll = _train_and_roll(wc, scene, cfg, ckpt_dir, init, resume, progress, tensorboard,
                                                     None)
    figures["source"] = "fine-tune" if init is not None else "scratch"
    return _outcome(wc, scene, out, roll, order, figures, bundle_dir)


def _policy_ref(bundle) -> dict:
    from seamgen.rl.bundle import WEIGHTS

    return {"name": bundle.path.name, "sha256": bundle.meta.get("files", {}).get(WEIGHTS)}


def _zero_shot(wc, scene, bundle):
    """Roll a finished policy out on the cell (no training): (RolloutOutcome, train figures,
    `_policy_legs` of the policy)."""
    from seamgen.rl.bundle import check_spaces, load_policy
    from seamgen.rl.generalist import is_generalist
    from seamgen.rl.rollout import rollout

    generalist = is_generalist(bundle)
    env_cfg = TrainConfig.model_validate(bundle.meta["config"]).env
    if generalist:  # a body it never saw: FCL's exact clearance, no distance field to build
        env_cfg = env_cfg.model_copy(update={"clearance_backend": ZERO_SHOT_CLEARANCE})
    starts = start_configs(wc, scene, env_cfg)
    env = SeamEnv(wc, starts, env_cfg, scene=scene)
    check_spaces(bundle, env)
    model, vecnorm = load_policy(bundle)
    policy = sb3_policy(model, vecnorm)
    out = rollout(wc, env, scene, policy)
    figures = {**bundle.meta.get("train", {}), "policy": _policy_ref(bundle)}
    if generalist and not out.ok:
        out, figures["starts_tried"] = _other_starts(wc, scene, env_cfg, policy, starts, out)
    return out, figures, _policy_legs(scene, env_cfg, policy)


def _other_starts(wc, scene, env_cfg, policy, starts, out):
    """A zero-shot rollout that failed, tried again from other starts (`start_alternatives`,
    at most ZERO_SHOT_STARTS per leg) on every leg that failed; the first start whose
    rollout passes that leg's evaluation is kept. Returns (the rollout of the starts kept,
    per failed leg the number of other starts rolled out)."""
    from seamgen.plan.evaluate import evaluate_leg, first_failure
    from seamgen.rl.env import start_alternatives
    from seamgen.rl.rollout import joint_path, rollout, run_episode, stop_reason

    starts, tried, changed = list(starts), {}, False
    for k, (leg, seam) in enumerate(zip(wc.legs, out.metrics["seams"])):
        if seam["ok"]:
            continue
        tried[leg.id] = 0
        for alt in start_alternatives(wc, scene, env_cfg, k, starts[k], ZERO_SHOT_STARTS):
            tried[leg.id] += 1
            trial = starts[:k] + [alt] + starts[k + 1:]
            ro = run_episode(SeamEnv(wc, trial, env_cfg, scene=scene), policy, k)
            if not stop_reason(ro) and first_failure(evaluate_leg(wc, scene, leg, joint_path(leg, ro)), wc) is None:
                starts, changed = trial, True
                break
    if not changed:  # no other start passed: the first rollout stands
        return out, tried
    # the legs' rollouts are deterministic: this one has each leg that passed above pass again
    return rollout(wc, SeamEnv(wc, starts, env_cfg, scene=scene), scene, policy), tried


def _train_and_roll(wc, scene, cfg: TrainConfig, ckpt_dir: Path, init, resume: bool, progress, tensorboard,
                    budget_s: float | None, until_gate: bool = False):
    from seamgen.rl.bundle import check_spaces, load_bundle, load_policy, make_meta, save_bundle
    from seamgen.rl.rollout import rollout

    starts = start_configs(wc, scene, cfg.env)
    env = SeamEnv(wc, starts, cfg.env, scene=scene)
    if init is not None:
        check_spaces(init, env)
    res = train(wc, scene, starts, cfg, ckpt_dir, resume=resume, init_from=init, progress=progress,
                tensorboard=tensorboard, budget_s=budget_s, until_gate=until_gate)
    figures = res.figures()
    # the bundle records the inputs of the cell as given (file order): `--load RUN` on that cell
    meta = make_meta(wc, env, cfg, starts, cfg.seed, figures)
    bundle_dir = save_bundle(Path(ckpt_dir) / "bundle", res.best_dir / MODEL, res.best_dir / VECNORM, meta)
    # the run's path is what its policy/ gives (`--load RUN` and regress act the same way)
    policy = sb3_policy(*load_policy(load_bundle(bundle_dir)))
    out = rollout(wc, env, scene, policy)
    return out, figures, bundle_dir, _policy_legs(scene, cfg.env, policy)


def _policy_legs(scene, env_cfg, policy):
    """plan_legs(wc) -> LegPlans for plan.sequence.sequence_seams: the policy rolled out on
    every leg of wc (its own start configurations, an env with the same settings) as
    rollout.rollout rolls it out; a leg where the policy stopped early has a reason."""
    from seamgen.plan.common import LegPlan
    from seamgen.rl.rollout import joint_path, run_episode, stop_reason

    def plan_legs(wc) -> list:
        env = SeamEnv(wc, start_configs(wc, scene, env_cfg), env_cfg, scene=scene)
        plans = []
        for k, leg in enumerate(wc.legs):
            ro = run_episode(env, policy, k)
            plans.append(LegPlan(leg.id, joint_path(leg, ro), stop_reason(ro)))
        return plans

    return plan_legs


def _outcome(wc, scene, out, plan_legs, order: str, figures: dict, bundle_dir: Path) -> LearnOutcome:
    """The outcome of the final rollout `out`; with several `seams:` entries, in the order and
    directions sequence_seams chooses (metrics and gates recomputed as plan.stage.plan does)."""
    from seamgen.plan.evaluate import gates, metrics
    from seamgen.plan.sequence import sequence_seams
    from seamgen.plan.stage import trajectory_arrays

    reasons = {s["id"]: s["reason"] for s in out.metrics["seams"]}
    wc, evals, reasons, program = sequence_seams(wc, scene, plan_legs, list(out.evals), reasons, order)
    if program is None:  # one entry: nothing to order, the rollout's figures as they are
        m, g = dict(out.metrics), out.gates
    else:
        m = metrics(wc, evals, out.metrics["planner"], reasons)
        m["program"] = program
        g = gates(wc, m)
        m["gates"] = g
    m["train"] = figures
    return LearnOutcome(m, g, trajectory_arrays(evals), bundle_dir, figures, wc)
