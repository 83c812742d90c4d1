"""Points on the limbs, and their distances, as inputs of a boundary network.

A limb-versus-limb submodel (1, 2, 3, 8 of Table I) is collided when two links come
close in space, which is a simple function of where points on the links are and a
hard one of the joint angles. Giving the network the distances between points of the
two limbs, as well as the joints, is worth more than doubling the data or the width
(docs/accuracy-study.md, "Points on the links as inputs").

Each limb carries 13 points, all fixed in a link frame:

* the origins of its three main frames (shoulder, elbow, wrist; hip, knee, ankle);
* the midpoints of its two long links (frame origin to the next frame's origin);
* the 8 corners of the distal link's mesh bounding box (hand, foot), in its frame:
  the mesh of the ground truth's geometry, so the palm box in ``paper``
  (:func:`limb_points`).

The inputs of a submodel are then ``d_ij = |p_i(q) - p'_j(q)|`` for pairs ``(i, j)``
of points of the two limbs (all 169, or a chosen subset), in metres.

Each limb also carries 3 *segments*, the axes of capsules around its links (upper arm,
forearm, hand; thigh, shin, foot): the principal axis of the link mesh's vertices,
between their extreme projections on it. Segment pairs add the distances between two
segments, ``min_{s, t in [0, 1]} |a(s) - b(t)|`` with ``a(s) = a0 + s (a1 - a0)``
(:func:`segment_distances`): closer to the meshes' distance than any pair of points
when a hand lies along a forearm (docs/accuracy-study.md, "Capsule axes as inputs").
"""

from __future__ import annotations

from dataclasses import dataclass, field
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
#: per limb kind: the links whose capsule axes are its segments
SEGMENT_LINKS = {"arm": ("upper_arm", "forearm", "hand"),
                 "leg": ("upper_leg", "lower_leg", "foot")}


@dataclass(frozen=True)
class LimbPoint:
    """A point fixed in a link frame: ``frame`` (URDF link), ``local`` (3,) metres."""

    name: str
    frame: str
    local: tuple[float, float, float]


@dataclass(frozen=True)
class LimbSegment:
    """A segment fixed in a link frame, from ``p0`` to ``p1`` (3,) metres: the axis of
    a capsule around the link, ``p0`` the end nearer the frame's origin."""

    name: str
    frame: str
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]


#: limb points per (robot hash, side, kind, geometry): fixed by the URDF and meshes, and
#: each Boundary.load asks for them (a distal link's mesh read costs ~0.4 s)
_LIMB_POINTS: dict[tuple[str, str, str, str], tuple[LimbPoint, ...]] = {}


def limb_points(robot: ICub, side: str, kind: str, geometry: str = "exact"
                ) -> tuple[LimbPoint, ...]:
    """The 13 points of one limb (see the module docstring), in that order. The distal
    link's corners and segment are those of its collision shape in the ground-truth
    ``geometry`` (:data:`sca_gym.geometry.GEOMETRIES`): in ``paper`` the hands are palm
    boxes, 6.5 x 2.4 x 6.9 cm against 15.9 x 5.1 x 13.4 cm for the mesh's bounding box,
    so that the corners of the mesh's box lie up to ~8 cm off the shape that collides."""
    key = (robot.model_hash, side, kind, geometry)
    if key not in _LIMB_POINTS:
        _LIMB_POINTS[key] = _limb_points(robot, side, kind, geometry)
    return _LIMB_POINTS[key]


def _limb_points(robot: ICub, side: str, kind: str, geometry: str
                 ) -> tuple[LimbPoint, ...]:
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
    v = load_link_geometry(robot, geometry, links=[link])[link].vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    for c in range(8):
        corner = [hi[axis] if c >> (2 - axis) & 1 else lo[axis] for axis in range(3)]
        points.append(LimbPoint(f"{side}_{distal}:{c}", f"{side}_{distal}",
                                tuple(float(v) for v in corner)))
    return tuple(points)


_LIMB_SEGMENTS: dict[tuple[str, str, str, str], tuple[LimbSegment, ...]] = {}


def limb_segments(robot: ICub, side: str, kind: str, geometry: str = "exact"
                  ) -> tuple[LimbSegment, ...]:
    """The 3 segments of one limb (see the module docstring), proximal first, of its
    links' collision shapes in ``geometry`` (:func:`limb_points`)."""
    key = (robot.model_hash, side, kind, geometry)
    if key not in _LIMB_SEGMENTS:
        from .geometry import load_link_geometry

        links = [f"{side}_{n}" for n in SEGMENT_LINKS[kind]]
        meshes = load_link_geometry(robot, geometry, links=links)
        _LIMB_SEGMENTS[key] = tuple(_axis(link, meshes[link].vertices) for link in links)
    return _LIMB_SEGMENTS[key]


