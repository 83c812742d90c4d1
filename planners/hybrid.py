"""Exact in the band: Gamma decides where it is confident, the meshes decide near contact.

For each submodel k a band ``lo_k <= Gamma_k <= hi_k`` is calibrated on the committed
held-out sets (:func:`calibrate_bands`): ``hi_k`` lies above the Gamma of every collided
posture of those sets and ``lo_k`` below that of every free one. Then a state is

* free for submodel k when Gamma_k > hi_k (no held-out collided posture is up there),
* collided when Gamma_k < lo_k for some k (no held-out free posture is down there),
* otherwise decided by the exact :class:`~sca_gym.MeshChecker` over the undecided
  submodels alone.

Motions: a segment certified above ``hi_k`` for every k by the Lipschitz certifier
(:mod:`.motion`, per-submodel margins) is free; otherwise it is checked state by state
at the problem's resolution with the same hybrid rule (OMPL's discrete check, as with
meshes). Start and goal are validated with the meshes alone, so a query that the
meshes call free is never refused.
"""

from __future__ import annotations

import numpy as np

from sca_gym.boundary import Boundary
from sca_gym.checks import check_number
from sca_gym.labels import COLLIDED
from sca_gym.mesh_checker import MeshChecker

from .motion import LipschitzMotionValidator
from .validity import (
    LearnedValidity,
    _ValidityChecker,
    closest_pair_text,
    discrete_segment_valid,
)

SLACK = 0.05  #: Gamma units added beyond the held-out extremes on either side
_CALIBRATED: dict[tuple, tuple] = {}  # per model folder, dtype, threshold, slack


def calibrate_bands(boundary: Boundary, threshold: float = COLLIDED, slack: float = SLACK
                    ) -> tuple[np.ndarray, np.ndarray, dict]:
    """``(lo, hi, info)``, each (10,): per submodel, ``hi`` = the largest Gamma of a
    held-out posture closer than ``threshold`` plus ``slack``, ``lo`` = the smallest
    Gamma of a held-out posture at or beyond it minus ``slack``, over the committed
    balanced and uniform sets (``models/icub_v2_5/testsets``). Computed once per process
    for a shipped model folder (about 70k postures per submodel)."""
    key = (boundary.folder, str(boundary.dtype), threshold, slack)
    if boundary.folder is not None and key in _CALIBRATED:
        lo, hi, info = _CALIBRATED[key]
        return lo.copy(), hi.copy(), dict(info)
    from importlib import resources

    from sca_gym.dataset import load_dataset
    from sca_gym.dataset.sampler import submodel_postures
    from sca_gym.submodels import SUBMODELS

    root = resources.files("sca_gym.models") / "icub_v2_5" / "testsets"
    lo, hi = np.zeros(len(SUBMODELS)), np.zeros(len(SUBMODELS))
    info = {"threshold_m": threshold, "slack": slack, "postures": {}}
    for sm in SUBMODELS:
        gammas, collided = [], []
        for kind in ("balanced", "uniform"):
            data = load_dataset(str(root / f"sm{sm.number:02d}-{kind}.npz"))
            q = submodel_postures(boundary.robot, sm, data.features)
            gammas.append(boundary.gamma(q)[:, sm.number - 1])
            collided.append(data.distance < threshold)
        g, c = np.concatenate(gammas), np.concatenate(collided)
        hi[sm.number - 1] = g[c].max() + slack
        lo[sm.number - 1] = g[~c].min() - slack
        info["postures"][sm.number] = int(len(g))
    if boundary.folder is not None:
        _CALIBRATED[key] = (lo.copy(), hi.copy(), dict(info))
    return lo, hi, info


class HybridValidity(LearnedValidity):
    """Gamma outside the calibrated band, exact meshes inside it (see the module docs).

    Args:
        problem: a :class:`~sca_gym.planners.problem.JointSpaceProblem`.
        boundary: the learned Gamma (default: the shipped 1 cm models, native kernel).
        checker: the exact mesh checker (default: a new one).
        threshold: collided below this mesh distance (m), as :class:`MeshValidity`.
        bands: ``(lo, hi)`` (10,) each; default :func:`calibrate_bands`.
    """

    name = "hybrid"

    def __init__(self, problem, boundary: Boundary | None = None,
                 checker: MeshChecker | None = None, threshold: float = COLLIDED,
                 bands: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__(problem, boundary, margin=0.0)
        self.checker = checker or MeshChecker(problem.robot, geometry=self.boundary.geometry)
        self.boundary.check_truth(self.checker)
        self.threshold = check_number("threshold", threshold, positive=True)
        self.checker.check_levels((self.threshold, self.threshold))
        if bands is None:
            lo, hi, self.calibration = calibrate_bands(self.boundary, self.threshold)
        else:
            lo, hi = (np.asarray(b, dtype=float) for b in bands)
            self.calibration = {"given": True}
        if lo.shape != (10,) or hi.shape != (10,) or not np.all(np.isfinite(lo + hi)) \
                or np.any(lo > hi):
            raise ValueError("bands must be two finite (10,) arrays with lo <= hi")
        self.lo, self.hi = lo[self.rows], hi[self.rows]
        self.mesh_calls = 0

    def _mesh_free(self, q: np.ndarray, rows: np.ndarray) -> bool:
        self.mesh_calls += 1
        d = self.checker.query(q, (rows + 1).tolist(),
                               levels=(self.threshold, self.threshold))[0]
        return bool(d.min() >= self.threshold)

    def valid(self, x: np.ndarray) -> bool:
        self.checks += 1
        q = self.problem.full(x)
        g = self.gamma_q(q)
        if not np.isfinite(g).all():  # a NaN would pass every band test below
            raise ValueError(f"the state holds NaN or inf ({x!r}); states must be finite")
        if np.any(g < self.lo):
            return False
        undecided = g <= self.hi
        return True if not undecided.any() else self._mesh_free(q, self.rows[undecided])

    def valid_exact(self, x: np.ndarray) -> bool:
        """The meshes' verdict alone (start and goal validation); ValueError for a
        state of the wrong shape, not finite, or outside the joint limits."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.problem.dim,):
            raise ValueError(f"a state has {self.problem.dim} values (the planned joints), "
                             f"got shape {x.shape}")
        q = self.problem.robot.check_posture(self.problem.full(x))  # names NaN, limits
        return self._mesh_free(q, self.rows)

    def clearance(self, x: np.ndarray) -> float:
        """Gamma above the band's top, the smallest over the submodels (Gamma units)."""
        return float((self.gamma_q(self.problem.full(x)) - self.hi).min())

    def segment_valid(self, x1: np.ndarray, x2: np.ndarray) -> bool:
        if self.certifier.native is not None and self.certifier.native_certified(
                self.problem.full(x1), self.problem.full(x2), self.hi):
            return True
        return discrete_segment_valid(self, x1, x2)

    def describe(self, x: np.ndarray) -> str:
        return closest_pair_text(self.checker, self.problem.full(x),
                                 (self.rows + 1).tolist(), self.threshold)

    def validity_checker(self, si) -> HybridValidityChecker:
        return HybridValidityChecker(si, self)

    def motion_validator(self, si) -> LipschitzMotionValidator:
        return LipschitzMotionValidator(si, self)


class HybridValidityChecker(_ValidityChecker):
    """``ob.StateValidityChecker`` of :class:`HybridValidity`."""


__all__ = ["HybridValidity", "HybridValidityChecker", "calibrate_bands"]
