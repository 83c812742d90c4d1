"""Input checks shared by every public function that takes postures.

Each check raises :class:`ValueError` with a message that says what is wrong and what
to do, so that a bad array never reaches Pinocchio, FCL or a network silently.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class NotRealNumbers(TypeError, ValueError):
    """Input that is not an array of real numbers (a TypeError; also a ValueError, the
    class these checks raised for it before)."""


def real_array(value: object, what: str) -> np.ndarray:
    """``value`` as a numpy array of real numbers (float, int or unsigned);
    :class:`NotRealNumbers` for complex, string, object and bool data, which a cast
    would quietly change."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise NotRealNumbers(f"{what} must be a numeric array, got "
                             f"{type(value).__name__}") from exc
    if arr.dtype.kind not in "fiu":
        raise NotRealNumbers(f"{what} must hold real numeric values (float or int), got dtype "
                        f"{arr.dtype}; convert it with np.asarray({what}, dtype=float)")
    return arr


def as_batch(q: object, width: int, what: str = "q", dtype: type = np.float64
             ) -> tuple[np.ndarray, bool]:
    """Return ``q`` as a finite ``(N, width)`` array and whether it was a single row.

    Raises:
        ValueError: ``q`` is not numeric, has the wrong shape, or holds NaN or inf.
    """
    arr = real_array(q, what)
    arr = arr.astype(dtype, copy=False)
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
    """A float64 copy of an agent's action; ValueError on a wrong shape or NaN/inf,
    TypeError on data that is not real numbers."""
    a = real_array(action, "action").astype(np.float64)
    if a.shape != tuple(shape):
        raise ValueError(f"action must have shape {tuple(shape)}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("action contains NaN or inf; check the policy's output")
    return a


def check_number(name: str, value: object, *, positive: bool = False,
                 minimum: float | None = None, allow_inf: bool = False) -> float:
    """``value`` as a float; ValueError naming ``name`` when it is not a real number,
    NaN, inf (unless ``allow_inf``), not > 0 (``positive``) or below ``minimum``.

    A NaN parameter would silently switch a check off (every comparison with NaN is
    False), so safety parameters go through here once, at construction."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if np.isnan(v) or (np.isinf(v) and not allow_inf):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if positive and not v > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum:g}, got {value!r}")
    return v
