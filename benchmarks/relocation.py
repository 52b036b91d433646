"""Relocation benchmark: the home-made RRT-Connect that `seamgen check`'s PTP planner
(seamgen.motion.assembly.plan_ptp) used before (`home_made_rrt`, kept below) against OMPL (seamgen.motion.omplptp.plan_ptp_ompl: RRTConnect, then
BKPIECE1 when it finds nothing; and each of the two alone) on relocation queries from the
example cells (issue 14). All share plan_ptp's cheap steps (direct move, retract via
points); they differ in the search after.

Each cell is loaded and planned the way `seamgen plan` does it (the `naive` planner, `search`
when naive fails a gate), its Cartesian passes built like `build_program` builds them (end
curves searched clear of the body with `end_search`), and the free space is the one
`seamgen check` plans PTP moves in (FreeSpace over the CollisionScene).
Queries per single-seam cell (CELLS):

* program: home -> pre-point of the pass, post-point -> home, post-point -> pre-point (the
  next seam leg, or the same one again when a cell has one leg);
* variants: the pre-point pose turned about the nozzle axis (VARIANT_DEG) and its other
  IK branches (free ones only), reached from the post-point and from home;
* seam: home -> the seam's first / last configuration (kept only when those are free; the
  nozzle stands 5 mm off the body there, closer than the PTP margin allows in most cells);
* random: pairs of random collision-free configurations (seeded) whose direct move is
  blocked (--random-pairs per cell, also in the multi-seam cells).

Queries per multi-seam cell (MULTI_CELLS: door_full, roof_full), the moves a station program
can make: every `seams:` entry is planned both ways as plan.sequence plans it (forward as
the file gives it, reversed with `reverse` flipped, by the same planner), a direction kept
when every leg of the entry passes the plan's gates and its passes build; then

* seam-to-seam: post-point of one entry (either direction) -> pre-point of every other entry
  (either direction): every move between two seams any order of the program can ask for;
* program: home -> pre-point and post-point -> home of every entry and direction, and
  post-point -> pre-point between the legs of one entry split at a corner.

For each query and planner: success, wall time, joint-space path length (sum of the L2
lengths of the segments, rad), PTP time (seamgen.motion.ptp.time_ptp of each segment, rest
to rest, Limits.from_cell, summed) and the number of via points; the planners run side by
side on each query (alternating which goes first), on one machine in one run.

Writes benchmarks/results/relocation.json and prints markdown tables.

    python benchmarks/relocation.py [--cells door_inner ...] [--random-pairs 10] [--variants]
    python benchmarks/relocation.py --queries-only   # the queries and the plan_ptp step that
                                                     # answers each, no planner run (fast)

(--variants adds the OMPL settings tried before choosing plan_ptp_ompl's defaults; slow.)
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import sys
import time
from importlib.metadata import version
from itertools import pairwise
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "relocation.json"
CELLS = ("door_inner", "wheel_arch", "roof_ditch", "sill_step", "hem_corner")  # one seam leg each
MULTI_CELLS = ("door_full", "roof_full")  # several `seams:` entries: seam-to-seam relocations
ALL_CELLS = CELLS + MULTI_CELLS  # the random stream of a cell is seeded with [SEED, its index here]
VARIANT_DEG = (-90.0, 90.0, 180.0)  # turns of the pre-point pose about the nozzle axis
BRANCHES = 2  # other IK branches of the pre-point pose kept per cell
RANDOM_PAIRS = 10  # blocked random pairs per cell
RANDOM_TRIES = 60  # random pairs drawn per wanted blocked pair at most
SEED = 14


# -- the cells and their queries -------------------------------------------------------------
def load_cell(name: str):
    """(workcell, FreeSpace, passes, planner used) of one example cell."""
    from seamgen.collision.freespace import FreeSpace
    from seamgen.motion.assembly import build_pass, end_search, split_path
    from seamgen.plan.stage import make_scene, plan
    from seamgen.units import DEG, MM
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, ROOT / "cells" / name / "cell.yaml")
    scene = make_scene(wc)
    space = FreeSpace(wc, scene, scene.checked_pairs())  # as seamgen.check.stage.check_run
    used = "naive"
    res = plan(wc, used, scene)
    if not res.ok:
        used = "search"
        res = plan(wc, used, scene)
    legs = {leg.id: leg for leg in wc.legs}
    proc = wc.cell.process
    clear = lambda Q: space.free(Q, proc.clearance_mm * MM, nozzle=0.0)  # as build_program
    ends = end_search(wc, space)
    passes = [build_pass(wc.chain, legs[lid], q, wc.cell.motion, proc.spacing_mm * MM, proc.axis_tolerance_deg * DEG,
                         clear, ends) for lid, q in split_path(res.trajectory)]
    seams = [q for _, q in split_path(res.trajectory)]
    return wc, space, passes, seams, used


def load_multiseam(name: str):
    """(workcell, FreeSpace, {(entry name, "forward"/"reversed"): passes}, planner used) of a
    multi-seam cell: every `seams:` entry planned both ways as plan.sequence plans it (the
    reversed entries by the same planner on the workcell with the reversed legs), a direction
    kept when every leg has a path that passes the plan's gates and its passes build.
    `naive`, or `search` for every leg when naive leaves a forward entry without passes."""
    import dataclasses

    from seamgen.cell.load import ref_seams
    from seamgen.collision.freespace import FreeSpace
    from seamgen.geometry.seam import build_legs
    from seamgen.motion.assembly import MotionError, build_pass, end_search
    from seamgen.plan.evaluate import evaluate_leg, first_failure
    from seamgen.plan.naive import plan_naive
    from seamgen.plan.search import plan_search
    from seamgen.plan.stage import make_scene
    from seamgen.units import DEG, MM
    from seamgen.workcell import load_workcell

    wc = load_workcell(None, None, ROOT / "cells" / name / "cell.yaml")
    scene = make_scene(wc)
    space = FreeSpace(wc, scene, scene.checked_pairs())  # as seamgen.check.stage.check_run
    proc, motion = wc.cell.process, wc.cell.motion
    clear = lambda Q: space.free(Q, proc.clearance_mm * MM, nozzle=0.0)  # as build_program
    ends = end_search(wc, space)
    refs = list(wc.cell.seams)
    names = [",".join(dict.fromkeys(s.id for s in ref_seams(r))) for r in refs]
    for used in ("naive", "search"):
        plan_legs = plan_naive if used == "naive" else (lambda w: plan_search(w, scene))
        out, dropped = {}, []
        for way in ("forward", "reversed"):
            rr = refs if way == "forward" else [r.model_copy(update={"reverse": not r.reverse}) for r in refs]
            legs = [[leg for s in ref_seams(r) for leg in build_legs(s, wc.body, wc.cell.body.matrix(), proc)]
                    for r in rr]  # as plan.sequence._ref_legs
            wc_way = dataclasses.replace(wc, legs=tuple(leg for ls in legs for leg in ls))
            plans = {lp.leg_id: lp for lp in plan_legs(wc_way)}
            for i, ls in enumerate(legs):
                passes = []
                for leg in ls:
                    lp = plans[leg.id]
                    ev = evaluate_leg(wc_way, scene, leg, lp.q) if lp.q is not None else None
                    if ev is None or lp.reason or first_failure(ev, wc_way) is not None:
                        passes = None
                        break
                    try:
                        passes.append(build_pass(wc.chain, leg, lp.q, motion, proc.spacing_mm * MM,
                                                 proc.axis_tolerance_deg * DEG, clear, ends))
                    except MotionError:
                        passes = None
                        break
                if passes:
                    out[(names[i], way)] = passes
                else:
                    dropped.append(f"{names[i]} ({way})")
        if all((n, "forward") in out for n in names):
            break
    return wc, space, out, used, dropped


def multiseam_queries(name: str, add) -> tuple:
    """The seam-to-seam and program queries of a multi-seam cell (module docstring)."""
    wc, space, variants, used, dropped = load_multiseam(name)
    home = np.asarray(wc.home, float)
    for (n, way), passes in variants.items():
        add("program", f"home -> pre {n} ({way})", home, passes[0].q[0])
        add("program", f"post {n} ({way}) -> home", passes[-1].q[-1], home)
        for a, b in pairwise(passes):
            add("program", f"post {a.name} -> pre {b.name} ({way})", a.q[-1], b.q[0])
    for (n, way), passes in variants.items():
        for (m, way2), nxt in variants.items():
            if m != n:
                add("seam-to-seam", f"post {n} ({way}) -> pre {m} ({way2})", passes[-1].q[-1], nxt[0].q[0])
    return wc, space, {"planner": used, "entries": len({n for n, _ in variants}), "directions_kept": len(variants),
                       "directions_dropped": dropped, "legs": sum(len(p) for p in variants.values())}


def _variants(wc, space, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Free configurations of the pose of q turned about the nozzle axis, and other IK branches."""
    from seamgen.geometry.rotations import axis_angle_matrix

    chain = wc.chain
    T = chain.fk(q)
    out = []
    for deg in VARIANT_DEG:
        G = T.copy()
        G[:3, :3] = T[:3, :3] @ axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.radians(deg))
        r = chain.ik(G, q, iters=200, tol_pos=1e-7, tol_rot=1e-7)
        if bool(r.ok) and space.free(r.q[None])[0]:
            out.append((f"turn {deg:+.0f} deg", r.q))
    sols = [s for s in chain.ik_all(T, tol=1e-7) if np.max(np.abs(s - q)) > 0.3 and space.free(s[None])[0]]
    sols.sort(key=lambda s: float(np.max(np.abs(s - q))))
    out += [(f"branch {k + 1}", s) for k, s in enumerate(sols[:BRANCHES])]
    return out