def _axis(link: str, v: np.ndarray) -> LimbSegment:
    """The principal axis of vertices v (V, 3) between their extreme projections."""
    c = v.mean(axis=0)
    axis = np.linalg.svd(v - c, full_matrices=False)[2][0]
    t = (v - c) @ axis
    ends = sorted((c + t.min() * axis, c + t.max() * axis), key=np.linalg.norm)
    p0, p1 = (tuple(float(x) for x in e) for e in ends)
    return LimbSegment(f"{link}:axis", link, p0, p1)


def segment_distances(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of segments a0-a1 and b0-b1 (..., 3): ``(d, s, t)`` (...,) with
    ``d = |a0 + s (a1 - a0) - b0 - t (b1 - b0)|`` the least over ``s, t in [0, 1]``
    (Ericson, Real-Time Collision Detection, 5.1.9; a segment of length 0 is a point).
    """
    diff, s, t = closest_points(a0, a1, b0, b1)
    return np.linalg.norm(diff, axis=-1), s, t


def closest_points(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(a(s) - b(t), s, t)`` (..., 3), (...,), (...,) at the closest points of the
    segments (:func:`segment_distances`, whose ``d`` is the difference's norm)."""
    u, v, r = a1 - a0, b1 - b0, a0 - b0
    a, e = (u * u).sum(-1), (v * v).sum(-1)
    b, c, f = (u * v).sum(-1), (u * r).sum(-1), (v * r).sum(-1)
    tiny = 1e-12
    den = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > tiny * np.maximum(a * e, tiny),
                     np.clip((b * f - c * e) / den, 0.0, 1.0), 0.0)
        s = np.where(e > tiny, s, np.clip(-c / a, 0.0, 1.0))  # b a point
        s = np.where(a > tiny, s, 0.0)  # a a point
        t = np.where(e > tiny, (b * s + f) / e, 0.0)
        # t outside [0, 1]: clamp it and take s closest to that end of b
        s = np.where(t < 0.0, np.where(a > tiny, np.clip(-c / a, 0.0, 1.0), 0.0),
                     np.where(t > 1.0, np.where(a > tiny, np.clip((b - c) / a, 0.0, 1.0),
                                                0.0), s))
    t = np.clip(t, 0.0, 1.0)
    return r + u * s[..., None] - v * t[..., None], s, t


