"""Evaluators of :class:`FusedWeights`: Gamma (N, K) and dGamma/dq (N, K, J).

* :class:`NumpyKernel`: batched matmuls; a dedicated path for one posture.
* :class:`NumbaKernel`: the same arithmetic compiled (:mod:`.compiled`), for one
  posture (the IK, safety-filter and planner inner loop, where numpy's per-call
  overhead dominates).
* :class:`TorchKernel`: batched matmuls in torch on CPU or CUDA, analytic gradient
  (no autograd).

Backward pass (eq. 5, per submodel k): ``g3 = w (1 - h3^2)``, ``g2 = (g3 W3)(1 - h2^2)``,
``g1 = (g2 W2)(1 - h1^2)``, ``dGamma/dq = g1 W1``.
"""

from __future__ import annotations

import os
import threading

import numpy as np

from .fused import FusedWeights

BATCH_CHUNK = 512  #: postures per block in batch evaluation (activations stay in L2)

_POOL = None


def _pool():
    """Worker threads for batch blocks, one per core (numpy releases the GIL in its
    matmuls and ufuncs)."""
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                                   thread_name_prefix="sca-gym-batch")
    return _POOL


#: pre-activation of the bias neurons of the batch layout: tanh(40) is exactly 1.0 in
#: float32 and float64, and its derivative 1 - 1^2 is exactly 0.
BIAS_UNIT = 40.0