def cell_queries(name: str, random_pairs: int, seed: int) -> tuple[list[dict], object, object, dict]:
    """The queries of one cell: dicts with kind, name, q0, q1 (rad)."""
    t0 = time.perf_counter()
    Q = []

    def add(kind, what, a, b):
        Q.append({"cell": name, "kind": kind, "name": what, "q0": np.asarray(a, float), "q1": np.asarray(b, float)})

    if name in MULTI_CELLS:
        wc, space, info = multiseam_queries(name, add)
    else:
        wc, space, info = single_queries(name, add)
    rng = np.random.default_rng([seed, ALL_CELLS.index(name) if name in ALL_CELLS else 99])
    lo, hi = wc.chain.lower, wc.chain.upper
    found, tries = 0, 0
    while found < random_pairs and tries < RANDOM_TRIES * random_pairs:
        tries += 1
        C = rng.uniform(lo, hi, (2, wc.chain.n))
        if space.free(C).all() and not space.segment(C[0], C[1]):
            found += 1
            add("random", f"random pair {found}", C[0], C[1])
    info.update(random_tries=tries, setup_s=round(time.perf_counter() - t0, 2))
    return Q, wc, space, info


def single_queries(name: str, add) -> tuple:
    """The program, variant and seam queries of a single-seam cell (module docstring)."""
    wc, space, passes, seams, used = load_cell(name)
    home = np.asarray(wc.home, float)

    add("program", f"home -> pre {passes[0].name}", home, passes[0].q[0])
    add("program", f"post {passes[-1].name} -> home", passes[-1].q[-1], home)
    for i, p in enumerate(passes):
        nxt = passes[(i + 1) % len(passes)]
        add("program", f"post {p.name} -> pre {nxt.name}", p.q[-1], nxt.q[0])
    for what, v in _variants(wc, space, passes[0].q[0]):
        add("variant", f"post {passes[-1].name} -> pre {passes[0].name} ({what})", passes[-1].q[-1], v)
        add("variant", f"home -> pre {passes[0].name} ({what})", home, v)
    skipped = 0
    for q in seams:
        for end, qe in (("first", q[0]), ("last", q[-1])):
            if space.free(qe[None])[0]:
                add("seam", f"home -> seam {end}", home, qe)
            else:
                skipped += 1
    return wc, space, {"planner": used, "legs": len(passes), "seam_ends_not_free": skipped}


