/* The single-posture kernel of _native.c for one precision: included once per precision
 * with T (float or double), L (lanes in a 32-byte vector), SUF (name suffix), SHUF2
 * (two-vector shuffle) and REDUCE (L row sums into one vector) defined. */

#define CAT_(a, b) a##_##b
#define CAT(a, b) CAT_(a, b)
#define V CAT(vec, SUF)
#define VI CAT(ivec, SUF)
#define BC CAT(broadcast, SUF)
#define TANH CAT(vtanh, SUF)
#define LAYER CAT(layer, SUF)
#define BACK CAT(back, SUF)

typedef T V __attribute__((vector_size(32), aligned(sizeof(T))));  /* unaligned loads */
typedef IT VI __attribute__((vector_size(32)));
#define LD(p) (*(const V *)(p))
#define ST(p, x) (*(V *)(p) = (x))

/* Broadcast. Kept as {0} + s, which GCC compiles to an add and a broadcast: written as
 * s - {0} or lane by lane, GCC emitted 32-byte loads and shuffles instead, and the
 * kernel ran 3x slower. */
INLINE V BC(T s) { V z = {0}; return z + s; }

#ifdef RATIONAL_TANH
/* tanh(v) = v P(v^2) / Q(v^2), P and Q of degree 4, fitted here (Lawson-weighted least
 * squares on [0, 9]) for float32: within 4e-7 of tanh, half the operations of the Pade
 * scheme below. Clamped to +-9, where tanh is 1 in float32, and to +-1 after. */
INLINE V TANH(V v) {
    const V lo = BC((T)-9.0), hi = BC((T)9.0), one = BC((T)1.0), neg = BC((T)-1.0);
    VI m = v < lo;
    v = (V)(((VI)lo & m) | ((VI)v & ~m));
    m = v > hi;
    v = (V)(((VI)hi & m) | ((VI)v & ~m));
    V u = v * v;
    V t = v * RATIONAL_TANH_P(u) / RATIONAL_TANH_Q(u);
    m = t > one;
    t = (V)(((VI)one & m) | ((VI)t & ~m));
    m = t < neg;
    return (V)(((VI)neg & m) | ((VI)t & ~m));
}
#else
/* tanh(v): a [7/6] Pade approximant at y = v/16, then four doublings
 * tanh(2y) = 2t / (1 + t^2) carried as one fraction P/Q (one division); the factor c
 * keeps P and Q near 1. The numba kernel's formula (compiled.py): within 5e-16 in
 * double, as the float64 gradient checks against finite differences need. */
INLINE V TANH(V v) {
    const V lo = BC((T)-19.0), hi = BC((T)19.0);
    VI m = v < lo;
    v = (V)(((VI)lo & m) | ((VI)v & ~m));
    m = v > hi;
    v = (V)(((VI)hi & m) | ((VI)v & ~m));
    const T c = (T)(1.0 / 135135.0);
    V y = v * (T)0.0625, y2 = y * y;
    V p = c * y * ((T)135135.0 + y2 * ((T)17325.0 + y2 * ((T)378.0 + y2)));
    V q = c * ((T)135135.0 + y2 * ((T)62370.0 + y2 * ((T)3150.0 + (T)28.0 * y2)));
    for (int i = 0; i < 4; i++) {
        V t = (T)2.0 * p * q;
        q = p * p + q * q;
        p = t;
    }
    return p / q;
}
#endif

/* h[i0 : i0 + L NV] = tanh(b + sum_j x[j] w[j, :]) with w input-major (n_in, rows of
 * stride ld >= n_out): NV accumulators per row parity stay in registers over all rows. */
#define TILE(NV) do {                                                                    \
        V a[NV], e[NV];                                                                  \
        for (int u = 0; u < NV; u++) { a[u] = LD(b + i0 + L * u); e[u] = BC(0); }        \
        for (int j = 0; j < n_in; j += 2) {                                              \
            const V xa = BC(x[j]), xb = BC(x[j + 1]);                                    \
            const T *r = w + (long)j * ld + i0;                                          \
            for (int u = 0; u < NV; u++) {                                               \
                a[u] += xa * LD(r + L * u);                                              \
                e[u] += xb * LD(r + ld + L * u);                                         \
            }                                                                            \
        }                                                                                \
        for (int u = 0; u < NV; u++) ST(h + i0 + L * u, TANH(a[u] + e[u]));             \
    } while (0)

