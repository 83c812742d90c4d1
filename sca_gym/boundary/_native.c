/* The native single-posture Gamma kernel: all K submodel networks and their gradients for
 * one posture, on the packed weights of compiled.pack (layers input-major, hidden widths
 * padded to multiples of 8, used joints to multiples of 8).
 *
 *   int sca_gym_gamma_f32(const float *q, const float *params, const int64_t *ints,
 *                         float *gamma, float *out, int grad);    (and _f64 for double)
 *
 * q (J,) radians; gamma (K,) written; with grad != 0, dGamma/dq into out (K, J), which the
 * caller has zeroed (joints a submodel does not use stay 0). Returns 1, or 0 when q holds
 * a NaN or inf (nothing evaluated), or -1 when a width exceeds MAX_WIDTH.
 *
 * Why C: numba's loops over these short rows (8-56 entries) kept their accumulators in
 * memory and paid per-loop vectorisation checks; here each layer is a tile of register
 * accumulators over 32-byte vectors (GCC vector extensions, no intrinsics), about 1.5x
 * faster than the numba kernel. On x86-64 with GCC the kernel is cloned for AVX-512,
 * AVX2+FMA and baseline x86-64, picked at load time, so one build runs on any x86-64.
 * Numba code calls it through its symbol (sca_gym.boundary.native), which keeps the
 * callers' numba caches valid.
 *
 * Built by setuptools as an extension module, so that it is compiled and installed with
 * the package: Python callers use its gamma() (below), numba code the C symbols, and the
 * IK the learned constraint rows of _native_rows.h (Rows). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <stdint.h>

#define MAX_WIDTH 256
/* the points stage's largest tables (_native_points.h) and z = [q, d] */
#define MAX_STAGE_FRAMES 160
#define MAX_STAGE_POINTS 256
#define MAX_Z 1024
/* the kernels' status -1: what they refuse to index */
#define BAD_PACKING "packed ints out of range (a width over MAX_WIDTH or a joint index outside q)"
#define ALIGN __attribute__((aligned(32)))
#define INLINE static inline __attribute__((always_inline))
#define EXPORT __attribute__((visibility("default")))
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define CLONES
#endif

/* Whether the points stage's tables (_native_points.h) index inside their arrays: one
 * branch-free pass, which the single-posture kernel makes on every call (numba callers
 * reach it without an entry point's check). */