# -- measuring one planner on one query ------------------------------------------------------
def planners(variants: bool) -> dict:
    from seamgen.motion import omplptp
    from seamgen.motion.assembly import plan_ptp
    from seamgen.motion.omplptp import plan_ptp_ompl

    def v(**kw):
        return functools.partial(plan_ptp_ompl, **kw)

    alone = 2 * omplptp.MAX_CHECKS  # a planner alone gets the worst-case budget of the two in turn
    out = {"home-made RRT-Connect": functools.partial(plan_ptp, search=home_made_rrt), "OMPL RRTConnect, then BKPIECE1 (plan_ptp_ompl)": plan_ptp_ompl,
           "OMPL RRTConnect alone": v(planner="RRTConnect", max_checks=alone),
           "OMPL BKPIECE1 alone": v(planner="BKPIECE1", max_checks=alone)}
    if variants:  # the settings tried before choosing the defaults of seamgen.motion.omplptp
        out.update({
            "OMPL RRTConnect range 0.5": v(planner="RRTConnect", max_checks=alone, range_rad=0.5),
            "OMPL RRTConnect range 2.0": v(planner="RRTConnect", max_checks=alone, range_rad=2.0),
            "OMPL RRTConnect whole joint range": v(planner="RRTConnect", max_checks=alone, narrow_rad=None),
            "OMPL RRTConnect + partial shortcuts": v(planner="RRTConnect", max_checks=alone,
                                                     simplify=("shortcut", "reduce", "collapse", "reduce")),
            "OMPL BIT*": v(planner="BITstar", max_checks=alone),
            "OMPL AORRTC": v(planner="AORRTC", max_checks=alone),
        })
    return out


