/* The points stage of the single-posture kernel, for one precision (included by
 * _native_kernel.h with T and SUF defined): z = [q, d(q)] for the networks that read
 * point distances, and the chain rule back to q (the algorithm of points.py).
 *
 * Packed by compiled.pack after the used-joint table (ints) and after the weights
 * (params); every packing carries the header, with O = 0 when no network reads points:
 *   ints:   C, O, F, P, D; chains C x 4 (frame start, frame count, point start, point
 *           count); frames F x 3 (parent frame or -1, q index or -1, sign +-1); points
 *           P (frame); outputs O x 6 (fused output k, chain a, chain b, z offset, pairs,
 *           first pair); pairs D x 4 (a0, a1 of chain a, b0, b1 of chain b, chain-local: the
 *           segments a0-a1 and b0-b1, a point pair as a0 = a1, b0 = b1).
 *   params: frames F x 33 (A, B, C row-major 3 x 3 with the link's rotation from its
 *           parent A + sin(theta) B + (1 - cos(theta)) C, the origin's translation, the
 *           axis in the parent frame); points P x 3 (metres, in their frame); the lever bounds
 *           D x J, |dd_i/dq_j| <= L_ij (points.py), for the certifier.
 * A chain's frames and points are contiguous, its frames a path (each one's parent the
 * one before it, the first a root) and its points sorted by frame. */

#define PFWD CAT(points_forward, SUF)
#define PBWD CAT(points_backward, SUF)
#define SQRT CAT(sqrt, SUF)
#define SINCOS CAT(sincos_all, SUF)
#define PDIFF CAT(pair_differences, SUF)
#define CLOSEST CAT(closest_points, SUF)
#define CLAMP01 CAT(clamp01, SUF)

INLINE T SQRT(T v) { return sizeof(T) == 4 ? sqrtf((float)v) : sqrt((double)v); }

/* sin and cos of q[0 .. J): once per call, not once per chain link (the chains share
 * joints, and a libm call costs ~15 ns). float32: x reduced to [-pi, pi], then the
 * Taylor series to degree 17 / 18 (within ~3e-7 there, as the float32 tanh); float64:
 * libm, as the float64 checks against finite differences need. */
INLINE void SINCOS(const T *q, int J, T *restrict s, T *restrict c) {
    if (sizeof(T) == 8) {
        for (int j = 0; j < J; j++) s[j] = (T)sin((double)q[j]), c[j] = (T)cos((double)q[j]);
        return;
    }
    for (int j = 0; j < J; j++) {
        /* round to nearest by the 1.5 2^23 shift (roundf is a libm call) */
        const T k = (q[j] * (T)0.15915494309189535 + (T)12582912.0) - (T)12582912.0;
        const T x = (q[j] - k * (T)6.28125) - k * (T)1.9353071795864769e-3, x2 = x * x;
        s[j] = x * ((T)1.0 + x2 * ((T)-1.0 / 6 + x2 * ((T)1.0 / 120 + x2 * ((T)-1.0 / 5040 +
               x2 * ((T)1.0 / 362880 + x2 * ((T)-1.0 / 39916800 + x2 * ((T)1.0 / 6227020800.0 +
               x2 * ((T)-1.0 / 1307674368000.0 + x2 * (T)(1.0 / 355687428096000.0)))))))));
        c[j] = (T)1.0 + x2 * ((T)-0.5 + x2 * ((T)1.0 / 24 + x2 * ((T)-1.0 / 720 +
               x2 * ((T)1.0 / 40320 + x2 * ((T)-1.0 / 3628800 + x2 * ((T)1.0 / 479001600.0 +
               x2 * ((T)-1.0 / 87178291200.0 + x2 * ((T)1.0 / 20922789888000.0 +
               x2 * (T)(-1.0 / 6402373705728000.0)))))))));
    }
}

