"""Gamma's constraint rows of the paper's eq. (6), for one layout of step columns.

For a joint step ``dq`` whose entries are the steps of the joints ``columns`` (or of no
joint, -1: the IK's floating base), the rows are

.. math::

    C = -\\nabla_q\\Gamma(q)[:, \\text{columns}], \\qquad
    d = \\max(\\ln(\\Gamma(q) - m + 1), e^{\\text{floor}}) \\text{ before the log},

so that ``C dq <= d`` keeps each Gamma_i above the margin m to first order
(:func:`sca_gym.constraints.collision_rows`). :class:`GammaRows` is the one way the
IK, the safety filter and any other per-step caller get them: it serves them from the
fastest kernel there is (the native C rows, optionally on a worker thread; else the
compiled numba kernel; else numpy), and keeps the smallest Gamma of the posture.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..checks import check_number
from ..constraints import FLOOR, collision_rows
from . import native


class GammaRows:
    """Rows ``C dq <= d`` of eq. (6) at postures q, for fixed step columns; made by
    :meth:`sca_gym.Boundary.rows`.

    Args:
        packed: the native kernel's packed weights ``(params, ints)``, or None (numpy).
        single: ``single(q, grad) -> (Gamma, dGamma/dq)`` of one posture (29,) without
            checks, for the numpy fallback.
        dtype: the dtype ``single`` takes.
        n_joints: 29.
        columns: (n,) per column of C, the joint (0..28) it is the step of, or -1 for a
            zero column.
        margin: keep Gamma >= margin instead of >= 0.
        floor: lower clip of ``d`` (see :mod:`sca_gym.constraints`).
        threaded: evaluate a :meth:`start` ed posture on the native worker thread (the
            IK overlaps it with its task terms, the safety filter with the env's step);
            the native kernel only.

    Call it with q (29,) radians, finite; the caller validates the shape (the
    hot loops that use it do so once). Returns ``(C (10, n), d (10,))``, float64.
    :attr:`min_gamma` is the smallest Gamma of that posture, :attr:`gamma` all ten.
    """

    def __init__(self, packed: tuple[np.ndarray, np.ndarray] | None,
                 single: Callable, dtype: np.dtype, n_joints: int, columns,
                 margin: float = 0.0, floor: float = FLOOR, threaded: bool = False) -> None:
        cols = np.asarray(columns)
        n = n_joints
        if (cols.ndim != 1 or cols.dtype.kind not in "iu" or cols.size == 0
                or cols.min() < -1 or cols.max() >= n):
            raise ValueError(f"columns must be a non-empty list of joint indices in 0..{n - 1} "
                             f"or -1 (a zero column), got {columns!r}")
        self._single, self._dtype = single, dtype
        self.columns = cols.astype(np.int64)
        self.margin = check_number("margin", margin)
        self.floor = check_number("floor", floor)
        self.min_gamma = math.nan
        self._gamma = np.full(0, math.nan)
        self._exp_floor = math.exp(self.floor)
        self._native = None if packed is None else native.rows(
            *packed, self.columns, self.margin, self._exp_floor, bool(threaded))
        self._packed = packed
        self._rows_at = None
        if packed is not None and self._native is None:
            from ..constraints import kernels

            self._rows_at = kernels()["rows_at"]

    @property
    def kernel(self) -> str:
        """Which kernel serves: "native C", "numba loops" or "numpy"."""
        if self._native is not None:
            return "native C"
        return "numba loops" if self._rows_at is not None else "numpy"

    @property
    def threaded(self) -> bool:
        """Whether :meth:`start` ed postures are evaluated on the native worker thread."""
        return self._native is not None and self._native.threaded

    @property
    def worker_jobs(self) -> int:
        """How many :meth:`start` ed postures the worker thread evaluated (0 unthreaded)."""
        return 0 if self._native is None else self._native.worker_jobs

    @property
    def gamma(self) -> np.ndarray:
        """Gamma (10,) float64 of the posture the last call returned rows for."""
        return self._native.gamma if self._native is not None else self._gamma.copy()

    def start(self, q: np.ndarray) -> None:
        """Begin evaluating q (on the worker thread when threaded); the next call with
        the same q returns its rows. A no-op on the other kernels."""
        if self._native is not None:
            self._native.start(q)

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._native is not None:
            C, d = self._native.rows(q)  # raises ValueError on NaN or inf
            self.min_gamma = self._native.min_gamma
            return C, d
        if self._rows_at is not None:
            C, d, gamma, finite = self._rows_at(q, *self._packed, self.columns, self.margin,
                                                self._exp_floor)
            if not finite:
                raise ValueError("q contains NaN or inf")
        else:
            gamma, grad = self._single(np.asarray(q, dtype=self._dtype), True)
            if not np.isfinite(gamma).all():
                raise ValueError("q contains NaN or inf")
            C, d = collision_rows(gamma, grad, self.floor, self.margin, self.columns)
        self.min_gamma = float(gamma.min())
        self._gamma = np.asarray(gamma, dtype=np.float64)
        return C, d
