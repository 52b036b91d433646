"""Robustness under disturbances (issue 15): the shipped PPO policy of a cell (closed loop)
against the `naive` and `search` planners (open loop), each disturbance on its own, seeded.
Writes benchmarks/results/robustness.json.

    .venv/bin/python benchmarks/robustness.py [--cells door_inner wheel_arch roof_ditch] [--n 5] [--seed 0]
        [--disturb joint_noise_deg=0.02,body_offset_mm=1,seam_noise_mm=0.1 --disturb joint_noise_deg=0.05,...]
        [--out FILE]
    .venv/bin/python benchmarks/robustness.py --table   # markdown table of the last results

Each --disturb names one magnitude per disturbance (keys below, any subset); repeat it for
more magnitudes. Without --disturb: joint noise 0.02 / 0.05 deg, body offset 1 / 2 mm, seam
noise 0.1 / 0.3 mm. A bad key or value exits 2 naming it.

The disturbances (one at a time; `seed` k of N draws the same numbers for every method):
  joint_noise_deg  vibration during execution: N(0, σ) added to every joint at every seam
      sample. Open loop: the planned joint path plus the noise, evaluated. Closed loop: after
      reset and after every env step the robot's joint state is displaced by the noise
      (`JitteredEnv`, a wrapper of SeamEnv in this file), the policy observes the displaced
      state and the next step starts from it; the displaced states are the executed path.
  body_offset_mm   thermal drift after planning: the body (mesh and the seam on it) is
      translated by |d| = magnitude in a seeded random direction. Open loop: planned on the
      nominal body, evaluated against the offset body's seam and clearance. Closed loop,
      two cases: "no sensor": the policy's targets and clearance model are the nominal
      ones (it has nothing that sees the offset, so its rollout is the nominal one),
      evaluated on the offset body; "seam sensor": a sensor locates the offset seam
      exactly, the policy's targets and its clearance model are the offset body's. The open
      loop planners do not get the sensor (re-planning with it is benchmarks/transfer.py).
  seam_noise_mm    seam-measurement noise: N(0, σ) per axis on the position of every
      resampled seam sample the planners / the policy are given (frame orientations and
      arc lengths kept); every path is evaluated against the true seam.

Per method and disturbance: the increase over the method's own undisturbed path of the
tracking error (max and mean, mm), the change of the min clearance (mm), the pass rate of the
plan gates (`seamgen.gates.PLAN`), the median over seeds. All evaluations are the planners'
own `evaluate_leg` (FCL clearance, self-collision, limits, wrist)."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from transfer import ROOT, _f, _med, closest

from seamgen.units import DEG, MM

CELLS = ("door_inner", "wheel_arch", "roof_ditch")
DISTURBANCES = {"joint_noise_deg": "deg", "body_offset_mm": "mm", "seam_noise_mm": "mm"}
DEFAULT_LEVELS = ({"joint_noise_deg": 0.02, "body_offset_mm": 1.0, "seam_noise_mm": 0.1},
                  {"joint_noise_deg": 0.05, "body_offset_mm": 2.0, "seam_noise_mm": 0.3})
OPEN_LOOP = ("naive", "search")
KIND_INDEX = {k: i for i, k in enumerate(DISTURBANCES)}


class DisturbError(ValueError):
    """A --disturb argument that does not parse; the message names the bad part."""


def parse_disturb(text: str) -> dict[str, float]:
    """"joint_noise_deg=0.05,body_offset_mm=2" -> {key: magnitude}; keys DISTURBANCES,
    magnitudes finite and >= 0."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        key, eq, val = (x.strip() for x in part.partition("="))
        if key not in DISTURBANCES:
            raise DisturbError(f"unknown disturbance {key!r} (known: {', '.join(DISTURBANCES)})")
        if not eq:
            raise DisturbError(f"{key}: give a magnitude, e.g. {key}=1")
        try:
            v = float(val)
        except ValueError:
            raise DisturbError(f"{key}: magnitude {val!r} is not a number") from None
        if not np.isfinite(v) or v < 0:
            raise DisturbError(f"{key}: magnitude {val!r} must be finite and >= 0")
        if key in out:
            raise DisturbError(f"{key} given twice in one --disturb")
        out[key] = v
    if not out:
        raise DisturbError("empty --disturb (give key=magnitude pairs)")
    return out


def rng_for(seed: int, kind: str, magnitude: float) -> np.random.Generator:
    """The draws of seed k for one disturbance and magnitude (the same for every method)."""
    return np.random.default_rng([seed, KIND_INDEX[kind], round(magnitude * 1e6)])


