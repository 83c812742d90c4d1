"""All ten submodel networks as one stacked network acting on q in radians.

Each submodel k evaluates a network on its features ``x_k = A_k q + c_k``: the
normalisation ``(q_j - lower_j) / (upper_j - lower_j)`` of its joints, composed for a
mirrored submodel with its mirror map (features permuted, torso roll and yaw
``x -> 1 - x``). Since that map is affine, it folds into the first layer:

    h1_k = tanh(W1_k (A_k q + c_k) + b1_k) = tanh((W1_k A_k) q + (W1_k c_k + b1_k)),

so the stacked first layer ``(K, H1, 29)`` takes radians directly, and the gradient
``dGamma_k/dq`` (eq. 5 times ``A_k``) carries the chain rule through normalisation and
mirroring with nothing left to do; joints a submodel does not use get exact zeros.
Layers 2-3 are stacked per submodel, ``(K, H2, H1)`` and ``(K, H3, H2)``, and the output
layer is reduced to ``Gamma = (w_free - w_collided) . h3 + (b_free - b_collided)``.

Networks of other hidden widths stack at the widest ones: a narrower network gets
padding units with zero weights in and out and zero bias. Each is tanh(0) = 0 and feeds
nothing, so Gamma and its gradient are those of the network itself, exactly. The
batch kernels pay for the widest network in every submodel; the single-posture native
kernel stops each submodel's layers at its own width
(:func:`sca_gym.boundary.compiled.live_widths`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..learning.network import COLLIDED_OUTPUT, FREE_OUTPUT, Network


def _pad(a: np.ndarray, rows: int, cols: int | None = None) -> np.ndarray:
    """``a`` with zero rows (and, given ``cols``, zero columns) appended up to that size."""
    widths = [(0, rows - a.shape[0])] + ([(0, cols - a.shape[1])] if cols is not None
                                         else [(0, 0)] * (a.ndim - 1))
    return np.pad(a, widths)


def feature_map(features: np.ndarray, lower: np.ndarray, upper: np.ndarray, n_joints: int,
                perm: np.ndarray | None = None, flip: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(A, c)`` with network input ``A q + c``: normalised joints ``features`` (indices
    into q), then ``x_p = where(flip, 1 - x[perm], x[perm])`` when a mirror map is given."""
    dim = len(features)
    perm = np.arange(dim) if perm is None else np.asarray(perm)
    flip = np.zeros(dim, dtype=bool) if flip is None else np.asarray(flip, dtype=bool)
    a = np.zeros((dim, n_joints))
    c = np.zeros(dim)
    for i in range(dim):
        j = features[perm[i]]
        span = upper[j] - lower[j]
        sign = -1.0 if flip[i] else 1.0
        a[i, j] = sign / span
        c[i] = (1.0 + lower[j] / span) if flip[i] else -lower[j] / span
    return a, c


@dataclass
class FusedWeights:
    """Stacked weights of K networks with equal hidden widths (H1, H2, H3)."""

    w1: np.ndarray  # (K, H1, J)
    b1: np.ndarray  # (K, H1)
    w2: np.ndarray  # (K, H2, H1)
    b2: np.ndarray  # (K, H2)
    w3: np.ndarray  # (K, H3, H2)
    b3: np.ndarray  # (K, H3)
    w: np.ndarray   # (K, H3)
    b: np.ndarray   # (K,)

    @classmethod
    def build(cls, entries: list[tuple[Network, np.ndarray, np.ndarray]]) -> FusedWeights:
        """From ``(network, A, c)`` per submodel, in output order; narrower networks are
        padded to the widest hidden widths (see the module docstring)."""
        if any(len(net.weights) != 4 for net, _, _ in entries):
            depths = sorted({len(net.weights) - 1 for net, _, _ in entries})
            raise ValueError(f"fusing needs networks with three hidden layers; got {depths}")
        h1, h2, h3 = (max(net.weights[i].shape[0] for net, _, _ in entries) for i in range(3))
        stack = {k: [] for k in ("w1", "b1", "w2", "b2", "w3", "b3", "w", "b")}
        for net, a, c in entries:
            (w1, w2, w3, w4), (b1, b2, b3, b4) = net.weights, net.biases
            stack["w1"].append(_pad(w1 @ a, h1))
            stack["b1"].append(_pad(w1 @ c + b1, h1))
            stack["w2"].append(_pad(w2, h2, h1))
            stack["b2"].append(_pad(b2, h2))
            stack["w3"].append(_pad(w3, h3, h2))
            stack["b3"].append(_pad(b3, h3))
            w4 = _pad(w4, w4.shape[0], h3)
            stack["w"].append(w4[FREE_OUTPUT] - w4[COLLIDED_OUTPUT])
            stack["b"].append(b4[FREE_OUTPUT] - b4[COLLIDED_OUTPUT])
        return cls(**{k: np.ascontiguousarray(np.array(v, dtype=np.float64))
                      for k, v in stack.items()})

    def all_finite(self) -> bool:
        """Whether every weight is finite (NaN weights make every Gamma NaN)."""
        return all(np.isfinite(getattr(self, k)).all() for k in self.__dataclass_fields__)

    def astype(self, dtype) -> FusedWeights:
        return FusedWeights(**{k: np.ascontiguousarray(getattr(self, k), dtype=dtype)
                               for k in self.__dataclass_fields__})

    @property
    def n_outputs(self) -> int:
        return self.w1.shape[0]

    def used_joints(self) -> list[np.ndarray]:
        """Per submodel, the indices of the joints its first layer reads (the columns
        of ``w1[k]`` with a nonzero weight), in joint order."""
        return [np.flatnonzero(np.any(w != 0, axis=0)) for w in self.w1]
