"""The paper's boundary network (Section IV-C, eq. 4-5) as plain arrays.

``z = W4 tanh(W3 tanh(W2 tanh(W1 x + b1) + b2) + b3) + b4`` with ``z = (z_collided,
z_free)`` and hidden widths 50-30-10; the boundary function is

    Gamma(x) = z_free - z_collided,        Gamma > 0 free, Gamma < 0 collided,

with ``x`` the submodel's normalised features in [0, 1]. Its gradient follows the chain
rule through the tanh layers (``d tanh(u) = 1 - tanh(u)^2``):

    dGamma/dx = (w4_free - w4_collided) diag(1 - h3^2) W3 diag(1 - h2^2) W2
                diag(1 - h1^2) W1.

Weights live in numpy (float64), saved as npz; torch is only used to train them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HIDDEN = (50, 30, 10)  #: the paper's hidden layer widths
COLLIDED_OUTPUT, FREE_OUTPUT = 0, 1


@dataclass
class Network:
    """A tanh MLP with two outputs; ``weights[i]`` is (out, in), ``biases[i]`` (out,)."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]

    @property
    def dim(self) -> int:
        return self.weights[0].shape[1]

    @property
    def n_parameters(self) -> int:
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases,
                                                        strict=True)))

    @property
    def widths(self) -> tuple[int, ...]:
        return (self.dim, *(w.shape[0] for w in self.weights))

    def logits(self, x: np.ndarray) -> np.ndarray:
        """Outputs ``(z_collided, z_free)``, (N, 2) for features (N, dim)."""
        h = np.asarray(x, dtype=np.float64)
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = np.tanh(h @ w.T + b)
        return h @ self.weights[-1].T + self.biases[-1]

    def gamma(self, x: np.ndarray) -> np.ndarray:
        """Gamma (N,) of features (N, dim)."""
        z = self.logits(x)
        return z[:, FREE_OUTPUT] - z[:, COLLIDED_OUTPUT]

    def gamma_and_grad(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gamma (N,) and dGamma/dx (N, dim), eq. 5."""
        h = np.asarray(x, dtype=np.float64)
        hidden = []
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = np.tanh(h @ w.T + b)
            hidden.append(h)
        w_out = self.weights[-1][FREE_OUTPUT] - self.weights[-1][COLLIDED_OUTPUT]
        b_out = self.biases[-1][FREE_OUTPUT] - self.biases[-1][COLLIDED_OUTPUT]
        gamma = h @ w_out + b_out
        grad = np.broadcast_to(w_out, h.shape)
        for w, h in zip(reversed(self.weights[:-1]), reversed(hidden), strict=True):
            grad = (grad * (1.0 - h * h)) @ w
        return gamma, grad

    def arrays(self) -> dict[str, np.ndarray]:
        """``W1, b1, ...`` for an npz file."""
        out = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True), start=1):
            out[f"W{i}"], out[f"b{i}"] = w, b
        return out

    @classmethod
    def from_arrays(cls, arrays: dict) -> Network:
        n = sum(1 for k in arrays if k.startswith("W"))
        if n == 0:
            raise ValueError("no weight matrices W1, W2, ... in the model file")
        weights = [np.asarray(arrays[f"W{i}"], dtype=np.float64) for i in range(1, n + 1)]
        biases = [np.asarray(arrays[f"b{i}"], dtype=np.float64) for i in range(1, n + 1)]
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            if b.shape != (w.shape[0],) or (i and w.shape[1] != weights[i - 1].shape[0]):
                raise ValueError(f"layer {i + 1} has inconsistent shapes W{w.shape} b{b.shape}")
        if weights[-1].shape[0] != 2:
            raise ValueError(f"the last layer has {weights[-1].shape[0]} outputs, expected 2 "
                             f"(collided, free)")
        return cls(weights, biases)