# -- disturbed inputs ------------------------------------------------------------------------
def jitter(qs: list[np.ndarray], sigma_rad: float, rng) -> list[np.ndarray]:
    """Joint paths (one (M, n) array per leg) plus N(0, sigma) per joint and sample."""
    return [q + sigma_rad * rng.standard_normal(q.shape) for q in qs]


def offset_direction(rng) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def offset_workcell(wc, d_m: np.ndarray):
    """The workcell with the body (mesh, seams) translated by d (m, world frame)."""
    from seamgen.workcell import resolve_workcell

    b = wc.cell.body
    xyz = [float(a + v / MM) for a, v in zip(b.xyz_mm, d_m)]
    cell = wc.cell.model_copy(update={"body": b.model_copy(update={"xyz_mm": tuple(xyz)})})
    return resolve_workcell(cell, validate_home=False)


def noisy_seam(wc, sigma_m: float, rng):
    """The workcell as a sensor with N(0, sigma) per axis position noise reports it: every
    resampled seam sample's frame and surface point moved; orientations and arc lengths kept."""
    legs = []
    for leg in wc.legs:
        e = sigma_m * rng.standard_normal((len(leg.s), 3))
        F = leg.frames.copy()
        F[:, :3, 3] += e
        legs.append(dataclasses.replace(leg, frames=F, surface=leg.surface + e))
    return dataclasses.replace(wc, legs=tuple(legs))


# -- evaluation ------------------------------------------------------------------------------
def evaluate_paths(wc, scene, qs: list[np.ndarray], planner: str, stopped: dict | None = None):
    """(metrics, gates, evals) of one joint path per leg of wc (same order), evaluated as
    `plan` evaluates its own paths. stopped: {leg id: reason} of a rollout that ended early."""
    from seamgen.plan.evaluate import evaluate_leg, first_failure, gates, metrics

    evals, reasons = [], {}
    for leg, q in zip(wc.legs, qs):
        ev = evaluate_leg(wc, scene, leg, q)
        fail = first_failure(ev, wc)
        reasons[leg.id] = (stopped or {}).get(leg.id) or (fail[1] if fail else "")
        evals.append(ev)
    m = metrics(wc, evals, planner, reasons)
    g = gates(wc, m)
    return m, g, evals


def row(m: dict, g: dict, evals) -> dict:
    t = m.get("tracking_error_mm") or {}
    return {"ok": bool(all(g.values())), "failed_gates": [k for k, v in g.items() if not v],
            "tracking_max_mm": t.get("max"), "tracking_mean_mm": t.get("mean"),
            "axis_max_deg": (m.get("axis_error_deg") or {}).get("max"),
            "min_clearance_mm": m.get("min_clearance_mm"), "collisions": m.get("collisions"),
            **closest(evals)}


def open_loop_paths(wc, planner: str, scene) -> list[np.ndarray]:
    from seamgen.plan.stage import plan

    out = plan(wc, planner, scene)
    q = {e.leg.id: e.q for e in out.evals}
    missing = [leg.id for leg in wc.legs if leg.id not in q]
    if missing:
        raise RuntimeError(f"{planner} found no path for {missing}")
    return [q[leg.id] for leg in wc.legs]


# -- closed loop -----------------------------------------------------------------------------
class JitteredEnv:
    """A SeamEnv whose robot is displaced by N(0, sigma) per joint after reset and after
    every step (vibration): the observation is of the displaced state, the next step starts
    from it and `history_q` records it (the executed path). sigma 0 is the plain env.
    Uses SeamEnv's state setter `_set_q` (sets joints, TCP, Jacobian, clearance)."""

    def __init__(self, env, sigma_rad: float, rng):
        self.env, self.sigma, self.rng = env, sigma_rad, rng

    def __getattr__(self, name):
        return getattr(self.env, name)

    def _kick(self):
        e = self.env
        if self.sigma > 0:
            e._set_q(e.q + self.sigma * self.rng.standard_normal(e.q.shape))
            e.history_q[-1] = e.q.copy()
        return e._obs()

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        return (self._kick() if self.sigma > 0 else obs), info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return (self._kick() if self.sigma > 0 else obs), r, term, trunc, info


