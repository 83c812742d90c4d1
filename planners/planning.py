"""One call from a query to a path: build the set-up, pick the planner, solve."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from .rrt_connect import GuidedRRTConnect
from .sampling import GradientGuidedSampler, GradientValidStateSampler
from .validity import LearnedValidity

#: OMPL planners that work here with these checkers, and ours.
PLANNERS = ("RRTConnect", "RRT", "PRM", "PRMstar", "BITstar", "KPIECE1", "GuidedRRTConnect",
            "PyRRTConnect")
PRM_FAMILY = ("PRM", "PRMstar")


@dataclass
class PlanResult:
    """Outcome of :func:`plan`: ``path`` (K, 29) rad or None, times and counts.

    ``solve_time`` and ``simplification_time`` are OMPL's own figures (its benchmark
    logs' ``time`` and ``simplification_time``); ``seconds`` is their sum, what the
    caller waited for."""

    solved: bool
    path: np.ndarray | None
    seconds: float
    planner: str
    length: float
    sampler_calls: int
    state_checks: int
    solve_time: float = float("nan")
    simplification_time: float = 0.0


def make_planner(name: str, si, problem, validity, sampler: GradientGuidedSampler | None):
    if name in ("GuidedRRTConnect", "PyRRTConnect"):
        return GuidedRRTConnect(si, problem, validity, sampler, name=name)
    if name not in PLANNERS:
        raise ValueError(f"unknown planner '{name}'; choose one of {PLANNERS}")
    if name == "PRMstar":
        return og.PRMstar(si)
    return getattr(og, name)(si)


def plan(problem, start, goal, validity=None, planner: str = "RRTConnect",
         time_limit: float = 5.0, guided: bool = False, simplify: bool = True,
         seed: int | None = None) -> PlanResult:
    """Plan from ``start`` to ``goal`` (postures (29,) or planned-joint vectors).

    Args:
        problem: a :class:`~sca_gym.planners.problem.JointSpaceProblem`.
        validity: :class:`LearnedValidity` (default) or :class:`MeshValidity`.
        planner: a name of :data:`PLANNERS`. ``GuidedRRTConnect`` samples with the
            gradient-guided sampler, ``PyRRTConnect`` is the same planner sampling
            uniformly; for PRM/PRM*, ``guided`` installs the guided valid-state sampler.
        time_limit: seconds of solving, > 0; ``math.inf`` solves until a solution is
            found. Simplification gets at most ``min(1, time_limit)`` s more.
        simplify: shortcut the solution (OMPL's path simplifier).
        seed: seeds our samplers; OMPL's own generator is seeded once per process with
            :func:`seed_ompl`.

    A start given as a posture (29,) is planned from as given: the joints the problem
    does not plan are held where the start has them (for this query; ``problem.hold``
    is unchanged afterwards), and a goal posture that holds them elsewhere is refused.

    Raises:
        ValueError: the start or goal is in collision for ``validity`` (before planning),
            a bad ``time_limit``, or a start and goal that differ in held joints.
    """
    if not isinstance(time_limit, int | float) or math.isnan(time_limit) or time_limit <= 0:
        raise ValueError(f"time_limit must be a number of seconds > 0 (math.inf: until "
                         f"solved); got {time_limit!r}")
    validity = validity or LearnedValidity(problem)
    hold = problem.query_hold(start, goal)
    saved, problem.hold = problem.hold, hold
    try:
        return _plan(problem, start, goal, validity, planner, float(time_limit), guided,
                     simplify, seed)
    finally:
        problem.hold = saved


def _plan(problem, start, goal, validity, planner, time_limit, guided, simplify, seed
          ) -> PlanResult:
    x_start, x_goal = problem.check_query(validity, start, goal)
    ss = problem.simple_setup(validity)
    si = ss.getSpaceInformation()
    sampler = None
    if planner == "GuidedRRTConnect" or guided:
        sampler = GradientGuidedSampler(_learned(validity, problem), seed=seed)
    elif planner == "PyRRTConnect":
        sampler = GradientGuidedSampler(_learned(validity, problem), guided=False, seed=seed)
    if planner in PRM_FAMILY and guided:
        allocator = _allocator(sampler)
        problem._keep.append(allocator)
        si.setValidStateSamplerAllocator(allocator)
    ss.setStartAndGoalStates(problem.to_state(x_start), problem.to_state(x_goal))
    pl = make_planner(planner, si, problem, validity, sampler)
    problem._keep.append(pl)
    ss.setPlanner(pl)
    checks0 = validity.checks
    if math.isinf(time_limit):
        ptc = ob.exactSolnPlannerTerminationCondition(ss.getProblemDefinition())
        problem._keep.append(ptc)
        ss.solve(ptc)
    else:
        ss.solve(time_limit)
    solve_time = ss.getLastPlanComputationTime()
    solved = bool(ss.haveExactSolutionPath())
    simplification_time = 0.0
    if solved and simplify:
        ss.simplifySolution(min(1.0, time_limit))
        simplification_time = ss.getLastSimplificationTime()
    path = problem.path_array(ss.getSolutionPath()) if solved else None
    return PlanResult(solved, path, solve_time + simplification_time, planner,
                      float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
                      if solved else float("nan"),
                      sampler.calls if sampler else 0, validity.checks - checks0,
                      solve_time, simplification_time)


_SEEDED: list[int] = []


def seed_ompl(seed: int) -> None:
    """Seed OMPL's random generator; OMPL allows this once per process, before any
    sampling (later calls are ignored here instead of printing OMPL's error)."""
    if not _SEEDED:
        ou.RNG.setSeed(max(int(seed), 1))  # OMPL refuses 0
        _SEEDED.append(seed)


def _learned(validity, problem) -> LearnedValidity:
    """The learned validity behind gradient sampling (a mesh run still samples with
    Gamma's gradient but checks states with meshes)."""
    return validity if isinstance(validity, LearnedValidity) else LearnedValidity(problem)


def _allocator(sampler):
    def allocate(si):
        vss = GradientValidStateSampler(si, sampler)
        sampler._keep = getattr(sampler, "_keep", []) + [vss]
        return vss
    return allocate


__all__ = ["PLANNERS", "PlanResult", "make_planner", "plan", "seed_ompl"]
