"""``SafetyFilter``: a Gymnasium action wrapper that keeps the robot out of
self-collision with the learned boundary.

Each step, with the agent's joint step ``u = a * scale`` on the active joints J, it
solves

.. math::

    \\min_{\\Delta q} \\|\\Delta q - u\\|^2 \\quad\\text{s.t.}\\quad
    \\max(q^- - q, -s) \\le \\Delta q \\le \\min(q^+ - q, s),\\quad
    -\\nabla_J\\Gamma_i(q)\\,\\Delta q \\le \\ln(\\Gamma_i(q) - m + 1),\\; i = 1..10

(:func:`sca_gym.constraints.collision_rows`; s = ``scale``, the action's own bound, and
m = ``margin``) and passes ``dq / scale`` on. When u clipped to the box already
satisfies every collision row it is the QP's optimum and no QP is solved; when it
violates one row alone, the QP of that row and the box is solved in closed form, which
is the whole QP's optimum when it satisfies the other rows (most QP steps). The joints
outside J are not moved by the env, so their gradient columns drop out. If the QP fails
or is infeasible, the filter stops the robot (dq = 0, safe from a free posture) and
says so. A submodel none of whose joints is active (the legs against each other, in the
reaching envs) is constant under every action: its row is left out, or a posture inside
its boundary would make every step infeasible and freeze the robot.

With ``overlap`` the rows of the posture a step leads to are computed on the native
kernel's worker thread while the env steps (the env's contacts and observation take
~250 us; Gamma and its gradient for the ten submodels ~15 us), so the next step finds
them ready. The worker spins for 2 ms after each job (a worker woken for each step
costs as much as the rows), so it holds a second core while the env runs. That is free
for one env in a process and costly where subprocess vector envs fill the cores (SB3's
PPO on two ``SubprocVecEnv`` envs, two cores: 397-513 steps/s with it, 537-649
without), so by default it is on in a main process with two cores or more and off in a
child process.

The wrapped env must expose, on ``env.unwrapped``, ``posture()`` (29,) rad,
``active_joints`` (indices into the 29) and ``action_scale`` (rad per unit action), as
the sca-gym envs do.

``info["filter"]``: ``modified`` (the action changed by more than 1e-6), ``change``
(|dq - u|, rad, joint limits included), ``intervention`` (what the collision rows
changed, in action units: ``|dq - u_box| / s`` with u_box the step clipped to the
joint limits; what ``penalty`` charges), ``min_gamma`` (before the step, over all ten
submodels), ``status`` ("ok", "fallback") and ``solver_status`` (the shortcut taken or
the QP's status). ``last_info`` holds the same and ``seconds``, the filter's own time
this step (kept out of ``info``, which Gymnasium's checker requires to be the same for
the same seed and actions).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping

import gymnasium as gym
import numpy as np

from .boundary import Boundary
from .checks import check_action, check_number
from .qp import QPSolver, make_solver
from .submodels import SUBMODELS


class SafetyFilter(gym.ActionWrapper):
    """Project the agent's action onto the learned self-collision-free set.

    Args:
        env: an env exposing ``posture``, ``active_joints``, ``action_scale``.
        boundary: the learned Gamma; default the shipped 1 cm models on the compiled
            float32 kernel (``Boundary.load(backend="native", dtype=np.float32)``, the
            fastest single-posture path; float32 rounding is ~1e-5 in Gamma). A string
            names a shipped set by its margin (``"3cm"``: Gamma = 0 at 3 cm from
            contact) or a model folder, loaded the same way.
        solver: QP back end, ``"daqp"`` (fastest here), ``"osqp"`` or ``"proxsuite"``.
        margin: keep Gamma >= margin instead of >= 0: a float for every submodel, or a
            mapping submodel number -> margin (the others 0), e.g. ``{4: 2.0, 7: 2.0}``
            for the arm-torso networks, which the 3 cm set shares with the 1 cm one.
        skip_inactive: skip the QP when the clipped action satisfies every row, or when
            one row alone settles the step in closed form (exact;
            False always solves, to time the QP back ends).
        overlap: compute the next posture's rows during the env's step (the module
            docstring); default: where the native kernel serves, the process has two
            cores or more and it is not a child process (a vector env's worker). The
            actions are the same either way.
        penalty: subtracted from the reward per unit of intervention, what the
            collision rows changed: ``|a_filtered - a_box|`` in action units, a_box the
            action clipped to [-1, 1] and to the joint limits (0: the env's reward as
            it is). It teaches the agent to stay off the boundary instead of pushing
            along it. A goal-conditioned env's ``compute_reward`` (HER's relabelling)
            is the task's alone.
    """

    def __init__(self, env: gym.Env, boundary: Boundary | None = None,
                 solver: str | QPSolver = "daqp", margin: float | Mapping[int, float] = 0.0,
                 skip_inactive: bool = True, overlap: bool | None = None,
                 penalty: float = 0.0) -> None:
        super().__init__(env)
        if not 0.0 <= penalty < math.inf:
            raise ValueError(f"penalty must be >= 0 and finite, got {penalty}")
        self.penalty = float(penalty)
        base = env.unwrapped
        for name in ("posture", "active_joints", "action_scale"):
            if not hasattr(base, name):
                raise TypeError(f"SafetyFilter needs env.unwrapped.{name} (the robot "
                                f"posture it filters); {type(base).__name__} has none")
        self.boundary = _boundary(boundary)
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        self.skip_inactive = skip_inactive
        robot = self.boundary.robot
        self._joints = _active_joints(base.active_joints, robot.n_joints)
        #: per submodel, whether an active joint moves it (the others are left out)
        self.controlled = np.array([np.isin(sm.features, self._joints).any()
                                    for sm in SUBMODELS])
        if overlap is None:
            import multiprocessing

            from .boundary import native

            overlap = (self.boundary.packed is not None and native.cores() >= 2
                       and multiprocessing.parent_process() is None)
        self._overlap = bool(overlap)
        self.margin = margin  # builds the rows of eq. 6 on the active joints
        self._lower, self._upper = robot.lower[self._joints], robot.upper[self._joints]
        n = len(self._joints)
        self._H = 2.0 * np.eye(n)
        self._no_eq = (np.zeros((0, n)), np.zeros(0))
        self._work = np.empty((4, n))  # the compiled step's u, box bounds, boxed u
        self._next = np.empty(robot.n_joints)  # the posture the filtered step leads to
        self._d = np.empty(len(SUBMODELS))  # the rows' d with the per-submodel margins
        self.last_info: dict = {}
        if hasattr(base, "compute_reward"):  # goal-conditioned envs: HER reads it here
            self.compute_reward = base.compute_reward

    @property
    def margin(self) -> float | dict[int, float]:
        """Gamma is kept >= margin (a float, or per submodel a dict); setting it rebuilds
        the constraint rows."""
        return dict(self._margins) if self._margins else self._rows.margin

    @margin.setter
    def margin(self, value: float | Mapping[int, float]) -> None:
        extra = np.zeros(len(SUBMODELS))
        self._margins = {}
        if isinstance(value, Mapping):
            numbers = [sm.number for sm in SUBMODELS]
            for k, m in value.items():
                k = int(k) if isinstance(k, str) and k.isdigit() else k  # JSON keys
                if k not in numbers:
                    raise ValueError(f"margin names submodel {k!r}; submodels are "
                                     f"1..{len(numbers)}")
                extra[numbers.index(k)] = check_number(f"margin of submodel {k}", m)
                self._margins[int(k)] = float(m)
            value = 0.0
        # the per-submodel part moves d = ln(Gamma - m + 1) in the compiled step
        self._extra = extra
        self._rows = self.boundary.rows(self._joints, value,  # checks the value
                                        threaded=self._overlap)
        self._exp_floor = math.exp(self._rows.floor)

    @property
    def overlap(self) -> bool:
        """Whether the next posture's rows are computed while the env steps."""
        return self._rows.threaded

    @property
    def rows(self):
        """The :class:`~sca_gym.boundary.rows.GammaRows` the filter constrains with."""
        return self._rows

    def action(self, action):
        start = time.perf_counter()
        shape = self.action_space.shape
        a = action
        if type(a) is not np.ndarray or a.shape != shape or a.dtype.char not in "fd":
            a = check_action(action, shape)  # lists, ints, float16, wrong shapes: here
        base = self.env.unwrapped
        scale = float(base.action_scale)
        q = base.posture()
        if type(q) is not np.ndarray or q.shape != _POSTURE or q.dtype != np.float64:
            q = _posture(q)  # the compiled step reads q[joints] unchecked
        if not 0.0 < scale < math.inf:
            raise ValueError(f"the env's action_scale is {scale}; it must be > 0 and finite")
        act = np.empty(shape, self.action_space.dtype)  # filled in when no QP is needed
        try:
            C, d = self._rows(q)
        except ValueError:
            raise ValueError("the env's posture contains NaN or inf; reset the env") from None
        min_gamma = self._rows.min_gamma
        work, nxt = self._work, self._next
        ok, mode, change = _box()(q, a, C, d, self._extra, self._exp_floor, self._d,
                                  self.controlled, self._joints, self._lower, self._upper,
                                  scale, act, work, nxt)
        d = self._d  # with the per-submodel margins
        if not ok:
            check_action(action, shape)  # raises with the usual message
        status, solver_status = "ok", _SHORTCUTS[mode]
        if not (self.skip_inactive and mode < 2):  # act holds the step otherwise
            u = work[0]
            keep = self.controlled
            res = self.solver.solve(self._H, -2.0 * u, *self._no_eq, C[keep], d[keep],
                                    work[1], work[2])
            solver_status = res.status
            if res.ok:
                dq = res.x
            else:
                dq, status = np.zeros_like(u), "fallback"
            diff = dq - u
            change = math.sqrt(diff @ diff)
            act[:] = np.minimum(np.maximum(dq / scale, -1.0), 1.0)
            _moved(q, act, self._joints, self._lower, self._upper, scale, nxt)  # as box does
        intervention = 0.0  # mode 0: the step clipped to the limits passes as it is
        if mode or not self.skip_inactive:
            moved = act - work[3] / scale
            intervention = math.sqrt(moved @ moved)
        self.last_info = {"modified": change > 1e-6, "change": change,
                          "intervention": intervention,
                          "min_gamma": min_gamma, "status": status,
                          "solver_status": solver_status,
                          "seconds": time.perf_counter() - start}
        return act

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self._overlap:  # the first step's rows, while the agent picks its action
            self._rows.start(self.env.unwrapped.posture())
        return obs, info

    def step(self, action):
        start = time.perf_counter()
        act = self.action(action)
        if self._overlap:  # the env moves the active joints by act * scale, clipped
            self._rows.start(self._next)
            self.last_info["seconds"] = time.perf_counter() - start
        obs, reward, terminated, truncated, info = self.env.step(act)
        info["filter"] = {k: v for k, v in self.last_info.items() if k != "seconds"}
        if self.penalty:
            reward = float(reward) - self.penalty * self.last_info["intervention"]
        return obs, reward, terminated, truncated, info