@dataclass(frozen=True)
class PointDistances:
    """Distances between points, and between segments, of two limbs: a submodel
    network's extra inputs, the D point distances then the S segment distances.

    Attributes:
        a, b: the points of the two limbs (13 each).
        pairs: (D, 2) indices into ``a`` and ``b``.
        sa, sb: the segments of the two limbs (3 each).
        segment_pairs: (S, 2) indices into ``sa`` and ``sb``.
    """

    a: tuple[LimbPoint, ...]
    b: tuple[LimbPoint, ...]
    pairs: np.ndarray
    sa: tuple[LimbSegment, ...] = ()
    sb: tuple[LimbSegment, ...] = ()
    segment_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))

    @classmethod
    def of_submodel(cls, robot: ICub, number: int, pairs: np.ndarray | None = None,
                    segment_pairs: np.ndarray | None = None, geometry: str = "exact"
                    ) -> PointDistances:
        """For a limb-versus-limb submodel; ``pairs`` default to all 13 x 13 points,
        ``segment_pairs`` to none. The limbs' segments are there either way: the fused
        kernels' limb chains carry their ends, so that the chain of a limb is one,
        shared by every network that reads it, whichever pairs each reads. The points
        are on the links' collision shapes in ``geometry`` (:func:`limb_points`)."""
        sm = submodel(number)
        if any(g not in GROUP_LIMB for g in sm.link_groups):
            raise ValueError(f"submodel {number} checks {sm.link_groups}: points are "
                             f"defined for limb-versus-limb submodels only")
        a, b = (limb_points(robot, *GROUP_LIMB[g], geometry) for g in sm.link_groups)
        if pairs is None:
            pairs = np.array([(i, j) for i in range(len(a)) for j in range(len(b))])
        sa, sb = (limb_segments(robot, *GROUP_LIMB[g], geometry) for g in sm.link_groups)
        pairs = _indices(pairs, len(a), len(b), "point")
        segment_pairs = _indices(np.zeros((0, 2)) if segment_pairs is None else
                                 segment_pairs, len(sa), len(sb), "segment")
        return cls(a, b, pairs, sa, sb, segment_pairs)

    @classmethod
    def named(cls, robot: ICub, number: int, names: list[str], geometry: str = "exact"
              ) -> PointDistances:
        """For a submodel, the pairs named ``"<point of a>|<point of b>"`` or
        ``"<segment of a>|<segment of b>"`` (:attr:`names`), points first, on the
        collision shapes of ``geometry``."""
        every = cls.of_submodel(robot, number, geometry=geometry)
        n = len(SEGMENT_LINKS["arm"])
        segments = cls.of_submodel(robot, number, pairs=np.zeros((0, 2)), segment_pairs=[
            (i, j) for i in range(n) for j in range(n)], geometry=geometry)
        index = {name: i for i, name in enumerate(every.names)}
        seg_index = {name: i for i, name in enumerate(segments.names)}
        unknown = [m for m in names if m not in index and m not in seg_index]
        if unknown:
            raise ValueError(f"unknown point pairs {unknown[:3]} for submodel {number}; "
                             f"pairs are named like {every.names[0]!r} (points) or "
                             f"{segments.names[0]!r} (segments)")
        points = [index[m] for m in names if m in index]
        if names[:len(points)] != [m for m in names if m in index]:
            raise ValueError("name the point pairs first, then the segment pairs")
        chosen = segments.segment_pairs[[seg_index[m] for m in names if m in seg_index]]
        return cls(every.a, every.b, every.pairs[points], every.sa, every.sb,
                   chosen.reshape(-1, 2))

    @property
    def names(self) -> list[str]:
        return ([f"{self.a[i].name}|{self.b[j].name}" for i, j in self.pairs] +
                [f"{self.sa[i].name}|{self.sb[j].name}" for i, j in self.segment_pairs])

    def __len__(self) -> int:
        """D + S, the number of distances."""
        return len(self.pairs) + len(self.segment_pairs)

    def segment_ends(self) -> tuple[tuple[LimbPoint, ...], tuple[LimbPoint, ...]]:
        """Each limb's segments as two points each (``p0`` then ``p1``), in order."""
        return tuple(tuple(LimbPoint(f"{g.name}{e}", g.frame, p)
                           for g in side for e, p in ((0, g.p0), (1, g.p1)))
                     for side in (self.sa, self.sb))

    @cached_property
    def _frames(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        ea, eb = self.segment_ends()
        every = (*self.a, *self.b, *ea, *eb)
        frames = sorted({p.frame for p in every})
        slot = np.array([frames.index(p.frame) for p in every])
        local = np.array([(*p.local, 1.0) for p in every])
        return frames, slot, local

    def points(self, robot: ICub, q: np.ndarray, chunk: int = 20_000) -> np.ndarray:
        """World points (N, 26 + 2 (|sa| + |sb|), 3) of postures q (N, 29): limb ``a``'s
        points, ``b``'s, then the ends of ``a``'s segments and of ``b``'s."""
        frames, slot, local = self._frames
        fk = BatchForwardKinematics(robot, frames)
        q = np.atleast_2d(q)
        out = np.empty((len(q), len(slot), 3))
        for s in range(0, len(q), chunk):
            poses = fk.poses(q[s:s + chunk])[:, slot]  # (n, P, 4, 4)
            out[s:s + chunk] = np.einsum("npij,pj->npi", poses[:, :, :3], local)
        return out

    def distances(self, robot: ICub, q: np.ndarray) -> np.ndarray:
        """(N, D + S) distances in metres of postures q (N, 29)."""
        p = self.points(robot, q)
        na, nb = len(self.a), len(self.b)
        d = np.linalg.norm(p[:, self.pairs[:, 0]] - p[:, na + self.pairs[:, 1]], axis=-1)
        if not len(self.segment_pairs):
            return d
        ea = na + nb + 2 * self.segment_pairs[:, 0]
        eb = na + nb + 2 * len(self.sa) + 2 * self.segment_pairs[:, 1]
        seg = segment_distances(p[:, ea], p[:, ea + 1], p[:, eb], p[:, eb + 1])[0]
        return np.hstack([d, seg])


def _indices(pairs, na: int, nb: int, kind: str) -> np.ndarray:
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if (pairs < 0).any() or (pairs[:, 0] >= na).any() or (pairs[:, 1] >= nb).any():
        raise ValueError(f"{kind} pairs must index {na} x {nb} {kind}s")
    return pairs
