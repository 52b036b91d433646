"""Placement benchmark (issue 13): seamgen places the body itself when no cell file is given
(seamgen.place, `load_workcell(BODY, SEAM, None, robot=...)`). Does the whole pipeline then
pass, and what does the side rule buy? Writes benchmarks/results/placement.json and prints
markdown tables.

    .venv/bin/python benchmarks/placement.py [--tasks 24] [--seed 0] [--no-learn]
                                             [--timesteps 4096] [--out PATH]
    .venv/bin/python benchmarks/placement.py --table   # the tables of the last results

Tasks: (a) the example cells cells/door_inner, wheel_arch, roof_ditch with ONLY their
body.stl + seam.csv (the robot named in their cell.yaml, everything else the defaults: the
default gun, process and planner settings, the robot on the floor); (b) --tasks tasks made
by tools/tasks/generate.py (--seed) in a temporary folder.

Per task, with the chosen placement:
  placement   load_workcell(body, seam, None, robot): found or the error; the wall time of
              the placement search (setup["placement"]["wall_s"]) and of the whole load;
              score, reachable share, what binds, side rule
  search      plan(wc, "search"): path gates (metrics["gates"])
  check       write_run + check_run: the timed program's gates, cycle time
  learn       learn(wc, TrainConfig(timesteps), ckpt, init_from=cells/door_inner/policy)
              (warm start, small budget): path gates, then write_run + check_run
  pipeline    passes when every stage above passes (learn only when not --no-learn)
and the same pipeline with the side deliberately WRONG: the chosen world_T_body turned 180°
about the vertical axis through the centre of the seams (bounding-box centre of the seam
surface samples), written as a cell file (the resolved cell with that body pose, home
dropped so that a clear one is chosen again) and loaded with load_workcell(None, None,
cell.yaml). Its reach score is `assess` at that pose on the same 40 samples the placement
scored. learn is skipped where search's path or timed program already fails, check where the
path fails.

A task built to be unreachable (a 4 m seam for a KR 16) passes when the placement raises
PlacementError naming the unreachable samples; those are reported separately.

For the example cells, also side by side with the hand-made cells/<c>/cell.yaml:
  hand        the hand-made cell as shipped (its base, gun, process): reach score of its
              body pose (`assess`) and search + check_run (cycle time)
  hand_pose   the hand-made body pose relative to the robot base with the default cell
              (the chain the chosen placement was scored with): `assess` only
  rule_hand   the placement rule run with the hand-made cell's robot base, gun, process
              and planner (place_body(wc.chain, ...) of that cell): score, then search +
              check_run on that cell with the body moved there
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shlex
import shutil
import statistics
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "placement.json"
CELLS = ("door_inner", "wheel_arch", "roof_ditch")
INIT_FROM = ROOT / "cells" / "door_inner" / "policy"


def _generator():
    import importlib.util

    spec = importlib.util.spec_from_file_location("seamgen_tools_tasks_generate", ROOT / "tools" / "tasks" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _err(e: BaseException) -> dict:
    return {"type": type(e).__name__, "message": str(e)[:600]}


# -- stages ----------------------------------------------------------------------------------
def stage_check(wc, outcome, run: Path, policy_dir=None) -> dict:
    from seamgen.check.stage import check_run
    from seamgen.runfolder import write_run
    from seamgen.workcell import cell_to_yaml_dict

    t = time.perf_counter()
    try:
        write_run(run, cell_to_yaml_dict(outcome.workcell.cell), outcome.trajectory, outcome.metrics,
                  extra_dirs={"policy": policy_dir} if policy_dir else None)
        res, _ = check_run(run)
    except Exception as e:  # noqa: BLE001 - a benchmark row records the fault and goes on
        return {"ok": False, "error": _err(e), "wall_s": round(time.perf_counter() - t, 2)}
    m = res.metrics
    fails = m.get("check", {}).get("failures") or []
    return {"ok": bool(res.ok), "failed_gates": [k for k, v in res.gates.items() if not v],
            "cycle_time_s": m.get("cycle_time_s"), "min_clearance_mm": m.get("min_clearance_mm"),
            "collisions": m.get("collisions"), "wall_s": round(time.perf_counter() - t, 2),
            "first_failure": fails[0]["message"][:300] if fails else None}


def path_figures(metrics: dict, gates: dict, wall: float) -> dict:
    t = metrics.get("tracking_error_mm") or {}
    return {"ok": bool(all(gates.values())), "failed_gates": [k for k, v in gates.items() if not v],
            "min_clearance_mm": metrics.get("min_clearance_mm"), "tracking_max_mm": t.get("max"),
            "collisions": metrics.get("collisions"), "wall_s": round(wall, 2),
            "reasons": [s["reason"][:200] for s in metrics.get("seams", []) if not s.get("ok", True)]}


def pipeline(wc, folder: Path, do_learn: bool, timesteps: int) -> dict:
    """search -> check; learn (warm start) -> check. learn is skipped where search's path or
    timed program already fails (the pipeline has failed then; it saves the budget)."""
    from seamgen.plan.stage import plan

    out: dict = {}
    t = time.perf_counter()
    try:
        res = plan(wc, "search")
        out["search"] = path_figures(res.metrics, res.gates, time.perf_counter() - t)
    except Exception as e:  # noqa: BLE001
        res = None
        out["search"] = {"ok": False, "error": _err(e), "wall_s": round(time.perf_counter() - t, 2)}
    if res is not None and out["search"]["ok"]:
        out["search_check"] = stage_check(wc, res, folder / "run-search")
    else:
        out["search_check"] = {"ok": False, "skipped": "search path fails"}
    if do_learn:
        if out["search"]["ok"] and out["search_check"]["ok"]:
            out["learn"], out["learn_check"] = run_learn(wc, folder, timesteps)
        else:
            why = "search path fails" if not out["search"]["ok"] else "search's timed program fails"
            out["learn"] = {"ok": False, "skipped": why}
            out["learn_check"] = {"ok": False, "skipped": why}
    stages = ["search", "search_check"] + (["learn", "learn_check"] if do_learn else [])
    out["ok"] = all(out[s]["ok"] for s in stages)
    out["first_failed_stage"] = next((s for s in stages if not out[s]["ok"]), None)
    return out


def run_learn(wc, folder: Path, timesteps: int) -> tuple[dict, dict]:
    from seamgen.rl.config import TrainConfig
    from seamgen.rl.learn import learn

    cfg = TrainConfig(timesteps=timesteps, seed=0, eval_every=max(1, timesteps // 2), checkpoint_every=timesteps)
    ckpt = folder / "ckpt"
    t = time.perf_counter()
    try:
        res = learn(wc, cfg, ckpt, init_from=INIT_FROM)
        fig = path_figures(res.metrics, res.gates, time.perf_counter() - t)
        fig["best_step"] = res.train.get("best_step")
        chk = stage_check(wc, res, folder / "run-learn", res.bundle_dir)
    except Exception as e:  # noqa: BLE001
        fig = {"ok": False, "error": _err(e), "wall_s": round(time.perf_counter() - t, 2)}
        chk = {"ok": False, "skipped": "learn failed"}
    shutil.rmtree(ckpt, ignore_errors=True)
    return fig, chk


# -- placements --------------------------------------------------------------------------------
def samples_body(cell):
    """(mesh_body, frames_body of the 40 samples the placement scores) for a resolved cell."""
    from seamgen.cell.load import load_mesh, load_seams
    from seamgen.place.search import FINE_SAMPLES, evenly
    from seamgen.place.setup import seam_samples

    mesh = load_mesh(cell.body.mesh, cell.body.units)
    seams = [s for ref in cell.seams for s in load_seams(ref.file)]
    frames, _, _ = seam_samples(seams, mesh, cell.process)
    return mesh, seams, frames[evenly(len(frames), FINE_SAMPLES)]


def assess_pose(chain, cell, frames, T, mesh) -> dict:
    from seamgen.place.reach import Requirements
    from seamgen.place.search import assess

    t = time.perf_counter()
    m = assess(chain, frames, T, mesh, Requirements.from_cell(cell), cell.tool)
    return {"score": round(m.score, 4), "reachable": round(m.share, 4), "binds": m.binds(),
            "wall_s": round(time.perf_counter() - t, 2)}


def turned(T: np.ndarray, centre: np.ndarray, deg: float = 180.0) -> np.ndarray:
    """T turned by deg about the vertical axis through centre (world)."""
    a = np.radians(deg)
    R = np.eye(4)
    R[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    Tc, Tci = np.eye(4), np.eye(4)
    Tc[:3, 3], Tci[:3, 3] = centre, -centre
    return Tc @ R @ Tci @ T


def write_cell(cell_dict: dict, T: np.ndarray | None, path: Path, drop_home: bool = True) -> Path:
    from seamgen.place.search import pose_values

    d = json.loads(json.dumps(cell_dict))
    if T is not None:
        d["body"]["xyz_mm"], d["body"]["rpy_deg"] = (list(v) for v in pose_values(T))
    if drop_home:
        d.pop("home_deg", None)
    d.pop("source", None)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


UNREACH_RE = re.compile(r"(\d+) of (\d+) scored samples are not reached at the best one \(score ([0-9.]+)\)")


def run_task(name: str, body: Path, seam: Path, robot: str, expected: str, folder: Path, args, extra: dict) -> dict:
    from seamgen.errors import PlacementError
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    row = {"task": name, "robot": robot, "expected": expected, **extra}
    t = time.perf_counter()
    try:
        wc = load_workcell(body, seam, None, robot=robot)
    except PlacementError as e:
        msg = str(e)
        mm = UNREACH_RE.search(msg)
        row["placement"] = {"found": False, "error": _err(e), "load_wall_s": round(time.perf_counter() - t, 2),
                            "unreachable_samples": int(mm.group(1)) if mm else None,
                            "scored_samples": int(mm.group(2)) if mm else None,
                            "best_score": float(mm.group(3)) if mm else None,
                            "names_samples": bool(re.search(r"s = \d+ mm \(", msg))}
        row["ok"] = expected == "unreachable" and row["placement"]["names_samples"]
        row["outcome"] = "refused as designed" if row["ok"] else "placement refused"
        return row
    except Exception as e:  # noqa: BLE001
        row["placement"] = {"found": False, "error": _err(e), "load_wall_s": round(time.perf_counter() - t, 2)}
        row["ok"], row["outcome"] = False, "error"
        return row
    load_s = time.perf_counter() - t
    p = {k: v for k, v in wc.setup["placement"].items() if k != "map"}  # the 40-row reach map stays out of the JSON
    row["placement"] = {"found": True, **p, "load_wall_s": round(load_s, 2), "xyz_mm": list(wc.cell.body.xyz_mm),
                        "rpy_deg": list(wc.cell.body.rpy_deg), "units": wc.cell.body.units,
                        "samples": int(sum(len(leg.s) for leg in wc.legs)), "home": wc.setup.get("home")}
    print(f"  {name}: placed in {p['wall_s']} s (load {load_s:.1f} s) score {p['score']} side {p['side']} "
          f"binds {p['binds']}", flush=True)
    if expected == "unreachable":
        row["note"] = "built to be unreachable, but a placement was found"
    row["chosen"] = pipeline(wc, folder / "chosen", not args.no_learn, args.timesteps)
    print(f"  {name}: chosen pipeline {'ok' if row['chosen']['ok'] else 'FAIL at ' + str(row['chosen']['first_failed_stage'])}",
          flush=True)
    # the wrong side: 180° about the vertical through the seams' centre
    mesh, _, frames = samples_body(wc.cell)
    T = wc.cell.body.matrix()
    surf = np.vstack([leg.surface for leg in wc.legs])
    centre = (surf.min(0) + surf.max(0)) / 2
    Tw = turned(T, centre)
    row["chosen_assess"] = assess_pose(wc.chain, wc.cell, frames, T, mesh)
    wrong = {"assess": assess_pose(wc.chain, wc.cell, frames, Tw, mesh)}
    try:
        path = write_cell(cell_to_yaml_dict(wc.cell), Tw, folder / "wrong" / "cell.yaml")
        wcw = load_workcell(None, None, path)
        wrong["xyz_mm"], wrong["rpy_deg"] = list(wcw.cell.body.xyz_mm), list(wcw.cell.body.rpy_deg)
        wrong.update(pipeline(wcw, folder / "wrong", not args.no_learn, args.timesteps))
    except Exception as e:  # noqa: BLE001
        wrong.update({"ok": False, "error": _err(e), "first_failed_stage": "load"})
    row["wrong"] = wrong
    print(f"  {name}: wrong side score {wrong['assess']['score']} pipeline "
          f"{'ok' if wrong['ok'] else 'FAIL at ' + str(wrong.get('first_failed_stage'))}", flush=True)
    row["ok"] = expected == "reachable" and row["chosen"]["ok"]
    row["outcome"] = "pipeline passes" if row["ok"] else (
        "unreachable task placed" if expected == "unreachable" else f"fails at {row['chosen']['first_failed_stage']}")
    row["wall_s"] = round(time.perf_counter() - t, 1)
    return row


def hand_made(name: str, row: dict, folder: Path) -> dict:
    """The hand-made cell next to the chosen placement (example cells only)."""
    from seamgen.place.setup import place_body
    from seamgen.workcell import cell_to_yaml_dict, load_workcell

    src = ROOT / "cells" / name / "cell.yaml"
    out: dict = {}
    wch = load_workcell(None, None, src)
    mesh, seams, frames = samples_body(wch.cell)
    Th = wch.cell.body.matrix()
    out["hand"] = {"xyz_mm": list(wch.cell.body.xyz_mm), "rpy_deg": list(wch.cell.body.rpy_deg),
                   "base_xyz_mm": list(wch.cell.base.xyz_mm), **assess_pose(wch.chain, wch.cell, frames, Th, mesh)}
    out["hand"].update(pipeline(wch, folder / "hand", False, 0))
    print(f"  {name}: hand-made score {out['hand']['score']} cycle "
          f"{out['hand']['search_check'].get('cycle_time_s')} s", flush=True)
    # the hand-made body pose relative to the base, in the default cell (the chosen chain)
    from seamgen.cell.models import Body, Cell, SeamRef
    from seamgen.robots.kinematics import Chain
    from seamgen.robots.library import load_robot

    dcell = Cell(robot=row["robot"], body=Body(mesh=(ROOT / "cells" / name / "body.stl").resolve()),
                 seams=[SeamRef(file=(ROOT / "cells" / name / "seam.csv").resolve())])
    dchain = Chain(load_robot(dcell.robot), dcell.base.matrix(), dcell.tool.tcp_matrix())
    dmesh, _, dframes = samples_body(dcell)
    Trel = np.linalg.inv(wch.cell.base.matrix()) @ Th
    out["hand_pose"] = assess_pose(dchain, dcell, dframes, Trel, dmesh)
    # the placement rule with the hand-made cell's base, gun, process and planner
    t = time.perf_counter()
    try:
        bs = place_body(wch.chain, mesh, seams, wch.cell, require=False)
        pl = bs.placement
        out["rule_hand"] = {"score": round(pl.score, 4), "reachable": round(pl.reach.share, 4), "binds": pl.binds,
                            "side": pl.side, "wall_s": round(pl.wall_s, 2), "xyz_mm": list(pl.xyz_mm),
                            "rpy_deg": list(pl.rpy_deg)}
        if pl.reach.share >= 1.0:
            path = write_cell(cell_to_yaml_dict(wch.cell), pl.matrix(), folder / "rule_hand" / "cell.yaml")
            wcr = load_workcell(None, None, path)
            out["rule_hand"].update(pipeline(wcr, folder / "rule_hand", False, 0))
        else:
            out["rule_hand"].update({"ok": False, "first_failed_stage": "placement"})
    except Exception as e:  # noqa: BLE001
        out["rule_hand"] = {"ok": False, "error": _err(e), "wall_s": round(time.perf_counter() - t, 2)}
    rh = out["rule_hand"]
    print(f"  {name}: rule with the hand cell's gun/base: score {rh.get('score')} cycle "
          f"{(rh.get('search_check') or {}).get('cycle_time_s')} s", flush=True)
    return out


# -- summary and tables -------------------------------------------------------------------------
def _med(xs):
    xs = [x for x in xs if x is not None]
    return round(statistics.median(xs), 3) if xs else None


def summarise(rows: list[dict], do_learn: bool) -> dict:
    reach = [r for r in rows if r["expected"] == "reachable"]
    unre = [r for r in rows if r["expected"] == "unreachable"]
    placed = [r for r in rows if r["placement"]["found"]]
    s = {
        "tasks": len(rows), "reachable_by_design": len(reach), "unreachable_by_design": len(unre),
        "passes": sum(r["ok"] for r in rows), "pass_share": round(sum(r["ok"] for r in rows) / len(rows), 3) if rows else None,
        "reachable_tasks_pipeline_passes_chosen": sum(r["ok"] for r in reach),
        "reachable_tasks_pipeline_passes_wrong": sum(bool(r.get("wrong", {}).get("ok")) for r in reach),
        "pass_share_chosen": round(sum(r["ok"] for r in reach) / len(reach), 3) if reach else None,
        "pass_share_wrong": round(sum(bool(r.get("wrong", {}).get("ok")) for r in reach) / len(reach), 3) if reach else None,
        "unreachable_refused_naming_samples": sum(r["ok"] for r in unre),
        "placement_found": len(placed),
        "placement_refused_reachable_tasks": [r["task"] for r in reach if not r["placement"]["found"]],
        "stage_passes_chosen": {}, "stage_passes_wrong": {},
        "median_placement_wall_s": _med([r["placement"].get("wall_s") for r in placed]),
        "median_load_wall_s": _med([r["placement"].get("load_wall_s") for r in rows]),
        "max_placement_wall_s": max((r["placement"].get("wall_s") or 0 for r in placed), default=None),
        "median_search_wall_s": _med([r["chosen"]["search"].get("wall_s") for r in placed if "chosen" in r]),
        "median_learn_wall_s": _med([r["chosen"].get("learn", {}).get("wall_s") for r in placed if "chosen" in r]),
        "median_task_wall_s": _med([r.get("wall_s") for r in placed]),
        "median_score_chosen": _med([r["placement"].get("score") for r in placed]),
        "median_score_wrong": _med([r["wrong"]["assess"]["score"] for r in placed if "assess" in r.get("wrong", {})]),
        "by_kind": {},
    }
    stages = ["search", "search_check"] + (["learn", "learn_check"] if do_learn else [])
    for side in ("chosen", "wrong"):
        s[f"stage_passes_{side}"] = {st: sum(bool(r.get(side, {}).get(st, {}).get("ok")) for r in reach) for st in stages}
    s["by_side"] = {}
    for r in reach:
        for key, group in (("by_kind", r.get("kind", "?")), ("by_side", r["placement"].get("side", "refused"))):
            k = s[key].setdefault(group, {"n": 0, "chosen": 0, "wrong": 0})
            k["n"] += 1
            k["chosen"] += int(r["ok"])
            k["wrong"] += int(bool(r.get("wrong", {}).get("ok")))
    return s


def _f(v, nd=2):
    return "–" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))


def _stage(p: dict | None) -> str:
    if not p:
        return "–"
    if p.get("ok"):
        return "pass"
    if p.get("skipped"):
        return "skip"
    if p.get("error"):
        return "ERR " + p["error"]["type"]
    g = [x for x in p.get("failed_gates", []) if x not in ("all_seams_ok",)]
    return "FAIL " + ",".join(g) if g else "FAIL"


def _why(p: dict) -> str:
    """One short phrase: why the first failing stage of a pipeline failed."""
    st = p.get("first_failed_stage")
    if not st:
        return ""
    if st == "load":
        return (p.get("error") or {}).get("message", "")[:90]
    x = p.get(st, {})
    if x.get("error"):
        return f"{st}: {x['error']['message'][:90]}"
    if st.endswith("check"):
        return f"{st}: {(x.get('first_failure') or '')[:90]}"
    return f"{st}: {'; '.join(x.get('reasons') or [])[:90]}"


def _kind_of_failure(p: dict) -> str:
    """A few words on why a pipeline's first failing stage failed (for the table)."""
    x = p.get(p.get("first_failed_stage") or "", {})
    err = (x.get("error") or {}).get("type")
    if err == "UnreachableError":
        return " (no IK solution)"
    if err:
        return f" ({err})"
    text = " ".join(x.get("reasons") or []) + (x.get("first_failure") or "")
    for key, words in (("joint-continuous", "no joint-continuous path"), ("candidates fail", "no valid node"),
                       ("TCP speed", "speed"), ("contact", "contact"), ("collides", "collision")):
        if key in text:
            return f" ({words})"
    return ""


