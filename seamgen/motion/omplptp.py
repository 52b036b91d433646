"""PTP via points from OMPL (the Open Motion Planning Library, its `ompl` Python wheel):
the search of seamgen.motion.assembly.plan_ptp (its default since it replaced the home-made
RRT-Connect, which benchmarks/relocation.py keeps as the reference).

    plan_ptp_ompl(space, chain, q0, q1)  ->  [q0, via, ..., q1] | None

The cheap steps stay those of `plan_ptp` (the direct move when it is free, then one via point
that pulls the gun back along its axis or up); only what they leave goes to OMPL
(`ompl_search`, passed to `plan_ptp` as its `search`):

* State space: `RealVectorStateSpace` over the joints (rad), bounded by the joint limits,
  narrowed by default to [min(q0, q1) - NARROW_RAD, max(q0, q1) + NARROW_RAD] like the
  home-made planner (the wrist joints of a KUKA turn +-350 deg; a via point a whole turn
  away is never wanted).
* Validity: `space.free` per state; motion validation: a `MotionValidator` subclass whose
  checkMotion is `space.segment` (the motion-bound bisection of
  seamgen.collision.freespace), so OMPL never accepts an edge on its own interpolation.
* Planners: `RRTConnect` (extension length RANGE_RAD, L2 over the joints), and when it finds
  nothing within its budget, `BKPIECE1` (bi-directional KPIECE: two trees grown towards the
  less covered cells of a projection of the joint space). Measured on the 58 relocation
  queries of the seven example cells that need a search (benchmarks/relocation.py,
  docs/benchmarks.md): the chain RRTConnect -> BKPIECE1 solves all 58, the home-made
  RRT-Connect 56, RRTConnect alone 55 and BKPIECE1 alone 55 (its paths ~13 % more PTP
  time); the chain's PTP time equals the home-made one's and its wall-time tail is cut by
  the budget. PLANNERS lists what can be chosen instead (`planner`); the asymptotically optimal ones (BIT*,
  AORRTC) are stopped at their first solution (a path-length objective whose cost threshold
  any path meets), like RRT-Connect. Not PRM: its solve() checks for a solution in a second
  C++ thread that calls back into Python (the termination condition) while the planning
  thread holds the GIL, and hung in a measurement.
* Termination (each planner): the first exact solution, or `max_checks` motion checks (the
  budget: ~5 s of an idle core, a motion check being one `space.segment` bisection), or
  `budget_s` of wall time, a safety net far beyond it. The check count, not the clock, ends
  a search, so the same seed and inputs give the same answer at any load (with a 5 s clock
  budget a loaded machine had RRT-Connect give up early and a move home left blocked that an
  idle one planned: docs/benchmarks.md, "Zero-shot transfer").
* Simplification: OMPL's `PathSimplifier`, `reduceVertices` then `collapseCloseVertices` and
  `reduceVertices` again (a PTP via point is a stop: fewer vias are worth more than a
  slightly shorter joint path; see benchmarks/relocation.py for the variants measured),
  each with a fixed number of steps, so the result does not depend on time.
* Determinism: OMPL seeds every random generator it makes from one global seed generator;
  `RNG.setSeed(seed + 1)` right before the planner's objects are made resets it (OMPL logs
  an error that seeding after the first use is not deterministic in general; that message is
  silenced: here every generator is made afresh after the reset, in the same order), so the
  same seed and inputs give the same path.
* Every segment of the returned path is checked again with `space.segment`; a path with a
  segment that fails (not expected: the motion validator is that test) gives None."""

from __future__ import annotations

import functools
import time
from itertools import pairwise

import numpy as np

from seamgen.motion.assembly import free_segment, plan_ptp

