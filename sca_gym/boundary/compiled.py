"""Compiled (numba) evaluators of :class:`~sca_gym.boundary.fused.FusedWeights`.

One posture at a time, for the IK, safety-filter and planner inner loops, where numpy's
per-call overhead dominates. All weights sit in one packed vector, so a call unboxes
four arguments instead of fourteen, and each layer is stored once, input-major
``(K, n_in, n_out)``: the forward pass reads it as ``h += x_j W[j, :]`` (contiguous
rows, four at a time so the accumulator is loaded and stored once per four rows) and
the backward pass reads the same rows as dot products ``g_j = W[j, :] . g``, four at a
time, while they are still in L1 from the forward pass (a second, transposed copy
would double the weights streamed from L2 per posture). Hidden widths are padded to
multiples of :data:`LANES`, so no loop has a scalar remainder; the first layer only
touches each submodel's own inputs (at most 16 of the 29 joints, plus the point
distances of a network that reads them, :mod:`.points`); the finite-input check happens
inside. Networks on point distances run in the C kernel only (the numba loops below
have no points stage). Batches stay with numpy: a blocked ``prange`` kernel was measured slower here
than numpy's BLAS matmuls and SIMD tanh in float32.

``tanh`` is a [7/6] Pade approximant at y = v/16 followed by four doublings
``tanh(2y) = 2t / (1 + t^2)`` carried as a fraction: multiplies, adds and one
division, no libm call, so it vectorises; within 5e-16 of ``np.tanh`` in float64. Constants are
float32 literals (all exact in float32) so that a float32 kernel stays in float32.

The same algorithm on the same packing is also written in C (``_native.c``), with each
layer's accumulators held in vector registers and, in float32, a cheaper rational tanh
(within 4e-7); where it is built, ``single`` is that kernel (about 1.5-2x faster) and the
numba loops above remain as ``single_numba``, the fallback and the reference the tests
compare it with.
"""

from __future__ import annotations

import numpy as np

from .fused import FusedWeights
from .native import functions as native_functions

LANES = 8  #: hidden widths are padded to multiples of this (one AVX register of float32)
MAX_WIDTH = 256  #: the native kernel's largest layer (its work vectors, as in _native.c)
ROWS = 8  #: used joints are padded to a multiple of this (native kernel: one vector of rows)


