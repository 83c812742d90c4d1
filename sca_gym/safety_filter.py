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
satisfies every collision row it is the QP's optimum and no QP is solved. The joints
outside J are not moved by the env, so their gradient columns drop out. If the QP fails
or is infeasible, the filter stops the robot (dq = 0, safe from a free posture) and
says so.

The wrapped env must expose, on ``env.unwrapped``, ``posture()`` (29,) rad,
``active_joints`` (indices into the 29) and ``action_scale`` (rad per unit action), as
the sca-gym envs do.

``info["filter"]``: ``modified`` (the action changed by more than 1e-6), ``change``
(|dq - u|, rad), ``min_gamma`` (before the step), ``status`` ("ok", "fallback").
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .boundary import Boundary
from .checks import check_action
from .constraints import collision_rows
from .qp import QPSolver, make_solver


class SafetyFilter(gym.ActionWrapper):
    """Project the agent's action onto the learned self-collision-free set.

    Args:
        env: an env exposing ``posture``, ``active_joints``, ``action_scale``.
        boundary: the learned Gamma; default the shipped 1 cm models on the compiled
            float32 kernel (``Boundary.load(backend="numba", dtype=np.float32)``, the
            fastest single-posture path; float32 rounding is ~1e-5 in Gamma).
        solver: QP back end, ``"daqp"`` (fastest here), ``"osqp"`` or ``"proxsuite"``.
        margin: keep Gamma >= margin instead of >= 0.
        skip_inactive: skip the QP when the clipped action satisfies every row (exact;
            False always solves, to time the QP back ends).
    """

    def __init__(self, env: gym.Env, boundary: Boundary | None = None,
                 solver: str | QPSolver = "daqp", margin: float = 0.0,
                 skip_inactive: bool = True) -> None:
        super().__init__(env)
        base = env.unwrapped
        for name in ("posture", "active_joints", "action_scale"):
            if not hasattr(base, name):
                raise TypeError(f"SafetyFilter needs env.unwrapped.{name} (the robot "
                                f"posture it filters); {type(base).__name__} has none")
        self.boundary = boundary or Boundary.load(backend="numba", dtype=np.float32)
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        self.margin = float(margin)
        self.skip_inactive = skip_inactive
        self._joints = np.asarray(base.active_joints)
        robot = self.boundary.robot
        self._lower, self._upper = robot.lower[self._joints], robot.upper[self._joints]
        n = len(self._joints)
        self._H = 2.0 * np.eye(n)
        self._no_eq = (np.zeros((0, n)), np.zeros(0))
        self.last_info: dict = {}

    def action(self, action):
        a = check_action(action, self.action_space.shape)
        base = self.env.unwrapped
        scale = float(base.action_scale)
        q = base.posture()
        u = np.minimum(np.maximum(a, -1.0), 1.0) * scale
        gamma, grad = self.boundary.gamma_and_grad_unchecked(
            q.astype(self.boundary.dtype), True)
        # rows in float64 whatever the evaluator's precision: the QP back ends want doubles
        C, d = collision_rows(gamma.astype(np.float64) - self.margin,
                              grad[:, self._joints].astype(np.float64))
        q_active = q[self._joints]
        lo = np.maximum(self._lower - q_active, -scale)
        hi = np.minimum(self._upper - q_active, scale)
        # The box projection of u is the QP's optimum without the collision rows; when it
        # satisfies them it is the optimum with them too (exact, and most steps).
        boxed = np.minimum(np.maximum(u, lo), hi)
        if self.skip_inactive and np.all(C @ boxed <= d):
            dq, status, solver_status = boxed, "ok", "rows inactive"
        else:
            res = self.solver.solve(self._H, -2.0 * u, *self._no_eq, C, d, lo, hi)
            solver_status = res.status
            if res.ok:
                dq, status = res.x, "ok"
            else:
                dq, status = np.zeros_like(u), "fallback"
        diff = dq - u
        change = float(np.sqrt(diff @ diff))
        self.last_info = {"modified": change > 1e-6, "change": change,
                          "min_gamma": float(gamma.min()), "status": status,
                          "solver_status": solver_status}
        return np.minimum(np.maximum(dq / scale, -1.0), 1.0).astype(self.action_space.dtype)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        info["filter"] = dict(self.last_info)
        return obs, reward, terminated, truncated, info
