"""The learned self-collision constraint of the paper's eq. (6).

For each submodel i, with Gamma_i(q) > 0 free and < 0 collided, the joint step dq must
satisfy the linearised barrier

.. math::

    -\\nabla\\Gamma_i(q)^T \\Delta q \\le \\ln(\\Gamma_i(q) + 1),

so that to first order Gamma_i(q + dq) >= Gamma_i(q) - ln(Gamma_i(q) + 1). Far from the
boundary the right-hand side is positive and the row is slack; as Gamma_i approaches 0
it tightens to 0, and inside the collided region it is negative: the step must climb
the gradient. ln is undefined for Gamma_i <= -1, so the right-hand side is clipped below
at ``floor`` (default -1, reached at Gamma_i = e^-1 - 1 = -0.63): a posture deep in
collision must raise each violated Gamma_i by at least 1 per step, as the authors' code
does for Gamma <= 0. The IK (:mod:`sca_gym.ik`) and the safety filter
(:class:`sca_gym.SafetyFilter`) share this function.
"""

from __future__ import annotations

import math

import numpy as np

FLOOR = -1.0  #: default lower clip of the right-hand side ln(Gamma + 1)


def collision_rows(gamma: np.ndarray, grad: np.ndarray, floor: float = FLOOR,
                   margin: float = 0.0, columns: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``C dq <= d`` of the learned self-collision constraint.

    Args:
        gamma: Gamma per submodel, (10,).
        grad: its gradient with respect to the joints in radians, (10, 29).
        floor: lower clip of the right-hand side.
        margin: rows for ``Gamma - margin`` (keep Gamma >= margin instead of >= 0).
        columns: per column of C, the joint (index into the 29) it is the step of, or -1
            for a zero column (the IK's floating base); default all 29 joints.

    Returns:
        ``C = -grad[:, columns]`` (10, n) and ``d = max(ln(gamma - margin + 1), floor)``
        (10,), float64 whatever the precision of the inputs (the QP back ends want
        doubles).
    """
    if gamma.ndim != 1 or grad.ndim != 2 or grad.shape[0] != gamma.shape[0]:
        raise ValueError(f"gamma must be (k,) and grad (k, n); got {gamma.shape} and "
                         f"{grad.shape}")
    columns = np.arange(grad.shape[1]) if columns is None else np.asarray(columns)
    if columns.ndim != 1 or np.any(columns >= grad.shape[1]) or np.any(columns < -1):
        raise ValueError(f"columns must be joint indices below {grad.shape[1]} or -1")
    # compiled: the IK calls this every iteration and the safety filter every step, where
    # a dozen numpy calls on (10, n) arrays cost more than the arithmetic
    return kernels()["rows"](gamma, grad, columns.astype(np.int64), float(margin),
                             math.exp(floor))


_KERNELS: dict | None = None


def kernels() -> dict:
    """The compiled core of :func:`collision_rows`, without checks, for compiled callers
    (the IK's learned strategy, the safety filter):

    * ``rows(gamma, grad, columns, margin, exp(floor)) -> (C, d)``;
    * ``rows_at(q, params, ints, columns, margin, exp(floor)) -> (C, d, gamma, finite)``:
      Gamma and its gradient at q from the compiled kernel
      (:mod:`sca_gym.boundary.compiled`, packed weights ``params, ints``), then the rows,
      in one call; nothing is evaluated when q is not finite.
    """
    global _KERNELS
    if _KERNELS is None:
        import numba

        from .boundary.compiled import kernels as gamma_kernels

        single = gamma_kernels()["single"]

        @numba.njit(cache=True, nogil=True)
        def rows(gamma, grad, columns, margin, exp_floor):  # pragma: no cover - compiled
            k, n = len(gamma), len(columns)
            C = np.zeros((k, n))
            d = np.empty(k)
            for i in range(k):
                d[i] = np.log(max(np.float64(gamma[i]) - margin + 1.0, exp_floor))
                for j in range(n):
                    if columns[j] >= 0:
                        C[i, j] = -np.float64(grad[i, columns[j]])
            return C, d

        @numba.njit(cache=True, nogil=True)
        def rows_at(q, params, ints, columns, margin, exp_floor):  # pragma: no cover
            gamma, grad, finite = single(q.astype(params.dtype), params, ints, True)
            if not finite:
                return np.empty((0, len(columns))), np.empty(0), gamma, False
            C, d = rows(gamma, grad, columns, margin, exp_floor)
            return C, d, gamma, True

        _KERNELS = {"rows": rows, "rows_at": rows_at}
    return _KERNELS