class Policy:
    """A cell's shipped policy bundle, loaded once: rollouts on any (disturbed) workcell."""

    def __init__(self, cell: str):
        from seamgen.rl.bundle import load_bundle, load_policy
        from seamgen.rl.config import TrainConfig
        from seamgen.rl.rollout import sb3_policy

        self.bundle = load_bundle(ROOT / "cells" / cell / "policy")
        self.cfg = TrainConfig.model_validate(self.bundle.meta["config"])
        self.act = sb3_policy(*load_policy(self.bundle))

    def paths(self, wc_given, scene_given, sigma_rad: float = 0.0, rng=None) -> tuple[list[np.ndarray], dict]:
        """Joint paths per leg of a deterministic rollout on the workcell the policy is given
        (its targets and its clearance model), joint noise sigma inside the rollout; and
        {leg id: why the rollout stopped early}."""
        from seamgen.rl.bundle import check_spaces
        from seamgen.rl.env import SeamEnv, start_configs
        from seamgen.rl.rollout import joint_path, run_episode

        env = SeamEnv(wc_given, start_configs(wc_given, scene_given, self.cfg.env), self.cfg.env, scene=scene_given)
        check_spaces(self.bundle, env)
        jenv = JitteredEnv(env, sigma_rad, rng)
        qs, stopped = [], {}
        for k, leg in enumerate(wc_given.legs):
            ro = run_episode(jenv, self.act, k)
            qs.append(joint_path(leg, ro))
            if ro.failure:
                stopped[leg.id] = f"policy stopped at s = {ro.s[-1] / MM:.0f} mm: {ro.failure}"
        env.close()
        return qs, stopped


# -- the benchmark ---------------------------------------------------------------------------
def delta(r: dict, ref: dict) -> dict:
    d = lambda k: None if r[k] is None or ref[k] is None else round(r[k] - ref[k], 4)
    return {"d_tracking_max_mm": d("tracking_max_mm"), "d_tracking_mean_mm": d("tracking_mean_mm"),
            "d_min_clearance_mm": d("min_clearance_mm")}


def run_cell(cell: str, levels: list[dict], n: int, seed0: int, log=print) -> dict:
    from seamgen.plan.stage import make_scene
    from seamgen.workcell import load_workcell

    t0 = time.perf_counter()
    wc = load_workcell(None, None, ROOT / "cells" / cell / "cell.yaml")
    scene = make_scene(wc)
    pol = Policy(cell)
    paths, ref = {}, {}
    for m in OPEN_LOOP:
        paths[m] = open_loop_paths(wc, m, scene)
    paths["policy"], stopped = pol.paths(wc, scene)
    for m in (*OPEN_LOOP, "policy"):
        ref[m] = row(*evaluate_paths(wc, scene, paths[m], m, stopped if m == "policy" else None))
    log(f"{cell} nominal: " + "  ".join(f"{m} {'ok' if r['ok'] else 'FAIL'} {_f(r['tracking_max_mm'], 4)} mm "
                                        f"clear {r['min_clearance_mm']}" for m, r in ref.items()))
    out = {"nominal": ref, "runs": []}
    kinds = [(k, lv[k]) for k in DISTURBANCES for lv in levels if k in lv]
    for kind, mag in kinds:
        for k in range(n):
            seed = seed0 + k
            rng = functools.partial(rng_for, seed, kind, mag)  # the same draws for every method
            res: dict = {}
            t = time.perf_counter()
            if kind == "joint_noise_deg":
                for m in OPEN_LOOP:
                    res[m] = row(*evaluate_paths(wc, scene, jitter(paths[m], mag * DEG, rng()), m))
                qs, st = pol.paths(wc, scene, mag * DEG, rng())
                res["policy"] = row(*evaluate_paths(wc, scene, qs, "ppo", st))
                info = {}
            elif kind == "body_offset_mm":
                d = mag * MM * offset_direction(rng())
                wc_off = offset_workcell(wc, d)
                scene_off = make_scene(wc_off)
                for m in OPEN_LOOP:
                    res[m] = row(*evaluate_paths(wc_off, scene_off, paths[m], m))
                res["policy_no_sensor"] = row(*evaluate_paths(wc_off, scene_off, paths["policy"], "ppo", stopped))
                qs, st = pol.paths(wc_off, scene_off)
                res["policy_seam_sensor"] = row(*evaluate_paths(wc_off, scene_off, qs, "ppo", st))
                info = {"offset_mm": [round(float(v / MM), 4) for v in d]}
            else:
                wc_noisy = noisy_seam(wc, mag * MM, rng())
                for m in OPEN_LOOP:
                    res[m] = row(*evaluate_paths(wc, scene, open_loop_paths(wc_noisy, m, scene), m))
                qs, st = pol.paths(wc_noisy, scene)
                res["policy"] = row(*evaluate_paths(wc, scene, qs, "ppo", st))
                info = {}
            for m, r in res.items():
                r.update(delta(r, ref[m.split("_")[0] if m.startswith("policy") else m]))
            out["runs"].append({"disturbance": kind, "magnitude": mag, "seed": seed, **info,
                                "wall_s": round(time.perf_counter() - t, 2), "methods": res})
            log(f"{cell} {kind}={mag} seed {seed}: " + "  ".join(
                f"{m} {'ok' if r['ok'] else 'FAIL'} +{_f(r['d_tracking_max_mm'], 3)} mm "
                f"clear {_f(r['d_min_clearance_mm'], 2)}" for m, r in res.items())
                + f"  ({time.perf_counter() - t:.1f} s)")
    out["summary"] = summarise(out["runs"])
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def summarise(runs: list[dict]) -> list[dict]:
    """Per disturbance, magnitude and method: medians over the seeds and the pass rate."""
    out = []
    keys = sorted({(r["disturbance"], r["magnitude"]) for r in runs}, key=lambda x: (KIND_INDEX[x[0]], x[1]))
    for kind, mag in keys:
        rs = [r for r in runs if r["disturbance"] == kind and r["magnitude"] == mag]
        for m in rs[0]["methods"]:
            xs = [r["methods"][m] for r in rs]
            out.append({"disturbance": kind, "magnitude": mag, "method": m, "n": len(xs),
                        "passed": sum(x["ok"] for x in xs), "pass_rate": round(sum(x["ok"] for x in xs) / len(xs), 3),
                        "median_d_tracking_max_mm": _med([x["d_tracking_max_mm"] for x in xs]),
                        "median_d_tracking_mean_mm": _med([x["d_tracking_mean_mm"] for x in xs]),
                        "median_d_min_clearance_mm": _med([x["d_min_clearance_mm"] for x in xs]),
                        "worst_d_min_clearance_mm": min((x["d_min_clearance_mm"] for x in xs
                                                         if x["d_min_clearance_mm"] is not None), default=None),
                        "failed_gates": sorted({g for x in xs for g in x["failed_gates"] if g != "all_seams_ok"})})
    return out


