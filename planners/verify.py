"""Check planned paths against the exact meshes, and repair them.

:func:`verify_path` walks every segment of a path at a fine resolution with the exact
:class:`MeshChecker` and reports the first posture where two checked links touch (mesh
distance 0: a real collision, no margin). :func:`plan_verified` plans with the learned
checker, verifies, and re-plans with a larger Gamma margin until the path is clean.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sca_gym.checks import check_number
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
    """Re-check ``path`` (K, 29) with exact meshes every ``resolution`` rad; ValueError
    for a path that is not finite postures within the limits, or a resolution that is
    not > 0."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 29 or len(path) < 1:
        raise ValueError(f"path must be (K, 29) postures in radians, got {path.shape}")
    checker.robot.check_posture(path)  # names a NaN, an inf or a joint out of its limits
    resolution = check_number("resolution", resolution, positive=True)
    points, segment = densify(path, resolution)
    for n, (q, i) in enumerate(zip(points, segment, strict=True)):
        d, pairs = checker.query(q, submodels, levels=(threshold, threshold))
        k = int(np.argmin(d))
        if d[k] < threshold:
            return Verification(False, n + 1, (int(i), q), tuple(pairs[k]))
    return Verification(True, len(points))


@dataclass
class RepairedPlan:
    """Outcome of :func:`plan_verified`.

    Attributes:
        path: the final path (K, 29), or None when nothing was found.
        verification: its verification by the exact meshes.
        margins: the learned margins planned with, in order.
        segment_repairs: segments re-planned with the exact meshes.
        stopped: why the margin repair stopped early, if it did.
    """

    path: np.ndarray | None
    verification: Verification | None
    margins: list[float] = field(default_factory=list)
    segment_repairs: int = 0
    stopped: str | None = None

    @property
    def valid(self) -> bool:
        return self.verification is not None and self.verification.valid


def plan_verified(problem, start, goal, checker: MeshChecker | None = None,
                  boundary=None, margin: float | None = None, increase: float = 2.0,
                  attempts: int = 3, resolution: float = 0.01, segment_attempts: int = 3,
                  mesh_time_limit: float = 20.0, **plan_kwargs) -> RepairedPlan:
    """Plan with the learned checker, verify with exact meshes, and repair.

    1. Re-plan with the margin raised by ``increase`` (Gamma units) while a collision is
       found, ``attempts`` plans at most. The margin never exceeds 0.95 x the smaller
       Gamma of the start and goal (beyond it they would be invalid themselves).
    2. If the path still collides, re-plan just the colliding stretch (between the
       nearest mesh-free waypoints around it) with the exact mesh checker and splice it
       in, ``segment_attempts`` times at most.
    """
    from .planning import plan
    from .validity import DEFAULT_MARGIN, LearnedValidity, MeshValidity

    checker = checker or MeshChecker(problem.robot)
    margin = DEFAULT_MARGIN if margin is None else margin
    tried, path, verification, stopped = [], None, None, None
    probe = LearnedValidity(problem, boundary, 0.0)
    ends = [np.asarray(x, dtype=float) for x in (start, goal)]
    cap = 0.95 * min(probe.gamma_q(x if x.shape == (29,) else problem.full(x)).min()
                     for x in ends)
    for _ in range(attempts):
        if margin > cap:
            if tried and cap <= tried[-1]:
                stopped = (f"no larger margin is possible: start or goal has Gamma "
                           f"{cap / 0.95:.2f}")
                break
            margin = cap
        validity = LearnedValidity(problem, probe.boundary, margin)
        result = plan(problem, start, goal, validity, **plan_kwargs)
        tried.append(margin)
        if not result.solved:
            break
        path = result.path
        verification = verify_path(path, checker, resolution, problem.submodels())
        if verification.valid:
            return RepairedPlan(path, verification, tried, 0, stopped)
        margin += increase
    repairs = 0
    if path is not None and verification is not None:
        mesh = MeshValidity(problem, checker)
        while not verification.valid and repairs < segment_attempts:
            stretch = _replan_stretch(problem, path, verification, mesh, plan,
                                      mesh_time_limit)
            if stretch is None:
                break
            path = stretch
            repairs += 1
            verification = verify_path(path, checker, resolution, problem.submodels())
    return RepairedPlan(path, verification, tried, repairs, stopped)


def _replan_stretch(problem, path, verification, mesh, plan, time_limit):
    """``path`` with the stretch around its first collision re-planned on meshes."""
    i = verification.collision[0]
    lo, hi = i, i + 1
    while lo > 0 and not mesh.valid(problem.reduce(path[lo])):
        lo -= 1
    while hi < len(path) - 1 and not mesh.valid(problem.reduce(path[hi])):
        hi += 1
    try:
        result = plan(problem, path[lo], path[hi], mesh, planner="RRTConnect",
                      time_limit=time_limit)
    except ValueError:
        return None
    if not result.solved:
        return None
    return np.concatenate([path[:lo], result.path, path[hi + 1:]])