class NumpyKernel:
    def __init__(self, weights: FusedWeights) -> None:
        fw = self.fw = weights
        k, h1, j = fw.w1.shape
        self.w1_flat = np.ascontiguousarray(fw.w1.reshape(k * h1, j))
        self.b1_flat = fw.b1.reshape(-1)
        self.shape1 = (k, h1)
        self._local = threading.local()
        self._batch_layout()

    def _batch_layout(self) -> None:
        """Weights for batches computed transposed, ``h (K, H, n)``: postures along the
        rows, so every matmul has n columns (BLAS's efficient shape) and every layer's
        input is contiguous. Each hidden layer gets a bias neuron whose pre-activation
        is :data:`BIAS_UNIT` (tanh gives exactly 1) and whose outgoing weights are the
        next layer's biases, so the biases ride inside the matmuls instead of costing
        a pass over memory each; the first layer's bias rides on a row of ones
        appended to q. The first layer of submodel k reads only the joints it uses."""
        fw = self.fw
        k, h1, _ = fw.w1.shape
        h2, h3 = fw.w2.shape[1], fw.w3.shape[1]
        dtype = fw.w1.dtype
        used = [np.flatnonzero(np.any(fw.w1[i] != 0, axis=0)) for i in range(k)]
        width = max(len(u) for u in used)
        ones_row = fw.w1.shape[2]  # row index of the ones appended to q^T
        self.rows = np.full((k, width + 1), ones_row, dtype=np.intp)
        l1 = np.zeros((k, h1 + 1, width + 1), dtype)
        for i, u in enumerate(used):  # padding columns read the ones row with weight 0
            self.rows[i, :len(u)] = u
            l1[i, :h1, :len(u)] = fw.w1[i][:, u]
        l1[:, :h1, width] = fw.b1
        l1[:, h1, width] = BIAS_UNIT
        l2 = np.zeros((k, h2 + 1, h1 + 1), dtype)
        l2[:, :h2, :h1], l2[:, :h2, h1], l2[:, h2, h1] = fw.w2, fw.b2, BIAS_UNIT
        l3 = np.zeros((k, h3, h2 + 1), dtype)
        l3[:, :, :h2], l3[:, :, h2] = fw.w3, fw.b3
        self.layers = (l1, l2, l3, np.ascontiguousarray(fw.w[:, None, :]))
        # the backward pass: transposed copies without the bias neurons
        self.back = (fw.w1,
                     np.ascontiguousarray(fw.w2.transpose(0, 2, 1)),
                     np.ascontiguousarray(fw.w3.transpose(0, 2, 1)),
                     np.ascontiguousarray(fw.w[:, :, None]))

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
        """Blocks of :data:`BATCH_CHUNK` postures, one per core at a time, each with a
        single-threaded BLAS: multi-threaded BLAS on these thin matrices was half as fast,
        and blocks that fit in L2 twice as fast as larger ones (measured side by side)."""
        from threadpoolctl import threadpool_limits

        n, k = len(q), self.fw.n_outputs
        gamma = np.empty((n, k), dtype=q.dtype)
        out = np.empty((n, k, q.shape[1]), dtype=q.dtype) if grad else None

        def block(s: int) -> None:
            e = min(s + BATCH_CHUNK, n)
            self._block(q[s:e], gamma[s:e], None if out is None else out[s:e])

        starts = range(0, n, BATCH_CHUNK)
        if len(starts) == 1:
            block(0)
        else:
            with threadpool_limits(limits=1, user_api="blas"):
                list(_pool().map(block, starts))  # list(): re-raises a block's error
        return gamma, out

    def _workspace(self, n: int, dtype) -> dict:
        """This thread's buffers for a block of n postures: fresh multi-MB temporaries
        cost more in page faults than their arithmetic (an add on 2048 x 500 took 4x its
        matmul), so blocks compute in place."""
        key = (n, np.dtype(dtype))
        ws = getattr(self._local, "ws", None)
        if ws is None or ws["key"] != key:
            l1, l2, l3, _ = self.layers
            k, j = self.rows.shape[0], self.fw.w1.shape[2]
            qt = np.empty((j + 1, n), dtype)
            qt[j] = 1.0
            ws = {"key": key, "qt": qt, "x": np.empty((k, l1.shape[2], n), dtype),
                  "h1": np.empty((k, l1.shape[1], n), dtype),
                  "h2": np.empty((k, l2.shape[1], n), dtype),
                  "h3": np.empty((k, l3.shape[1], n), dtype), "z": np.empty((k, 1, n), dtype),
                  "g2": np.empty((k, l2.shape[1] - 1, n), dtype),
                  "g1": np.empty((k, l1.shape[1] - 1, n), dtype)}
            self._local.ws = ws
        return ws

    def _block(self, q: np.ndarray, gamma: np.ndarray, out: np.ndarray | None) -> None:
        """Gamma of n postures into ``gamma`` (n, K) and, when ``out`` is given,
        dGamma/dq into it (n, K, J), in the transposed layout of :meth:`_batch_layout`."""
        n = len(q)
        ws = self._workspace(n, q.dtype)
        qt, x, h1, h2, h3, z = ws["qt"], ws["x"], ws["h1"], ws["h2"], ws["h3"], ws["z"]
        l1, l2, l3, lo = self.layers
        qt[:-1] = q.T
        np.take(qt, self.rows, axis=0, out=x)
        np.matmul(l1, x, out=h1)
        np.tanh(h1, out=h1)
        np.matmul(l2, h1, out=h2)
        np.tanh(h2, out=h2)
        np.matmul(l3, h2, out=h3)
        np.tanh(h3, out=h3)
        np.matmul(lo, h3, out=z)
        np.add(z[:, 0, :].T, self.fw.b, out=gamma)
        if out is None:
            return
        b1, b2, b3, bo = self.back
        g1, g2 = ws["g1"], ws["g2"]
        a1, a2 = h1[:, :-1], h2[:, :-1]  # without the bias neurons
        for h in (h3, a2, a1):  # 1 - h^2, in place: the activations are not needed again
            np.multiply(h, h, out=h)
            np.subtract(1.0, h, out=h)
        np.multiply(h3, bo, out=h3)
        np.matmul(b3, h3, out=g2)
        g2 *= a2
        np.matmul(b2, g2, out=g1)
        g1 *= a1
        # the last product written straight into out (n, K, J): BLAS reads g1
        # transposed and writes rows of stride K * J, so no transpose pass is needed
        np.matmul(g1.transpose(0, 2, 1), b1, out=out.transpose(1, 0, 2))


class NumbaKernel:
    """The compiled single-posture kernel (:mod:`sca_gym.boundary.compiled`)."""

    def __init__(self, weights: FusedWeights) -> None:
        from .compiled import kernels, pack

        self.fw = weights
        self.params, self.ints = pack(weights)
        self._single = kernels()["single"]

    def single(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        gamma, out, finite = self._single(q, self.params, self.ints, grad)
        if not finite:
            raise ValueError("q contains NaN or inf")
        return gamma, (out if grad else None)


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