INLINE T CLAMP01(T v) { return v < (T)0 ? (T)0 : v > (T)1 ? (T)1 : v; }

/* s, t of the closest points a0 + s u, b0 + t w of m segment pairs (r = a0 - b0; SoA,
 * x y z blocks of stride ld), into so, to: the algorithm of
 * link_points.segment_distances (Ericson 5.1.9) as selects, so that the loop runs in
 * vector lanes. */
INLINE void CLOSEST(int m, int ld, const T *restrict u, const T *restrict w,
                    const T *restrict r, T *restrict so, T *restrict to) {
    const T tiny = (T)1e-12;
    for (int k = 0; k < m; k++) {
        const T ux = u[k], uy = u[ld + k], uz = u[2 * ld + k], wx = w[k], wy = w[ld + k],
                wz = w[2 * ld + k], rx = r[k], ry = r[ld + k], rz = r[2 * ld + k];
        const T a = ux * ux + uy * uy + uz * uz, e = wx * wx + wy * wy + wz * wz;
        const T b = ux * wx + uy * wy + uz * wz, c = ux * rx + uy * ry + uz * rz;
        const T f = wx * rx + wy * ry + wz * rz, den = a * e - b * b;
        const T ae = a * e > tiny ? a * e : tiny;
        const int general = den > tiny * ae, a_ok = a > tiny, e_ok = e > tiny;
        const T ia = (T)1 / (a_ok ? a : (T)1), ie = (T)1 / (e_ok ? e : (T)1);
        T s = general ? CLAMP01((b * f - c * e) / (general ? den : (T)1)) : (T)0;
        const T s_b0 = a_ok ? CLAMP01(-c * ia) : (T)0, s_b1 = a_ok ? CLAMP01((b - c) * ia) : (T)0;
        s = e_ok ? s : s_b0; /* b a point */
        s = a_ok ? s : (T)0; /* a a point */
        const T t = e_ok ? (b * s + f) * ie : (T)0;
        /* t clamped to an end of b: s nearest that end */
        so[k] = t < (T)0 ? s_b0 : t > (T)1 ? s_b1 : s;
        to[k] = CLAMP01(t);
    }
}

/* v_a(s) - v_b(t) of every distance of every output, in order (x, y, z into dx, dy, dz;
 * D long), for per-point vectors v (P x 3: positions, velocities), with v_a(s) = v_a0 +
 * s (v_a1 - v_a0) and v_b(t) likewise. solve: s and t of the closest points of the
 * positions v into sv, tv (the segment pairs gathered for one vector pass of CLOSEST);
 * else read from there (the closest points' velocities: the derivative of a least
 * distance at fixed s, t). A point pair has s = t = 0 and no arithmetic besides.
 * Returns D. */