_POSTURE = (29,)
_SHORTCUTS = ("rows inactive", "one row, closed form", None)


def _boundary(boundary: Boundary | str | None) -> Boundary:
    """The filter's Gamma: a Boundary, a shipped set's margin ("1cm", "3cm") or a model
    folder; None is the shipped 1 cm set."""
    if isinstance(boundary, Boundary):
        return boundary
    fast = {"backend": "native", "dtype": np.float32}
    if boundary is None:
        return Boundary.load(**fast)
    if isinstance(boundary, str):
        if os.path.isdir(boundary):
            return Boundary.load(boundary, **fast)
        return Boundary.load(margin=boundary, **fast)  # names the shipped sets if unknown
    raise TypeError(f"boundary must be a Boundary, a shipped set's margin ('1cm', '3cm') "
                    f"or a model folder, got {type(boundary).__name__}")


def _posture(q) -> np.ndarray:
    """The env's posture as the float64 (29,) array the compiled step indexes."""
    arr = np.asarray(q)
    if arr.shape != _POSTURE or arr.dtype.kind not in "fiu":
        raise ValueError(f"env.unwrapped.posture() must return the 29 joint angles (29,) "
                         f"in radians, got shape {arr.shape} dtype {arr.dtype}; a floating-"
                         "base configuration (36,) holds them in its last 29 values")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _active_joints(joints, n: int) -> np.ndarray:
    """``env.unwrapped.active_joints`` as distinct int indices below n, checked once."""
    arr = np.asarray(joints)
    if arr.ndim != 1 or arr.size == 0 or arr.dtype.kind not in "iu":
        raise ValueError(f"env.unwrapped.active_joints must be a non-empty list of joint "
                         f"indices, got {joints!r}")
    if arr.min() < 0 or arr.max() >= n or len(np.unique(arr)) != arr.size:
        raise ValueError(f"env.unwrapped.active_joints must be distinct indices in "
                         f"0..{n - 1}, got {arr.tolist()}")
    return arr.astype(np.int64)