/* NV accumulators alone (enough independent sums when NV >= 8): one broadcast a row */
#define WIDE(NV) do {                                                                    \
        V a[NV];                                                                         \
        for (int u = 0; u < NV; u++) a[u] = LD(b + i0 + L * u);                          \
        for (int j = 0; j < n_in; j++) {                                                 \
            const V xa = BC(x[j]);                                                       \
            const T *r = w + (long)j * ld + i0;                                          \
            for (int u = 0; u < NV; u++) a[u] += xa * LD(r + L * u);                     \
        }                                                                                \
        for (int u = 0; u < NV; u++) ST(h + i0 + L * u, TANH(a[u]));                     \
    } while (0)

INLINE void LAYER(T *restrict h, const T *restrict b, const T *restrict x,
                  const T *restrict w, int n_in, int n_out, int ld) {
    int i0 = 0;
    for (; i0 + 8 * L <= n_out; i0 += 8 * L) WIDE(8);
    for (; i0 + 4 * L <= n_out; i0 += 4 * L) TILE(4);
    switch ((n_out - i0) / L) {
    case 3: TILE(3); break;
    case 2: TILE(2); break;
    case 1: TILE(1); break;
    default: break;
    }
}
#undef TILE
#undef WIDE

/* out[j] = sum_i w[j, i] g[i] over i < n_in (the transposed product, on the forward
 * pass's rows, of stride ld, while they are in L1), L rows at a time, reduced into one
 * vector. */
INLINE void BACK(T *restrict out, const T *restrict g, const T *restrict w, int n_rows,
                 int n_in, int ld) {
    for (int j = 0; j < n_rows; j += L) {
        V a[L];
        const T *row[L]; /* one base per row: each load is (row + 4 i), no address adds */
        for (int r = 0; r < L; r++) a[r] = BC(0), row[r] = w + (long)(j + r) * ld;
        for (int i = 0; i < n_in; i += L) {
            const V gi = LD(g + i);
            for (int r = 0; r < L; r++) a[r] += LD(row[r] + i) * gi;
        }
        ST(out + j, REDUCE(a));
    }
}

#include "_native_points.h"

/* See _native.c: Gamma (K,) and, with grad, dGamma/dq (K, J) into zeroed out; 0 when q is
 * not finite (nothing evaluated). The networks read z = [q, d(q)]: q, then the point
 * distances of the points stage (_native_points.h), when the packing has one. check: the
 * packing's widths and indices are checked first (-1 when one is out of range); a caller
 * that checked its own copy of the packing once (packed_weights with indices) passes 0,
 * which saves ~6 % of a call's instructions and ~4 % of its time. */
