/* The points stage of the single-posture kernel, for one precision (included by
 * _native_kernel.h with T and SUF defined): z = [q, d(q)] for the networks that read
 * point distances, and the chain rule back to q (the algorithm of points.py).
 *
 * Packed by compiled.pack after the used-joint table (ints) and after the weights
 * (params); every packing carries the header, with O = 0 when no network reads points:
 *   ints:   C, O, F, P, D; chains C x 4 (frame start, frame count, point start, point
 *           count); frames F x 3 (parent frame or -1, q index or -1, sign +-1); points
 *           P (frame); outputs O x 6 (fused output k, chain a, chain b, z offset, pairs,
 *           first pair); pairs D x 2 (point of chain a, point of chain b, chain-local).
 *   params: frames F x 15 (the joint origin's rotation rows and translation, 3 x 4, then
 *           the unit axis); points P x 3 (metres, in their frame); the lever bounds
 *           D x J, |dd_i/dq_j| <= L_ij (points.py), for the certifier.
 * A chain's frames and points are contiguous and its frames' parents lie inside it. */

#define PFWD CAT(points_forward, SUF)
#define PBWD CAT(points_backward, SUF)
#define SQRT CAT(sqrt, SUF)
#define SIN CAT(sin, SUF)
#define COS CAT(cos, SUF)

INLINE T SQRT(T v) { return sizeof(T) == 4 ? sqrtf((float)v) : sqrt((double)v); }
INLINE T SIN(T v) { return sizeof(T) == 4 ? sinf((float)v) : sin((double)v); }
INLINE T COS(T v) { return sizeof(T) == 4 ? cosf((float)v) : cos((double)v); }

/* World poses fr (F x 12: rotation rows, translation), world joint axes wax (F x 3),
 * world points pts (P x 3), and the distances into z[J ...]. */
static void PFWD(const T *q, const int64_t *restrict st, const T *restrict sp,
                 T *restrict fr, T *restrict wax, T *restrict pts, T *z) {
    const int C = (int)st[0], O = (int)st[1], F = (int)st[2], P = (int)st[3];
    const int64_t *frames = st + 5 + 4 * C, *pframe = frames + 3 * F, *outs = pframe + P,
                  *pairs = outs + 6 * O, *chains = st + 5;
    const T *org = sp, *loc = sp + 15 * F;
    for (int f = 0; f < F; f++) {
        const int64_t par = frames[3 * f], idx = frames[3 * f + 1];
        const T *o = org + 15 * f;
        T R[9], t[3];
        if (par < 0) {
            for (int i = 0; i < 3; i++) {
                for (int j = 0; j < 3; j++) R[3 * i + j] = o[4 * i + j];
                t[i] = o[4 * i + 3];
            }
        } else {
            const T *p = fr + 12 * par;
            for (int i = 0; i < 3; i++) {
                for (int j = 0; j < 3; j++)
                    R[3 * i + j] = p[3 * i] * o[j] + p[3 * i + 1] * o[4 + j] + p[3 * i + 2] * o[8 + j];
                t[i] = p[3 * i] * o[3] + p[3 * i + 1] * o[7] + p[3 * i + 2] * o[11] + p[9 + i];
            }
        }
        const T ax = o[12], ay = o[13], az = o[14];
        for (int i = 0; i < 3; i++) wax[3 * f + i] = R[3 * i] * ax + R[3 * i + 1] * ay + R[3 * i + 2] * az;
        T *out = fr + 12 * f;
        if (idx >= 0) { /* R R(axis, theta), R(axis, theta) = I + s K + (1 - c) K^2 */
            const T th = (T)frames[3 * f + 2] * q[idx], s = SIN(th), c1 = (T)1.0 - COS(th);
            const T rot[9] = {(T)1.0 + c1 * (ax * ax - (T)1.0), -s * az + c1 * ax * ay,
                              s * ay + c1 * ax * az, s * az + c1 * ax * ay,
                              (T)1.0 + c1 * (ay * ay - (T)1.0), -s * ax + c1 * ay * az,
                              -s * ay + c1 * ax * az, s * ax + c1 * ay * az,
                              (T)1.0 + c1 * (az * az - (T)1.0)};
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    out[3 * i + j] = R[3 * i] * rot[j] + R[3 * i + 1] * rot[3 + j] + R[3 * i + 2] * rot[6 + j];
        } else {
            for (int i = 0; i < 9; i++) out[i] = R[i];
        }
        for (int i = 0; i < 3; i++) out[9 + i] = t[i];
    }
    for (int p = 0; p < P; p++) {
        const T *f = fr + 12 * pframe[p], *l = loc + 3 * p;
        for (int i = 0; i < 3; i++)
            pts[3 * p + i] = f[3 * i] * l[0] + f[3 * i + 1] * l[1] + f[3 * i + 2] * l[2] + f[9 + i];
    }
    for (int o = 0; o < O; o++) {
        const int64_t *e = outs + 6 * o, *pr = pairs + 2 * e[5];
        const T *pa = pts + 3 * chains[4 * e[1] + 2], *pb = pts + 3 * chains[4 * e[2] + 2];
        for (int i = 0; i < e[4]; i++) {
            const T *a = pa + 3 * pr[2 * i], *b = pb + 3 * pr[2 * i + 1];
            const T dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
            z[e[3] + i] = SQRT(dx * dx + dy * dy + dz * dz);
        }
    }
}

