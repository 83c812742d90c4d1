"""State validity for OMPL: the learned Gamma or the exact meshes.

Each checker has a numpy core (``valid(x)``, ``clearance(x)``, ``segment_valid``) used by
our own code, and hands OMPL an ``ob.StateValidityChecker`` subclass:

* :class:`LearnedValidity` -> :class:`LearnedValidityChecker`: a state is valid when
  every Gamma_k of the submodels that the planned joints move exceeds ``margin``;
  ``clearance`` = min_k Gamma_k - margin. Motions are checked by the certified
  :class:`~sca_gym.planners.motion.LipschitzMotionValidator`.
* :class:`MeshValidity` -> :class:`MeshValidityChecker`: valid when no checked link
  pair of those submodels is closer than ``threshold`` (1 cm, the models' collided
  threshold) by :class:`MeshChecker`; ``clearance`` = smallest mesh distance minus the
  threshold. Motions: OMPL's discrete check at the problem's resolution.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob

from sca_gym.boundary import Boundary
from sca_gym.checks import check_number
from sca_gym.labels import COLLIDED
from sca_gym.mesh_checker import MeshChecker

from .motion import LipschitzMotionValidator, SegmentCertifier

#: Gamma units. Chosen on the committed uniform held-out sets (all ten submodels): at
#: margin 0 / 1 / 2 / 3, 3.2 / 1.4 / 0.5 / 0.2 % of the collided postures pass as valid,
#: while 0.5-3.1 % of the free ones are rejected at 2 (README, planning section).
DEFAULT_MARGIN = 2.0


class LearnedValidity:
    """Learned Gamma on a :class:`~sca_gym.planners.problem.JointSpaceProblem`."""

    name = "learned"

    def __init__(self, problem, boundary: Boundary | None = None,
                 margin: float = DEFAULT_MARGIN) -> None:
        self.problem = problem
        self.boundary = boundary or Boundary.load(robot=problem.robot, backend="native")
        self.margin = check_number("margin", margin)
        self.submodels = tuple(problem.submodels())
        self.rows = np.array(self.submodels) - 1  # their rows in Gamma's (10,)
        self.checks = 0
        self.certifier = SegmentCertifier(self)

    def gamma_q(self, q: np.ndarray) -> np.ndarray:
        """Gamma of the relevant submodels at posture ``q`` (29,)."""
        return self.boundary.gamma_of(q, self.submodels, check=False)

    def gamma_and_grad(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gamma (k,) and its gradient over the planned joints (k, dim)."""
        g, grad = self.boundary.gamma_of(self.problem.full(x), self.submodels, grad=True,
                                         check=False)
        return g, grad[:, self.problem.joints]

    def valid(self, x: np.ndarray) -> bool:
        self.checks += 1
        return bool(self.gamma_q(self.problem.full(x)).min() > self.margin)

    def clearance(self, x: np.ndarray) -> float:
        return float(self.gamma_q(self.problem.full(x)).min() - self.margin)

    def segment_valid(self, x1: np.ndarray, x2: np.ndarray) -> bool:
        return self.certifier.segment_valid(x1, x2)

    def describe(self, x: np.ndarray) -> str:
        g = self.gamma_q(self.problem.full(x))
        k = int(np.argmin(g))
        return (f"Gamma of submodel {self.rows[k] + 1} is {g[k]:.2f}, margin "
                f"{self.margin:g}")

    def validity_checker(self, si) -> LearnedValidityChecker:
        return LearnedValidityChecker(si, self)

    def motion_validator(self, si) -> LipschitzMotionValidator:
        return LipschitzMotionValidator(si, self)


class MeshValidity:
    """Exact mesh distances on a :class:`~sca_gym.planners.problem.JointSpaceProblem`."""

    name = "mesh"

    def __init__(self, problem, checker: MeshChecker | None = None,
                 threshold: float = COLLIDED) -> None:
        self.problem = problem
        self.checker = checker or MeshChecker(problem.robot)
        self.threshold = check_number("threshold", threshold, positive=True)
        self.checker.check_levels((self.threshold, self.threshold))
        self._submodels = problem.submodels()
        self.checks = 0

    def distances(self, q: np.ndarray) -> np.ndarray:
        return self.checker.query(q, self._submodels,
                                  levels=(self.threshold, self.threshold))[0]

    def valid(self, x: np.ndarray) -> bool:
        self.checks += 1
        return bool(self.distances(self.problem.full(x)).min() >= self.threshold)

    def clearance(self, x: np.ndarray) -> float:
        d = self.checker.distances(self.problem.full(x), self._submodels)
        return float(d.min() - self.threshold)

    def segment_valid(self, x1: np.ndarray, x2: np.ndarray) -> bool:
        """Discrete check at the problem's resolution (x1 taken as checked)."""
        return discrete_segment_valid(self, x1, x2)

    def describe(self, x: np.ndarray) -> str:
        return closest_pair_text(self.checker, self.problem.full(x), self._submodels,
                                 self.threshold)

    def validity_checker(self, si) -> MeshValidityChecker:
        return MeshValidityChecker(si, self)

    def motion_validator(self, si) -> None:
        return None  # OMPL's DiscreteMotionValidator


def discrete_segment_valid(validity, x1: np.ndarray, x2: np.ndarray) -> bool:
    """``validity.valid`` every ``resolution x max_extent`` along x1-x2 (x1 taken as
    checked): OMPL's discrete motion check."""
    problem = validity.problem
    step = problem.resolution * problem.max_extent
    n = max(int(np.ceil(np.linalg.norm(x2 - x1) / step)), 1)
    return all(validity.valid(x1 + (x2 - x1) * t) for t in np.arange(1, n + 1) / n)


def closest_pair_text(checker: MeshChecker, q: np.ndarray, submodels, threshold: float
                      ) -> str:
    """"link_a - link_b at D cm by the meshes, threshold T cm" for posture ``q``."""
    d, pairs = checker.query(q, list(submodels))
    k = int(np.argmin(d))
    return (f"{pairs[k][0]} - {pairs[k][1]} at {d[k] * 100:.2f} cm by the meshes, "
            f"threshold {threshold * 100:g} cm")


class _ValidityChecker(ob.StateValidityChecker):
    """An ``ob.StateValidityChecker`` over a numpy validity core."""

    def __init__(self, si: ob.SpaceInformation, validity) -> None:
        super().__init__(si)
        self.validity = validity

    def isValid(self, state) -> bool:
        return self.validity.valid(self.validity.problem.to_array(state))

    def clearance(self, state) -> float:
        return self.validity.clearance(self.validity.problem.to_array(state))


class LearnedValidityChecker(_ValidityChecker):
    """``ob.StateValidityChecker`` on the learned Gamma (see :class:`LearnedValidity`):
    valid when every relevant Gamma exceeds the margin; clearance min Gamma - margin."""


class MeshValidityChecker(_ValidityChecker):
    """``ob.StateValidityChecker`` on exact mesh distances (see :class:`MeshValidity`):
    valid when no checked pair is closer than the threshold; clearance in metres."""
