"""OMPL plugin of sca-gym (``sca_gym.planners``): plan in the iCub's joint space with
the learned self-collision boundary.

* :class:`JointSpaceProblem`: a ``RealVectorStateSpace`` over a preset of joints
  ("arms" 14, "upper_body" 17, "whole_body" 29), the others held.
* :class:`LearnedValidityChecker` / :class:`MeshValidityChecker`: OMPL state validity
  checkers on Gamma or on the exact meshes (numpy cores :class:`LearnedValidity`,
  :class:`MeshValidity`).
* :class:`HybridValidity` / :class:`HybridValidityChecker`: Gamma where it is confident,
  the exact meshes in a band around its boundary calibrated on held-out data.
* :class:`LipschitzMotionValidator`: segments certified free with Lipschitz bounds.
* :class:`GradientGuidedSampler`, :class:`GradientValidStateSampler` (PRM family) and
  :class:`GuidedRRTConnect` (an ``ob.Planner``): gradient-guided sampling.
* :func:`plan`, :func:`verify_path`, :func:`plan_verified` (repair).

Example::

    from sca_gym.planners import JointSpaceProblem, plan, verify_path
    problem = JointSpaceProblem(joints="arms")
    result = plan(problem, start, goal, planner="RRTConnect", time_limit=2.0)
"""

from __future__ import annotations

import atexit
import os
import sys


def _hide_nanobind_leak_report() -> None:
    # nanobind reports "leaked instances" of OMPL objects at interpreter teardown,
    # after atexit handlers: point stderr at /dev/null just before, flushing first.
    try:
        sys.stderr.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
    except OSError:  # pragma: no cover - best effort
        pass


atexit.register(_hide_nanobind_leak_report)

from .hybrid import HybridValidity, HybridValidityChecker, calibrate_bands  # noqa: E402
from .motion import (  # noqa: E402
    BoxLipschitz,
    LipschitzMotionValidator,
    SegmentCertifier,
    global_lipschitz,
)
from .planning import PLANNERS, PlanResult, plan, seed_ompl  # noqa: E402
from .problem import PRESETS, JointSpaceProblem  # noqa: E402
from .rrt_connect import GuidedRRTConnect  # noqa: E402
from .sampling import GradientGuidedSampler, GradientValidStateSampler  # noqa: E402
from .validity import (  # noqa: E402
    LearnedValidity,
    LearnedValidityChecker,
    MeshValidity,
    MeshValidityChecker,
)
from .verify import Verification, plan_verified, verify_path  # noqa: E402

__all__ = [
    "PLANNERS", "PRESETS", "BoxLipschitz", "GradientGuidedSampler",
    "GradientValidStateSampler", "GuidedRRTConnect", "HybridValidity",
    "HybridValidityChecker", "JointSpaceProblem", "LearnedValidity",
    "LearnedValidityChecker", "LipschitzMotionValidator", "MeshValidity",
    "MeshValidityChecker", "PlanResult", "SegmentCertifier", "Verification",
    "calibrate_bands", "global_lipschitz", "plan", "plan_verified", "seed_ompl",
    "verify_path",
]
