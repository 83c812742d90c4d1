"""Cartesian tasks of the differential IK, as data.

A task asks one quantity of the robot to reach a target: the position or orientation of
a frame, or the centre of mass. Linearised at the current configuration it is the row
block ``J dq = e`` with

* position: ``e = p* - p`` (m), ``J`` the linear rows of the frame Jacobian;
* orientation: ``e = log(R* R^T)`` (rotation vector in world axes, rad), ``J`` the
  angular rows;
* com: ``e = c* - c`` (m), ``J`` the centre-of-mass Jacobian,

all Jacobians in ``LOCAL_WORLD_ALIGNED`` over the floating-base velocity (35,). A
``weight`` per axis sets the diagonal of the paper's Q; :data:`HARD` (infinity) makes
that axis a hard equality, as the paper does for the feet and the CoM x-y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

HARD = math.inf
KINDS = ("position", "orientation", "com")


@dataclass
class Task:
    """One task: ``kind`` in :data:`KINDS`, ``frame`` (not for com), ``target`` (3,) for
    position/com or (3, 3) rotation for orientation, ``weight`` scalar or (3,)."""

    kind: str
    target: np.ndarray
    weight: float | np.ndarray = 1.0
    frame: str | None = None
    name: str = field(default="")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"task kind must be one of {KINDS}, got '{self.kind}'")
        if self.kind != "com" and not self.frame:
            raise ValueError(f"a {self.kind} task needs a frame")
        shape = (3, 3) if self.kind == "orientation" else (3,)
        self.target = np.asarray(self.target, dtype=float)
        if self.target.shape != shape or not np.all(np.isfinite(self.target)):
            raise ValueError(f"{self.kind} task target must be finite with shape {shape}, "
                             f"got {self.target.shape}")
        w = np.broadcast_to(np.asarray(self.weight, dtype=float), (3,)).copy()
        if np.any(np.isnan(w)) or np.any(w < 0):
            raise ValueError(f"task weights must be >= 0 or HARD, got {w}")
        self.weight = w
        self.name = self.name or (f"{self.frame}_{self.kind}" if self.frame else "com")

    @property
    def hard(self) -> np.ndarray:
        """Mask of the axes that are hard equalities, (3,)."""
        return np.isinf(self.weight)


def position_task(frame: str, target, weight=1.0) -> Task:
    """Frame origin to ``target`` (3,) m."""
    return Task("position", target, weight, frame)


def orientation_task(frame: str, target, weight=1.0) -> Task:
    """Frame orientation to ``target`` (3, 3) rotation matrix."""
    return Task("orientation", target, weight, frame)


def com_task(target, weight=1.0) -> Task:
    """Centre of mass to ``target`` (3,) m."""
    return Task("com", target, weight)