def measure(plan, wc, space, q: dict, limits, dt: float, seed: int) -> dict:
    from seamgen.motion.assembly import PtpMove
    from seamgen.motion.ptp import time_ptp

    e0 = space.evaluations
    t0 = time.perf_counter()
    vias = plan(space, wc.chain, q["q0"], q["q1"], seed=seed)
    wall = time.perf_counter() - t0
    row = {"ok": vias is not None, "wall_s": round(wall, 4), "evaluations": space.evaluations - e0}
    if vias is not None:
        segs = list(pairwise(vias))
        if not all(space.segment(a, b) for a, b in segs):
            raise AssertionError(f"{q['cell']} {q['name']}: a returned segment is not free")
        row["vias"] = len(vias) - 2
        row["length_rad"] = round(float(sum(np.linalg.norm(b - a) for a, b in segs)), 4)
        row["ptp_s"] = round(float(sum(time_ptp(PtpMove("bench", a, b), limits, dt).duration for a, b in segs)), 4)
    return row


# -- the run ---------------------------------------------------------------------------------
def _median(x):
    return round(float(np.median(x)), 4) if len(x) else None


def _p90(x):
    return round(float(np.percentile(x, 90)), 4) if len(x) else None


def summarise(rows: list[dict], names: list[str], subset) -> dict:
    """Per planner over the queries in `subset`: successes, medians (wall time also p90 and
    max); ratios vs the first name on the queries both solved; sums over the queries every
    planner solved."""
    qs = [r for r in rows if subset(r)]
    every = [r for r in qs if all(r["planners"][n]["ok"] for n in names)]
    out = {"queries": len(qs), "solved_by_all": len(every)}
    base = names[0]
    for n in names:
        ok = [r for r in qs if r["planners"][n]["ok"]]
        both = [r for r in qs if r["planners"][n]["ok"] and r["planners"][base]["ok"]]
        s = {"solved": len(ok),
             "wall_s_median": _median([r["planners"][n]["wall_s"] for r in qs]),
             "wall_s_p90": _p90([r["planners"][n]["wall_s"] for r in qs]),
             "wall_s_max": round(max(r["planners"][n]["wall_s"] for r in qs), 4) if qs else None,
             "wall_s_total": round(sum(r["planners"][n]["wall_s"] for r in qs), 2),
             "evaluations_median": _median([r["planners"][n]["evaluations"] for r in qs]),
             "length_rad_median": _median([r["planners"][n]["length_rad"] for r in ok]),
             "ptp_s_median": _median([r["planners"][n]["ptp_s"] for r in ok]),
             "vias_median": _median([r["planners"][n]["vias"] for r in ok]),
             "ptp_s_sum_solved_by_all": round(sum(r["planners"][n]["ptp_s"] for r in every), 2),
             "length_rad_sum_solved_by_all": round(sum(r["planners"][n]["length_rad"] for r in every), 2),
             "both_solved": len(both)}
        if n != base and both:
            s["ratio_vs_home"] = {k: _median([r["planners"][n][k] / max(r["planners"][base][k], 1e-9) for r in both])
                                  for k in ("wall_s", "length_rad", "ptp_s")}
        out[n] = s
    return out