_BOX = None
# The compiled helpers box calls are module globals, not closure cells (numba keys its
# disk cache on a closure's contents: a closure over them compiled anew in every
# process; see sca_gym.qp).
_moved = _along = None


def _box():
    """The filter's per-step work after Gamma's rows, compiled:
    ``box(q, a, C, d, extra, exp_floor, d_out, controlled, joints, lower, upper, scale,
    act, work, nxt) -> (ok, mode, change)``, with ``d_out`` receiving d moved by the
    per-submodel margins ``extra``, ``ln(max(e^d - extra, e^floor))`` (exact: e^d is
    Gamma - m + 1 wherever d is above its floor), the rows of the submodels not
    ``controlled`` left out, and
    ``work`` (4, n) receiving u (the clipped action in rad), the step's
    box ``max(q^- - q, -s) <= dq <= min(q^+ - q, s)`` on the active joints and u
    projected on it, and ``mode``:

    * 0: the projection satisfies every row ``C dq <= d``; it is the QP's optimum;
    * 1: it violates one row ``c dq <= e`` alone, and the QP restricted to that row and
      the box, solved in closed form, satisfies every other row: that is the QP's
      optimum too (the KKT conditions hold with one multiplier);
    * 2: the QP is needed (several rows violated, or the one-row solution violates
      another row or does not exist).

    In modes 0 and 1 ``act`` receives the filtered action dq / s, ``change`` is
    ``|dq - u|`` and ``nxt`` (29,) the posture the step leads to (q, with the active
    joints moved by ``act * s`` and clipped to their limits, as the env moves them); ok
    is False for a non-finite action. One call instead of some twenty
    numpy calls, which right after a physics step (cold caches) cost more than the
    arithmetic, and a QP solve only where one row cannot settle the step.

    The one-row problem, ``min |x - u|^2`` s.t. ``c x <= e``, ``lo <= x <= hi``, has
    the solution ``x(l) = clip(u - l c, lo, hi)`` for the smallest ``l >= 0`` with
    ``c x(l) <= e``; ``c x(l)`` is piecewise linear and non-increasing in l, with
    breakpoints where a coordinate reaches a bound, so l is found between two of
    them."""
    global _BOX, _moved, _along
    if _BOX is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def moved(q, act, joints, lower, upper, scale, nxt):  # pragma: no cover - compiled
            """nxt[joints] = clip(q[joints] + act * scale, lower, upper)."""
            for j in range(len(joints)):
                v = q[joints[j]] + np.float64(act[j]) * scale
                nxt[joints[j]] = min(max(v, lower[j]), upper[j])

        _moved = moved

        @numba.njit(cache=True, nogil=True)
        def along(u, c, lo, hi, lam):  # pragma: no cover - compiled
            """c . clip(u - lam c, lo, hi)."""
            s = 0.0
            for j in range(len(u)):
                s += c[j] * min(max(u[j] - lam * c[j], lo[j]), hi[j])
            return s

        _along = along

        @numba.njit(cache=True, nogil=True)
        def box(q, a, C, d_in, extra, exp_floor, d, controlled, joints, lower, upper,
                scale, act, work, nxt):  # pragma: no cover - compiled
            n = len(joints)
            for i in range(len(d_in)):
                d[i] = d_in[i] if extra[i] == 0.0 else np.log(
                    max(np.exp(d_in[i]) - extra[i], exp_floor))
            u, lo, hi, boxed = work[0], work[1], work[2], work[3]
            for j in range(n):
                if not np.isfinite(a[j]):
                    return False, 2, 0.0
            nxt[:] = q
            change = 0.0
            for j in range(n):
                qj = q[joints[j]]
                u[j] = min(max(np.float64(a[j]), -1.0), 1.0) * scale
                lo[j] = max(lower[j] - qj, -scale)
                hi[j] = min(upper[j] - qj, scale)
                boxed[j] = min(max(u[j], lo[j]), hi[j])
                act[j] = min(max(boxed[j] / scale, -1.0), 1.0)
                change += (boxed[j] - u[j]) ** 2
            row, violated = -1, 0
            for i in range(len(d)):
                if not controlled[i]:
                    continue
                s = 0.0
                for j in range(n):
                    s += C[i, j] * boxed[j]
                if s > d[i]:
                    row, violated = i, violated + 1
            if violated == 0:
                _moved(q, act, joints, lower, upper, scale, nxt)
                return True, 0, np.sqrt(change)
            if violated > 1:
                return True, 2, 0.0
            c, e = C[row], d[row]
            breaks = np.empty(2 * n)
            m = 0
            for j in range(n):
                if c[j] != 0.0:
                    for t in ((u[j] - hi[j]) / c[j], (u[j] - lo[j]) / c[j]):
                        if t > 0.0:
                            breaks[m] = t
                            m += 1
            breaks = np.sort(breaks[:m])
            prev, g_prev, lam = 0.0, _along(u, c, lo, hi, 0.0), -1.0
            for k in range(m):
                g = _along(u, c, lo, hi, breaks[k])
                if g <= e:  # linear between the two breakpoints
                    lam = prev + (g_prev - e) * (breaks[k] - prev) / (g_prev - g)
                    break
                prev, g_prev = breaks[k], g
            if lam < 0.0:  # the box alone cannot satisfy the row
                return True, 2, 0.0
            x = np.empty(n)
            for j in range(n):
                x[j] = min(max(u[j] - lam * c[j], lo[j]), hi[j])
            for i in range(len(d)):
                if i != row and controlled[i]:
                    s = 0.0
                    for j in range(n):
                        s += C[i, j] * x[j]
                    if s > d[i]:
                        return True, 2, 0.0
            change = 0.0
            for j in range(n):
                act[j] = min(max(x[j] / scale, -1.0), 1.0)
                change += (x[j] - u[j]) ** 2
            _moved(q, act, joints, lower, upper, scale, nxt)
            return True, 1, np.sqrt(change)

        _BOX = box
    return _BOX
