"""RRT-Connect written against OMPL's ``ob.Planner``, with a pluggable sampler.

OMPL's C++ RRT-family planners draw their samples from the state space's own sampler,
which the 2.0.1 Python bindings cannot replace. This planner is a Python
``ob.Planner`` subclass (``SimpleSetup.solve`` and ``ompl.tools.Benchmark`` run it like
any other planner) implementing bidirectional RRT-Connect (Kuffner and LaValle 2000):
grow a tree towards a sample with one step of at most ``range`` (rad), then greedily
connect the other tree to the new node; swap trees each iteration. Samples come from a
:class:`~sca_gym.planners.sampling.GradientGuidedSampler` (guided or uniform), motions
are checked with the problem's validity (``segment_valid``), and the solution is
handed to the problem definition as an ``og.PathGeometric``.

Start and goal come from the problem definition, as in every OMPL planner: the start
states through ``getPlannerInputStates().nextStart()`` and the goal through
``nextGoal`` (a ``GoalState`` or any sampleable goal region), so a user-built
``SimpleSetup`` or ``ompl.tools.Benchmark`` plans its own query.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob
from ompl import geometric as og


class _Tree:
    def __init__(self, root: np.ndarray, capacity: int = 1024) -> None:
        self.nodes = np.empty((capacity, root.size))
        self.parent = np.empty(capacity, dtype=int)
        self.nodes[0], self.parent[0], self.size = root, -1, 1

    def add(self, x: np.ndarray, parent: int) -> int:
        if self.size == len(self.nodes):
            self.nodes = np.concatenate([self.nodes, np.empty_like(self.nodes)])
            self.parent = np.concatenate([self.parent, np.empty_like(self.parent)])
        self.nodes[self.size], self.parent[self.size] = x, parent
        self.size += 1
        return self.size - 1

    def nearest(self, x: np.ndarray) -> int:
        diff = self.nodes[:self.size] - x
        return int(np.argmin(np.einsum("ij,ij->i", diff, diff)))

    def branch(self, i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(self.nodes[i])
            i = self.parent[i]
        return out


class GuidedRRTConnect(ob.Planner):
    """RRT-Connect with samples from ``sampler``.

    Args:
        si: the problem's space information.
        problem: the :class:`~sca_gym.planners.problem.JointSpaceProblem`.
        validity: its validity (learned or mesh) for states and motions.
        sampler: a :class:`~sca_gym.planners.sampling.GradientGuidedSampler`.
        range: longest extension (rad); default 0.2 x the space's maximum extent, as
            OMPL's RRTConnect.
    """

    def __init__(self, si, problem, validity, sampler, range: float | None = None,
                 name: str | None = None) -> None:
        super().__init__(si, name or ("GuidedRRTConnect" if sampler.guided
                                      else "PyRRTConnect"))
        self.problem, self.validity, self.sampler = problem, validity, sampler
        self.range = range or 0.2 * problem.max_extent
        self.iterations = 0
        self.start: np.ndarray | None = None  # read from the problem definition
        self.solution: np.ndarray | None = None
        self._keep: list = []

    def _extend(self, tree: _Tree, x: np.ndarray) -> tuple[str, int]:
        near = tree.nearest(x)
        base = tree.nodes[near]
        delta = x - base
        dist = float(np.linalg.norm(delta))
        reached = dist <= self.range
        new = x if reached else base + delta * (self.range / dist)
        if not self.validity.valid(new) or not self.validity.segment_valid(base, new):
            return "trapped", -1
        return ("reached" if reached else "advanced"), tree.add(new, near)

    def _query(self, ptc) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The first valid start and goal of the problem definition (goal regions
        sampled), or None for the one that is missing."""
        pis = self.getPlannerInputStates()
        pis.restart()  # each solve plans the whole query anew
        start = pis.nextStart()
        start = None if start is None else self.problem.to_array(start)
        goal = pis.nextGoal(ptc)
        return start, None if goal is None else self.problem.to_array(goal)

    def solve(self, ptc) -> ob.PlannerStatus:
        self.solution = None
        self.start, goal = self._query(ptc)
        if self.start is None:
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        if goal is None:
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        trees = [_Tree(self.start), _Tree(goal)]
        while not ptc():
            self.iterations += 1
            a, b = trees[0], trees[1]
            status, i = self._extend(a, self.sampler.sample())
            if status != "trapped":
                target = a.nodes[i]
                status_b, j = "advanced", -1
                while status_b == "advanced" and not ptc():
                    status_b, j = self._extend(b, target)
                if status_b == "reached":
                    # root of a ... node i == node j ... root of b
                    self.solution = np.array(a.branch(i)[::-1] + b.branch(j)[1:])
                    break
            trees = [b, a]
        if self.solution is None:
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        # Order from start to goal: the tree rooted at the start comes first.
        if not np.allclose(self.solution[0], self.start):
            self.solution = self.solution[::-1]
        path = og.PathGeometric(self.getSpaceInformation())
        for x in self.solution:
            state = self.problem.to_state(x)
            self._keep.append(state)
            path.append(state)
        self._keep.append(path)
        self.getProblemDefinition().addSolutionPath(path, False, -1.0, self.getName())
        return ob.PlannerStatus(ob.PlannerStatus.EXACT_SOLUTION)

    def clear(self) -> None:
        super().clear()
        self.solution = None