def _refusal(pl: dict) -> str:
    reasons = sorted(set(re.findall(r"mm \(([a-z ]+)\)", pl["error"]["message"])))
    if pl.get("unreachable_samples") is None:
        return pl["error"]["message"][:140]
    return (f"placement refused: {pl['unreachable_samples']} of {pl['scored_samples']} scored samples unreachable at the "
            f"best placement (score {_f(pl.get('best_score'))}; {', '.join(reasons)})")


def table(result: dict) -> str:
    learn = result.get("learn", True)
    hdr = ("| task | kind | units / up / normals | seam mm | placed (s) | score | side | binds | search | check | "
           + ("learn | learn check | " if learn else "") + "pipeline | wrong-side score | wrong-side pipeline |")
    lines = [hdr, "|" + "---|" * (hdr.count("|") - 1)]
    for r in result["rows"]:
        pl = r["placement"]
        var = f"{r.get('units', 'mm')} / {r.get('up', 'z')} / {'yes' if r.get('normals_in_csv') else 'no'}"
        if not pl["found"]:
            named = (f"refused: {pl.get('unreachable_samples')}/{pl.get('scored_samples')} samples unreachable, best score "
                     f"{_f(pl.get('best_score'))}") if pl.get("unreachable_samples") is not None else \
                f"refused: {pl['error']['type']}"
            empty = " | " * (5 + (2 if learn else 0))
            lines.append(f"| {r['task']} | {r.get('kind', '')} | {var} | {_f(r.get('seam_mm'), 0)} | {named} "
                         f"({_f(pl.get('load_wall_s'), 1)} s){empty}| **{r['outcome']}** | – | – |")
            continue
        c, w = r["chosen"], r["wrong"]
        cells = [_stage(c["search"]), _stage(c["search_check"])]
        if learn:
            cells += [_stage(c.get("learn")), _stage(c.get("learn_check"))]
        lines.append(f"| {r['task']} | {r.get('kind', '')} | {var} | {_f(r.get('seam_mm'), 0)} | yes ({_f(pl['wall_s'], 1)}) | "
                     f"{_f(pl['score'], 3)} | {pl['side']} | {pl['binds']} | " + " | ".join(cells) +
                     f" | **{'pass' if c['ok'] else 'FAIL'}** | {_f(w.get('assess', {}).get('score'), 3)} | "
                     f"{'pass' if w.get('ok') else 'FAIL at ' + str(w.get('first_failed_stage')) + _kind_of_failure(w)} |")
    s = result["summary"]
    lines += ["", "| summary | value |", "|---|---|",
              f"| tasks (reachable / unreachable by design) | {s['tasks']} ({s['reachable_by_design']} / {s['unreachable_by_design']}) |",
              f"| whole pipeline passes, chosen placement (reachable tasks) | {s['reachable_tasks_pipeline_passes_chosen']}/{s['reachable_by_design']} ({_f(s['pass_share_chosen'], 3)}) |",
              f"| whole pipeline passes, side turned 180° | {s['reachable_tasks_pipeline_passes_wrong']}/{s['reachable_by_design']} ({_f(s['pass_share_wrong'], 3)}) |",
              f"| unreachable tasks refused with the samples named | {s['unreachable_refused_naming_samples']}/{s['unreachable_by_design']} |",
              f"| all tasks counted as passes (incl. refused-as-designed) | {s['passes']}/{s['tasks']} ({_f(s['pass_share'], 3)}) |",
              f"| stage passes, chosen | {', '.join(f'{k} {v}' for k, v in s['stage_passes_chosen'].items())} |",
              f"| stage passes, wrong side | {', '.join(f'{k} {v}' for k, v in s['stage_passes_wrong'].items())} |",
              f"| median reach score: chosen / wrong side | {_f(s['median_score_chosen'], 3)} / {_f(s['median_score_wrong'], 3)} |",
              (f"| median wall s: placement search / whole load / search / learn / task | {_f(s['median_placement_wall_s'])} / "
               f"{_f(s['median_load_wall_s'])} / {_f(s['median_search_wall_s'])} / {_f(s['median_learn_wall_s'])} / "
               f"{_f(s['median_task_wall_s'])} |"),
              f"| max placement wall s | {_f(s['max_placement_wall_s'])} |"]
    lines += ["", "| kind / side rule | reachable tasks | pipeline passes: chosen | turned 180° |", "|---|---|---|---|"]
    for k, v in list(s["by_kind"].items()) + [(f"side rule: {a}", b) for a, b in s.get("by_side", {}).items()]:
        lines.append(f"| {k} | {v['n']} | {v['chosen']} | {v['wrong']} |")
    hm = [r for r in result["rows"] if "hand_made" in r]
    if hm:
        lines += ["", ("| cell | hand-made: score (binds) / search / check, cycle s | hand-made pose, default gun: score | "
                       "chosen: score / pipeline (search, check cycle s) | rule with the hand cell's gun and base: score / "
                       "search / check, cycle s |"), "|---|---|---|---|---|"]
        for r in hm:
            h, hp, rh = r["hand_made"]["hand"], r["hand_made"]["hand_pose"], r["hand_made"]["rule_hand"]
            if r["placement"]["found"]:
                ch = (f"{_f(r['placement']['score'], 3)} / {_stage(r['chosen']['search'])}, "
                      f"{_stage(r['chosen']['search_check'])} {_f(r['chosen']['search_check'].get('cycle_time_s'))}")
            else:
                ch = f"refused (best {_f(r['placement'].get('best_score'))})"
            lines.append(f"| {r['task']} | {_f(h['score'], 3)} ({h['binds']}) / {_stage(h['search'])} / {_stage(h['search_check'])} "
                         f"{_f(h['search_check'].get('cycle_time_s'))} | {_f(hp['score'], 3)} ({hp['binds']}) | {ch} | "
                         f"{_f(rh.get('score'), 3)} / {_stage(rh.get('search'))} / {_stage(rh.get('search_check'))} "
                         f"{_f((rh.get('search_check') or {}).get('cycle_time_s'))} |")
    fails = [r for r in result["rows"] if not r["ok"]]
    if fails:
        lines += ["", "| failing task | why (first failing stage) |", "|---|---|"]
        for r in fails:
            why = _refusal(r["placement"]) if not r["placement"]["found"] else _why(r["chosen"])
            lines.append(f"| {r['task']} | {why} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=int, default=24, help="generated tasks (tools/tasks/generate.py)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-learn", action="store_true", help="skip the warm-started learn stage")
    ap.add_argument("--no-cells", action="store_true", help="skip the three example cells")
    ap.add_argument("--timesteps", type=int, default=4096, help="learn budget (warm start from cells/door_inner/policy)")
    ap.add_argument("--only", nargs="*", default=None, help="run only these task names (cells or tNN_kind)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--table", action="store_true", help="print the tables of --out and exit")
    args = ap.parse_args()
    if args.table:
        print(table(json.loads(args.out.read_text())))
        return
    if not args.no_learn:
        import stable_baselines3  # noqa: F401  imported before any timing
        import torch  # noqa: F401

    t_start = time.perf_counter()
    result = {"benchmark": "placement",
              "command": " ".join([".venv/bin/python", "benchmarks/placement.py", *map(shlex.quote, sys.argv[1:])]),
              "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                          "python": platform.python_version(), "platform": platform.platform()},
              "load_average_start": [round(x, 2) for x in os.getloadavg()], "seed": args.seed, "n_tasks": args.tasks,
              "learn": not args.no_learn, "timesteps": None if args.no_learn else args.timesteps,
              "init_from": str(INIT_FROM.relative_to(ROOT)), "rows": []}
    with tempfile.TemporaryDirectory(prefix="seamgen-placement-") as tmp:
        tmp = Path(tmp)
        todo = []
        if not args.no_cells:
            for c in CELLS:
                robot = yaml.safe_load((ROOT / "cells" / c / "cell.yaml").read_text())["robot"]
                todo.append((c, ROOT / "cells" / c / "body.stl", ROOT / "cells" / c / "seam.csv", robot, "reachable",
                             {"kind": "example cell", "units": "mm", "up": "z", "normals_in_csv": False,
                              "seam_mm": json.loads((ROOT / "cells" / c / "geometry.json").read_text())["seam"]["length_mm"]},
                             True))
        if args.tasks:
            gen = _generator()
            metas = gen.generate(tmp / "tasks", args.tasks, args.seed, quiet=True)
            result["generator"] = {"script": "tools/tasks/generate.py", "n": args.tasks, "seed": args.seed}
            for m in metas:
                d = Path(m["dir"])
                todo.append((m["task"], d / m["files"]["body"], d / m["files"]["seam"], m["robot"], m["expected"],
                             {"kind": m["kind"], "variant": m.get("variant"), "units": m["units"], "up": m["up_axis"],
                              "normals_in_csv": m["normals_in_csv"], "seam_mm": m["seam_length_mm"],
                              "triangles": m["triangles"], "mean_normal_model": m["mean_normal_model"]}, False))
        for name, body, seam, robot, expected, extra, is_cell in todo:
            if args.only and name not in args.only:
                continue
            print(f"{name} ({robot}, {extra.get('kind')})", flush=True)
            folder = tmp / "work" / name
            try:
                row = run_task(name, body, seam, robot, expected, folder, args, extra)
                if is_cell:
                    row["hand_made"] = hand_made(name, row, folder)
            except Exception as e:  # noqa: BLE001
                row = {"task": name, "robot": robot, "expected": expected, **extra, "ok": False, "outcome": "benchmark error",
                       "placement": {"found": False, "error": _err(e)}, "traceback": traceback.format_exc()[-2000:]}
            shutil.rmtree(folder, ignore_errors=True)
            result["rows"].append(row)
            print(f"{name}: {row['outcome']}", flush=True)
            result["summary"] = summarise(result["rows"], not args.no_learn)
            result["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
            result["wall_s"] = round(time.perf_counter() - t_start, 1)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(result, indent=2) + "\n")  # partial results survive an interruption
    print(table(result))
    print(f"wrote {args.out} in {result['wall_s']} s")


if __name__ == "__main__":
    main()