static inline __attribute__((always_inline)) int stage_ok(const int64_t *st, int64_t J,
                                                          int64_t K) {
    const int64_t C = st[0], O = st[1], F = st[2], P = st[3], D = st[4];
    if (C < 0 || O < 0 || O > K || F < 0 || F > MAX_STAGE_FRAMES || P < 0 ||
        P > MAX_STAGE_POINTS || D < 0 || J + D > MAX_Z)
        return 0;
    const int64_t *chains = st + 5, *frames = chains + 4 * C, *pframe = frames + 3 * F,
                  *outs = pframe + P, *pairs = outs + 6 * O;
    uint64_t bad = 0;
    for (int64_t c = 0; c < C; c++) {
        const int64_t *e = chains + 4 * c;
        bad |= ((uint64_t)e[0] >= (uint64_t)F) | (e[1] < 1) |
               ((uint64_t)e[1] > (uint64_t)(F - e[0])) | ((uint64_t)e[2] > (uint64_t)P) |
               ((uint64_t)e[3] > (uint64_t)(P - e[2]));
        if (bad) return 0;
        bad |= frames[3 * e[0]] != -1; /* a path: each link's parent the one before */
        for (int64_t f = e[0] + 1; f < e[0] + e[1]; f++) bad |= frames[3 * f] != f - 1;
        for (int64_t i = e[2]; i < e[2] + e[3]; i++) /* points on its links, sorted */
            bad |= (pframe[i] < e[0]) | (pframe[i] >= e[0] + e[1]) |
                   ((i > e[2]) && (pframe[i] < pframe[i - 1]));
    }
    for (int64_t f = 0; f < F; f++) /* a joint inside q, a sign of +-1 */
        bad |= ((uint64_t)(frames[3 * f + 1] + 1) > (uint64_t)J) |
               ((uint64_t)(frames[3 * f + 2] + 1) > 2) | (frames[3 * f + 2] == 0);
    for (int64_t i = 0; i < P; i++) bad |= (uint64_t)pframe[i] >= (uint64_t)F;
    int64_t seen = 0;
    for (int64_t o = 0; o < O; o++) { /* the outputs' distances in order in z */
        const int64_t *e = outs + 6 * o;
        bad |= ((uint64_t)e[0] >= (uint64_t)K) | ((uint64_t)e[1] >= (uint64_t)C) |
               ((uint64_t)e[2] >= (uint64_t)C) | (e[3] != J + seen) | (e[5] != seen) |
               ((uint64_t)e[4] > (uint64_t)(D - seen));
        if (bad) return 0;
        const uint64_t na = (uint64_t)chains[4 * e[1] + 3], nb = (uint64_t)chains[4 * e[2] + 3];
        for (int64_t i = 0; i < e[4]; i++) {
            const int64_t *x = pairs + 4 * (seen + i);
            bad |= ((uint64_t)x[0] >= na) | ((uint64_t)x[1] >= na) | ((uint64_t)x[2] >= nb) |
                   ((uint64_t)x[3] >= nb);
        }
        seen += e[4];
    }
    return !bad && seen == D;
}

/* After the stage's tables (whose sizes stage_ok checked): each submodel's own hidden
 * widths (K x 3, compiled.live_widths), within the padded ones and multiples of 8. */
static inline __attribute__((always_inline)) const int64_t *live_widths(const int64_t *st) {
    return st + 5 + 4 * st[0] + 3 * st[2] + st[3] + 6 * st[1] + 4 * st[4];
}

static inline __attribute__((always_inline)) int live_ok(const int64_t *lw, int64_t K,
                                                         const int64_t *n) {
    uint64_t bad = 0;
    for (int64_t k = 0; k < K; k++)
        for (int i = 0; i < 3; i++)
            bad |= ((uint64_t)lw[3 * k + i] > (uint64_t)n[i]) | (uint64_t)(lw[3 * k + i] % 8);
    return !bad;
}

#if defined(__clang__)
#define SHUF2(x, y, ...) __builtin_shufflevector(x, y, __VA_ARGS__)
#else
#define SHUF2(x, y, ...) __builtin_shuffle(x, y, (VI){__VA_ARGS__}) /* VI: the int vector */
#endif

/* The float32 tanh's rational approximant, tanh(v) = v P(v^2) / Q(v^2) on |v| <= 9 (see
 * _native_kernel.h), shared by the single-posture and the batch kernels. */
#define RATIONAL_TANH_P(u)                                                                \
    ((T)9.9999990678561620e-01 + (u) * ((T)1.3373191747272678e-01 + (u) * (              \
     (T)3.4865722997235588e-03 + (u) * ((T)2.0471586420453120e-05                         \
                                        + (u) * (T)1.3183759038088421e-08))))
#define RATIONAL_TANH_Q(u)                                                                \
    ((T)1.0 + (u) * ((T)4.6706488742092150e-01 + (u) * ((T)2.5841949088485690e-02 + (u) * ( \
     (T)3.2713657596401990e-04 + (u) * (T)7.7024980328179430e-07))))

/* float: 8 lanes. hadd is AVX's within-128-bit-lane pairwise add; three rounds and a
 * final swap of halves leave the 8 row sums in order. */
