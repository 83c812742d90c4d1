"""Check planned paths against the exact meshes, and repair them.

:func:`verify_path` walks every segment of a path at a fine resolution with the exact
:class:`MeshChecker` and reports the first posture where two checked links touch (mesh
distance 0: a real collision, no margin). :func:`plan_verified` plans with the learned
checker, verifies, and re-plans with a larger Gamma margin until the path is clean.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sca_gym.mesh_checker import MeshChecker

CONTACT = 1e-6  # m: FCL reports 0 for touching or interpenetrating meshes


@dataclass
class Verification:
    """Outcome of :func:`verify_path`.

    Attributes:
        valid: no checked posture is in contact.
        checked: number of postures checked.
        collision: index of the segment and the posture (29,) of the first contact.
        links: the pair in contact there.
    """

    valid: bool
    checked: int
    collision: tuple[int, np.ndarray] | None = None
    links: tuple[str, str] | None = None


def densify(path: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Postures every ``resolution`` rad (Euclidean) along a path (K, 29), with the
    segment index of each."""
    points, segment = [path[:1]], [0]
    for i in range(len(path) - 1):
        n = max(int(np.ceil(np.linalg.norm(path[i + 1] - path[i]) / resolution)), 1)
        t = (np.arange(1, n + 1) / n)[:, None]
        points.append(path[i] + t * (path[i + 1] - path[i]))
        segment += [i] * n
    return np.concatenate(points), np.array(segment)


def verify_path(path: np.ndarray, checker: MeshChecker, resolution: float = 0.01,
                submodels=None, threshold: float = CONTACT) -> Verification:
    """Re-check ``path`` (K, 29) with exact meshes every ``resolution`` rad."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 29 or len(path) < 1:
        raise ValueError(f"path must be (K, 29) postures in radians, got {path.shape}")
    points, segment = densify(path, resolution)
    for n, (q, i) in enumerate(zip(points, segment, strict=True)):
        d, pairs = checker.query(q, submodels, levels=(threshold, threshold))
        k = int(np.argmin(d))
        if d[k] < threshold:
            return Verification(False, n + 1, (int(i), q), tuple(pairs[k]))
    return Verification(True, len(points))


@dataclass
class RepairedPlan:
    """Outcome of :func:`plan_verified`: the last plan, its verification, the margins
    tried in order, and why the repair stopped early (``None`` when it did not)."""

    result: object
    verification: Verification | None
    margins: list[float] = field(default_factory=list)
    stopped: str | None = None

    @property
    def valid(self) -> bool:
        return self.verification is not None and self.verification.valid


def plan_verified(problem, start, goal, checker: MeshChecker | None = None,
                  boundary=None, margin: float | None = None, increase: float = 2.0,
                  attempts: int = 3, resolution: float = 0.01, **plan_kwargs
                  ) -> RepairedPlan:
    """Plan with the learned checker, verify with meshes, re-plan with the margin raised
    by ``increase`` (Gamma units) while a collision is found, ``attempts`` plans at most.

    The margin never exceeds 0.95 x the smaller Gamma of the start and goal (beyond it
    they would be invalid themselves); when no larger margin is left, the repair stops
    and says why in ``stopped``."""
    from .planning import plan
    from .validity import DEFAULT_MARGIN, LearnedValidity

    checker = checker or MeshChecker(problem.robot)
    margin = DEFAULT_MARGIN if margin is None else margin
    tried, result, verification, stopped = [], None, None, None
    probe = LearnedValidity(problem, boundary, 0.0)
    ends = [np.asarray(x, dtype=float) for x in (start, goal)]
    cap = 0.95 * min(probe.gamma_q(x if x.shape == (29,) else problem.full(x)).min()
                     for x in ends)
    for _ in range(attempts):
        if tried and margin > cap:
            if cap <= tried[-1]:
                stopped = (f"no larger margin is possible: start or goal has Gamma "
                           f"{cap / 0.95:.2f}")
                break
            margin = cap
        validity = LearnedValidity(problem, probe.boundary, margin)
        try:
            result_next = plan(problem, start, goal, validity, **plan_kwargs)
        except ValueError as exc:  # start or goal inside the larger margin
            stopped = str(exc)
            break
        tried.append(margin)
        result = result_next
        if not result.solved:
            verification = None
            break
        verification = verify_path(result.path, checker, resolution, problem.submodels())
        if verification.valid:
            break
        margin += increase
    return RepairedPlan(result, verification, tried, stopped)
