"""Lipschitz bounds of the learned Gamma and a motion validator that certifies segments.

Along a segment q(t) = q1 + t (q2 - q1), t in [0, 1], of length D (rad), each network's
Gamma_k changes at most as fast as its Lipschitz bound along the direction u:

.. math::

    |\\tfrac{d}{ds}\\Gamma_k| = |w^T D_3 W_3 D_2 W_2 D_1 W_1 u|
        \\le |w|^T s_3 \\odot |W_3| (s_2 \\odot |W_2| (s_1 \\odot |W_1 u|)) = L_k(B, u),

where D_i = diag(tanh') of layer i and s_i bounds tanh' over a box B of postures
(interval propagation of the pre-activations through the weights; s_i = 1 gives the
global bound :func:`global_lipschitz`, computed from the weights alone). If Gamma_k at
the midpoint of a piece of length l exceeds the margin by more than L_k l / 2 for every
k, no posture of the piece is collided for the networks: the piece is certified free
without looking inside it. Pieces that are not certified are bisected; a piece shorter
than ``min_length`` that still cannot be certified counts as in collision (never
optimistic). This needs far fewer evaluations than a fixed-resolution check on long
free segments, and it never lets a network-collided posture through.

Where the native kernel is built, a segment is certified in one compiled call
(``_native_certify.h``, the same algorithm in float64); the numpy version below is the
fallback and the reference the tests compare it with.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob

from sca_gym.boundary import native
from sca_gym.boundary.compiled import pack
from sca_gym.boundary.fused import FusedWeights

#: Gamma units added to the margin by the float64 native certifier when the validity's
#: own Gamma is float32 (~1e-5 apart), so that it never certifies what the validity
#: would call collided
FLOAT32_SLACK = 1e-3


def global_lipschitz(weights: FusedWeights, joints: np.ndarray | None = None,
                     stage=None) -> np.ndarray:
    """Lipschitz constants (K,) of every Gamma_k with respect to q in radians (Euclidean
    norm over ``joints``, default all): the product of the layers' spectral norms. With
    a points ``stage`` the first layer's is ``|W1_q| + |W1_d| |L|`` (``L``: the
    distances' lever bounds, whose Frobenius norm bounds their Jacobian's)."""
    n = weights.w1.shape[2] if stage is None else stage.n_joints
    cols = np.arange(n) if joints is None else np.asarray(joints)
    lever = None if stage is None else stage.lever_bounds()[:, cols]

    def first(k: int) -> float:
        out = np.linalg.norm(weights.w1[k][:, cols], 2)
        if lever is not None:
            out += np.linalg.norm(weights.w1[k][:, n:], 2) * np.linalg.norm(lever)
        return out

    return np.array([np.linalg.norm(weights.w[k]) * np.linalg.norm(weights.w3[k], 2)
                     * np.linalg.norm(weights.w2[k], 2) * first(k)
                     for k in range(len(weights.b))])


def _tanh_slope_bound(center: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """max of tanh'(z) = 1 - tanh(z)^2 over [center - radius, center + radius]."""
    nearest = np.maximum(np.abs(center) - radius, 0.0)
    return 1.0 - np.tanh(nearest) ** 2


def _interval(center, radius):
    lo, hi = np.tanh(center - radius), np.tanh(center + radius)
    return 0.5 * (hi + lo), 0.5 * (hi - lo)


class BoxLipschitz:
    """Directional Lipschitz bounds of all K networks over boxes of postures.

    Networks on point distances (``stage``, :mod:`sca_gym.boundary.points`) read
    ``z = [q, d(q)]``: over the box a distance lies within ``d(centre) +- L r`` and
    moves along u at most ``L |u|`` (``L``: the stage's lever bounds), which enter the
    first layer in absolute value."""

    def __init__(self, weights: FusedWeights, stage=None) -> None:
        self.w = weights
        self.stage = stage
        self.lever = None if stage is None else stage.lever_bounds()
        self.abs1 = np.abs(weights.w1)
        self.abs2 = np.abs(weights.w2)
        self.abs3 = np.abs(weights.w3)
        self.absw = np.abs(weights.w)
        self.evaluations = 0

    def __call__(self, lo: np.ndarray, hi: np.ndarray, u: np.ndarray) -> np.ndarray:
        """L_k(B, u) (K,) for the box ``lo <= q <= hi`` (29,) and unit direction ``u``."""
        self.evaluations += 1
        w = self.w
        c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
        if self.stage is None:
            z1c = w.w1 @ c + w.b1
            z1r = self.abs1 @ r
            v = np.abs(w.w1 @ u)
        else:
            n = len(c)
            z1c = w.w1 @ self.stage.z(c)[0] + w.b1
            z1r = self.abs1 @ np.concatenate([r, self.lever @ r])
            v = np.abs(w.w1[:, :, :n] @ u) + self.abs1[:, :, n:] @ (self.lever @ np.abs(u))
        s1 = _tanh_slope_bound(z1c, z1r)
        h1c, h1r = _interval(z1c, z1r)
        z2c = np.einsum("kij,kj->ki", w.w2, h1c) + w.b2
        z2r = np.einsum("kij,kj->ki", self.abs2, h1r)
        s2 = _tanh_slope_bound(z2c, z2r)
        h2c, h2r = _interval(z2c, z2r)
        z3c = np.einsum("kij,kj->ki", w.w3, h2c) + w.b3
        z3r = np.einsum("kij,kj->ki", self.abs3, h2r)
        s3 = _tanh_slope_bound(z3c, z3r)
        v = s1 * v
        v = s2 * np.einsum("kij,kj->ki", self.abs2, v)
        v = s3 * np.einsum("kij,kj->ki", self.abs3, v)
        return np.einsum("ki,ki->k", self.absw, v)