#define T float
#define IT int32_t
#define L 8
#define SUF f32
#define RATIONAL_TANH
#define HADD(x, y) (SHUF2(x, y, 0, 2, 8, 10, 4, 6, 12, 14) + SHUF2(x, y, 1, 3, 9, 11, 5, 7, 13, 15))
#define REDUCE(a)                                                                          \
    ({                                                                                     \
        __typeof__(a[0]) u0 = HADD(HADD(a[0], a[1]), HADD(a[2], a[3]));                    \
        __typeof__(a[0]) u1 = HADD(HADD(a[4], a[5]), HADD(a[6], a[7]));                    \
        SHUF2(u0, u1, 0, 1, 2, 3, 8, 9, 10, 11) + SHUF2(u0, u1, 4, 5, 6, 7, 12, 13, 14, 15); \
    })
#include "_native_kernel.h"
#undef T
#undef IT
#undef L
#undef SUF
#undef HADD
#undef REDUCE
#undef RATIONAL_TANH

/* double: 4 lanes, the same scheme in two rounds. */
#define T double
#define IT int64_t
#define L 4
#define SUF f64
#define HADD(x, y) (SHUF2(x, y, 0, 4, 2, 6) + SHUF2(x, y, 1, 5, 3, 7))
#define REDUCE(a)                                                                          \
    ({                                                                                     \
        __typeof__(a[0]) u0 = HADD(a[0], a[1]), u1 = HADD(a[2], a[3]);                     \
        SHUF2(u0, u1, 0, 1, 4, 5) + SHUF2(u0, u1, 2, 3, 6, 7);                             \
    })
#include "_native_kernel.h"
#undef T
#undef IT
#undef L
#undef SUF
#undef HADD
#undef REDUCE

/* Whether params and ints are what compiled.pack gives (ints: the six sizes K, W, H1,
 * H2, H3, J, then K used-joint counts and K x W joint indices): sizes that match each
 * other and the arrays, widths within MAX_WIDTH and multiples of 8 (the kernels' tiles),
 * counts within W and indices within J. So an edited or mismatched pair is an error,
 * never a read past an array (the single-posture kernel also checks the indices as it
 * reads them, for its numba callers). Sets TypeError or ValueError otherwise. */
static int packing_matches(PyArrayObject *p, PyArrayObject *ints, int indices) {
    const int64_t *iv = (const int64_t *)PyArray_DATA(ints);
    const int64_t K = iv[0], W = iv[1], n1 = iv[2], n2 = iv[3], n3 = iv[4], J = iv[5];
    const int64_t size = PyArray_SIZE(ints);
    for (int i = 1; i < 5; i++)
        if (iv[i] < 0 || iv[i] > MAX_WIDTH || iv[i] % 8) {
            PyErr_SetString(PyExc_ValueError, "packed ints: a width is negative, over "
                                              "MAX_WIDTH or not a multiple of 8");
            return 0;
        }
    if (K < 1 || K > 4096 || J < 1 || J > MAX_WIDTH) {
        PyErr_SetString(PyExc_ValueError, "packed ints: K or J out of range");
        return 0;
    }
    const int64_t params = K * (W * n1 + n1 + n1 * n2 + n2 + n2 * n3 + 2 * n3 + 1);
    /* the points stage's tables follow (_native_points.h) */
    const int64_t s0 = 6 + K + K * W;
    if (size < s0 + 5) {
        PyErr_SetString(PyExc_TypeError,
                        "params and ints are not a packing of compiled.pack (sizes differ)");
        return 0;
    }
    const int64_t *st = iv + s0, C = st[0], O = st[1], F = st[2], P = st[3], D = st[4];
    if (C < 0 || O < 0 || O > K || F < 0 || F > MAX_STAGE_FRAMES || P < 0 ||
        P > MAX_STAGE_POINTS || D < 0 || J + D > MAX_Z || C > F) {
        PyErr_SetString(PyExc_ValueError, "packed ints: the points stage's sizes are out "
                                          "of range");
        return 0;
    }
    if (size != s0 + 5 + 4 * C + 3 * F + P + 6 * O + 4 * D + 3 * K ||
        PyArray_SIZE(p) != params + 33 * F + 3 * P + D * J) {
        PyErr_SetString(PyExc_TypeError,
                        "params and ints are not a packing of compiled.pack (sizes differ)");
        return 0;
    }
    if (!live_ok(live_widths(st), K, iv + 2)) {
        PyErr_SetString(PyExc_ValueError, "packed ints: a submodel's hidden width is over "
                                          "the padded width or not a multiple of 8");
        return 0;
    }
    if (!indices) return 1; /* the single-posture kernel checks them as it reads them */
    if (!stage_ok(st, J, K)) {
        PyErr_SetString(PyExc_ValueError, "packed ints: a points-stage index is out of range");
        return 0;
    }
    for (int64_t k = 0; k < K; k++)
        if (iv[6 + k] < 0 || iv[6 + k] > W) {
            PyErr_SetString(PyExc_ValueError, "packed ints: a used-joint count exceeds W");
            return 0;
        }
    for (int64_t t = 0; t < K * W; t++)
        if (iv[6 + K + t] < 0 || iv[6 + K + t] >= J + D) {
            PyErr_SetString(PyExc_ValueError, "packed ints: a joint index is outside 0..J-1");
            return 0;
        }
    return 1;
}