INLINE int PDIFF(const int64_t *restrict st, const T *restrict v, T *restrict dx,
                 T *restrict dy, T *restrict dz, T *restrict sv, T *restrict tv, int solve) {
    const int C = (int)st[0], O = (int)st[1], F = (int)st[2], P = (int)st[3], D = (int)st[4];
    const int64_t *chains = st + 5, *outs = st + 5 + 4 * C + 3 * F + P, *pairs = outs + 6 * O;
    const int ld = solve ? D : 0; /* u = a1 - a0, w = b1 - b0, r = a0 - b0 (SoA) */
    T u[3 * ld + 1], w[3 * ld + 1], r[3 * ld + 1];
    int at[ld + 1], m = 0, n = 0;
    for (int o = 0; o < O; o++) {
        const int64_t *e = outs + 6 * o, *pr = pairs + 4 * e[5];
        const T *va = v + 3 * chains[4 * e[1] + 2], *vb = v + 3 * chains[4 * e[2] + 2];
        for (int i = 0; i < e[4]; i++, n++) {
            const int64_t *x = pr + 4 * i;
            const T *a = va + 3 * x[0], *b = vb + 3 * x[2];
            if (x[0] == x[1] && x[2] == x[3]) {
                if (solve) sv[n] = tv[n] = 0;
                dx[n] = a[0] - b[0], dy[n] = a[1] - b[1], dz[n] = a[2] - b[2];
                continue;
            }
            const T *a1 = va + 3 * x[1], *b1 = vb + 3 * x[3];
            if (solve) {
                for (int c = 0; c < 3; c++)
                    u[c * ld + m] = a1[c] - a[c], w[c * ld + m] = b1[c] - b[c],
                    r[c * ld + m] = a[c] - b[c];
                at[m++] = n;
                continue;
            }
            const T s = sv[n], t = tv[n];
            dx[n] = a[0] + s * (a1[0] - a[0]) - b[0] - t * (b1[0] - b[0]);
            dy[n] = a[1] + s * (a1[1] - a[1]) - b[1] - t * (b1[1] - b[1]);
            dz[n] = a[2] + s * (a1[2] - a[2]) - b[2] - t * (b1[2] - b[2]);
        }
    }
    if (m) {
        T s[m], t[m];
        CLOSEST(m, ld, u, w, r, s, t);
        for (int k = 0; k < m; k++) {
            const int i = at[k];
            sv[i] = s[k], tv[i] = t[k];
            dx[i] = r[k] + s[k] * u[k] - t[k] * w[k];
            dy[i] = r[ld + k] + s[k] * u[ld + k] - t[k] * w[ld + k];
            dz[i] = r[2 * ld + k] + s[k] * u[2 * ld + k] - t[k] * w[2 * ld + k];
        }
    }
    return n;
}

/* World poses fr (F x 12: rotation rows, translation), world joint axes wax (F x 3),
 * world points pts (P x 3), the distances into z[J ...], their unit vectors (from b(t)
 * to a(s)) and closest points into ud (x, y, z, s, t blocks of D). */
INLINE void PFWD(const T *q, int J, const int64_t *restrict st, const T *restrict sp,
                 T *restrict fr, T *restrict wax, T *restrict pts, T *restrict ud, T *z) {
    const int C = (int)st[0], F = (int)st[2], P = (int)st[3];
    const int64_t *frames = st + 5 + 4 * C, *pframe = frames + 3 * F;
    const T *org = sp, *loc = sp + 33 * F;
    T sq[J], cq[J];
    SINCOS(q, J, sq, cq);
    for (int f = 0; f < F; f++) {
        const int64_t par = frames[3 * f], idx = frames[3 * f + 1];
        const T *o = org + 33 * f;
        T M[9];
        if (idx >= 0) {
            const T s = (T)frames[3 * f + 2] * sq[idx], c1 = (T)1.0 - cq[idx];
            for (int i = 0; i < 9; i++) M[i] = o[i] + s * o[9 + i] + c1 * o[18 + i];
        } else {
            for (int i = 0; i < 9; i++) M[i] = o[i];
        }
        T *out = fr + 12 * f, *w = wax + 3 * f;
        if (par < 0) {
            for (int i = 0; i < 9; i++) out[i] = M[i];
            for (int i = 0; i < 3; i++) out[9 + i] = o[27 + i], w[i] = o[30 + i];
            continue;
        }
        const T *p = fr + 12 * par;
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++)
                out[3 * i + j] = p[3 * i] * M[j] + p[3 * i + 1] * M[3 + j] + p[3 * i + 2] * M[6 + j];
            out[9 + i] = p[3 * i] * o[27] + p[3 * i + 1] * o[28] + p[3 * i + 2] * o[29] + p[9 + i];
            w[i] = p[3 * i] * o[30] + p[3 * i + 1] * o[31] + p[3 * i + 2] * o[32];
        }
    }
    for (int p = 0; p < P; p++) {
        const T *f = fr + 12 * pframe[p], *l = loc + 3 * p;
        for (int i = 0; i < 3; i++)
            pts[3 * p + i] = f[3 * i] * l[0] + f[3 * i + 1] * l[1] + f[3 * i + 2] * l[2] + f[9 + i];
    }
    /* the pairs' coordinates gathered first (structure of arrays), so that the
     * distances, their square roots and divisions run as vector loops */
    T ax[st[4] + 1], ay[st[4] + 1], az[st[4] + 1];
    const int n = PDIFF(st, pts, ax, ay, az, ud + 3 * st[4], ud + 4 * st[4], 1);
    /* outputs lie in z in order (compiled.pack), so z[J + n] is distance n */
    T *restrict d = z + J, *restrict ux = ud, *restrict uy = ud + n, *restrict uz = ud + 2 * n;
    for (int i = 0; i < n; i++) {
        const T r = SQRT(ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]);
        const T inv = (T)1.0 / (r > (T)1e-12 ? r : (T)1e-12);
        d[i] = r, ux[i] = ax[i] * inv, uy[i] = ay[i] * inv, uz[i] = az[i] * inv;
    }
}