def table(summary: dict, names: list[str], title: str) -> str:
    lines = [f"**{title}** ({summary['queries']} queries)", "",
             ("| planner | solved | wall s p50 | wall s p90 | wall s (total) | checked configs (median) "
              "| length rad (median) | PTP s (median) | vias (median) | wall / home | length / home | PTP s / home |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        s = summary[n]
        r = s.get("ratio_vs_home", {})

        def f(x):
            return "-" if x is None else f"{x:g}"
        lines.append(f"| {n} | {s['solved']}/{summary['queries']} | {f(s['wall_s_median'])} | {f(s['wall_s_p90'])} | "
                     f"{f(s['wall_s_total'])} | "
                     f"{f(s['evaluations_median'])} | {f(s['length_rad_median'])} | {f(s['ptp_s_median'])} | "
                     f"{f(s['vias_median'])} | {f(r.get('wall_s'))} | {f(r.get('length_rad'))} | {f(r.get('ptp_s'))} |")
    lines += ["", f"On the {summary['solved_by_all']} queries every planner solved, summed PTP s: "
              + ", ".join(f"{n} {summary[n]['ptp_s_sum_solved_by_all']:g}" for n in names)]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", nargs="*", default=list(ALL_CELLS))
    ap.add_argument("--random-pairs", "--random", dest="random", type=int, default=RANDOM_PAIRS,
                    help=f"seeded random collision-free pairs with a blocked direct move per cell (default {RANDOM_PAIRS})")
    ap.add_argument("--variants", action="store_true", help="also the OMPL settings tried (slower)")
    ap.add_argument("--queries-only", action="store_true",
                    help="build the queries and count which plan_ptp step answers them; run no planner, write nothing")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from seamgen.motion.timing import Limits

    t_start = time.perf_counter()
    load = [os.getloadavg()[0]]
    plans = planners(args.variants)
    names = list(plans)
    rows, cells = [], {}
    for name in args.cells:
        queries, wc, space, info = cell_queries(name, args.random, SEED)
        cells[name] = info
        if args.queries_only:
            from collections import Counter

            c = Counter((q["kind"], stage(space, wc.chain, q["q0"], q["q1"])) for q in queries)
            info["stages"] = {f"{k} {st}": v for (k, st), v in sorted(c.items())}
            print(name, json.dumps(info), file=sys.stderr, flush=True)
            continue
        limits = Limits.from_cell(wc.robot, wc.cell.motion)
        dt = wc.cell.motion.ipo_cycle_ms / 1000.0
        for k, q in enumerate(queries):
            how = stage(space, wc.chain, q["q0"], q["q1"])
            order = names if k % 2 == 0 else names[::-1]
            res = {n: measure(plans[n], wc, space, q, limits, dt, seed=k) for n in order}
            rows.append({"cell": name, "kind": q["kind"], "name": q["name"], "direct_free": how == "direct", "stage": how,
                         "q0_deg": np.round(np.degrees(q["q0"]), 3).tolist(),
                         "q1_deg": np.round(np.degrees(q["q1"]), 3).tolist(),
                         "planners": {n: res[n] for n in names}})
            load.append(os.getloadavg()[0])
            print(f"{name:11s} {q['kind']:12s} {q['name'][:50]:50s} {how:8s} "
                  + " | ".join(f"{res[n]['ok']!s:5s} {res[n]['wall_s']:7.3f}s {res[n].get('ptp_s', float('nan')):6.2f}"
                               for n in names), file=sys.stderr, flush=True)
    if args.queries_only:
        tot = {}
        for info in cells.values():
            for k, v in info["stages"].items():
                tot[k] = tot.get(k, 0) + v
        print(json.dumps(tot, indent=1), f"\nsearch: {sum(v for k, v in tot.items() if k.endswith(' search'))}")
        return

    def blocked(r):
        return not r["direct_free"]

    def searched(r):
        return r["stage"] == "search"

    summary = {"all": summarise(rows, names, lambda r: True),
               "blocked": summarise(rows, names, blocked),
               "searched": summarise(rows, names, searched),
               "searched_station": summarise(rows, names, lambda r: searched(r) and r["kind"] in ("program", "seam-to-seam")),
               "searched_random": summarise(rows, names, lambda r: searched(r) and r["kind"] == "random"),
               "searched_other": summarise(rows, names, lambda r: searched(r) and r["kind"] in ("variant", "seam"))}
    counts = {}
    for r in rows:
        c = counts.setdefault(r["cell"], {}).setdefault(r["kind"], {})
        c[r["stage"]] = c.get(r["stage"], 0) + 1
    from seamgen.motion import omplptp

    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, check=False).stdout.strip()

    out = {"commit": git("rev-parse", "HEAD"), "uncommitted_changes": bool(git("status", "--porcelain")),
           "machine": platform.processor() or platform.machine(), "cores": os.cpu_count(),
           "python": platform.python_version(), "ompl": version("ompl"),
           "command": " ".join(["python", "benchmarks/relocation.py", *sys.argv[1:]]),
           "settings": {"home_made": {"RRT_STEP_RAD": RRT_STEP_RAD, "RRT_NODES": RRT_NODES,
                                      "RRT_SHORTCUTS": RRT_SHORTCUTS},
                        "ompl": {"PLANNER": list(omplptp.PLANNER), "BUDGET_S": omplptp.BUDGET_S, "MAX_CHECKS": omplptp.MAX_CHECKS,
                                 "RANGE_RAD": omplptp.RANGE_RAD, "NARROW_RAD": omplptp.NARROW_RAD,
                                 "SIMPLIFY": list(omplptp.SIMPLIFY), "SIMPLIFY_STEPS": omplptp.SIMPLIFY_STEPS}},
           "wall_s": round(time.perf_counter() - t_start, 1), "seed": SEED, "random_pairs_per_cell": args.random,
           "load_1min": {"min": round(min(load), 2), "median": round(float(np.median(load)), 2), "max": round(max(load), 2)},
           "cells": cells, "queries": len(rows), "blocked_direct": sum(blocked(r) for r in rows),
           "searched": summary["searched"]["queries"], "counts": counts, "summary": summary, "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{len(rows)} queries, {out['blocked_direct']} with a blocked direct move, "
          f"{out['searched']} of those past the retract via points; {out['wall_s']} s\n")
    print(table(summary["all"], names, "All queries") + "\n")
    print(table(summary["blocked"], names, "Direct move blocked") + "\n")
    print(table(summary["searched"], names, "Direct move and retract vias blocked (the planner searches)") + "\n")
    print(table(summary["searched_station"], names, "Searched, station-program queries (program, seam-to-seam)") + "\n")
    print(table(summary["searched_random"], names, "Searched, random pairs"))


def stage(space, chain, q0, q1) -> str:
    """Which step of plan_ptp answers the query: "direct", "retract" (one via point pulling
    the gun back), "search" (the planners differ only here) or "end not free"."""
    from seamgen.motion.assembly import plan_ptp

    if space.segment(q0, q1):
        return "direct"
    called = []
    vias = plan_ptp(space, chain, q0, q1, search=lambda *a: called.append(1))
    return "search" if called else "retract" if vias is not None else "end not free"

# -- the home-made RRT-Connect that plan_ptp used before OMPL (kept here as the reference) --
RRT_STEP_RAD = 0.6  # RRT-Connect extension step (max over joints)
RRT_NODES = 1500  # RRT-Connect iterations before giving up
RRT_SHORTCUTS = 60  # random shortcut attempts on a found path


def home_made_rrt(space, chain, q0, q1, seed: int = 0):
    """plan_ptp's search before OMPL: RRT-Connect (deterministic seed) with shortcutting,
    sampling within pi of the two ends; None after RRT_NODES iterations."""
    from seamgen.motion.assembly import free_segment

    rng = np.random.default_rng(seed)
    lower, upper = chain.lower, chain.upper
    lo = np.maximum(lower, np.minimum(q0, q1) - np.pi)  # sample near the two ends (wrist joints turn +-350 deg)
    hi = np.minimum(upper, np.maximum(q0, q1) + np.pi)
    trees = [([q0], [-1]), ([q1], [-1])]

    def extend(tree, target):
        nodes, parent = tree
        Q = np.array(nodes)
        k = int(np.argmin(np.max(np.abs(Q - target), axis=1)))
        d = target - Q[k]
        step = np.max(np.abs(d))
        new = target if step <= RRT_STEP_RAD else Q[k] + d * (RRT_STEP_RAD / step)
        if not free_segment(space, Q[k], new):
            return None
        nodes.append(new)
        parent.append(k)
        return new

    def chain_of(tree, k):
        nodes, parent = tree
        out = []
        while k != -1:
            out.append(nodes[k])
            k = parent[k]
        return out

    for it in range(RRT_NODES):
        a, b = trees[it % 2], trees[1 - it % 2]
        target = rng.uniform(lo, hi) if rng.random() > 0.1 else b[0][0]
        new = extend(a, target)
        if new is None:
            continue
        while True:  # connect the other tree greedily
            got = extend(b, new)
            if got is None:
                break
            if np.max(np.abs(got - new)) < 1e-12:
                pa = chain_of(a, len(a[0]) - 1)[::-1]
                pb = chain_of(b, len(b[0]) - 1)
                path = pa + pb[1:]
                if it % 2 == 1:
                    path = path[::-1]
                return _shortcut(space, path, rng)
    return None


def _shortcut(space, path, rng):
    from seamgen.motion.assembly import free_segment

    path = list(path)
    for _ in range(RRT_SHORTCUTS):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i > 1 and free_segment(space, path[i], path[j]):
            path = path[:i + 1] + path[j:]
    return path


if __name__ == "__main__":
    main()
