"""Self-collision strategies of the differential IK, interchangeable.

Each strategy turns the current posture into :class:`CollisionTerms`: hard rows
``C dq <= d`` and/or soft rows ``J dq ~ e`` with weights, over the IK's velocity (35,)
(base 6 + joints 29).

* :class:`NoCollision`: nothing (the paper's "No SCA").
* :class:`LearnedCollision`: one row per submodel from the learned boundary,
  ``-grad Gamma_i(q) . dq <= ln(Gamma_i(q) + 1)`` (:func:`sca_gym.constraints.collision_rows`;
  the base columns are 0: self-collision does not depend on the base), and a check of
  each step against Gamma at the posture it reaches (:meth:`LearnedCollision.correct`).
* :class:`RepulsionCollision`: the paper's Jacobian baseline, eq. (7). For each submodel
  the closest points p1, p2 between its two link groups (FCL on the links' convex hulls),
  ``v = (p1 - p2) / |p1 - p2|``, and the soft task ``(J_p1 - J_p2) dq = s v + sigma``
  with weight S, active while the hulls are closer than ``activation``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import fcl
import numpy as np

from ..boundary import Boundary, native
from ..checks import check_number
from ..collision_pairs import load_pairs
from ..constraints import FLOOR
from ..geometry import load_link_geometry
from ..labels import NEAR


class KinematicView(Protocol):
    """What a collision strategy reads of the IK at its current configuration (the
    :class:`~sca_gym.ik.solver.DifferentialIK` is one): the velocity size and frames."""

    nv: int  #: velocity variables: floating base (6) + joints

    def frame_jacobian(self, frame: str) -> np.ndarray:
        """(6, nv) world-aligned Jacobian of ``frame``."""

    def frame_placement(self, frame: str):
        """The pinocchio SE3 world placement of ``frame``."""


@dataclass
class CollisionTerms:
    """Hard rows ``C dq <= d`` (k, 35), (k,) and optional soft rows (m, 35), (m,), (m,)."""

    C: np.ndarray
    d: np.ndarray
    soft_J: np.ndarray | None = None
    soft_e: np.ndarray | None = None
    soft_w: np.ndarray | None = None


class CollisionStrategy:
    """Base class; ``terms(ik, joints)`` is called once per IK iteration after the IK
    has updated its kinematics at the current configuration. ``prepare(ik, joints)`` is
    called before that update, with the same joints: a strategy may start work there
    that does not need the kinematics."""

    name = "base"

    def prepare(self, ik: KinematicView, joints: np.ndarray) -> None:
        """Nothing by default."""

    def terms(self, ik: KinematicView, joints: np.ndarray) -> CollisionTerms:
        raise NotImplementedError  # pragma: no cover - interface

    def correct(self, joints: np.ndarray, trial: np.ndarray, round_: int
                ) -> tuple[np.ndarray, np.ndarray] | None:
        """After the step from ``joints`` to ``trial`` (29,) was solved: hard rows
        ``(C, d)`` to add to this iteration's before it solves the step again (round
        ``round_`` = 0, 1, ...; all the rows of this step so far), or None: the step
        stands. None by default."""
        return None


class NoCollision(CollisionStrategy):
    """No self-collision handling."""

    name = "none"

    def terms(self, ik, joints):
        return CollisionTerms(np.zeros((0, ik.nv)), np.zeros(0))


class LearnedCollision(CollisionStrategy):
    """The learned rows of eq. (6), one per submodel, with each step checked.

    The row of submodel i at q promises, to first order, Gamma_i(q + dq) >= L_i =
    min(Gamma_i(q) - d_i, m) (d_i its right-hand side, m the margin: the barrier's
    level, or climbing out by at least 1 from inside). A trained Gamma is flat far from
    the boundary and steep near it, so a step can break that promise by a lot: from 6 cm
    to contact in one step, or from 8 mm deeper to contact (the pick-up benchmark with
    an accurate network of submodel 2). So after each step to q1 the IK reads Gamma at
    q1, and where Gamma_i(q1) < L_i - ``tolerance`` it adds the row linearised there,

    .. math::

        \\Gamma_i(q_1) + \\nabla\\Gamma_i(q_1)^T (\\Delta q' - \\Delta q) \\ge L_i,

    and solves the step again from q (at most ``trial_rows`` times). The step keeps its
    length along the boundary, where halving it or tightening the row at q (with the
    gradient that misled it) stalls the hands.

    Args:
        boundary: the learned Gamma; default the shipped 1 cm models on the compiled
            float32 kernel (the fastest single-posture path).
        margin: rows use Gamma - margin, keeping Gamma >= margin instead of >= 0.
        floor: lower clip of ln(Gamma + 1) (see :func:`collision_rows`).
        threaded: evaluate the rows on a worker thread (the native kernel's
            :func:`sca_gym.boundary.native.rows`) while the IK linearises its tasks,
            which do not depend on them; default: where the process may run on two or
            more cores. The rows are the same either way.
        trial_rows: how many times a step may be solved again with rows at its trial
            posture (0: the paper's rows only, no check).
        tolerance: how far below its promise L_i a Gamma_i may fall before that.
    """

    name = "learned"

    def __init__(self, boundary: Boundary | None = None, margin: float = 0.0,
                 floor: float = FLOOR, threaded: bool | None = None,
                 trial_rows: int = 3, tolerance: float = 0.5) -> None:
        self.boundary = boundary or Boundary.load(backend="native", dtype=np.float32)
        self.margin = check_number("margin", margin)
        self.floor = check_number("floor", floor)
        self.threaded = native.cores() >= 2 if threaded is None else bool(threaded)
        if isinstance(trial_rows, bool) or not isinstance(trial_rows, int | np.integer) \
                or trial_rows < 0:
            raise ValueError(f"trial_rows must be a whole number >= 0, got {trial_rows!r}")
        self.trial_rows = int(trial_rows)
        self.tolerance = check_number("tolerance", tolerance, positive=True)
        self.corrections = 0  #: steps solved again, over this strategy's life
        self._rows = None  # Gamma's rows for the IK's velocity columns, made once
        self._nv = -1  # the IK velocity size they were made for
        self._exp_floor = math.exp(self.floor)
        self._here = None  # Gamma at the IK's current posture
        self._last = None  # the last trial posture checked: (joints, C, d, Gamma) there
        self._step = None  # this step's promise L less the tolerance, the rows added so far

    def _setup(self, ik, joints) -> None:
        # Velocity columns: the base's are zero (-1), then the 29 joints.
        columns = np.concatenate([np.full(ik.nv - len(joints), -1), np.arange(len(joints))])
        self._rows = self.boundary.rows(columns, self.margin, self.floor, self.threaded)
        self._moved = self._rows.columns >= 0  # the columns that are joints' steps
        self._nv = ik.nv
        self._last = None

    def prepare(self, ik, joints):
        if self._nv != ik.nv:
            self._setup(ik, joints)
        if not self._reached(joints):
            self._rows.start(joints)  # on the native worker thread, while the tasks linearise

    def _reached(self, joints: np.ndarray) -> bool:
        # whether joints is the posture the last check reached: its rows are kept
        return self._last is not None and bool((self._last[0] == joints).all())

    def terms(self, ik, joints):
        if self._nv != ik.nv:
            self._setup(ik, joints)
        if self._reached(joints):
            _, C, d, self._here = self._last
            return CollisionTerms(C, d)
        try:
            C, d = self._rows(joints)
        except ValueError as exc:
            raise ValueError(f"the IK's joints: {exc}") from None
        if self.trial_rows:
            self._here = self._rows.gamma
        return CollisionTerms(C, d)

    def correct(self, joints, trial, round_):
        if round_ >= self.trial_rows or self._rows is None:
            return None
        if round_ == 0:  # a new step from q = joints: its rows' promise, less the tolerance
            g0 = self._here
            d0 = np.log(np.maximum(g0 - self.margin + 1.0, self._exp_floor))
            self._step = (np.minimum(g0 - d0, self.margin) - self.tolerance, None)
        floor, added = self._step
        # the rows at the trial posture: the next iteration's if the step stands (the IK
        # has clipped it to the limits; it is finite as q and the step are)
        C1, d1 = self._rows(trial)
        g1 = self._rows.gamma
        self._last = (trial.copy(), C1, d1, g1)
        bad = g1 < floor
        if not bad.any():  # the common case: the step kept its promise
            return None
        bad = np.flatnonzero(bad)
        step = np.zeros(self._nv)  # dq in the IK's velocity columns
        step[self._moved] = (trial - joints)[self._rows.columns[self._moved]]
        # C1 = -grad Gamma(q1): Gamma_i(q1) - C1_i (dq' - dq) >= L_i = floor_i + tolerance
        rows = C1[bad]
        rhs = g1[bad] + rows @ step - floor[bad] - self.tolerance
        if added is not None:
            rows, rhs = np.vstack([added[0], rows]), np.concatenate([added[1], rhs])
        self._step = (floor, (rows, rhs))
        self.corrections += 1
        return rows, rhs


class RepulsionCollision(CollisionStrategy):
    """The Jacobian repulsion baseline of eq. (7) on convex hulls.

    Args:
        robot: the iCub whose link hulls are used.
        scale: s, metres per iteration the closest points are asked to separate.
        weight: S, the task weight (same for the three rows of each submodel).
        activation: hulls farther apart than this (m) add no task.

    Overlapping hulls (their meshes may still be apart: the chest's hull holds the
    upper arms' at rest) have no closest points; their row pushes the hull centres
    apart, with the centres' relative Jacobian.
    """

    name = "repulsion"

    def __init__(self, robot, scale: float = 0.02, weight: float = 10.0,
                 activation: float = NEAR) -> None:
        self.scale, self.weight, self.activation = scale, weight, activation
        geometry = load_link_geometry(robot)
        pairs = load_pairs(robot)
        links = sorted({name for p in pairs.values() for pair in p for name in pair})
        self.links = tuple(links)
        index = {name: i for i, name in enumerate(links)}
        self._hull = [fcl.CollisionObject(geometry[n].convex()) for n in links]
        self._center = np.array([geometry[n].center for n in links])
        self._radius = np.array([geometry[n].radius for n in links])
        self._pairs = {k: (np.array([index[a] for a, _ in p]), np.array([index[b] for _, b in p]))
                       for k, p in pairs.items()}
        self._request = fcl.DistanceRequest(enable_nearest_points=True)
        self.last_distances: dict[int, float] = {}

    def _point_jacobian(self, ik, frame: str, point: np.ndarray) -> np.ndarray:
        J = ik.frame_jacobian(frame)
        r = point - ik.frame_placement(frame).translation
        # v_p = v_o + w x r = v_o - [r]x w
        skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        return J[:3] - skew @ J[3:]

    def terms(self, ik, joints):
        poses = [ik.frame_placement(n) for n in self.links]
        R = np.array([p.rotation for p in poses])
        t = np.array([p.translation for p in poses])
        centers = np.einsum("lij,lj->li", R, self._center) + t
        placed: set[int] = set()
        rows_J, rows_e = [], []
        self.last_distances = {}
        for k, (a, b) in self._pairs.items():
            gap = (np.linalg.norm(centers[a] - centers[b], axis=1) - self._radius[a]
                   - self._radius[b])
            near = np.flatnonzero(gap < self.activation)
            best = (np.inf, None)
            for j in near:
                ia, ib = int(a[j]), int(b[j])
                for i in (ia, ib):
                    if i not in placed:
                        self._hull[i].setTransform(fcl.Transform(R[i], t[i]))
                        placed.add(i)
                result = fcl.DistanceResult()
                dist = fcl.distance(self._hull[ia], self._hull[ib], self._request, result)
                if dist < best[0]:
                    best = (dist, (ia, ib, np.array(result.nearest_points[0]),
                                   np.array(result.nearest_points[1])))
            if best[1] is None or best[0] >= self.activation:
                continue
            self.last_distances[k] = float(best[0])
            ia, ib, p1, p2 = best[1]
            v = p1 - p2
            if best[0] <= 1e-6 or np.linalg.norm(v) < 1e-9:
                # Overlapping hulls: FCL reports -1 and both points at the world origin;
                # push the hulls' centres apart, at the centres.
                p1, p2 = centers[ia], centers[ib]
                v = p1 - p2
            v = v / max(np.linalg.norm(v), 1e-12)
            J_rel = (self._point_jacobian(ik, self.links[ia], p1)
                     - self._point_jacobian(ik, self.links[ib], p2))
            rows_J.append(J_rel)
            rows_e.append(self.scale * v)
        empty = CollisionTerms(np.zeros((0, ik.nv)), np.zeros(0))
        if not rows_J:
            return empty
        J = np.vstack(rows_J)
        empty.soft_J, empty.soft_e = J, np.concatenate(rows_e)
        empty.soft_w = np.full(len(J), self.weight)
        return empty
