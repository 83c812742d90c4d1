/* Gamma alone for a batch of float32 postures (included by _native.c).
 *
 *   void sca_gym_gamma_batch_f32(const float *q, int64_t n, const float *params,
 *                                const int64_t *ints, float *gamma);
 *
 * q (n, J) row-major, radians, finite (the caller checks); gamma (n, K) written. The
 * packed weights of compiled.pack, as for the single-posture kernel.
 *
 * Layout: 16 postures ride in the lanes of one 64-byte vector. A tile's q is transposed
 * once (J vectors), then every layer is out[o] = tanh(b[o] + sum_i w[i, o] in[i]) with
 * RB outputs' accumulators in registers over all inputs: each weight is a broadcast
 * operand of one fused multiply-add that serves 16 postures, and nothing but the inputs
 * is read from memory. Against numpy's blocked matmuls this skips the activations' round
 * trips through L2 and the separate tanh passes. */

#define PB 16 /* postures per tile: the lanes */
#define RB 8  /* outputs per register tile */

typedef float VB __attribute__((vector_size(4 * PB), aligned(4)));
typedef int32_t VBI __attribute__((vector_size(4 * PB)));

INLINE VB bcast_b(float s) { VB z = {0}; return z + s; } /* as in the single kernel */

/* The float32 rational tanh of the single-posture kernel, on 16 lanes. */
INLINE VB tanh_b(VB v) {
#define T float
    const VB lo = bcast_b(-9.0f), hi = bcast_b(9.0f), one = bcast_b(1.0f),
             neg = bcast_b(-1.0f);
    VBI m = v < lo;
    v = (VB)(((VBI)lo & m) | ((VBI)v & ~m));
    m = v > hi;
    v = (VB)(((VBI)hi & m) | ((VBI)v & ~m));
    VB u = v * v;
    VB t = v * RATIONAL_TANH_P(u) / RATIONAL_TANH_Q(u);
    m = t > one;
    t = (VB)(((VBI)one & m) | ((VBI)t & ~m));
    m = t < neg;
    return (VB)(((VBI)neg & m) | ((VBI)t & ~m));
#undef T
}

/* out[o] = tanh(b[o] + sum_{i < n_in} w[i * n_out + o] in[i]), o < n_out (a multiple of
 * RB: compiled.pack pads the widths to multiples of 8). */
INLINE void dense_b(VB *restrict out, const VB *restrict in, int n_in,
                    const float *restrict w, const float *restrict b, int n_out) {
    for (int o = 0; o < n_out; o += RB) {
        VB acc[RB];
        for (int r = 0; r < RB; r++) acc[r] = bcast_b(b[o + r]);
        for (int i = 0; i < n_in; i++) {
            const VB x = in[i];
            const float *wr = w + (long)i * n_out + o;
            /* vector * scalar: GCC feeds the weight to the multiply-add as an embedded
             * broadcast ({0} + w here costs an add and a broadcast per weight) */
            for (int r = 0; r < RB; r++) acc[r] += x * wr[r];
        }
        for (int r = 0; r < RB; r++) out[o + r] = tanh_b(acc[r]);
    }
}

EXPORT CLONES void sca_gym_gamma_batch_f32(const float *restrict q, int64_t n,
                                           const float *restrict p,
                                           const int64_t *restrict ints,
                                           float *restrict gamma) {
    const int K = (int)ints[0], W = (int)ints[1], n1 = (int)ints[2], n2 = (int)ints[3],
              n3 = (int)ints[4], J = (int)ints[5];
    const int64_t *n_used = ints + 6, *used = ints + 6 + K;
    const float *w1 = p, *b1 = w1 + (long)K * W * n1, *w2 = b1 + K * n1,
                *b2 = w2 + (long)K * n1 * n2, *w3 = b2 + K * n2,
                *b3 = w3 + (long)K * n2 * n3, *wo = b3 + K * n3, *bo = wo + K * n3;
    VB qt[MAX_WIDTH] __attribute__((aligned(64))), x[MAX_WIDTH] __attribute__((aligned(64))),
        h1[MAX_WIDTH] __attribute__((aligned(64))), h2[MAX_WIDTH] __attribute__((aligned(64))),
        h3[MAX_WIDTH] __attribute__((aligned(64)));
    for (int64_t s = 0; s < n; s += PB) {
        const int m = n - s < PB ? (int)(n - s) : PB; /* a last, partial tile repeats */
        for (int j = 0; j < J; j++)                   /* its last posture in the lanes */
            for (int l = 0; l < PB; l++) qt[j][l] = q[(s + (l < m ? l : m - 1)) * J + j];
        for (int k = 0; k < K; k++) {
            const int nu = (int)n_used[k];
            for (int t = 0; t < nu; t++) x[t] = qt[used[k * W + t]];
            dense_b(h1, x, nu, w1 + (long)k * W * n1, b1 + k * n1, n1);
            dense_b(h2, h1, n1, w2 + (long)k * n1 * n2, b2 + k * n2, n2);
            dense_b(h3, h2, n2, w3 + (long)k * n2 * n3, b3 + k * n3, n3);
            VB acc = bcast_b(bo[k]);
            for (int i = 0; i < n3; i++) acc += h3[i] * wo[k * n3 + i];
            for (int l = 0; l < m; l++) gamma[(s + l) * K + k] = acc[l];
        }
    }
}

#undef PB
#undef RB