/* Adds dGamma_k/dq of output o's distances (their gradient g) into out (J,): forces
 * g u on the points, then w . (M - o x F) at each joint, distal links first. acc: F x 6
 * scratch (force, moment). */
static void PBWD(const int64_t *restrict st, const T *restrict fr, const T *restrict wax,
                 const T *restrict pts, int o, const T *restrict g, T *restrict out,
                 T *restrict acc) {
    const int C = (int)st[0], O = (int)st[1], F = (int)st[2], P = (int)st[3];
    const int64_t *chains = st + 5, *frames = st + 5 + 4 * C, *pframe = frames + 3 * F,
                  *e = pframe + P + 6 * o, *pr = pframe + P + 6 * O + 2 * e[5];
    const int64_t *ca = chains + 4 * e[1], *cb = chains + 4 * e[2];
    for (int f = (int)ca[0]; f < ca[0] + ca[1]; f++)
        for (int i = 0; i < 6; i++) acc[6 * f + i] = 0;
    for (int f = (int)cb[0]; f < cb[0] + cb[1]; f++)
        for (int i = 0; i < 6; i++) acc[6 * f + i] = 0;
    for (int i = 0; i < e[4]; i++) {
        const int64_t ia = ca[2] + pr[2 * i], ib = cb[2] + pr[2 * i + 1];
        const T *a = pts + 3 * ia, *b = pts + 3 * ib;
        const T dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
        const T d = SQRT(dx * dx + dy * dy + dz * dz);
        const T s = g[i] / (d > (T)1e-12 ? d : (T)1e-12);
        const T f[3] = {s * dx, s * dy, s * dz};
        T *A = acc + 6 * pframe[ia], *B = acc + 6 * pframe[ib];
        for (int j = 0; j < 3; j++) A[j] += f[j], B[j] -= f[j];
        A[3] += a[1] * f[2] - a[2] * f[1], A[4] += a[2] * f[0] - a[0] * f[2];
        A[5] += a[0] * f[1] - a[1] * f[0];
        B[3] -= b[1] * f[2] - b[2] * f[1], B[4] -= b[2] * f[0] - b[0] * f[2];
        B[5] -= b[0] * f[1] - b[1] * f[0];
    }
    for (int side = 0; side < 2; side++) {
        const int64_t *c = side ? cb : ca;
        for (int f = (int)(c[0] + c[1]) - 1; f >= c[0]; f--) {
            const int64_t par = frames[3 * f], idx = frames[3 * f + 1];
            T *A = acc + 6 * f;
            if (idx >= 0) {
                const T *w = wax + 3 * f, *t = fr + 12 * f + 9;
                const T mx = A[3] - (t[1] * A[2] - t[2] * A[1]),
                        my = A[4] - (t[2] * A[0] - t[0] * A[2]),
                        mz = A[5] - (t[0] * A[1] - t[1] * A[0]);
                out[idx] += (T)frames[3 * f + 2] * (w[0] * mx + w[1] * my + w[2] * mz);
            }
            if (par >= 0)
                for (int i = 0; i < 6; i++) acc[6 * par + i] += A[i];
        }
    }
}

#undef PFWD
#undef PBWD
#undef SQRT
#undef SIN
#undef COS
