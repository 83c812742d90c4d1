"""The point-distance inputs of fused networks: ``z = [q, d(q)]``, and the chain rule back.

A network on points (:class:`sca_gym.learning.points_network.PointsNetwork`) reads,
besides its joint features, distances between points of two limbs
(:mod:`sca_gym.link_points`). The fused kernels evaluate every network on
``z = [q (J,), d (D,)]``, where ``d`` stacks the distances of each fused output that
has them; a mirrored output takes its partner's distances at the mirror posture M(q).
Since the distances' min-max scaling is affine, it folds into the first layer like the
joints' normalisation (:func:`sca_gym.boundary.fused.feature_map`).

Each output's distances come from two *limb chains*: the links from the root to a
limb's points. A joint on a chain is either a feature of the network's submodel, read
as ``theta = sign * q[index]`` (sign -1 for the joints the mirror map flips, index the
mirrored joint), or frozen at 0, as in the training postures.

A distance may also be between two segments (capsule axes), ``d = |a(s) - b(t)|`` at
the closest points ``a(s) = a0 + s (a1 - a0)``, ``b(t) = b0 + t (b1 - b0)``. Every
distance is kept as four chain points ``(a0, a1, b0, b1)``, a point pair as ``(a, a, b,
b)``: its closest points are then the points themselves.

Gradient. With ``g = dGamma_k/dd`` and ``u`` the unit vector from b(t) to a(s) of a
distance, a force ``f = g u`` acts on a(s) and ``-f`` on b(t). At unique closest points
the derivative of the least distance is that of ``|a(s) - b(t)|`` at fixed s and t
(Danskin), so the force splits onto the segments' ends: ``(1 - s) f`` on a0, ``s f``
on a1, ``-(1 - t) f`` on b0, ``-t f`` on b1. A joint j with world axis
``w_j`` through ``o_j`` turns every point beyond it, so

    dGamma_k/dtheta_j = w_j . sum_{p beyond j} (p - o_j) x f_p = w_j . (M - o_j x F),

with ``F = sum f_p`` and ``M = sum p x f_p`` accumulated from the distal links back to
the root: one sweep per chain, whatever the number of distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..batch_kinematics import BatchForwardKinematics, joint_rotations, skew
from ..joints import MIRROR_FLIPPED, mirror_name
from ..link_points import PointDistances, closest_points
from ..robot import ICub


def _folded(parent, origin, axis, index, sign, point_link, point_local) -> Chain:
    """The chain without its links that do not turn (fixed or frozen joints): a link's
    points move to its parent's frame and its children's origins compose with its own,
    so that the kernels multiply fewer poses (the same world points, exactly)."""
    parent, origin, index = list(parent), [np.array(o) for o in origin], list(index)
    point_link, point_local = list(point_link), [np.array(p) for p in point_local]
    keep = []
    for f in range(len(parent)):
        if index[f] >= 0 or (parent[f] < 0 and f in point_link):
            keep.append(f)
            continue
        for i, link in enumerate(point_link):  # points onto the parent's frame
            if link == f:
                point_link[i] = parent[f]
                point_local[i] = origin[f][:3, :3] @ point_local[i] + origin[f][:3, 3]
        for c in range(f + 1, len(parent)):
            if parent[c] == f:
                parent[c], origin[c] = parent[f], origin[f] @ origin[c]
    slot = {f: i for i, f in enumerate(keep)}
    return Chain(np.array([slot[parent[f]] if parent[f] >= 0 else -1 for f in keep]),
                 np.array([origin[f] for f in keep]), np.array([axis[f] for f in keep]),
                 np.array([index[f] for f in keep]), np.array([sign[f] for f in keep]),
                 np.array([slot[f] for f in point_link]), np.array(point_local))


@dataclass(frozen=True)
class Chain:
    """Links from the root to one limb's points, with the points on them.

    Attributes:
        parent: (F,) index of each link's parent in the chain, -1 for the root.
        origin: (F, 4, 4) the joint's fixed ``<origin>`` from the parent.
        axis: (F, 3) unit joint axis in the link frame.
        index: (F,) the q entry a joint reads, -1 for a fixed or frozen joint.
        sign: (F,) +1 or -1: ``theta = sign * q[index]``.
        point_link: (P,) the link each point is fixed in.
        point_local: (P, 3) metres, in that link's frame.
    """

    parent: np.ndarray
    origin: np.ndarray
    axis: np.ndarray
    index: np.ndarray
    sign: np.ndarray
    point_link: np.ndarray
    point_local: np.ndarray

    @classmethod
    def of_points(cls, robot: ICub, points, features: np.ndarray, mirrored: bool) -> Chain:
        """The chain of ``points`` (LimbPoint tuple) whose joints in ``features`` (q
        indices of the network's submodel) move; read at M(q) when ``mirrored``."""
        fk = BatchForwardKinematics(robot, sorted({p.frame for p in points}))
        names = [c[0] for c in fk.chain]
        index, sign = [], []
        for _, _, _, _, j in fk.chain:
            if j < 0 or j not in set(features.tolist()):
                index.append(-1), sign.append(1.0)
                continue
            name = robot.joint_names[j]
            if mirrored:  # M(q)[j] = -q[mirror(j)] for the flipped joints, else q[mirror(j)]
                index.append(robot.joint_names.index(mirror_name(name)))
                sign.append(-1.0 if name in MIRROR_FLIPPED else 1.0)
            else:
                index.append(j), sign.append(1.0)
        return _folded(
            [c[1] for c in fk.chain], [c[2] for c in fk.chain], [c[3] for c in fk.chain],
            index, sign, [names.index(p.frame) for p in points],
            [np.array(p.local, dtype=np.float64) for p in points])

    def key(self) -> bytes:
        return b"".join(np.ascontiguousarray(a).tobytes() for a in (
            self.parent, self.origin, self.axis, self.index, self.sign, self.point_link,
            self.point_local))

    def frames(self, q: np.ndarray) -> np.ndarray:
        """(N, F, 4, 4) world poses of the chain's links for postures (N, J)."""
        n = len(q)
        out = np.empty((n, len(self.parent), 4, 4))
        for i, (parent, origin, axis, j, s) in enumerate(zip(
                self.parent, self.origin, self.axis, self.index, self.sign, strict=True)):
            base = np.broadcast_to(origin, (n, 4, 4)) if parent < 0 else out[:, parent] @ origin
            if j < 0:
                out[:, i] = base
                continue
            k = skew(axis)
            out[:, i] = base @ joint_rotations(k, k @ k, s * q[:, j])
        return out

    def points(self, frames: np.ndarray) -> np.ndarray:
        """(N, P, 3) world points from the chain's frames."""
        f = frames[:, self.point_link]
        return np.einsum("npij,pj->npi", f[:, :, :3, :3], self.point_local) + f[:, :, :3, 3]

    def torques(self, frames: np.ndarray, points: np.ndarray, force: np.ndarray,
                grad: np.ndarray) -> None:
        """Add ``w_j . (M - o_j x F)`` of the point forces (N, P, 3) into grad (N, J)."""
        n, f_count = len(frames), len(self.parent)
        big_f = np.zeros((n, f_count, 3))
        big_m = np.zeros((n, f_count, 3))
        np.add.at(big_f, (slice(None), self.point_link), force)
        np.add.at(big_m, (slice(None), self.point_link), np.cross(points, force))
        for i in range(f_count - 1, -1, -1):
            if self.index[i] >= 0:
                w = frames[:, i, :3, :3] @ self.axis[i]
                o = frames[:, i, :3, 3]
                grad[:, self.index[i]] += self.sign[i] * np.einsum(
                    "ni,ni->n", w, big_m[:, i] - np.cross(o, big_f[:, i]))
            if self.parent[i] >= 0:
                big_f[:, self.parent[i]] += big_f[:, i]
                big_m[:, self.parent[i]] += big_m[:, i]


#: the tables of no stage, as :func:`sca_gym.boundary.compiled.pack` appends them
EMPTY_TABLES = (np.zeros(5, dtype=np.int64), np.zeros(0))


@dataclass(frozen=True)
class PointsOutput:
    """The distances of one fused output: chains ``a`` and ``b`` (indices into the
    stage's chains), ``ends`` (D + S, 4) their chain points ``(a0, a1, b0, b1)`` (point
    pairs first, as ``(a, a, b, b)``, then segment pairs) and where they start in z."""

    output: int
    a: int
    b: int
    ends: np.ndarray
    offset: int

    def __len__(self) -> int:
        return len(self.ends)

    @property
    def segment(self) -> np.ndarray:
        """(D + S,) bool: the distances between segments."""
        return (self.ends[:, 0] != self.ends[:, 1]) | (self.ends[:, 2] != self.ends[:, 3])


class PointsStage:
    """``z = [q, d(q)]`` for the fused outputs with point inputs, and the chain rule."""

    def __init__(self, robot: ICub, n_joints: int) -> None:
        self.robot = robot
        self.n_joints = n_joints
        self.chains: list[Chain] = []
        self.outputs: list[PointsOutput] = []
        self._keys: dict[bytes, int] = {}

    @property
    def size(self) -> int:
        """Length of z."""
        return self.n_joints + sum(len(o) for o in self.outputs)

    def _chain(self, chain: Chain) -> int:
        key = chain.key()
        if key not in self._keys:  # chains shared between outputs are computed once
            self._keys[key] = len(self.chains)
            self.chains.append(chain)
        return self._keys[key]

    def add(self, output: int, distances: PointDistances, features: np.ndarray,
            mirrored: bool) -> slice:
        """Add the distances of fused output ``output``; returns their columns in z.
        A limb's chain carries its points, then its segments' ends."""
        offset = self.size
        ea, eb = distances.segment_ends()
        a, b = (self._chain(Chain.of_points(self.robot, (*pts, *ends), features, mirrored))
                for pts, ends in ((distances.a, ea), (distances.b, eb)))
        pa, pb = distances.pairs.T
        sa = len(distances.a) + 2 * distances.segment_pairs[:, 0]
        sb = len(distances.b) + 2 * distances.segment_pairs[:, 1]
        ends = np.concatenate([np.stack([pa, pa, pb, pb], axis=1),
                               np.stack([sa, sa + 1, sb, sb + 1], axis=1)]).astype(np.int64)
        self.outputs.append(PointsOutput(output, a, b, ends, offset))
        return slice(offset, offset + len(ends))

    def lever_bounds(self) -> np.ndarray:
        """``L`` (D, J) with ``|dd_i/dq_j| <= L_ij`` everywhere: a joint turns a point
        at most as fast as the point is far from its axis, and that distance is at most
        the lengths of the links between (the fixed origins' translations) plus the
        point's offset in its link. So over a box of postures of half-widths r, d_i
        lies within ``d_i(centre) +- (L r)_i`` (the planners' certificates).

        A segment's closest point ``(1 - s) p0 + s p1`` moves no faster than the faster
        of its ends, joint by joint, and a least distance over the segments' points no
        faster than its fastest candidate: a segment's row takes the larger of its
        ends' lever arms on each side."""
        out = np.zeros((self.size - self.n_joints, self.n_joints))
        levers = [np.array([self._levers(c, p) for p in range(len(c.point_link))])
                  for c in self.chains]  # (P, J) per chain, shared between outputs
        for o in self.outputs:
            rows = slice(o.offset - self.n_joints, o.offset - self.n_joints + len(o))
            for side, chain in ((0, o.a), (2, o.b)):
                lever = levers[chain]
                out[rows] += np.maximum(lever[o.ends[:, side]], lever[o.ends[:, side + 1]])
        return out

    def _levers(self, chain: Chain, p: int) -> np.ndarray:
        """(J,) the lever arms of chain point p: per joint, a bound on its distance to
        the joint's axis."""
        out = np.zeros(self.n_joints)
        f = chain.point_link[p]
        reach = float(np.linalg.norm(chain.point_local[p]))
        while f >= 0:  # from the point's link back to the root
            if chain.index[f] >= 0:
                out[chain.index[f]] += reach
            reach += float(np.linalg.norm(chain.origin[f][:3, 3]))
            f = chain.parent[f]
        return out

    def rate_bounds(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(g, c)`` (D,) along the joint direction u (J,), everywhere: ``|d_i'| <= g_i``
        and ``|d_i''| <= c_i + g_i^2 / d_i`` (the native certifier's linearisation).

        With ``l_j >= |p - o_j|`` a point's lever arms (:meth:`lever_bounds`, which do
        not grow towards the point) and ``s = sum |u_j|`` over its chain's joints, each
        column of the point's Jacobian changes as ``|d(w_j x (p - o_j))/ds| <= 2 s l_j``
        (the axis turns with the joints before j, the point moves relative to o_j), so
        ``|p''| <= 2 s sum_j |u_j| l_j``. For ``d = |p_a - p_b|``,
        ``d'' <= |p_a'' - p_b''| + |p_a' - p_b'|^2 / d``.

        A segment distance is a least distance: ``g`` bounds its rate (it is Lipschitz),
        but where its closest points jump it has no second derivative, so its ``c`` is
        inf (the native certifier bounds it by ``g`` alone)."""
        lever = self.lever_bounds() * np.abs(u)
        g, c = lever.sum(axis=1), np.zeros(len(lever))
        for o in self.outputs:
            rows = slice(o.offset - self.n_joints, o.offset - self.n_joints + len(o))
            for chain in (self.chains[o.a], self.chains[o.b]):
                on = np.zeros(self.n_joints, dtype=bool)
                on[chain.index[chain.index >= 0]] = True
                c[rows] += 2.0 * np.abs(u)[on].sum() * lever[rows][:, on].sum(axis=1)
            c[rows] = np.where(o.segment, np.inf, c[rows])
        return g, c

    def tables(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ints, floats)`` of the native kernel (layout in ``_native_points.h``)."""
        head, chains, frames, pframe, outs, pairs = [], [], [], [], [], []
        geometry, local, renumber = [], [], []
        n_frames = n_points = n_pairs = 0
        for c in self.chains:
            if (c.parent != np.arange(-1, len(c.parent) - 1)).any():
                raise ValueError("the native points stage takes chains that are paths")
            order = np.argsort(c.point_link, kind="stable")  # points sorted by link
            renumber.append(np.argsort(order))
            chains.append((n_frames, len(c.parent), n_points, len(c.point_link)))
            for parent, origin, axis, j, s in zip(c.parent, c.origin, c.axis, c.index,
                                                  c.sign, strict=True):
                frames.append((parent + n_frames if parent >= 0 else -1, j, int(s)))
                # R(theta) = A + sin B + (1 - cos) C with A the origin's rotation, B = A K,
                # C = A K^2 (Rodrigues), then the origin's translation and A axis
                rot = origin[:3, :3]
                k = skew(axis) * (j >= 0)
                geometry.append(np.concatenate([rot.ravel(), (rot @ k).ravel(),
                                                (rot @ k @ k).ravel(), origin[:3, 3],
                                                rot @ axis]))
            pframe.extend(c.point_link[order] + n_frames)
            local.append(c.point_local[order].ravel())
            n_frames += len(c.parent)
            n_points += len(c.point_link)
        for o in self.outputs:
            outs.append((o.output, o.a, o.b, o.offset, len(o), n_pairs))
            ends = np.concatenate([renumber[o.a][o.ends[:, :2]], renumber[o.b][o.ends[:, 2:]]],
                                  axis=1)
            pairs.append(ends.ravel())
            n_pairs += len(o)
        head = [len(self.chains), len(self.outputs), n_frames, n_points, n_pairs]
        ints = np.concatenate([np.asarray(head), np.ravel(chains), np.ravel(frames),
                               np.asarray(pframe), np.ravel(outs), *pairs]).astype(np.int64)
        return ints, np.concatenate([np.ravel(geometry), *local, self.lever_bounds().ravel()])

    def evaluate(self, q: np.ndarray) -> tuple[list, list]:
        """The chains' frames and points at postures q (N, J), for :meth:`z` and
        :meth:`chain_rule` at the same postures."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        frames = [c.frames(q) for c in self.chains]
        return frames, [c.points(f) for c, f in zip(self.chains, frames, strict=True)]

    def z(self, q: np.ndarray, evaluated: tuple | None = None) -> np.ndarray:
        """(N, size) inputs of postures q (N, J) (``evaluated``: :meth:`evaluate` at q)."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        out = np.empty((len(q), self.size))
        out[:, :self.n_joints] = q
        _, points = evaluated or self.evaluate(q)
        for o in self.outputs:
            out[:, o.offset:o.offset + len(o)] = self._closest(o, points)[1]
        return out

    def _closest(self, o: PointsOutput, points: list) -> tuple[np.ndarray, ...]:
        """``(diff, d, s, t)`` of output o's distances, with the world points of the
        chains (:meth:`evaluate`): a(s) - b(t) (N, D + S, 3), its norm, s and t."""
        pa, pb = points[o.a][:, o.ends[:, :2]], points[o.b][:, o.ends[:, 2:]]
        diff, s, t = closest_points(pa[:, :, 0], pa[:, :, 1], pb[:, :, 0], pb[:, :, 1])
        return diff, np.linalg.norm(diff, axis=-1), s, t

    def chain_rule(self, q: np.ndarray, grad_z: np.ndarray,
                   evaluated: tuple | None = None) -> np.ndarray:
        """dGamma/dq (N, K, J) from dGamma/dz (N, K, size) at postures q (N, J)."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        out = np.array(grad_z[..., :self.n_joints], dtype=np.float64)
        if not self.outputs:
            return out
        frames, points = evaluated or self.evaluate(q)
        for o in self.outputs:
            diff, d, s, t = self._closest(o, points)
            u = diff / np.maximum(d, 1e-12)[..., None]
            f = grad_z[:, o.output, o.offset:o.offset + len(o), None] * u  # (N, D, 3)
            for chain, side, sign, w in ((o.a, 0, 1.0, s), (o.b, 2, -1.0, t)):
                force = np.zeros((len(q), len(self.chains[chain].point_link), 3))
                np.add.at(force, (slice(None), o.ends[:, side]), sign * (1.0 - w[..., None]) * f)
                np.add.at(force, (slice(None), o.ends[:, side + 1]), sign * w[..., None] * f)
                self.chains[chain].torques(frames[chain], points[chain], force,
                                           out[:, o.output])
        return out