def _pad(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    out = np.zeros(shape, dtype=a.dtype)
    out[tuple(slice(0, n) for n in a.shape)] = a
    return out


def _round_up(n: int, m: int) -> int:
    return -(-n // m) * m


def pack(fw: FusedWeights, stage=None) -> tuple[np.ndarray, np.ndarray]:
    """``(params, ints)``: every weight in one flat array of ``fw``'s dtype, and the
    sizes ``K, W, H1, H2, H3, J``, each submodel's number of used joints and their
    indices (K, W). Layers are stored input-major: ``w1t`` (K, W, H1) over the used
    joints, ``w2t`` (K, H1, H2), ``w3t`` (K, H2, H3). Then the tables of the points
    ``stage`` (:meth:`sca_gym.boundary.points.PointsStage.tables`; an empty one without
    a stage): the networks' inputs are then ``z = [q, d]`` and ``J`` is q's length.
    Last, each submodel's own hidden widths (K, 3) (:func:`live_widths`).

    Hidden widths are padded with zero neurons to multiples of :data:`LANES` (50-30-10
    becomes 56-32-16) and the used joints with zero-weight entries to a multiple of
    :data:`ROWS`: a padded neuron or joint has zero weights in and out, so it changes no
    result, and every loop runs without a remainder."""
    k, n1, n_joints = fw.w1.shape
    n2, n3 = fw.w2.shape[1], fw.w3.shape[1]
    p1, p2, p3 = (_round_up(n, LANES) for n in (n1, n2, n3))
    used = fw.used_joints()
    width = _round_up(max(len(u) for u in used), ROWS)
    w1t = np.zeros((k, width, p1), dtype=fw.w1.dtype)
    index = np.zeros((k, width), dtype=np.int64)  # padding reads joint 0, weight 0
    for i, u in enumerate(used):
        w1t[i, :len(u), :n1] = fw.w1[i][:, u].T
        index[i, :len(u)] = u
    parts = (w1t, _pad(fw.b1, (k, p1)), _pad(fw.w2, (k, p2, p1)).transpose(0, 2, 1),
             _pad(fw.b2, (k, p2)), _pad(fw.w3, (k, p3, p2)).transpose(0, 2, 1),
             _pad(fw.b3, (k, p3)), _pad(fw.w, (k, p3)), fw.b)
    if stage is None:
        from .points import EMPTY_TABLES

        stage_ints, stage_floats, n_joints = EMPTY_TABLES[0], EMPTY_TABLES[1], n_joints
    else:
        stage_ints, stage_floats = stage.tables()
        n_joints = stage.n_joints
    params = np.concatenate([np.ascontiguousarray(a).ravel() for a in parts] + [stage_floats])
    ints = np.concatenate([[k, width, p1, p2, p3, n_joints], [len(u) for u in used],
                           index.ravel(), stage_ints, live_widths(fw).ravel()])
    return np.ascontiguousarray(params, dtype=fw.w1.dtype), ints.astype(np.int64)


def live_widths(fw: FusedWeights) -> np.ndarray:
    """(K, 3) each submodel's own hidden widths, rounded up to :data:`LANES`: past its
    last neuron with a weight in, a bias or a weight out, a layer holds only the zero
    neurons that pad it to the widest network's width. A neuron there outputs tanh(0) = 0
    and carries no gradient, so the single-posture kernel stops each layer at the
    submodel's width: a set whose arm networks are wider than the others' costs the
    arms alone (the last block of ints; the batch kernels run the padded widths)."""
    def live(w_in, b, w_out):  # (K, H, n_in), (K, H), (K, n_out, H)
        alive = (w_in != 0).any(axis=2) | (b != 0) | (w_out != 0).any(axis=1)
        last = np.where(alive.any(axis=1), alive.shape[1] - np.argmax(alive[:, ::-1], axis=1), 0)
        return np.array([_round_up(int(n), LANES) for n in last])

    return np.stack([live(fw.w1, fw.b1, fw.w2), live(fw.w2, fw.b2, fw.w3),
                     live(fw.w3, fw.b3, fw.w[:, None, :])], axis=1)


_KERNELS: dict | None = None


def kernels() -> dict:
    """The compiled kernels (compiled once, cached on disk by numba): ``single_numba``,
    ``single_native`` (the C kernel of :mod:`~sca_gym.boundary.native`, where it is built)
    and ``single``, the native one where present. All take ``(q, params, ints, grad)``."""
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = _compile()
    return _KERNELS


# compiled helpers called from compiled functions: module globals, not closure cells,
# so that numba's disk cache holds across processes (see sca_gym.qp)
_tanh = _axpy_rows = _dot_rows = _unpack = None


def _compile() -> dict:  # pragma: no cover - compiled code
    global _tanh, _axpy_rows, _dot_rows, _unpack
    try:
        import numba
    except ImportError as exc:
        raise ValueError("backend 'numba' needs numba: pip install numba") from exc
    from numba import float32

    one, two = float32(1.0), float32(2.0)

    # error_model="numpy": no ZeroDivisionError check, which would stop vectorisation;
    # fast-math without "nnan"/"ninf", which would remove the finiteness check.
    fast = {"nsz", "arcp", "contract", "afn", "reassoc"}
    jit = numba.njit(cache=True, nogil=True, fastmath=fast, error_model="numpy")

    @numba.njit(cache=True, nogil=True, fastmath=fast, error_model="numpy", inline="always")
    def tanh(v):
        y = min(max(v, float32(-19.0)), float32(19.0)) * float32(0.0625)
        y2 = y * y
        # the Pade fraction P/Q carried unreduced through the doublings (one division in
        # all); the common factor c keeps P and Q near 1 so float32 cannot overflow,
        # and cancels in the ratio.
        c = float32(1.0 / 135135.0)
        p = c * y * (float32(135135.0) + y2 * (float32(17325.0) + y2 * (float32(378.0)
                                                                        + y2)))
        q = c * (float32(135135.0) + y2 * (float32(62370.0) + y2 * (float32(3150.0)
                                                                    + float32(28.0) * y2)))
        p, q = two * p * q, p * p + q * q
        p, q = two * p * q, p * p + q * q
        p, q = two * p * q, p * p + q * q
        p, q = two * p * q, p * p + q * q
        return p / q

    @numba.njit(cache=True, nogil=True, fastmath=fast, error_model="numpy", inline="always")
    def axpy_rows(acc, x, w, k, n_in, n_out):
        """acc[i] += sum_j x[j] w[k, j, i], four rows of w per pass over acc."""
        for j in range(0, n_in, 4):
            a0, a1, a2, a3 = x[j], x[j + 1], x[j + 2], x[j + 3]
            for i in range(n_out):
                acc[i] += (a0 * w[k, j, i] + a1 * w[k, j + 1, i]) + (
                    a2 * w[k, j + 2, i] + a3 * w[k, j + 3, i])

    @numba.njit(cache=True, nogil=True, fastmath=fast, error_model="numpy", inline="always")
    def dot_rows(out, g, w, k, n_rows, n_in):
        """out[j] = sum_i w[k, j, i] g[i] (the transpose of axpy_rows), four at a time."""
        for j in range(0, n_rows, 4):
            s0 = s1 = s2 = s3 = g[0] * float32(0.0)  # zeros of the working precision
            for i in range(n_in):
                s0 += w[k, j, i] * g[i]
                s1 += w[k, j + 1, i] * g[i]
                s2 += w[k, j + 2, i] * g[i]
                s3 += w[k, j + 3, i] * g[i]
            out[j], out[j + 1], out[j + 2], out[j + 3] = s0, s1, s2, s3

    @numba.njit(cache=True, nogil=True, inline="always")
    def unpack(p, ints):
        k, w, n1, n2, n3 = ints[0], ints[1], ints[2], ints[3], ints[4]
        o = 0
        w1t = p[o:o + k * w * n1].reshape((k, w, n1))
        o += k * w * n1
        b1 = p[o:o + k * n1].reshape((k, n1))
        o += k * n1
        w2t = p[o:o + k * n1 * n2].reshape((k, n1, n2))
        o += k * n1 * n2
        b2 = p[o:o + k * n2].reshape((k, n2))
        o += k * n2
        w3t = p[o:o + k * n2 * n3].reshape((k, n2, n3))
        o += k * n2 * n3
        b3 = p[o:o + k * n3].reshape((k, n3))
        o += k * n3
        wo = p[o:o + k * n3].reshape((k, n3))
        bo = p[o + k * n3:o + k * n3 + k]
        n_used = ints[6:6 + k]
        used = ints[6 + k:6 + k + k * w].reshape((k, w))
        return w1t, b1, w2t, b2, w3t, b3, wo, bo, n_used, used

    _tanh, _axpy_rows, _dot_rows, _unpack = tanh, axpy_rows, dot_rows, unpack

    @jit
    def single(q, p, ints, grad):
        """Gamma (K,), dGamma/dq (K, J) (or (0, J) without ``grad``) and whether q
        was finite (nothing is evaluated otherwise)."""
        w1t, b1, w2t, b2, w3t, b3, wo, bo, n_used, used = _unpack(p, ints)
        k_n, width, n1, n2, n3, n_j = ints[0], ints[1], ints[2], ints[3], ints[4], ints[5]
        gamma = np.empty(k_n, dtype=p.dtype)
        out = np.zeros((k_n if grad else 0, n_j), dtype=p.dtype)
        for t in range(n_j):
            if not np.isfinite(q[t]):
                return gamma, out, False
        # one allocation for the work vectors (each allocation costs ~0.1 us)
        work = np.empty(width + 2 * (n1 + n2 + n3), dtype=p.dtype)
        x = work[:width]  # the used joints; their gradient on the way back
        o = width
        h1, g1 = work[o:o + n1], work[o + n1:o + 2 * n1]
        o += 2 * n1
        h2, g2 = work[o:o + n2], work[o + n2:o + 2 * n2]
        o += 2 * n2
        h3, g3 = work[o:o + n3], work[o + n3:o + 2 * n3]
        for k in range(k_n):
            for t in range(width):
                x[t] = q[used[k, t]]
            for i in range(n1):  # a loop: numba's slice copy costs ~0.1 us a call
                h1[i] = b1[k, i]
            _axpy_rows(h1, x, w1t, k, width, n1)
            for i in range(n1):
                h1[i] = _tanh(h1[i])
            for i in range(n2):
                h2[i] = b2[k, i]
            _axpy_rows(h2, h1, w2t, k, n1, n2)
            for i in range(n2):
                h2[i] = _tanh(h2[i])
            for i in range(n3):
                h3[i] = b3[k, i]
            _axpy_rows(h3, h2, w3t, k, n2, n3)
            acc = bo[k]
            for i in range(n3):
                h3[i] = _tanh(h3[i])
                acc += wo[k, i] * h3[i]
            gamma[k] = acc
            if not grad:
                continue
            for i in range(n3):
                g3[i] = wo[k, i] * (one - h3[i] * h3[i])
            _dot_rows(g2, g3, w3t, k, n2, n3)
            for i in range(n2):
                g2[i] *= one - h2[i] * h2[i]
            _dot_rows(g1, g2, w2t, k, n1, n2)
            for i in range(n1):
                g1[i] *= one - h1[i] * h1[i]
            _dot_rows(x, g1, w1t, k, width, n1)
            for t in range(n_used[k]):
                out[k, used[k, t]] = x[t]
        return gamma, out, True

    out = {"single_numba": single, "single": single}
    native = native_functions()
    if native is not None:
        gamma_f32, gamma_f64 = native

        @jit
        def single_native(q, p, ints, grad):
            """As ``single``, through the C kernel."""
            q = np.ascontiguousarray(q)
            gamma = np.empty(ints[0], dtype=p.dtype)
            out = np.zeros((ints[0] if grad else 0, ints[5]), dtype=p.dtype)
            args = (q.ctypes.data, p.ctypes.data, ints.ctypes.data, gamma.ctypes.data,
                    out.ctypes.data, np.int32(1 if grad else 0))
            status = gamma_f32(*args) if p.itemsize == 4 else gamma_f64(*args)
            return gamma, out, status == 1

        out["single_native"] = out["single"] = single_native
    return out