/* Adds dGamma_k/dq of output o's distances (their gradient g) into out (J,): forces
 * g u on the closest points, split onto the segments' ends, then w . (M - o x F) at each
 * joint, distal links first. force: 6 P scratch (the two chains' point forces). */
INLINE void PBWD(const int64_t *restrict st, const T *restrict fr, const T *restrict wax,
                 const T *restrict pts, const T *restrict ud, int J, int o,
                 const T *restrict g, T *restrict out, T *restrict force) {
    const int C = (int)st[0], O = (int)st[1], F = (int)st[2], P = (int)st[3];
    const int64_t *chains = st + 5, *frames = st + 5 + 4 * C, *pframe = frames + 3 * F,
                  *e = pframe + P + 6 * o, *pr = pframe + P + 6 * O + 4 * e[5];
    const int64_t *ca = chains + 4 * e[1], *cb = chains + 4 * e[2];
    const int64_t D = st[4], first = e[3] - J;
    const T *ux = ud + first, *uy = ud + D + first, *uz = ud + 2 * D + first,
            *sv = ud + 3 * D + first, *tv = ud + 4 * D + first;
    T *fa = force, *fb = force + 3 * ca[3];
    for (int i = 0; i < 3 * (ca[3] + cb[3]); i++) force[i] = 0;
    for (int i = 0; i < e[4]; i++) {
        const T fx = g[i] * ux[i], fy = g[i] * uy[i], fz = g[i] * uz[i];
        const int64_t *x = pr + 4 * i;
        T *A = fa + 3 * x[0], *B = fb + 3 * x[2];
        if (x[0] == x[1] && x[2] == x[3]) {
            A[0] += fx, A[1] += fy, A[2] += fz, B[0] -= fx, B[1] -= fy, B[2] -= fz;
            continue;
        }
        T *A1 = fa + 3 * x[1], *B1 = fb + 3 * x[3];
        const T s = sv[i], t = tv[i], s0 = (T)1 - s, t0 = (T)1 - t;
        A[0] += s0 * fx, A[1] += s0 * fy, A[2] += s0 * fz;
        A1[0] += s * fx, A1[1] += s * fy, A1[2] += s * fz;
        B[0] -= t0 * fx, B[1] -= t0 * fy, B[2] -= t0 * fz;
        B1[0] -= t * fx, B1[1] -= t * fy, B1[2] -= t * fz;
    }
    /* a chain is a path (each link's parent the one before) with its points sorted by
     * link (compiled.pack): F and M are running sums from the distal end */
    for (int side = 0; side < 2; side++) {
        const int64_t *c = side ? cb : ca;
        const T *fp = side ? fb : fa;
        T Fx = 0, Fy = 0, Fz = 0, Mx = 0, My = 0, Mz = 0;
        int64_t i = c[2] + c[3] - 1;
        for (int64_t f = c[0] + c[1] - 1; f >= c[0]; f--) {
            for (; i >= c[2] && pframe[i] == f; i--) {
                const T *p = pts + 3 * i, *q = fp + 3 * (i - c[2]);
                Fx += q[0], Fy += q[1], Fz += q[2];
                Mx += p[1] * q[2] - p[2] * q[1], My += p[2] * q[0] - p[0] * q[2];
                Mz += p[0] * q[1] - p[1] * q[0];
            }
            const int64_t idx = frames[3 * f + 1];
            if (idx < 0) continue;
            const T *w = wax + 3 * f, *t = fr + 12 * f + 9;
            const T mx = Mx - (t[1] * Fz - t[2] * Fy), my = My - (t[2] * Fx - t[0] * Fz),
                    mz = Mz - (t[0] * Fy - t[1] * Fx);
            out[idx] += (T)frames[3 * f + 2] * (w[0] * mx + w[1] * my + w[2] * mz);
        }
    }
}