class SegmentCertifier:
    """Certify segments free for the learned checker (see the module docs).

    Args:
        validity: a :class:`~sca_gym.planners.validity.LearnedValidity`.
        min_length: pieces shorter than this (rad) that are not certified count as
            collided.
    """

    def __init__(self, validity, min_length: float = 1e-3) -> None:
        self.validity = validity
        self.bound = BoxLipschitz(validity.boundary.weights, validity.boundary.stage)
        self.min_length = min_length
        self.gamma_evaluations = 0
        self.segments = 0
        # what a fixed-resolution check at the problem's resolution would have evaluated
        self.discrete_evaluations = 0
        self.certified: list[tuple[np.ndarray, np.ndarray]] | None = None  # for tests
        boundary = validity.boundary
        self.native = native.certifier()
        if self.native is not None:
            self._packed = pack(boundary.weights.astype(np.float64), boundary.stage)
            self._rows = np.asarray(validity.rows, dtype=np.int64)
            self._slack = FLOAT32_SLACK if boundary.dtype == np.float32 else 0.0

    def segment_valid(self, x1: np.ndarray, x2: np.ndarray) -> bool:
        """True when the network calls no posture of the segment collided (x1 is taken
        as already checked, as OMPL's motion validators do)."""
        self.segments += 1
        problem = self.validity.problem
        q1, q2 = problem.full(x1), problem.full(x2)
        if self.native is not None and self.certified is None:
            step = problem.resolution * problem.max_extent
            self.discrete_evaluations += max(int(np.ceil(np.linalg.norm(q2 - q1) / step)), 1)
            return self.native_certified(q1, q2, self.validity.margin)
        return self._segment_valid_numpy(x1, q1, q2)

    def native_certified(self, q1: np.ndarray, q2: np.ndarray, margins) -> bool:
        """The native certificate of the segment q1-q2 (postures (29,)) above
        ``margins`` (one, or one per submodel of the validity); needs :attr:`native`."""
        valid, evaluations = self.native(q1, q2, *self._packed, self._rows,
                                         np.asarray(margins, dtype=float) + self._slack,
                                         self.min_length)
        self.gamma_evaluations += evaluations
        return valid

    def _segment_valid_numpy(self, x1: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
        problem = self.validity.problem
        delta = q2 - q1
        length = float(np.linalg.norm(delta))
        step = problem.resolution * problem.max_extent
        self.discrete_evaluations += max(int(np.ceil(length / step)), 1)
        if length == 0.0:
            return self.validity.valid(x1)
        u = delta / length
        margin, rows = self.validity.margin, self.validity.rows
        stack = [(0.0, 1.0)]
        while stack:
            a, b = stack.pop()
            qa, qb = q1 + a * delta, q1 + b * delta
            gamma = self.validity.gamma_q(0.5 * (qa + qb))
            self.gamma_evaluations += 1
            if gamma.min() <= margin:
                return False
            piece = (b - a) * length
            lipschitz = self.bound(np.minimum(qa, qb), np.maximum(qa, qb), u)[rows]
            if np.all(gamma - 0.5 * piece * lipschitz > margin):
                if self.certified is not None:
                    self.certified.append((qa, qb))
                continue
            if piece < self.min_length:
                return False
            m = 0.5 * (a + b)
            stack += [(m, b), (a, m)]
        return True


class LipschitzMotionValidator(ob.MotionValidator):
    """OMPL motion validator on the validity's ``segment_valid``: the
    :class:`SegmentCertifier` of a learned validity, certified-then-exact for the
    hybrid one."""

    def __init__(self, si: ob.SpaceInformation, validity) -> None:
        super().__init__(si)
        self.validity = validity

    def checkMotion(self, s1, s2) -> bool:
        problem = self.validity.problem
        return self.validity.segment_valid(problem.to_array(s1), problem.to_array(s2))
