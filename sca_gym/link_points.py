"""Points on the limbs, and their distances, as inputs of a boundary network.

A limb-versus-limb submodel (1, 2, 3, 8 of Table I) is collided when two links come
close in space, which is a simple function of where points on the links are and a
hard one of the joint angles. Giving the network the distances between points of the
two limbs, as well as the joints, is worth more than doubling the data or the width
(docs/accuracy-study.md, "Points on the links as inputs").

Each limb carries 13 points, all fixed in a link frame:

* the origins of its three main frames (shoulder, elbow, wrist; hip, knee, ankle);
* the midpoints of its two long links (frame origin to the next frame's origin);
* the 8 corners of the distal link's mesh bounding box (hand, foot), in its frame.

The inputs of a submodel are then ``d_ij = |p_i(q) - p'_j(q)|`` for pairs ``(i, j)``
of points of the two limbs (all 169, or a chosen subset), in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .batch_kinematics import BatchForwardKinematics
from .robot import ICub
from .submodels import submodel

#: per limb kind: the frames whose origins are points, the frame pairs whose midpoints
#: are (the second frame's origin is fixed in the first's), and the distal link whose
#: mesh bounding-box corners are
LIMBS: dict[str, tuple[tuple[str, ...], tuple[tuple[str, str], ...], str]] = {
    "arm": (("upper_arm", "elbow_1", "wrist_1"),
            (("upper_arm", "elbow_1"), ("forearm", "wrist_1")), "hand"),
    "leg": (("upper_leg", "lower_leg", "ankle_1"),
            (("upper_leg", "lower_leg"), ("lower_leg", "ankle_1")), "foot"),
}
#: link group of Table I -> (side prefix, limb kind)
GROUP_LIMB = {"left_arm": ("l", "arm"), "right_arm": ("r", "arm"),
              "left_leg": ("l", "leg"), "right_leg": ("r", "leg")}
POINTS_PER_LIMB = 13


@dataclass(frozen=True)
class LimbPoint:
    """A point fixed in a link frame: ``frame`` (URDF link), ``local`` (3,) metres."""

    name: str
    frame: str
    local: tuple[float, float, float]


#: limb points per (robot hash, side, kind): fixed by the URDF and meshes, and each
#: Boundary.load asks for them (a distal link's mesh read costs ~0.4 s)
_LIMB_POINTS: dict[tuple[str, str, str], tuple[LimbPoint, ...]] = {}


def limb_points(robot: ICub, side: str, kind: str) -> tuple[LimbPoint, ...]:
    """The 13 points of one limb (see the module docstring), in that order."""
    key = (robot.model_hash, side, kind)
    if key not in _LIMB_POINTS:
        _LIMB_POINTS[key] = _limb_points(robot, side, kind)
    return _LIMB_POINTS[key]


def _limb_points(robot: ICub, side: str, kind: str) -> tuple[LimbPoint, ...]:
    from .geometry import load_link_geometry

    origins, mids, distal = LIMBS[kind]
    fk = BatchForwardKinematics(robot, [f"{side}_{n}" for pair in mids for n in pair])
    poses = fk.poses(robot.zero())[0]
    points = [LimbPoint(f"{side}_{n}", f"{side}_{n}", (0.0, 0.0, 0.0)) for n in origins]
    for i, (a, b) in enumerate(mids):
        # the child origin in the parent frame is fixed: the joint turns about it
        rel = np.linalg.solve(poses[2 * i], poses[2 * i + 1])[:3, 3]
        points.append(LimbPoint(f"{side}_{a}-{b}", f"{side}_{a}",
                                tuple(float(v) for v in 0.5 * rel)))
    link = f"{side}_{distal}"
    v = load_link_geometry(robot, links=[link])[link].vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    for c in range(8):
        corner = [hi[axis] if c >> (2 - axis) & 1 else lo[axis] for axis in range(3)]
        points.append(LimbPoint(f"{side}_{distal}:{c}", f"{side}_{distal}",
                                tuple(float(v) for v in corner)))
    return tuple(points)


@dataclass(frozen=True)
class PointDistances:
    """Distances between points of two limbs, as a submodel network's extra inputs.

    Attributes:
        a, b: the points of the two limbs (13 each).
        pairs: (D, 2) indices into ``a`` and ``b``.
    """

    a: tuple[LimbPoint, ...]
    b: tuple[LimbPoint, ...]
    pairs: np.ndarray

    @classmethod
    def of_submodel(cls, robot: ICub, number: int, pairs: np.ndarray | None = None
                    ) -> PointDistances:
        """For a limb-versus-limb submodel; ``pairs`` default to all 13 x 13."""
        sm = submodel(number)
        if any(g not in GROUP_LIMB for g in sm.link_groups):
            raise ValueError(f"submodel {number} checks {sm.link_groups}: points are "
                             f"defined for limb-versus-limb submodels only")
        a, b = (limb_points(robot, *GROUP_LIMB[g]) for g in sm.link_groups)
        if pairs is None:
            pairs = np.array([(i, j) for i in range(len(a)) for j in range(len(b))])
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if (pairs < 0).any() or (pairs[:, 0] >= len(a)).any() or (pairs[:, 1] >= len(b)).any():
            raise ValueError(f"point pairs must index {len(a)} x {len(b)} points")
        return cls(a, b, pairs)

    @classmethod
    def named(cls, robot: ICub, number: int, names: list[str]) -> PointDistances:
        """For a submodel, the pairs named ``"<point of a>|<point of b>"`` (:attr:`names`)."""
        every = cls.of_submodel(robot, number)
        index = {name: i for i, name in enumerate(every.names)}
        unknown = [n for n in names if n not in index]
        if unknown:
            raise ValueError(f"unknown point pairs {unknown[:3]} for submodel {number}; "
                             f"pairs are named like {every.names[0]!r}")
        return cls(every.a, every.b, every.pairs[[index[n] for n in names]])

    @property
    def names(self) -> list[str]:
        return [f"{self.a[i].name}|{self.b[j].name}" for i, j in self.pairs]

    @cached_property
    def _frames(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        frames = sorted({p.frame for p in (*self.a, *self.b)})
        slot = np.array([frames.index(p.frame) for p in (*self.a, *self.b)])
        local = np.array([(*p.local, 1.0) for p in (*self.a, *self.b)])
        return frames, slot, local

    def points(self, robot: ICub, q: np.ndarray, chunk: int = 20_000) -> np.ndarray:
        """World points (N, 26, 3), limb ``a``'s then ``b``'s, of postures q (N, 29)."""
        frames, slot, local = self._frames
        fk = BatchForwardKinematics(robot, frames)
        q = np.atleast_2d(q)
        out = np.empty((len(q), len(slot), 3))
        for s in range(0, len(q), chunk):
            poses = fk.poses(q[s:s + chunk])[:, slot]  # (n, 26, 4, 4)
            out[s:s + chunk] = np.einsum("npij,pj->npi", poses[:, :, :3], local)
        return out

    def distances(self, robot: ICub, q: np.ndarray) -> np.ndarray:
        """(N, D) distances in metres of postures q (N, 29)."""
        p = self.points(robot, q)
        na = len(self.a)
        return np.linalg.norm(p[:, self.pairs[:, 0]] - p[:, na + self.pairs[:, 1]], axis=-1)
