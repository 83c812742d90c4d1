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
 * Built by setuptools as an (empty) extension module so that it is compiled and
 * installed with the package; it is loaded as a plain shared library. */

#include <Python.h>
#include <math.h>
#include <stdint.h>

#define MAX_WIDTH 256
#define ALIGN __attribute__((aligned(32)))
#define INLINE static inline __attribute__((always_inline))
#define EXPORT __attribute__((visibility("default")))
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define CLONES
#endif

#if defined(__clang__)
#define SHUF2(x, y, ...) __builtin_shufflevector(x, y, __VA_ARGS__)
#else
#define SHUF2(x, y, ...) __builtin_shuffle(x, y, (VI){__VA_ARGS__}) /* VI: the int vector */
#endif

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

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_native",
    "The native Gamma kernel, loaded as a shared library by sca_gym.boundary.native.", -1,
    NULL};

PyMODINIT_FUNC PyInit__native(void) { return PyModule_Create(&module); }