/* Whether the packing has a points stage (networks reading point distances): the batch
 * kernel takes networks on the joints alone, gamma_batch loops the single kernel for
 * the others. */
static int has_points(PyObject *ints) {
    const int64_t *iv = (const int64_t *)PyArray_DATA((PyArrayObject *)ints);
    return iv[6 + iv[0] + iv[0] * iv[1] + 1] > 0;
}

/* The dtype of packed weights (NPY_FLOAT32 or NPY_FLOAT64) when params and ints are
 * contiguous arrays of compiled.pack's dtypes and sizes; 0 with TypeError otherwise. One
 * check for every entry point that takes them (gamma, gamma_batch, Rows, certify); with
 * indices, also the index table (kernels that do not check what they read). */
static int packed_weights(PyObject *params, PyObject *ints, int indices) {
    if (!PyArray_Check(params) || !PyArray_Check(ints) ||
        !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)params) ||
        !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)ints)) {
        PyErr_SetString(PyExc_TypeError, "params and ints must be contiguous arrays");
        return 0;
    }
    PyArrayObject *p = (PyArrayObject *)params, *iv = (PyArrayObject *)ints;
    const int type = PyArray_TYPE(p);
    if ((type != NPY_FLOAT32 && type != NPY_FLOAT64) || PyArray_TYPE(iv) != NPY_INT64 ||
        PyArray_SIZE(iv) < 6) {
        PyErr_SetString(PyExc_TypeError, "params must be float32 or float64, ints int64");
        return 0;
    }
    return packing_matches(p, iv, indices) ? type : 0;
}

/* Gamma (and the gradient) of q for a Python caller: q converted to the weights' dtype
 * (the same object when it is a contiguous array of it), checked to be (J,), the kernel
 * run with the GIL released, (gamma, grad or None) returned. once: the packing is a
 * Kernel's own copy, checked when it was made. */
