"""Input checks shared by every public function that takes postures.

Each check raises :class:`ValueError` with a message that says what is wrong and what
to do, so that a bad array never reaches Pinocchio, FCL or a network silently.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def as_batch(q: object, width: int, what: str = "q", dtype: type = np.float64
             ) -> tuple[np.ndarray, bool]:
    """Return ``q`` as a finite ``(N, width)`` array and whether it was a single row.

    Raises:
        ValueError: ``q`` is not numeric, has the wrong shape, or holds NaN or inf.
    """
    try:
        arr = np.asarray(q, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a numeric array, got {type(q).__name__}") from exc
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(
            f"{what} has shape {np.shape(q)}, expected ({width},) or (N, {width})"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        kind = "NaN" if np.isnan(arr[tuple(bad)]) else "inf"
        where = f"index {bad[1]}" if single else f"row {bad[0]}, column {bad[1]}"
        raise ValueError(f"{what} contains {kind} at {where}; postures must be finite")
    return arr, single


def check_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 names: Sequence[str], what: str = "q", tol: float = 1e-9) -> None:
    """Raise ValueError naming the first joint of ``q`` (N, n) outside [lower, upper]."""
    below = q < lower - tol
    above = q > upper + tol
    bad = below | above
    if np.any(bad):
        row, col = np.argwhere(bad)[0]
        raise ValueError(
            f"{what}: joint '{names[col]}' = {q[row, col]:.6g} rad is outside its limits "
            f"[{lower[col]:.6g}, {upper[col]:.6g}]"
            + (f" (row {row})" if q.shape[0] > 1 else "")
            + "; pass clip=True to clip postures to the joint limits"
        )


def check_action(action: object, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 copy of an agent's action; ValueError on a wrong shape or NaN/inf."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != tuple(shape):
        raise ValueError(f"action must have shape {tuple(shape)}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("action contains NaN or inf; check the policy's output")
    return a
