"""Differential inverse kinematics of the floating-base iCub as a QP (paper eq. 6).

Each iteration linearises the tasks at q and solves, over the velocity dq (35,) = base
(6, Pinocchio free-flyer convention) + 29 joints,

.. math::

    \\min_{\\Delta q}\\; \\sum_t \\|J_t \\Delta q - e_t\\|^2_{Q_t}
        + \\Delta q^T R \\Delta q
    \\quad\\text{s.t.}\\quad J_h \\Delta q = e_h,\\;
    q^- - q \\le \\Delta q_{joints} \\le q^+ - q,\\;
    C \\Delta q \\le d,

then sets q <- q (+) dq. The soft tasks' slack form of the paper
(``J dq = e + delta``, cost ``delta^T Q delta``) is solved with the slack eliminated,
which is the same problem with 35 instead of 35 + #rows variables; hard tasks
(weight :data:`~sca_gym.ik.tasks.HARD`) are the equalities ``J_h dq = e_h``. The
collision strategy (:mod:`sca_gym.ik.collision`) adds the rows ``C dq <= d`` (learned)
or soft repulsion rows (Jacobian baseline), and may check each step at the posture it
reaches (:meth:`~sca_gym.ik.collision.CollisionStrategy.correct`): rows it adds there
join ``C dq <= d`` and the same step is solved again, from the same q.

A QP that fails or is infeasible is never applied: the iteration keeps q (dq = 0),
stops, and the result lists the failure.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..checks import as_batch, check_limits, check_number
from ..qp import QPSolver, make_solver
from ..robot import ICub
from .collision import CollisionStrategy, NoCollision
from .linearise import COM, ORIENTATION, POSITION, kernels
from .tasks import Task

BASE_BOUND = 1e6  # the base velocity is unbounded; a large finite box suits every solver


@dataclass
class IKResult:
    """Outcome of :meth:`DifferentialIK.solve`.

    Attributes:
        q: final floating-base configuration (36,): base position (m), quaternion
            (x, y, z, w), 29 joints (rad).
        iterations: iterations whose step was applied.
        failures: (iteration, solver status) for each QP that failed (at most one: the
            solve stops there, keeping the last good q).
        errors: final task errors, name -> norm of e (m or rad).
        seconds: wall time of the iterations.
        path: with ``solve(..., path=True)``, the configurations (iterations + 1, 36)
            from ``q0`` to :attr:`q`; None otherwise.
    """

    q: np.ndarray
    iterations: int
    failures: list[tuple[int, str]] = field(default_factory=list)
    errors: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    path: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def joints(self) -> np.ndarray:
        """The 29 joint angles of :attr:`q`, radians."""
        return self.q[7:]


class DifferentialIK:
    """Whole-body differential IK with pluggable self-collision handling.

    Args:
        robot: the iCub (its floating-base kinematics are used).
        collision: a collision strategy; default :class:`NoCollision`.
        solver: QP back end name (``"osqp"``, ``"daqp"``, ``"proxsuite"``) or instance.
        damping: diagonal of R (the paper's 0.05).
        iterations: maximum iterations (the paper's 15).
        tol: stop early when max |dq| < tol (None: always run ``iterations``).
        max_step: trust region, the largest joint change per iteration (rad; None: only
            the joint limits). The linearisation of Gamma holds only near q: an
            unbounded first step towards a far target moves joints by ~1 rad and can
            jump across a whole collided region.

    Threads: an IK keeps its kinematics buffers and the solver's warm start between
    iterations, so one object serves one thread at a time; a second thread entering
    :meth:`solve` meanwhile gets a RuntimeError. Build one IK per thread.
    """

    def __init__(self, robot: ICub | None = None, collision: CollisionStrategy | None = None,
                 solver: str | QPSolver = "osqp", damping: float = 0.05,
                 iterations: int = 15, tol: float | None = None,
                 max_step: float | None = 0.15) -> None:
        self.robot = robot or ICub()
        self.kin = self.robot.floating
        self.model, self.data = self.kin.model, self.kin.model.createData()
        self.collision = collision or NoCollision()
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        # R > 0 keeps the QP strictly convex: one optimum, and DAQP needs it
        damping = check_number("damping", damping, positive=True)
        if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer) \
                or iterations < 1:
            raise ValueError(f"iterations must be a whole number >= 1, got {iterations!r}")
        tol = None if tol is None else check_number("tol", tol, positive=True)
        self.damping, self.iterations, self.tol = damping, int(iterations), tol
        self.max_step = (np.inf if max_step is None
                         else check_number("max_step", max_step, positive=True))
        self._busy = threading.Lock()
        self._iq, self._iv = self.kin._iq, self.kin._iv
        self._q_full = pin.neutral(self.model)
        self._v_full = np.zeros(self.model.nv)
        self.nv = len(self._iv)
        self._lower, self._upper = self.robot.lower, self.robot.upper
        # pinocchio's data.J is a view that computeJointJacobians updates in place
        self._joint_J = self.data.J
        self._no_jcom, self._no_com = np.zeros((3, self.model.nv)), np.zeros(3)
        self._task_errors = kernels()["task_errors"]
        self._qp_terms = kernels()["qp_terms"]

    # -- kinematics at the current configuration ---------------------------------------
    def _update(self, qf: np.ndarray, need_com: bool) -> None:
        # Joint placements and Jacobians once; frames are placed on demand (the model
        # has ~200 frames, a task uses 4) and the CoM reuses the joint Jacobians.
        pin.computeJointJacobians(self.model, self.data, qf)
        if need_com:
            self._jcom = pin.jacobianCenterOfMass(self.model, self.data, False)
            self._com = self.data.com[0]

    def frame_jacobian(self, frame: str) -> np.ndarray:
        """Jacobian (6, 35) of ``frame`` at the last configuration (LOCAL_WORLD_ALIGNED)."""
        fid = self.kin.frame_id(frame)
        return pin.getFrameJacobian(self.model, self.data, fid,
                                    pin.LOCAL_WORLD_ALIGNED)[:, self._iv]

    def frame_placement(self, frame: str) -> pin.SE3:
        """World placement of ``frame`` at the last configuration."""
        return pin.updateFramePlacement(self.model, self.data, self.kin.frame_id(frame))

    # -- solve ----------------------------------------------------------------------------
    def check_configuration(self, q: object) -> np.ndarray:
        """Validated floating-base configuration (36,); joints within limits."""
        arr, single = as_batch(q, self.kin.nq)
        if not single:
            raise ValueError(f"q must be one configuration (36,), got {arr.shape}")
        arr = arr[0].copy()
        check_limits(arr[None, 7:], self._lower, self._upper, self.robot.joint_names)
        norm = np.linalg.norm(arr[3:7])
        if norm < 1e-9:
            raise ValueError("q[3:7] is the base quaternion (x, y, z, w); it is zero")
        arr[3:7] /= norm
        return arr

    def errors(self, q: object, tasks: Sequence[Task]) -> dict[str, float]:
        """Norm of every task's error at ``q`` (m or rad)."""
        qf = self._q_full
        qf[self._iq] = self.check_configuration(q)
        if not tasks:
            self._update(qf, False)
            return {}
        e = self._linearise(self._plan(tasks), qf)[1]
        return {t.name: float(np.linalg.norm(e[3 * k:3 * k + 3])) for k, t in enumerate(tasks)}

    def _support(self, frame_ids: list[int]) -> np.ndarray:
        """(F, nv of the model): the velocity columns of the joints from the root to
        each frame's parent joint (the columns its Jacobian has)."""
        out = np.zeros((len(frame_ids), self.model.nv), dtype=bool)
        for i, fid in enumerate(frame_ids):
            for j in self.model.supports[self.model.frames[fid].parentJoint]:
                if j > 0:
                    joint = self.model.joints[j]
                    out[i, joint.idx_v:joint.idx_v + joint.nv] = True
        return out

    def _plan(self, tasks: Sequence[Task]) -> _Plan:
        frames = sorted({t.frame for t in tasks if t.frame})
        slot = {f: i for i, f in enumerate(frames)}
        rows, weights = [], []
        for task in tasks:
            if task.kind == "com":
                rows.append(6 * len(frames) + np.arange(3))
            else:
                first = 6 * slot[task.frame] + (0 if task.kind == "position" else 3)
                rows.append(first + np.arange(3))
            weights.append(task.weight)
        w = np.concatenate(weights)
        hard = np.isinf(w)
        rows = np.concatenate(rows)
        n_stack = 6 * len(frames) + 3
        kinds = {"position": POSITION, "orientation": ORIENTATION, "com": COM}
        target_p, target_R = np.zeros((len(tasks), 3)), np.zeros((len(tasks), 3, 3))
        for k, t in enumerate(tasks):
            (target_R if t.kind == "orientation" else target_p)[k] = t.target
        frame_ids = [self.kin.frame_id(f) for f in frames]
        return _Plan(frame_ids=frame_ids,
                     kinds=np.array([kinds[t.kind] for t in tasks], dtype=np.int64),
                     slots=np.array([slot.get(t.frame, -1) for t in tasks], dtype=np.int64),
                     target_p=target_p, target_R=target_R,
                     flat=(rows[:, None] * self.model.nv + self._iv[None, :]).ravel(),
                     stack=np.zeros((n_stack, self.model.nv)),
                     placements=np.empty((len(frames), 4, 4)),
                     support=self._support(frame_ids),
                     J=np.empty((len(rows), len(self._iv))), e=np.empty(len(rows)),
                     hard=hard, soft_w=w[~hard], need_com=any(t.kind == "com" for t in tasks))

    def _linearise(self, plan: _Plan, qf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All task rows (3T, 35) and errors (3T,) at ``qf``, in task order (buffers of
        ``plan``, overwritten by the next call)."""
        model, data = self.model, self.data
        self._update(qf, plan.need_com)
        placements = plan.placements
        for i, fid in enumerate(plan.frame_ids):
            placements[i] = pin.updateFramePlacement(model, data, fid).homogeneous
        jcom, com = (self._jcom, self._com) if plan.need_com else (self._no_jcom, self._no_com)
        self._task_errors(placements, plan.kinds, plan.slots, plan.target_p, plan.target_R,
                          com, plan.e, self._joint_J, plan.support, jcom, plan.stack,
                          plan.flat, plan.J)
        return plan.J, plan.e

    def solve(self, q0: object, tasks: Sequence[Task], path: bool = False) -> IKResult:
        """Run the IK from ``q0`` (36,) towards ``tasks``; see :class:`IKResult`
        (``path``: keep every iterate in :attr:`IKResult.path`)."""
        if not self._busy.acquire(blocking=False):
            raise RuntimeError("this DifferentialIK is solving in another thread; it is "
                               "not thread-safe: build one DifferentialIK per thread")
        try:
            return self._solve(q0, tasks, path)
        finally:
            self._busy.release()

    def _step(self, qf: np.ndarray, res) -> np.ndarray | None:
        """The configuration (36,) one QP step ``res`` reaches from ``qf``; None when
        the QP failed."""
        if not res.ok:
            return None
        self._v_full[self._iv] = res.x
        q_new = pin.integrate(self.model, qf, self._v_full)[self._iq]
        # Solver tolerances leave joints a hair outside their limits (two ufuncs:
        # np.clip's Python wrapper costs more than the clipping).
        joints = q_new[7:]
        np.minimum(np.maximum(joints, self._lower, out=joints), self._upper, out=joints)
        return q_new

    def _solve(self, q0: object, tasks: Sequence[Task], path: bool = False) -> IKResult:
        q = self.check_configuration(q0)
        iterates = [q.copy()] if path else None
        plan = self._plan(tasks)
        nv = self.nv
        soft_rows = np.flatnonzero(~plan.hard)
        hard_rows = np.flatnonzero(plan.hard)
        lower = np.full(nv, -BASE_BOUND)
        upper = np.full(nv, BASE_BOUND)
        failures: list[tuple[int, str]] = []
        done = 0
        start = time.perf_counter()
        qf = self._q_full
        for it in range(self.iterations):
            qf[self._iq] = q
            joints = q[7:]
            self.collision.prepare(self, joints)
            J, e = self._linearise(plan, qf)
            terms = self.collision.terms(self, joints)
            rows, errors, soft, weights = J, e, soft_rows, plan.soft_w
            if terms.soft_J is not None:  # soft collision rows (repulsion) join the tasks
                rows, errors = np.vstack([J, terms.soft_J]), np.concatenate([e, terms.soft_e])
                soft = np.concatenate([soft_rows, len(J) + np.arange(len(terms.soft_e))])
                weights = np.concatenate([weights, terms.soft_w])
            H, g, A_eq, b_eq = self._qp_terms(
                rows, errors, soft, weights, self.damping, hard_rows, joints, self._lower,
                self._upper, self.max_step, lower, upper)
            res = self.solver.solve(H, g, A_eq, b_eq, terms.C, terms.d, lower, upper,
                                    context=None if it else "first")
            q_new = self._step(qf, res)
            # the strategy checks the step at the posture it reaches and may add rows
            round_ = 0
            while q_new is not None and (
                    extra := self.collision.correct(joints, q_new[7:], round_)) is not None:
                res = self.solver.solve(H, g, A_eq, b_eq, np.vstack([terms.C, extra[0]]),
                                        np.concatenate([terms.d, extra[1]]), lower, upper,
                                        context="corrected")
                q_new = self._step(qf, res)
                round_ += 1
            if q_new is None:
                failures.append((it, res.status))
                break
            dq = res.x
            q = q_new
            done += 1
            if iterates is not None:
                iterates.append(q.copy())
            if self.tol is not None and np.max(np.abs(dq)) < self.tol:
                break
        seconds = time.perf_counter() - start
        return IKResult(q=q, iterations=done, failures=failures,
                        errors=self.errors(q, tasks), seconds=seconds,
                        path=None if iterates is None else np.array(iterates))


@dataclass
class _Plan:
    """Tasks compiled to arrays: frames, kinds and targets, and the buffers of one
    linearisation."""

    frame_ids: list[int]
    kinds: np.ndarray  # (T,) POSITION / ORIENTATION / COM
    slots: np.ndarray  # (T,) index into frame_ids (-1 for com)
    target_p: np.ndarray  # (T, 3) position and com targets
    target_R: np.ndarray  # (T, 3, 3) orientation targets
    flat: np.ndarray  # flat indices of the task rows x velocity columns into ``stack``
    stack: np.ndarray  # (6F + 3, nv of the model): frame Jacobians, then the CoM's
    placements: np.ndarray  # (F, 4, 4) frame placements
    support: np.ndarray  # (F, nv of the model) the columns of each frame's Jacobian
    J: np.ndarray  # (3T, 35) task rows
    e: np.ndarray  # (3T,) task errors
    hard: np.ndarray
    soft_w: np.ndarray
    need_com: bool