PLANNER = ("RRTConnect", "BKPIECE1")  # tried in turn: the first that finds a path wins
BUDGET_S = 60.0  # wall-time safety net of each planner tried (s); MAX_CHECKS is the budget
MAX_CHECKS = 600  # motion checks (space.segment calls) before a planner gives up (~50-150 per s)
RANGE_RAD = 1.0  # extension length of the tree planners (L2 over the joints, rad)
NARROW_RAD = np.pi  # sample within this of the two ends (per joint), inside the joint limits
SIMPLIFY_STEPS = 60  # maxSteps of each PathSimplifier call (0 would be OMPL's path-length based default)
SIMPLIFY = ("reduce", "collapse", "reduce")  # the PathSimplifier steps, in order
FIRST_SOLUTION_COST = 1e9  # rad: the cost threshold that stops optimising planners at their first path

PLANNERS = ("RRTConnect", "BKPIECE1", "BITstar", "AORRTC")  # what `planner` may name


def plan_ptp_ompl(space, chain, q0, q1, seed: int = 0, budget_s: float = BUDGET_S, **options
                  ) -> list[np.ndarray] | None:
    """Joint-space via points q0, ..., q1 whose straight segments are free in `space` (see
    seamgen.motion.assembly.plan_ptp; the same cheap steps first), OMPL for the rest
    (`ompl_search`, options passed on). None if no path is found within the budget."""
    search = functools.partial(ompl_search, budget_s=budget_s, **options)
    return plan_ptp(space, chain, np.asarray(q0, float), np.asarray(q1, float), seed, search=search)


def ompl_search(space, chain, q0, q1, seed: int = 0, budget_s: float = BUDGET_S, max_checks: int | None = MAX_CHECKS,
                planner: str | tuple[str, ...] = PLANNER, range_rad: float = RANGE_RAD,
                narrow_rad: float | None = NARROW_RAD, simplify: tuple[str, ...] = SIMPLIFY,
                stats: dict | None = None) -> list[np.ndarray] | None:
    """OMPL's answer for q0 -> q1 (both free) alone: via points [q0, ..., q1] with every
    segment free per `space.segment`, or None. planner: one of PLANNERS, or several tried in
    turn until one finds a path (each with its own budget_s and max_checks); range_rad: the
    extension length of the tree planners; narrow_rad: None samples the whole joint range;
    simplify: PathSimplifier steps ("reduce", "collapse", "shortcut" = partialShortcutPath);
    stats: a dict that receives what the search did (per planner tried: checks, states, raw
    states of the path, status; "planner": the one that found the path)."""
    names = (planner,) if isinstance(planner, str) else tuple(planner)
    tried = []
    for name in names:
        one: dict = {"planner": name}
        path = _search_one(space, chain, q0, q1, seed, budget_s, max_checks, name, range_rad, narrow_rad, simplify, one)
        tried.append(one)
        if path is not None:
            break
    if stats is not None:
        stats.update(tried=tried, planner=tried[-1]["planner"] if path is not None else None,
                     checks=sum(t["checks"] for t in tried), states=sum(t["states"] for t in tried),
                     status=tried[-1]["status"])
    return path