INLINE int CAT(gamma_body, SUF)(const T *restrict q, const T *restrict p,
                                const int64_t *restrict ints, T *restrict gamma,
                                T *restrict out, int grad, int check) {
    const int K = (int)ints[0], W = (int)ints[1], n1 = (int)ints[2], n2 = (int)ints[3],
              n3 = (int)ints[4], J = (int)ints[5];
    const int64_t *n_used = ints + 6, *used = ints + 6 + K, *st = used + (long)K * W;
    for (int t = 0; t < J; t++)
        if (!isfinite(q[t])) return 0;
    const int O = (int)st[1], Z = J + (int)st[4];
    const int64_t *lw = live_widths(st);
    if (check) {
        if (W > MAX_WIDTH || n1 > MAX_WIDTH || n2 > MAX_WIDTH || n3 > MAX_WIDTH) return -1;
        if (!(O ? stage_ok(st, J, K) : st[4] == 0)) return -1;
        if (!live_ok(lw, K, ints + 2)) return -1;
        /* an index outside z or a count above W, before reading any (one vectorised
         * pass) */
        uint64_t bad = 0;
        for (long t = 0; t < (long)K * W; t++) bad |= (uint64_t)used[t] >= (uint64_t)Z;
        for (int k = 0; k < K; k++) bad |= (uint64_t)n_used[k] > (uint64_t)W;
        if (bad) return -1;
    }
    const T *w1 = p, *b1 = w1 + (long)K * W * n1, *w2 = b1 + K * n1,
            *b2 = w2 + (long)K * n1 * n2, *w3 = b2 + K * n2, *b3 = w3 + (long)K * n2 * n3,
            *wo = b3 + K * n3, *bo = wo + K * n3;
    T x[MAX_WIDTH] ALIGN, h1[MAX_WIDTH] ALIGN, h2[MAX_WIDTH] ALIGN, h3[MAX_WIDTH] ALIGN,
      g1[MAX_WIDTH] ALIGN, g2[MAX_WIDTH] ALIGN, g3[MAX_WIDTH] ALIGN;
    /* the stage's work arrays at its own sizes (a few kB: they stay in L1) */
    const int nF = O ? (int)st[2] : 1, nP = O ? (int)st[3] : 1, nD = O ? (int)st[4] : 1;
    T zs[O ? Z : 1], fr[12 * nF], wax[3 * nF], pts[3 * nP], ud[5 * nD], gz[nD], force[6 * nP];
    const T *z = q;
    if (O) {
        for (int t = 0; t < J; t++) zs[t] = q[t];
        CAT(points_forward, SUF)(q, J, st, bo + K, fr, wax, pts, ud, zs);
        z = zs;
    }
    for (int k = 0; k < K; k++) {
        const T *w1k = w1 + (long)k * W * n1, *w2k = w2 + (long)k * n1 * n2,
                *w3k = w3 + (long)k * n2 * n3, *wok = wo + k * n3;
        /* the first layer runs over this submodel's own rows (padded to even / to L) */
        const int rows = (int)n_used[k], even = (rows + 1) & ~1, lanes = (rows + L - 1) / L * L;
        for (int t = 0; t < lanes; t++) x[t] = z[used[k * W + t]];
        /* and each hidden layer up to this submodel's own width (the rest pads) */
        const int m1 = (int)lw[3 * k], m2 = (int)lw[3 * k + 1], m3 = (int)lw[3 * k + 2];
        LAYER(h1, b1 + k * n1, x, w1k, even, m1, n1);
        LAYER(h2, b2 + k * n2, h1, w2k, m1, m2, n2);
        LAYER(h3, b3 + k * n3, h2, w3k, m2, m3, n3);
        V dot = BC(0); /* m3 is a multiple of 8: whole vectors, no serial chain */
        for (int i = 0; i < m3; i += L) dot += LD(wok + i) * LD(h3 + i);
        T acc = bo[k];
        for (int l = 0; l < L; l++) acc += dot[l];
        gamma[k] = acc;
        if (!grad) continue;
        for (int i = 0; i < m3; i++) g3[i] = wok[i] * ((T)1.0 - h3[i] * h3[i]);
        BACK(g2, g3, w3k, m2, m3, n3);
        for (int i = 0; i < m2; i++) g2[i] *= (T)1.0 - h2[i] * h2[i];
        BACK(g1, g2, w2k, m1, m2, n2);
        for (int i = 0; i < m1; i++) g1[i] *= (T)1.0 - h1[i] * h1[i];
        BACK(x, g1, w1k, lanes, m1, n1);
        T *outk = out + (long)k * J;
        if (!O) {
            for (int t = 0; t < rows; t++) outk[used[k * W + t]] = x[t];
            continue;
        }
        const int64_t *outs = st + 5 + 4 * st[0] + 3 * st[2] + st[3];
        for (int o = 0; o < O; o++) /* a distance no weight reads has gradient 0 */
            if (outs[6 * o] == k)
                memset(gz + (outs[6 * o + 3] - J), 0, (size_t)outs[6 * o + 4] * sizeof(T));
        /* the used entries are sorted (compiled.pack): the joints, then the distances */
        int t = 0;
        for (; t < rows && used[k * W + t] < J; t++) outk[used[k * W + t]] = x[t];
        for (; t < rows; t++) {
            const int64_t i = used[k * W + t];
            if (i < J) outk[i] = x[t];
            else gz[i - J] = x[t];
        }
        for (int o = 0; o < O; o++)
            if (outs[6 * o] == k)
                CAT(points_backward, SUF)(st, fr, wax, pts, ud, J, o,
                                          gz + (outs[6 * o + 3] - J), outk, force);
    }
    return 1;
}

/* The kernel for numba callers and _native.gamma: it checks the packing it is given. */
EXPORT CLONES int CAT(sca_gym_gamma, SUF)(const T *restrict q, const T *restrict p,
                                          const int64_t *restrict ints, T *restrict gamma,
                                          T *restrict out, int grad) {
    return CAT(gamma_body, SUF)(q, p, ints, gamma, out, grad, 1);
}

/* The kernel for entry points that checked their own copy of the packing once (Kernel,
 * Rows, gamma_batch): the same arithmetic without the checks. */
static CLONES int CAT(gamma_checked_once, SUF)(const T *restrict q, const T *restrict p,
                                               const int64_t *restrict ints,
                                               T *restrict gamma, T *restrict out, int grad) {
    return CAT(gamma_body, SUF)(q, p, ints, gamma, out, grad, 0);
}

#undef LD
#undef ST
#undef V
#undef VI
#undef BC
#undef TANH
#undef LAYER
#undef BACK