static PyObject *single_call(PyObject *q_obj, PyArrayObject *p, const int64_t *iv, int type,
                             int grad, int once) {
    PyArrayObject *q = (PyArrayObject *)PyArray_FROM_OTF(
        q_obj, type, NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    if (q == NULL) return NULL;
    if (PyArray_NDIM(q) != 1 || PyArray_DIM(q, 0) != iv[5]) {
        Py_DECREF(q);
        PyErr_Format(PyExc_ValueError, "q must have shape (%lld,) in radians",
                     (long long)iv[5]);
        return NULL;
    }
    npy_intp gshape[1] = {(npy_intp)iv[0]}, oshape[2] = {(npy_intp)iv[0], (npy_intp)iv[5]};
    PyArrayObject *g = (PyArrayObject *)PyArray_SimpleNew(1, gshape, type);
    PyArrayObject *o = grad ? (PyArrayObject *)PyArray_ZEROS(2, oshape, type, 0) : NULL;
    if (g == NULL || (grad && o == NULL)) {
        Py_DECREF(q);
        Py_XDECREF(g);
        Py_XDECREF(o);
        return NULL;
    }
    int status;
    void *qd = PyArray_DATA(q), *pd = PyArray_DATA(p), *gd = PyArray_DATA(g),
         *od = grad ? PyArray_DATA(o) : NULL;
    Py_BEGIN_ALLOW_THREADS
    if (type == NPY_FLOAT32)
        status = once ? gamma_checked_once_f32(qd, pd, iv, gd, od, grad)
                      : sca_gym_gamma_f32(qd, pd, iv, gd, od, grad);
    else
        status = once ? gamma_checked_once_f64(qd, pd, iv, gd, od, grad)
                      : sca_gym_gamma_f64(qd, pd, iv, gd, od, grad);
    Py_END_ALLOW_THREADS
    Py_DECREF(q);
    if (status != 1) {
        Py_DECREF(g);
        Py_XDECREF(o);
        PyErr_SetString(PyExc_ValueError, status == 0 ? "q contains NaN or inf"
                                                      : BAD_PACKING);
        return NULL;
    }
    if (!grad) {
        o = (PyArrayObject *)Py_None;
        Py_INCREF(Py_None);
    }
    PyObject *out = PyTuple_Pack(2, (PyObject *)g, (PyObject *)o);
    Py_DECREF(g);
    Py_DECREF(o);
    return out;
}

/* The Python entry point for a packing given with each call (a numba dispatch and its
 * boxing cost ~2 us a call, this ~0.5 us; a Kernel, below, saves the packing's checks):
 *   gamma(q, params, ints, grad) -> (gamma (K,), dGamma/dq (K, J) or None)
 * q (J,), converted to the params' dtype (float32 or float64) and made contiguous
 * where it is not already; raises ValueError when q is not finite or not (J,). */
static PyObject *py_gamma(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "gamma(q, params, ints, grad) takes 4 arguments");
        return NULL;
    }
    const int type = packed_weights(args[1], args[2], 0);
    if (!type) return NULL;
    const int grad = PyObject_IsTrue(args[3]);
    if (grad < 0) return NULL;
    return single_call(args[0], (PyArrayObject *)args[1],
                       (const int64_t *)PyArray_DATA((PyArrayObject *)args[2]), type, grad, 0);
}

/* A copy of a packing's ints, checked once (packed_weights with its indices), so that
 * the kernel can skip its per-call checks: nothing outside can edit the copy. NULL with
 * an exception set when the packing is not one of compiled.pack. */
static int64_t *checked_copy(PyObject *params, PyObject *ints, int *type) {
    *type = packed_weights(params, ints, 1);
    if (!*type) return NULL;
    const size_t size = (size_t)PyArray_SIZE((PyArrayObject *)ints) * sizeof(int64_t);
    int64_t *copy = PyMem_Malloc(size);
    if (copy == NULL) {
        PyErr_NoMemory();
        return NULL;
    }
    memcpy(copy, PyArray_DATA((PyArrayObject *)ints), size);
    return copy;
}

/* Kernel(params, ints): the single-posture kernel bound to one packing, checked when
 * made; kernel(q, grad) -> (Gamma (K,), dGamma/dq (K, J) or None), as gamma(), for q a
 * 1-D float32 or float64 numpy array, and NotImplemented for anything else (lists,
 * batches, other dtypes: the caller's general path). What Boundary calls first for
 * every input. The params stay referenced (a referenced numpy array cannot be
 * resized), the ints are copied. */
typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall;
    PyArrayObject *params;
    int64_t *ints;
    int type;
} KernelObject;

static PyObject *kernel_call(KernelObject *k, PyObject *const *args, size_t nargsf,
                             PyObject *kwnames) {
    if (PyVectorcall_NARGS(nargsf) != 2 || (kwnames && PyTuple_GET_SIZE(kwnames))) {
        PyErr_SetString(PyExc_TypeError, "kernel(q, grad) takes 2 positional arguments");
        return NULL;
    }
    PyObject *q = args[0];
    if (!PyArray_CheckExact(q) || PyArray_NDIM((PyArrayObject *)q) != 1 ||
        (PyArray_TYPE((PyArrayObject *)q) != NPY_FLOAT32 &&
         PyArray_TYPE((PyArrayObject *)q) != NPY_FLOAT64))
        Py_RETURN_NOTIMPLEMENTED;
    const int grad = PyObject_IsTrue(args[1]);
    if (grad < 0) return NULL;
    return single_call(q, k->params, k->ints, k->type, grad, 1);
}

static int kernel_init(KernelObject *k, PyObject *args, PyObject *kwargs) {
    static char *names[] = {"params", "ints", NULL};
    PyObject *params, *ints;
    if (k->params != NULL) {
        PyErr_SetString(PyExc_TypeError, "Kernel is initialised once");
        return -1;
    }
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OO", names, &params, &ints)) return -1;
    k->ints = checked_copy(params, ints, &k->type);
    if (k->ints == NULL) return -1;
    Py_INCREF(params);
    k->params = (PyArrayObject *)params;
    k->vectorcall = (vectorcallfunc)kernel_call;
    return 0;
}

static void kernel_dealloc(KernelObject *k) {
    Py_XDECREF(k->params);
    PyMem_Free(k->ints);
    Py_TYPE(k)->tp_free((PyObject *)k);
}

static PyObject *kernel_uninitialised(KernelObject *k, PyObject *args, PyObject *kwargs) {
    (void)args, (void)kwargs;
    if (k->params == NULL)
        PyErr_SetString(PyExc_TypeError, "Kernel was not initialised");
    else
        PyErr_SetString(PyExc_TypeError, "kernel(q, grad) takes 2 positional arguments");
    return NULL;
}

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "sca_gym.boundary._native.Kernel",
    .tp_basicsize = sizeof(KernelObject),
    .tp_dealloc = (destructor)kernel_dealloc,
    .tp_vectorcall_offset = offsetof(KernelObject, vectorcall),
    .tp_call = (ternaryfunc)kernel_uninitialised,
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_doc = "Kernel(params, ints): the single-posture kernel bound to one packing, "
              "checked once; kernel(q, grad) -> (Gamma (K,), dGamma/dq (K, J) or None) "
              "for q a 1-D float32 or float64 array, NotImplemented otherwise",
    .tp_init = (initproc)kernel_init,
    .tp_new = PyType_GenericNew,
};

#include "_native_rows.h"
#include "_native_batch.h"
#include "_native_certify.h"

/* gamma_batch(q, params, ints, out): Gamma of postures q (N, J), finite and C-contiguous,
 * into out (N, K), both of the params' dtype: float32 for any packing, float64 for one
 * with a points stage (whose single-posture kernel serves either precision; float64
 * networks on the joints alone stay with numpy's batches). The GIL is released, so that
 * threads can split a batch. */
