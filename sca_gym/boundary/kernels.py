"""Evaluators of :class:`FusedWeights`: Gamma (N, K) and dGamma/dq (N, K, J).

* :class:`NumpyKernel`: batched matmuls; a dedicated path for one posture.
* :class:`NumbaKernel`: the same arithmetic as compiled loops, for one posture (the
  IK and safety-filter inner loop), where numpy's per-call overhead dominates.
* :class:`TorchKernel`: batched matmuls in torch on CPU or CUDA, analytic gradient
  (no autograd).

Backward pass (eq. 5, per submodel k): ``g3 = w (1 - h3^2)``, ``g2 = (g3 W3)(1 - h2^2)``,
``g1 = (g2 W2)(1 - h1^2)``, ``dGamma/dq = g1 W1``.
"""

from __future__ import annotations

import numpy as np

from .fused import FusedWeights

BATCH_CHUNK = 8192  #: rows per block in batch evaluation (keeps activations in cache)


class NumpyKernel:
    def __init__(self, weights: FusedWeights) -> None:
        fw = self.fw = weights
        k, h1, j = fw.w1.shape
        self.w1_flat = np.ascontiguousarray(fw.w1.reshape(k * h1, j))
        self.b1_flat = fw.b1.reshape(-1)
        self.w2t = np.ascontiguousarray(fw.w2.transpose(0, 2, 1))
        self.w3t = np.ascontiguousarray(fw.w3.transpose(0, 2, 1))
        self.shape1 = (k, h1)

    def single(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        fw = self.fw
        h1 = np.tanh(self.w1_flat @ q + self.b1_flat).reshape(self.shape1)
        h2 = np.tanh(np.matmul(fw.w2, h1[:, :, None])[:, :, 0] + fw.b2)
        h3 = np.tanh(np.matmul(fw.w3, h2[:, :, None])[:, :, 0] + fw.b3)
        gamma = np.einsum("ki,ki->k", fw.w, h3) + fw.b
        if not grad:
            return gamma, None
        g = fw.w * (1.0 - h3 * h3)
        g = np.matmul(g[:, None, :], fw.w3)[:, 0] * (1.0 - h2 * h2)
        g = np.matmul(g[:, None, :], fw.w2)[:, 0] * (1.0 - h1 * h1)
        return gamma, np.matmul(g[:, None, :], fw.w1)[:, 0]

    def batch(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        n, k = len(q), self.fw.n_outputs
        gamma = np.empty((n, k), dtype=q.dtype)
        out = np.empty((n, k, q.shape[1]), dtype=q.dtype) if grad else None
        for s in range(0, n, BATCH_CHUNK):
            g, d = self._block(q[s:s + BATCH_CHUNK], grad)
            gamma[s:s + BATCH_CHUNK] = g
            if grad:
                out[s:s + BATCH_CHUNK] = d
        return gamma, out

    def _block(self, q: np.ndarray, grad: bool):
        fw = self.fw
        n = len(q)
        h1 = np.tanh(q @ self.w1_flat.T + self.b1_flat).reshape(n, *self.shape1)
        h1 = h1.transpose(1, 0, 2)  # (K, n, H1)
        h2 = np.tanh(np.matmul(h1, self.w2t) + fw.b2[:, None, :])
        h3 = np.tanh(np.matmul(h2, self.w3t) + fw.b3[:, None, :])
        gamma = (np.matmul(h3, fw.w[:, :, None])[:, :, 0] + fw.b[:, None]).T
        if not grad:
            return gamma, None
        g = fw.w[:, None, :] * (1.0 - h3 * h3)
        g = np.matmul(g, fw.w3) * (1.0 - h2 * h2)
        g = np.matmul(g, fw.w2) * (1.0 - h1 * h1)
        return gamma, np.matmul(g, fw.w1).transpose(1, 0, 2)


class NumbaKernel:
    """One posture at a time, compiled with numba. The first layer only touches each
    submodel's own joints (at most 16 of 29), gathered through an index table."""

    def __init__(self, weights: FusedWeights) -> None:
        self.fw = weights
        self._fn = _numba_single()
        k, h1, j = weights.w1.shape
        used = [np.flatnonzero(np.any(weights.w1[i] != 0, axis=0)) for i in range(k)]
        width = max(len(u) for u in used)
        self.n_used = np.array([len(u) for u in used], dtype=np.int64)
        self.used = np.zeros((k, width), dtype=np.int64)
        self.w1 = np.zeros((k, h1, width), dtype=weights.w1.dtype)
        for i, u in enumerate(used):
            self.used[i, :len(u)] = u
            self.w1[i, :, :len(u)] = weights.w1[i][:, u]

    def single(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        fw = self.fw
        gamma = np.empty(fw.n_outputs, dtype=fw.w.dtype)
        out = np.zeros(fw.w1.shape[::2], dtype=fw.w.dtype)
        self._fn(q, self.w1, self.used, self.n_used, fw.b1, fw.w2, fw.b2, fw.w3, fw.b3,
                 fw.w, fw.b, gamma, out, grad)
        return gamma, (out if grad else None)


_NUMBA = None


def _numba_single():
    global _NUMBA
    if _NUMBA is not None:
        return _NUMBA
    try:
        import numba
    except ImportError as exc:
        raise ValueError("backend 'numba' needs numba: pip install numba") from exc

    @numba.njit(cache=True, nogil=True, fastmath=True, inline="always")
    def tanh(v):  # pragma: no cover
        # tanh(y) by a [7/6] Pade approximant at y = v/16, then four doublings
        # tanh(2y) = 2t / (1 + t^2) carried as a fraction p/q: only mul/add and two
        # divisions, no libm call; within 5e-16 of np.tanh over the real line.
        y = min(max(v, -19.0), 19.0) * 0.0625
        y2 = y * y
        p = y * (135135.0 + y2 * (17325.0 + y2 * (378.0 + y2)))
        p = p / (135135.0 + y2 * (62370.0 + y2 * (3150.0 + 28.0 * y2)))
        q = 1.0
        p, q = 2.0 * p * q, p * p + q * q
        p, q = 2.0 * p * q, p * p + q * q
        p, q = 2.0 * p * q, p * p + q * q
        p, q = 2.0 * p * q, p * p + q * q
        return p / q

    @numba.njit(cache=True, nogil=True, fastmath=True)
    def single(q, w1, used, n_used, b1, w2, b2, w3, b3, w, b, gamma, out,
               grad):  # pragma: no cover
        k_n, n1, width = w1.shape
        n2, n3 = w2.shape[1], w3.shape[1]
        x = np.empty(width, dtype=w1.dtype)
        h1 = np.empty(n1, dtype=w1.dtype)
        h2 = np.empty(n2, dtype=w1.dtype)
        h3 = np.empty(n3, dtype=w1.dtype)
        g2 = np.empty(n2, dtype=w1.dtype)
        g1 = np.empty(n1, dtype=w1.dtype)
        gx = np.empty(width, dtype=w1.dtype)
        for k in range(k_n):
            m = n_used[k]
            for t in range(m):
                x[t] = q[used[k, t]]
            for i in range(n1):
                s = b1[k, i]
                for t in range(m):
                    s += w1[k, i, t] * x[t]
                h1[i] = tanh(s)
            for i in range(n2):
                s = b2[k, i]
                for j in range(n1):
                    s += w2[k, i, j] * h1[j]
                h2[i] = tanh(s)
            acc = b[k]
            for i in range(n3):
                s = b3[k, i]
                for j in range(n2):
                    s += w3[k, i, j] * h2[j]
                h3[i] = tanh(s)
                acc += w[k, i] * h3[i]
            gamma[k] = acc
            if not grad:
                continue
            g2[:] = 0.0
            for i in range(n3):
                g3 = w[k, i] * (1.0 - h3[i] * h3[i])
                for j in range(n2):
                    g2[j] += g3 * w3[k, i, j]
            g1[:] = 0.0
            for i in range(n2):
                gi = g2[i] * (1.0 - h2[i] * h2[i])
                for j in range(n1):
                    g1[j] += gi * w2[k, i, j]
            gx[:] = 0.0
            for i in range(n1):
                gi = g1[i] * (1.0 - h1[i] * h1[i])
                for t in range(m):
                    gx[t] += gi * w1[k, i, t]
            for t in range(m):
                out[k, used[k, t]] = gx[t]

    _NUMBA = single
    return single


class TorchKernel:
    """Batches in torch (CPU or CUDA), same arithmetic, no autograd."""

    def __init__(self, weights: FusedWeights, device: str = "cpu") -> None:
        import torch

        self.torch = torch
        if device == "cuda" and not torch.cuda.is_available():
            raise ValueError("device 'cuda' asked for, but torch sees no CUDA device")
        self.device = torch.device(device)
        t = {k: torch.as_tensor(getattr(weights, k), device=self.device)
             for k in weights.__dataclass_fields__}
        k, h1, j = weights.w1.shape
        self.w1t = t["w1"].reshape(k * h1, j).T.contiguous()
        self.b1 = t["b1"].reshape(-1)
        self.w2, self.w2t = t["w2"], t["w2"].transpose(1, 2).contiguous()
        self.w3, self.w3t = t["w3"], t["w3"].transpose(1, 2).contiguous()
        self.w1 = t["w1"]
        self.b2, self.b3 = t["b2"][:, None, :], t["b3"][:, None, :]
        self.w, self.b = t["w"], t["b"]
        self.shape1 = (k, h1)

    def batch(self, q, grad: bool):
        """``q``: a tensor (N, J) on this device, or an array; returns tensors."""
        torch = self.torch
        with torch.no_grad():
            q = torch.as_tensor(q, device=self.device, dtype=self.w.dtype)
            n = len(q)
            h1 = torch.tanh(torch.addmm(self.b1, q, self.w1t)).reshape(n, *self.shape1)
            h1 = h1.transpose(0, 1)
            h2 = torch.tanh(torch.baddbmm(self.b2, h1, self.w2t))
            h3 = torch.tanh(torch.baddbmm(self.b3, h2, self.w3t))
            gamma = (torch.bmm(h3, self.w[:, :, None])[:, :, 0] + self.b[:, None]).T
            if not grad:
                return gamma, None
            g = self.w[:, None, :] * (1.0 - h3 * h3)
            g = torch.bmm(g, self.w3) * (1.0 - h2 * h2)
            g = torch.bmm(g, self.w2) * (1.0 - h1 * h1)
            return gamma, torch.bmm(g, self.w1).transpose(0, 1)