def _search_one(space, chain, q0, q1, seed, budget_s, max_checks, planner, range_rad, narrow_rad, simplify,
                stats: dict) -> list[np.ndarray] | None:
    """One OMPL planner on q0 -> q1 (see `ompl_search`)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    n = len(q0)
    lower, upper = np.asarray(chain.lower, float), np.asarray(chain.upper, float)
    if narrow_rad is not None:
        lower = np.maximum(lower, np.minimum(q0, q1) - narrow_rad)
        upper = np.minimum(upper, np.maximum(q0, q1) + narrow_rad)
    lower, upper = np.minimum(lower, np.minimum(q0, q1)), np.maximum(upper, np.maximum(q0, q1))

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # the re-seeding error (see the module docstring), planner chatter
    try:
        ou.RNG.setSeed(int(seed) + 1)  # 0 is not a seed to OMPL
        ss = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for k in range(n):
            bounds.setLow(k, float(lower[k]))
            bounds.setHigh(k, float(upper[k]))
        ss.setBounds(bounds)
        si = ob.SpaceInformation(ss)

        def vec(state) -> np.ndarray:
            return np.array([state[k] for k in range(n)])

        counts = {"states": 0, "checks": 0}

        def valid(state) -> bool:
            counts["states"] += 1
            return bool(space.free(vec(state)[None])[0])

        class SegmentValidator(ob.MotionValidator):
            """OMPL's motion check = FreeSpace.segment (OMPL never interpolates on its own)."""

            def checkMotion(self, s1, s2, *last_valid) -> bool:  # OMPL's name
                counts["checks"] += 1  # the lastValid overload is not used by these planners
                return free_segment(space, vec(s1), vec(s2))

        si.setStateValidityChecker(valid)
        validator = SegmentValidator(si)  # kept referenced until the end: OMPL holds it
        si.setMotionValidator(validator)
        si.setup()
        pdef = ob.ProblemDefinition(si)
        start, goal = si.allocState(), si.allocState()
        for k in range(n):
            start[k], goal[k] = float(q0[k]), float(q1[k])
        pdef.setStartAndGoalStates(start, goal)
        objective = ob.PathLengthOptimizationObjective(si)
        objective.setCostThreshold(ob.Cost(FIRST_SOLUTION_COST))  # any path satisfies it
        pdef.setOptimizationObjective(objective)
        algo = _make_planner(og, si, planner, range_rad)
        algo.setProblemDefinition(pdef)
        algo.setup()
        deadline = time.perf_counter() + budget_s
        cap = np.inf if max_checks is None else max_checks

        def stop() -> bool:
            return time.perf_counter() > deadline or counts["checks"] >= cap or pdef.hasExactSolution()

        status = algo.solve(ob.PlannerTerminationCondition(stop))
        exact = pdef.hasExactSolution()
        raw = None
        if exact:
            path = pdef.getSolutionPath()
            raw = path.getStateCount()
            _simplify(og, si, path, simplify)
            Q = [vec(s) for s in path.getStates()]
    finally:
        ou.setLogLevel(level)
    stats.update(counts, status=str(status), raw_states=raw)
    if not exact:
        return None
    if not (np.allclose(Q[0], q0, atol=1e-9) and np.allclose(Q[-1], q1, atol=1e-9)):
        return None
    Q[0], Q[-1] = q0, q1  # the exact arrays of the contract
    Q = [q for i, q in enumerate(Q) if i == 0 or np.max(np.abs(q - Q[i - 1])) > 0]
    if not all(free_segment(space, a, b) for a, b in pairwise(Q)):
        return None
    return Q


def _make_planner(og, si, name: str, range_rad: float):
    if name == "RRTConnect":
        p = og.RRTConnect(si)
        p.setRange(range_rad)
    elif name == "BKPIECE1":
        p = og.BKPIECE1(si)
        p.setRange(range_rad)
    elif name == "BITstar":
        p = og.BITstar(si)
    elif name == "AORRTC":
        p = og.AORRTC(si)
        p.setRange(range_rad)
    else:
        raise ValueError(f"unknown OMPL planner {name!r}; one of {', '.join(PLANNERS)}")
    return p


def _simplify(og, si, path, steps) -> None:
    """OMPL's PathSimplifier, step by step with fixed step counts (deterministic)."""
    ps = og.PathSimplifier(si)
    for step in steps:
        if path.getStateCount() <= 2:
            return
        if step == "reduce":
            ps.reduceVertices(path, SIMPLIFY_STEPS)
        elif step == "collapse":
            ps.collapseCloseVertices(path, SIMPLIFY_STEPS)
        elif step == "shortcut":
            ps.partialShortcutPath(path, SIMPLIFY_STEPS)
        else:
            raise ValueError(f"unknown PathSimplifier step {step!r}")