/* The distances' rates dd (D,) along the joint velocity u (J,) at the posture of the
 * last forward pass: frame angular and origin velocities down each chain, then
 * v_p = v_o + w x (p - o) and dd_i = u_i . (v_a - v_b) (the certifier's slopes). */
INLINE void CAT(points_rates, SUF)(const int64_t *restrict st, const T *restrict fr,
                                   const T *restrict wax, const T *restrict pts,
                                   const T *restrict ud, const T *restrict u, T *restrict dd,
                                   T *restrict vel) {
    const int C = (int)st[0], F = (int)st[2];
    const int64_t *chains = st + 5, *frames = st + 5 + 4 * C, *pframe = frames + 3 * F;
    const int64_t D = st[4];
    for (int c = 0; c < C; c++) {
        const int64_t *e = chains + 4 * c;
        T w[3] = {0, 0, 0}, v[3] = {0, 0, 0}, o[3] = {0, 0, 0}, om[F > 0 ? 3 * F : 1];
        T vo[F > 0 ? 3 * F : 1];
        for (int64_t f = e[0]; f < e[0] + e[1]; f++) {
            const T *t = fr + 12 * f + 9;
            if (f > e[0]) /* the origin moves with the parent's angular velocity */
                for (int i = 0; i < 3; i++) {
                    const int a = (i + 1) % 3, b = (i + 2) % 3;
                    v[i] += w[a] * (t[b] - o[b]) - w[b] * (t[a] - o[a]);
                }
            const int64_t idx = frames[3 * f + 1];
            if (idx >= 0)
                for (int i = 0; i < 3; i++) w[i] += (T)frames[3 * f + 2] * u[idx] * wax[3 * f + i];
            for (int i = 0; i < 3; i++) o[i] = t[i], om[3 * f + i] = w[i], vo[3 * f + i] = v[i];
        }
        for (int64_t i = e[2]; i < e[2] + e[3]; i++) {
            const int64_t f = pframe[i];
            const T *p = pts + 3 * i, *t = fr + 12 * f + 9, *wf = om + 3 * f;
            for (int k = 0; k < 3; k++) {
                const int a = (k + 1) % 3, b = (k + 2) % 3;
                vel[3 * i + k] = vo[3 * f + k] + wf[a] * (p[b] - t[b]) - wf[b] * (p[a] - t[a]);
            }
        }
    }
    T vx[D + 1], vy[D + 1], vz[D + 1];
    const int n = PDIFF(st, vel, vx, vy, vz, (T *)ud + 3 * D, (T *)ud + 4 * D, 0);
    for (int i = 0; i < n; i++) dd[i] = ud[i] * vx[i] + ud[D + i] * vy[i] + ud[2 * D + i] * vz[i];
}

#undef PFWD
#undef PBWD
#undef SQRT
#undef SINCOS
#undef PDIFF
#undef CLOSEST
#undef CLAMP01