def table(result: dict) -> str:
    lines = [("| cell | disturbance | method | nominal: pass, tracking max mm | pass (gates) | "
              "Δ tracking max mm | Δ tracking mean mm | Δ min clearance mm (worst) | failed gates |"),
             "|---|---|---|---|---|---|---|---|---|"]
    for cell, c in result["cells"].items():
        for s in c.get("summary", []):
            ref = c["nominal"]["policy" if s["method"].startswith("policy") else s["method"]]
            unit = DISTURBANCES[s["disturbance"]]
            lines.append(f"| {cell} | {s['disturbance'].rsplit('_', 1)[0]} {s['magnitude']:g} {unit} | {s['method']} | "
                         f"{'pass' if ref['ok'] else 'FAIL'}, {_f(ref['tracking_max_mm'], 3)} | "
                         f"{s['passed']}/{s['n']} | {_f(s['median_d_tracking_max_mm'], 3)} | "
                         f"{_f(s['median_d_tracking_mean_mm'], 3)} | {_f(s['median_d_min_clearance_mm'], 2)} "
                         f"({_f(s['worst_d_min_clearance_mm'], 2)}) | {', '.join(s['failed_gates']) or '–'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", nargs="*", default=list(CELLS))
    ap.add_argument("--n", type=int, default=5, help="seeds per disturbance and magnitude")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--disturb", action="append", default=None, metavar="KEY=MAG[,KEY=MAG]",
                    help=f"magnitudes of one level ({', '.join(f'{k} ({u})' for k, u in DISTURBANCES.items())}); "
                         "repeat for more levels")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "robustness.json")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --out and exit")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return 0
    try:
        levels = [parse_disturb(t) for t in args.disturb] if args.disturb else [dict(lv) for lv in DEFAULT_LEVELS]
    except DisturbError as e:
        print(f"robustness.py: error: --disturb: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    result = {"command": " ".join([".venv/bin/python", "benchmarks/robustness.py", *map(shlex.quote, argv or sys.argv[1:])]),
              "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                          "python": platform.python_version()},
              "load_average_start": [round(x, 2) for x in os.getloadavg()],
              "seed": args.seed, "n": args.n, "levels": levels, "units": DISTURBANCES,
              "closed_loop_senses": {
                  "joint_noise_deg": "its own (displaced) joint state every step",
                  "body_offset_mm": ("policy_no_sensor: nothing of the offset (nominal targets and clearance model); "
                                     "policy_seam_sensor: the offset seam and body exactly"),
                  "seam_noise_mm": "only the noisy seam (targets); the clearance model is the true body"},
              "cells": {}}
    for cell in args.cells:
        result["cells"][cell] = run_cell(cell, levels, args.n, args.seed, log=lambda s: print(s, flush=True))
        result["wall_s"] = round(time.perf_counter() - t0, 1)
        result["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")  # partial results survive an interruption
    print(table(result))
    print(f"wrote {args.out} in {result['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