static PyObject *py_gamma_batch(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "gamma_batch(q, params, ints, out) takes 4 arguments");
        return NULL;
    }
    int type;
    /* checked once and copied: the loop below runs without the GIL and without the
     * kernel's per-call checks, so no other thread may edit what it reads */
    int64_t *iv = checked_copy(args[1], args[2], &type);
    if (iv == NULL) return NULL;
    const int points = has_points(args[2]);
    for (int i = 0; i < 4; i += 3)
        if ((type != NPY_FLOAT32 && !points) || !PyArray_Check(args[i]) ||
            !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)args[i]) ||
            PyArray_TYPE((PyArrayObject *)args[i]) != type) {
            PyErr_SetString(PyExc_TypeError, "gamma_batch takes contiguous q and out of the "
                                             "params' dtype (float32, or float64 with a "
                                             "points stage), and int64 ints");
            PyMem_Free(iv);
            return NULL;
        }
    PyArrayObject *q = (PyArrayObject *)args[0], *p = (PyArrayObject *)args[1],
                  *out = (PyArrayObject *)args[3];
    if (PyArray_NDIM(q) != 2 || PyArray_DIM(q, 1) != iv[5] || PyArray_NDIM(out) != 2 ||
        PyArray_DIM(out, 0) != PyArray_DIM(q, 0) || PyArray_DIM(out, 1) != iv[0]) {
        PyErr_Format(PyExc_ValueError, "q must be (N, %lld) and out (N, %lld)",
                     (long long)iv[5], (long long)iv[0]);
        PyMem_Free(iv);
        return NULL;
    }
    int status = 1;
    Py_BEGIN_ALLOW_THREADS
    const npy_intp n = PyArray_DIM(q, 0), J = iv[5], K = iv[0];
    /* networks on point distances: the single-posture kernel, posture by posture (its
     * points stage is per posture; still ~10x numpy's forward kinematics) */
#define EACH_POSTURE(T, kernel)                                                            \
    for (npy_intp i = 0; i < n && status == 1; i++)                                        \
        status = kernel((const T *)PyArray_DATA(q) + i * J, PyArray_DATA(p), iv,           \
                        (T *)PyArray_DATA(out) + i * K, NULL, 0)
    if (points && type == NPY_FLOAT64) {
        EACH_POSTURE(double, gamma_checked_once_f64);
    } else if (points) {
        EACH_POSTURE(float, gamma_checked_once_f32);
    } else {
        sca_gym_gamma_batch_f32(PyArray_DATA(q), n, PyArray_DATA(p), iv, PyArray_DATA(out));
    }
    Py_END_ALLOW_THREADS
#undef EACH_POSTURE
    PyMem_Free(iv);
    if (status != 1) {
        PyErr_SetString(PyExc_ValueError, status == 0 ? "q contains NaN or inf" : BAD_PACKING);
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"gamma", (PyCFunction)(void (*)(void))py_gamma, METH_FASTCALL,
     "gamma(q, params, ints, grad) -> (Gamma (K,), dGamma/dq (K, J) or None)"},
    {"gamma_batch", (PyCFunction)(void (*)(void))py_gamma_batch, METH_FASTCALL,
     "gamma_batch(q, params, ints, out): Gamma of postures q (N, J) into out (N, K), of the "
     "params' dtype (float64 with a points stage only)"},
    {"certify", (PyCFunction)(void (*)(void))py_certify, METH_FASTCALL,
     "certify(q1, q2, params, ints, rows, margin, min_length) -> (valid, evaluations): "
     "the segment q1-q2 certified free for the submodels rows (see _native_certify.h)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_native",
    "The native Gamma kernel (also loaded as a shared library by sca_gym.boundary.native).",
    -1, methods};

PyMODINIT_FUNC PyInit__native(void) {
    import_array();
    if (PyType_Ready(&RowsType) < 0 || PyType_Ready(&KernelType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&RowsType);
    if (PyModule_AddObject(m, "Rows", (PyObject *)&RowsType) < 0) {
        Py_DECREF(&RowsType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(m, "Kernel", (PyObject *)&KernelType) < 0) {
        Py_DECREF(&KernelType);
        Py_DECREF(m);
        return NULL;
    }
    static int at_fork = 0;
    if (!at_fork) at_fork = pthread_atfork(NULL, NULL, on_fork_child) == 0;
    return m;
}
