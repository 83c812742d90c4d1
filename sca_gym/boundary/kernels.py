"""Evaluators of :class:`FusedWeights`: Gamma (N, K) and dGamma/dq (N, K, J).

* :class:`NumpyKernel`: batched matmuls on the transposed :class:`BatchLayout`
  (blocks of postures, one per core); a dedicated path for one posture.
* :class:`NumbaKernel`: the same arithmetic compiled (:mod:`.compiled`), for one
  posture (the IK, safety-filter and planner inner loop, where numpy's per-call
  overhead dominates); float32 batches of Gamma alone in the native batch kernel
  (``_native_batch.h``: postures in the vector lanes, every layer's accumulators in
  registers), blocks of :data:`NATIVE_CHUNK` postures spread over the cores.
* :class:`TorchKernel`: the same batched matmuls in torch on CPU or CUDA, analytic
  gradient (no autograd).

Backward pass (eq. 5, per submodel k): ``g3 = w (1 - h3^2)``, ``g2 = (g3 W3)(1 - h2^2)``,
``g1 = (g2 W2)(1 - h1^2)``, ``dGamma/dq = g1 W1``.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass

import numpy as np

from .fused import FusedWeights

BATCH_CHUNK = 512  #: postures per block in batch evaluation (activations stay in L2)
CUDA_CHUNK = 1 << 18  #: postures per block on CUDA (bounds the activations' memory)
NATIVE_CHUNK = 4096  #: postures per call of the native batch kernel (~3 ms a call)

_POOL = None


def _forget_pool() -> None:
    # A fork()ed child inherits the executor object but not its threads: work queued
    # there would wait forever. The child builds its own pool on first use.
    global _POOL
    _POOL = None


os.register_at_fork(after_in_child=_forget_pool)


def _pool():
    """Worker threads for batch blocks, one per core (numpy releases the GIL in its
    matmuls and ufuncs); a fork()ed child gets a pool of its own."""
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                                   thread_name_prefix="sca-gym-batch")
    return _POOL


#: pre-activation of the bias neurons of the batch layout: tanh(40) is exactly 1.0 in
#: float32 and float64, and its derivative 1 - 1^2 is exactly 0.
BIAS_UNIT = 40.0


@dataclass
class BatchLayout:
    """Weights for batches computed transposed, ``h (K, H, n)``: postures along the
    columns, so every matmul has n columns (BLAS's efficient shape) and every layer's
    input is contiguous. Each hidden layer gets a bias neuron whose pre-activation is
    :data:`BIAS_UNIT` (tanh gives exactly 1) and whose outgoing weights are the next
    layer's biases, so the biases ride inside the matmuls instead of costing a pass over
    memory each; the first layer's bias rides on a row of ones appended to q^T. The
    first layer of submodel k reads only the joints it uses (rows of that q^T)."""

    rows: np.ndarray  # (K, W + 1) rows of [q^T; 1] each submodel reads
    l1: np.ndarray  # (K, H1 + 1, W + 1)
    l2: np.ndarray  # (K, H2 + 1, H1 + 1)
    l3: np.ndarray  # (K, H3, H2 + 1)
    lo: np.ndarray  # (K, 1, H3) output weights (the output bias is added at the end)
    b: np.ndarray  # (K,)
    # the backward pass, without the bias neurons
    w1: np.ndarray  # (K, H1, J)
    w2t: np.ndarray  # (K, H1, H2)
    w3t: np.ndarray  # (K, H2, H3)
    wcol: np.ndarray  # (K, H3, 1)

    @classmethod
    def build(cls, fw: FusedWeights) -> BatchLayout:
        k, h1, ones_row = fw.w1.shape  # the ones follow the J joints in [q^T; 1]
        h2, h3 = fw.w2.shape[1], fw.w3.shape[1]
        dtype = fw.w1.dtype
        used = fw.used_joints()
        width = max(len(u) for u in used)
        rows = np.full((k, width + 1), ones_row, dtype=np.intp)
        l1 = np.zeros((k, h1 + 1, width + 1), dtype)
        for i, u in enumerate(used):  # padding columns read the ones row with weight 0
            rows[i, :len(u)] = u
            l1[i, :h1, :len(u)] = fw.w1[i][:, u]
        l1[:, :h1, width] = fw.b1
        l1[:, h1, width] = BIAS_UNIT
        l2 = np.zeros((k, h2 + 1, h1 + 1), dtype)
        l2[:, :h2, :h1], l2[:, :h2, h1], l2[:, h2, h1] = fw.w2, fw.b2, BIAS_UNIT
        l3 = np.zeros((k, h3, h2 + 1), dtype)
        l3[:, :, :h2], l3[:, :, h2] = fw.w3, fw.b3
        c = np.ascontiguousarray
        return cls(rows, l1, l2, l3, c(fw.w[:, None, :]), fw.b, fw.w1,
                   c(fw.w2.transpose(0, 2, 1)), c(fw.w3.transpose(0, 2, 1)),
                   c(fw.w[:, :, None]))


class PointsKernel:
    """A kernel of networks on ``z = [q, d(q)]`` (:mod:`.points`) seen as one on q: the
    inputs go through the points stage, the gradient back through its chain rule."""

    def __init__(self, stage, inner) -> None:
        self.stage, self.inner = stage, inner

    def single(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        gamma, out = self.batch(q[None], grad)
        return gamma[0], None if out is None else out[0]

    def batch(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        evaluated = self.stage.evaluate(q)  # the limbs' kinematics, once for both
        gamma, out = self.inner.batch(self.stage.z(q, evaluated).astype(q.dtype), grad)
        if out is None:
            return gamma, None
        return gamma, self.stage.chain_rule(q, out, evaluated).astype(q.dtype)


class NumpyKernel:
    def __init__(self, weights: FusedWeights) -> None:
        fw = self.fw = weights
        k, h1, j = fw.w1.shape
        self.w1_flat = np.ascontiguousarray(fw.w1.reshape(k * h1, j))
        self.b1_flat = fw.b1.reshape(-1)
        self.shape1 = (k, h1)
        self._local = threading.local()
        self.layout = BatchLayout.build(weights)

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
            lay = self.layout
            l1, l2, l3 = lay.l1, lay.l2, lay.l3
            k, j = lay.rows.shape[0], self.fw.w1.shape[2]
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
        dGamma/dq into it (n, K, J), in the transposed :class:`BatchLayout`."""
        n = len(q)
        ws = self._workspace(n, q.dtype)
        qt, x, h1, h2, h3, z = ws["qt"], ws["x"], ws["h1"], ws["h2"], ws["h3"], ws["z"]
        lay = self.layout
        qt[:-1] = q.T
        np.take(qt, lay.rows, axis=0, out=x)
        np.matmul(lay.l1, x, out=h1)
        np.tanh(h1, out=h1)
        np.matmul(lay.l2, h1, out=h2)
        np.tanh(h2, out=h2)
        np.matmul(lay.l3, h2, out=h3)
        np.tanh(h3, out=h3)
        np.matmul(lay.lo, h3, out=z)
        np.add(z[:, 0, :].T, lay.b, out=gamma)
        if out is None:
            return
        g1, g2 = ws["g1"], ws["g2"]
        a1, a2 = h1[:, :-1], h2[:, :-1]  # without the bias neurons
        for h in (h3, a2, a1):  # 1 - h^2, in place: the activations are not needed again
            np.multiply(h, h, out=h)
            np.subtract(1.0, h, out=h)
        np.multiply(h3, lay.wcol, out=h3)
        np.matmul(lay.w3t, h3, out=g2)
        g2 *= a2
        np.matmul(lay.w2t, g2, out=g1)
        g1 *= a1
        # the last product written straight into out (n, K, J): BLAS reads g1
        # transposed and writes rows of stride K * J, so no transpose pass is needed
        np.matmul(g1.transpose(0, 2, 1), lay.w1, out=out.transpose(1, 0, 2))


class NumbaKernel:
    """The compiled single-posture kernel (:mod:`sca_gym.boundary.compiled`)."""

    def __init__(self, weights: FusedWeights, stage=None) -> None:
        from .compiled import MAX_WIDTH, kernels, pack
        from .native import entry as native_entry
        from .native import kernel as native_kernel

        if stage is not None and native_entry() is None:
            raise ValueError("networks on point distances need the native kernel, which "
                             "is not built here (or SCA_GYM_NATIVE=0)")
        self.fw = weights
        self.params, self.ints = pack(weights, stage)
        if max(self.ints[1:5]) > MAX_WIDTH:  # the native kernel's work vectors
            raise ValueError(f"backend 'numba' takes layers of at most {MAX_WIDTH} neurons "
                             f"and joints, got {self.ints[1:5].tolist()}: use backend='numpy'")
        self._single = kernels()["single"]
        # Python callers go straight to the native kernel where it is built (a numba
        # dispatch costs more than the kernel's own arithmetic), bound to this packing:
        # entry(q, grad) -> (Gamma, dGamma/dq or None)
        self.entry = (native_kernel(self.params, self.ints) if "single_native" in kernels()
                      else None)
        self._gamma_batch = None
        # float64 batches too where a points stage runs: the C loop over the postures
        # is ~15x numpy's batched forward kinematics (100k postures of the shipped set:
        # 0.58 s against 8.97 s; joint-only float64 stays numpy's)
        if self.entry is not None and (self.params.dtype == np.float32 or stage is not None):
            from . import _native

            self._gamma_batch = _native.gamma_batch

    def batch_gamma(self, q: np.ndarray) -> np.ndarray | None:
        """Gamma (N, K) of finite postures (N, J) from the native batch kernel, blocks of
        :data:`NATIVE_CHUNK` over the cores (the kernel releases the GIL), in the weights'
        dtype; None where there is no native batch kernel (not built, or float64 weights
        on the joints alone)."""
        if self._gamma_batch is None:
            return None
        dtype = self.params.dtype
        q = np.ascontiguousarray(q, dtype=dtype)
        n = len(q)
        gamma = np.empty((n, self.fw.n_outputs), dtype=dtype)
        run, params, ints = self._gamma_batch, self.params, self.ints

        def block(s: int) -> None:
            run(q[s:s + NATIVE_CHUNK], params, ints, gamma[s:s + NATIVE_CHUNK])

        if n <= NATIVE_CHUNK:
            block(0)
        else:
            list(_pool().map(block, range(0, n, NATIVE_CHUNK)))
        return gamma

    def single(self, q: np.ndarray, grad: bool) -> tuple[np.ndarray, np.ndarray | None]:
        if self.entry is not None:  # ValueError on NaN/inf or a wrong shape
            out = self.entry(q, grad)
            if out is not NotImplemented:  # (an array subclass, say)
                return out
        gamma, out, finite = self._single(q, self.params, self.ints, grad)
        if not finite:
            raise ValueError("q contains NaN or inf")
        return gamma, (out if grad else None)


class TorchKernel:
    """Batches in torch (CPU or CUDA) on the same :class:`BatchLayout`, no autograd.

    On the CPU blocks of :data:`BATCH_CHUNK` postures keep the activations in cache
    (torch threads each matmul itself); on CUDA blocks of :data:`CUDA_CHUNK` only bound
    the memory."""

    def __init__(self, weights: FusedWeights, device: str = "cpu") -> None:
        import torch

        self.torch = torch
        if device == "cuda" and not torch.cuda.is_available():
            raise ValueError("device 'cuda' asked for, but torch sees no CUDA device")
        self.device = torch.device(device)
        lay = BatchLayout.build(weights)
        self.t = {name: torch.as_tensor(getattr(lay, name), device=self.device)
                  for name in lay.__dataclass_fields__}
        self.t["rows"] = self.t["rows"].to(torch.int64).reshape(-1)
        self.shape = (weights.w1.shape[0], lay.rows.shape[1], weights.w1.shape[1],
                      weights.w2.shape[1], weights.w1.shape[2])  # K, W + 1, H1, H2, J
        self.chunk = CUDA_CHUNK if self.device.type == "cuda" else BATCH_CHUNK

    def batch(self, q, grad: bool):
        """``q``: a tensor (N, J) on this device, or an array; returns tensors."""
        torch, t = self.torch, self.t
        k, w, n1, n2, j = self.shape
        with torch.no_grad():
            q = torch.as_tensor(q, device=self.device, dtype=t["b"].dtype)
            n = len(q)
            gamma = torch.empty((n, k), device=self.device, dtype=q.dtype)
            out = torch.empty((n, k, j), device=self.device, dtype=q.dtype) if grad else None
            ones = torch.ones((1, min(n, self.chunk)), device=self.device, dtype=q.dtype)
            for s in range(0, n, self.chunk):
                qs = q[s:s + self.chunk]
                m = len(qs)
                x = torch.cat([qs.T, ones[:, :m]]).index_select(0, t["rows"]).view(k, w, m)
                h1 = torch.bmm(t["l1"], x).tanh_()
                h2 = torch.bmm(t["l2"], h1).tanh_()
                h3 = torch.bmm(t["l3"], h2).tanh_()
                gamma[s:s + m] = torch.bmm(t["lo"], h3)[:, 0, :].T + t["b"]
                if not grad:
                    continue
                a1, a2 = h1[:, :n1], h2[:, :n2]  # without the bias neurons
                g = torch.bmm(t["w3t"], (1.0 - h3 * h3) * t["wcol"]) * (1.0 - a2 * a2)
                g = torch.bmm(t["w2t"], g) * (1.0 - a1 * a1)
                out[s:s + m] = torch.bmm(g.transpose(1, 2), t["w1"]).transpose(0, 1)
            return gamma, out
