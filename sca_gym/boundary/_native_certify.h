/* Certified segments for the planners' motion checks, in one call per segment (included by
 * _native.c): the algorithm of planners/motion.py's SegmentCertifier on the packed float64
 * weights of compiled.pack.
 *
 *   certify(q1, q2, params, ints, rows, margins, min_length) -> (valid, evaluations)
 *
 * margins: one per entry of rows (or one float for all): submodel rows[i] is certified
 * above margins[i].
 *
 * Along q(t) = q1 + t (q2 - q1) a piece [a, b] of length l is certified free when, for
 * every submodel k of rows, Gamma_k at its midpoint minus L_k l / 2 exceeds margin, where
 * L_k bounds |dGamma_k/ds| along the segment over the piece's bounding box (interval
 * propagation of the pre-activations, tanh' bounded over each interval, and of each
 * unit's rate along the segment as a signed interval). Pieces that are
 * not certified are bisected; a midpoint at or below the margin, or a piece shorter than
 * min_length that is still not certified, makes the segment invalid (never optimistic).
 * q1 is taken as checked, as OMPL's motion validators do. Double precision throughout,
 * plain loops over the input-major rows (GCC vectorises the inner ones).
 *
 * A submodel certified over a piece is certified over its halves (their boxes lie in
 * the piece's box, so the bound holds there too, and the Gamma they need is above the
 * margin by the same argument): each piece carries the mask of the submodels still to
 * certify, and its halves evaluate only those, usually one or two of the ten.
 *
 * Why native: the Python certifier paid ~0.3 ms a segment in small numpy calls, and OMPL's
 * path simplification asks for thousands of segments. */

#define CERTIFY_STACK 256
/* Gamma units by which a certificate must clear the margin: covers cert_tanh's error
 * (within 5e-16 of tanh) carried through the three layers */
#define CERTIFY_EPS 1e-9

/* tanh without libm: the [7/6] Pade approximant at v/16 and four doublings
 * tanh(2y) = 2t / (1 + t^2) carried as one fraction (the float64 algorithm of
 * compiled.py; within 5e-16 of tanh, odd and monotone); ~27 % faster pieces than libm's
 * tanh here (one-piece certificate 66 vs 91 us, arms preset, seven submodels). */
static inline double cert_tanh(double v) {
    const double y = fmin(fmax(v, -19.0), 19.0) * 0.0625, y2 = y * y, c = 1.0 / 135135.0;
    double p = c * y * (135135.0 + y2 * (17325.0 + y2 * (378.0 + y2)));
    double q = c * (135135.0 + y2 * (62370.0 + y2 * (3150.0 + 28.0 * y2)));
    for (int i = 0; i < 4; i++) {
        const double p2 = 2.0 * p * q;
        q = p * p + q * q;
        p = p2;
    }
    return p / q;
}

/* Gamma_k at c, the piece's midpoint, and over the piece (the box c +- r of its joints)
 * the bound L_k on |dGamma_k . u|, indexed like the networks' inputs z = [q, d] (J
 * joints, then the point distances). A distance is linearised along the piece, of
 * half-length h: at its midpoint its rate along u is u[i] (signed), its rate varies by
 * at most kappa[i] over the piece and departs from the tangent by at most r[i]; so the
 * first layer's range is |W1_q| r + |W1_d d'| h + |W1_d| r_d, its slope
 * |W1_q u + W1_d d'| + |W1_d| kappa. The correlated distances of one hand move
 * together: far tighter than bounding each one by its lever arms. Each unit's rate goes
 * to the next layer as a signed interval [v - vn, v + vn] (tanh' within [d_lo, d_hi]
 * times the pre-activation's rate), whose sums keep their cancellations: within the
 * bound sum |W| |rate| it replaces. */
static void certify_submodel(const double *p, const int64_t *iv, int k, const double *c,
                             const double *r, const double *u, const double *kappa,
                             double h_half, double *gamma, double *bound) {
    const int64_t J = iv[5];
    const int K = (int)iv[0], W = (int)iv[1], n1 = (int)iv[2], n2 = (int)iv[3],
              n3 = (int)iv[4];
    const int64_t *used = iv + 6 + K + (int64_t)k * W, rows = iv[6 + k];
    /* this submodel's own widths; the rows keep the padded strides n1, n2, n3 */
    const int64_t *lw = live_widths(iv + 6 + K + (int64_t)K * W) + 3 * k;
    const int m1 = (int)lw[0], m2 = (int)lw[1], m3 = (int)lw[2];
    const double *w1 = p, *b1 = w1 + (long)K * W * n1, *w2 = b1 + (long)K * n1,
                 *b2 = w2 + (long)K * n1 * n2, *w3 = b2 + (long)K * n2,
                 *b3 = w3 + (long)K * n2 * n3, *wo = b3 + (long)K * n3, *bo = wo + (long)K * n3;
    w1 += (long)k * W * n1, b1 += (long)k * n1, w2 += (long)k * n1 * n2;
    b2 += (long)k * n2, w3 += (long)k * n2 * n3, b3 += (long)k * n3, wo += (long)k * n3;
    /* v +- vn: the interval of each unit's rate along u over the piece (signed, so
     * that the next layer's sums keep their cancellations) */
    double h[MAX_WIDTH], zc[MAX_WIDTH], zr[MAX_WIDTH], v[MAX_WIDTH], hc[MAX_WIDTH],
        hr[MAX_WIDTH], h2[MAX_WIDTH], vn[MAX_WIDTH], v2[MAX_WIDTH];
    /* layer 1: the point (the box's centre c, the piece's midpoint), the box and the
     * direction at once; v the joints' part of the rate, zl the distances' */
    double zl[MAX_WIDTH];
    for (int o = 0; o < m1; o++) zc[o] = b1[o], zr[o] = 0.0, v[o] = 0.0, vn[o] = 0.0, zl[o] = 0.0;
    for (int t = 0; t < rows; t++) { /* past rows: padding, zero weights */
        const double ct = c[used[t]], rt = r[used[t]], ut = u[used[t]];
        const double *row = w1 + (long)t * n1;
        if (used[t] < J)
            for (int o = 0; o < m1; o++) {
                zc[o] += row[o] * ct;
                zr[o] += fabs(row[o]) * rt;
                v[o] += row[o] * ut;
            }
        else {
            const double kt = kappa[used[t]];
            for (int o = 0; o < m1; o++) {
                zc[o] += row[o] * ct;
                zr[o] += fabs(row[o]) * rt;
                zl[o] += row[o] * ut;
                vn[o] += fabs(row[o]) * kt;
            }
        }
    }
    for (int o = 0; o < m1; o++) zr[o] += fabs(zl[o]) * h_half, v[o] += zl[o], h[o] = zc[o];
    const int widths[3] = {m1, m2, m3}, strides[3] = {n1, n2, n3};
    const double *ws[2] = {w2, w3}, *bs[2] = {b2, b3};
    for (int layer = 0; layer < 3; layer++) {
        const int n = widths[layer];
        for (int o = 0; o < n; o++) {
            h[o] = cert_tanh(h[o]);
            const double lo = cert_tanh(zc[o] - zr[o]), hi = cert_tanh(zc[o] + zr[o]);
            /* tanh' <= 1 - tanh(z*)^2 at z* the interval's point nearest 0: tanh(z*) is
             * lo when the interval is above 0, hi below, 0 when it holds 0 */
            const double s = lo > 0.0 ? lo : hi < 0.0 ? hi : 0.0;
            hc[o] = 0.5 * (hi + lo), hr[o] = 0.5 * (hi - lo);
            /* the unit's rate tanh'(z) z' with tanh'(z) in [d_lo, d_hi] (its least at
             * the interval's end farthest from 0) and z' in [v - vn, v + vn] */
            const double d_hi = 1.0 - s * s, d_lo = 1.0 - fmax(lo * lo, hi * hi);
            const double a = v[o] - vn[o], b = v[o] + vn[o];
            const double r_lo = a >= 0.0 ? d_lo * a : d_hi * a,
                         r_hi = b >= 0.0 ? d_hi * b : d_lo * b;
            v[o] = 0.5 * (r_hi + r_lo), vn[o] = 0.5 * (r_hi - r_lo);
        }
        if (layer == 2) break;
        const int m = widths[layer + 1], ld = strides[layer + 1];
        const double *w = ws[layer], *b = bs[layer];
        double rn[MAX_WIDTH];
        for (int o = 0; o < m; o++) h2[o] = zc[o] = b[o], zr[o] = 0.0, v2[o] = 0.0, rn[o] = 0.0;
        for (int i = 0; i < n; i++) {
            const double *row = w + (long)i * ld;
            for (int o = 0; o < m; o++) {
                h2[o] += row[o] * h[i];
                zc[o] += row[o] * hc[i];
                zr[o] += fabs(row[o]) * hr[i];
                v2[o] += row[o] * v[i];
                rn[o] += fabs(row[o]) * vn[i];
            }
        }
        for (int o = 0; o < m; o++) h[o] = h2[o], v[o] = v2[o], vn[o] = rn[o];
    }
    double g = bo[k], rate = 0.0, L = 0.0;
    for (int i = 0; i < m3; i++) g += wo[i] * h[i], rate += wo[i] * v[i], L += fabs(wo[i]) * vn[i];
    L += fabs(rate);
    *gamma = g;
    *bound = L;
}

/* 1 certified, 0 not (a collided midpoint or a piece below min_length); *evaluations
 * counts the pieces looked at. -1 when the bisection would overflow its stack. */
static int certify_segment(const double *q1, const double *q2, const double *p,
                           const int64_t *iv, const int64_t *rows, int n_rows,
                           const double *margins, double min_length, long *evaluations) {
    const int J = (int)iv[5], K = (int)iv[0], W = (int)iv[1];
    const int64_t n1 = iv[2], n2 = iv[3], n3 = iv[4];
    /* the points stage (_native_points.h): z = [q, d(q)]; over a box of half-widths r a
     * distance moves at most (L r)_i, and along u at most (L |u|)_i per unit length */
    const int64_t *st = iv + 6 + K + (int64_t)K * W;
    const int O = (int)st[1], D = (int)st[4];
    const double *sp = p + K * (W * n1 + n1 + n1 * n2 + n2 + n2 * n3 + 2 * n3 + 1),
                 *lever = sp + 33 * st[2] + 3 * st[3];
    double delta[MAX_WIDTH], u[MAX_Z], c[MAX_Z], r[MAX_Z], kappa[MAX_Z];
    double g[O ? D : 1], curv[O ? D : 1], vel[O ? 3 * MAX_STAGE_POINTS : 1];
    double fr[O ? 12 * MAX_STAGE_FRAMES : 1], wax[O ? 3 * MAX_STAGE_FRAMES : 1],
        pts[O ? 3 * MAX_STAGE_POINTS : 1], ud[O ? 5 * MAX_Z : 1];
    signed char segment[O ? D : 1]; /* a distance between segments */
    int ends[O ? 4 * D : 1];        /* its four chain points, as stage point indices */
    double length = 0.0;
    for (int j = 0; j < J; j++) delta[j] = q2[j] - q1[j], length += delta[j] * delta[j];
    length = sqrt(length);
    for (int j = 0; j < J; j++) u[j] = length > 0.0 ? delta[j] / length : 0.0;
    /* Per distance i between points a and b: g, the bound on its rate along u, and curv,
     * on its points' accelerations. On a serial chain, with l_j >= |p - o_j| the lever
     * arms (non-increasing towards the point) and s = sum |u_j| over the chain's joints,
     * |d(w_j x (p - o_j))/ds| <= 2 s l_j, so |p''| <= 2 s sum_j |u_j| l_j = 2 s g_p; and
     * d'' <= |p_a'' - p_b''| + |p_a' - p_b'|^2 / d <= curv + g^2 / d. A distance
     * between segments is a least distance, with no second derivative where its closest
     * points jump: it is bounded by its rate alone (points.py, rate_bounds). */
    const int64_t *stc = st + 5, *stf = stc + 4 * st[0];
    const int64_t *sto = stf + 3 * st[2] + st[3];
    for (int o = 0; o < O; o++) {
        const int64_t *e = sto + 6 * o;
        double s_side[2] = {0.0, 0.0};
        signed char side_of[J]; /* 1: chain a, 2: chain b, 3: both */
        for (int j = 0; j < J; j++) side_of[j] = 0;
        for (int side = 0; side < 2; side++) {
            const int64_t *c = stc + 4 * e[1 + side];
            for (int64_t f = c[0]; f < c[0] + c[1]; f++) {
                const int64_t idx = stf[3 * f + 1];
                if (idx < 0 || side_of[idx] & (1 << side)) continue;
                side_of[idx] |= (signed char)(1 << side);
                s_side[side] += fabs(u[idx]);
            }
        }
        for (int64_t i = e[3] - J; i < e[3] - J + e[4]; i++) {
            const int64_t *pr = sto + 6 * O + 4 * i;
            segment[i] = pr[0] != pr[1] || pr[2] != pr[3];
            for (int k = 0; k < 4; k++) ends[4 * i + k] = (int)(stc[4 * e[1 + k / 2] + 2] + pr[k]);
            double ga = 0.0, gb = 0.0;
            g[i] = 0.0;
            for (int j = 0; j < J; j++) {
                const double l = lever[(long)i * J + j] * fabs(u[j]);
                g[i] += l;
                /* a joint on both chains: its lever sum counted on both sides */
                if (side_of[j] & 1) ga += l;
                if (side_of[j] & 2) gb += l;
            }
            curv[i] = 2.0 * (s_side[0] * ga + s_side[1] * gb);
        }
    }
    /* the rows whose networks read distances: a piece left with none of them open
     * skips the points stage */
    uint64_t reads = 0;
    for (int i = 0; i < n_rows; i++)
        for (int o = 0; o < O; o++)
            if (sto[6 * o] == rows[i]) reads |= (uint64_t)1 << i;
    double stack_a[CERTIFY_STACK], stack_b[CERTIFY_STACK];
    uint64_t stack_mask[CERTIFY_STACK];
    int top = 0;
    stack_a[0] = 0.0, stack_b[0] = 1.0, top = 1;
    stack_mask[0] = n_rows == 64 ? ~(uint64_t)0 : (((uint64_t)1 << n_rows) - 1); /* <= 64 */
    *evaluations = 0;
    while (top > 0) {
        top--;
        const double a = stack_a[top], b = stack_b[top], m = 0.5 * (a + b);
        const uint64_t mask = stack_mask[top];
        for (int j = 0; j < J; j++) {
            const double qa = q1[j] + a * delta[j], qb = q1[j] + b * delta[j];
            /* the box's centre is the midpoint: Gamma is evaluated there */
            c[j] = q1[j] + m * delta[j];
            r[j] = 0.5 * fabs(qb - qa) + 4e-16 * (fabs(qa) + fabs(qb));
        }
        const double half = 0.5 * (b - a) * length; /* the piece's half-length */
        if (mask & reads) { /* the distances at the midpoint into c[J ...] */
            points_forward_f64(c, J, st, sp, fr, wax, pts, ud, c);
            points_rates_f64(st, fr, wax, pts, ud, u, u + J, vel);
            for (int i = 0; i < D; i++) {
                /* the tangent, within r of the distance and kappa of its rate; or, where
                 * that is wider (the piece reaches d = 0, or the curvature bound
                 * outgrows the rate's), by its rate alone (a distance between segments
                 * always: points.py). |d'| is at most the closest points' relative
                 * speed, at most the largest of its ends' at the piece's midpoint (the
                 * relative velocity is bilinear in s, t) plus curv per unit length
                 * (their accelerations), and at most g everywhere. */
                const double dmin = c[J + i] - g[i] * half;
                const double kap = dmin > 1e-9 ? curv[i] + g[i] * g[i] / dmin : 1e30;
                if (segment[i] || kap * half >= g[i]) {
                    double speed = 0.0;
                    for (int ka = 0; ka < 2; ka++)
                        for (int kb = 2; kb < 4; kb++) {
                            const double *va = vel + 3 * ends[4 * i + ka],
                                         *vb = vel + 3 * ends[4 * i + kb];
                            const double dx = va[0] - vb[0], dy = va[1] - vb[1], dz = va[2] - vb[2];
                            speed = fmax(speed, sqrt(dx * dx + dy * dy + dz * dz));
                        }
                    const double rate = fmin(g[i], speed + curv[i] * half),
                                 mean = fmin(g[i], speed + 0.5 * curv[i] * half);
                    u[J + i] = 0.0, r[J + i] = mean * half, kappa[J + i] = rate;
                    continue;
                }
                r[J + i] = 0.5 * kap * half * half, kappa[J + i] = kap * half;
            }
        }
        ++*evaluations;
        const double piece = (b - a) * length;
        uint64_t open = 0; /* the submodels this piece does not certify */
        for (int i = 0; i < n_rows; i++) {
            if (!(mask >> i & 1)) continue; /* certified over a parent piece */
            double gamma, bound;
            certify_submodel(p, iv, (int)rows[i], c, r, u, kappa, half, &gamma, &bound);
            if (!(gamma > margins[i])) return 0; /* NaN never passes */
            if (!(gamma - 0.5 * piece * bound > margins[i] + CERTIFY_EPS))
                open |= (uint64_t)1 << i;
        }
        if (!open) continue;
        if (piece < min_length) return 0;
        if (top + 2 > CERTIFY_STACK) return -1;
        stack_a[top] = m, stack_b[top] = b, stack_mask[top] = open, top++; /* [a, m] first */
        stack_a[top] = a, stack_b[top] = m, stack_mask[top] = open, top++;
    }
    return 1;
}

static PyObject *py_certify(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError,
                        "certify(q1, q2, params, ints, rows, margins, min_length) takes 7 "
                        "arguments");
        return NULL;
    }
    const int type = packed_weights(args[2], args[3], 1);
    if (!type) return NULL;
    if (type != NPY_FLOAT64) {
        PyErr_SetString(PyExc_TypeError, "certify takes float64 packed weights");
        return NULL;
    }
    const int64_t *iv = (const int64_t *)PyArray_DATA((PyArrayObject *)args[3]);
    const double min_length = PyFloat_AsDouble(args[6]);
    if (PyErr_Occurred()) return NULL;
    if (!(min_length > 0.0) || !isfinite(min_length)) {
        PyErr_SetString(PyExc_ValueError, "min_length must be > 0 and finite");
        return NULL;
    }
    PyArrayObject *q1 = (PyArrayObject *)PyArray_FROM_OTF(args[0], NPY_FLOAT64,
                                                          NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    PyArrayObject *q2 = (PyArrayObject *)PyArray_FROM_OTF(args[1], NPY_FLOAT64,
                                                          NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    PyArrayObject *rows = (PyArrayObject *)PyArray_FROM_OTF(args[4], NPY_INT64,
                                                            NPY_ARRAY_IN_ARRAY);
    PyArrayObject *margins = (PyArrayObject *)PyArray_FROM_OTF(
        args[5], NPY_FLOAT64, NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
    double margin_buffer[MAX_WIDTH];
    PyObject *out = NULL;
    if (q1 == NULL || q2 == NULL || rows == NULL || margins == NULL) goto done;
    if (PyArray_NDIM(q1) != 1 || PyArray_DIM(q1, 0) != iv[5] || PyArray_NDIM(q2) != 1 ||
        PyArray_DIM(q2, 0) != iv[5] || PyArray_NDIM(rows) != 1) {
        PyErr_Format(PyExc_ValueError, "q1 and q2 must have shape (%lld,) and rows be 1-D",
                     (long long)iv[5]);
        goto done;
    }
    const double *a = PyArray_DATA(q1), *b = PyArray_DATA(q2);
    for (int64_t j = 0; j < iv[5]; j++)
        if (!isfinite(a[j]) || !isfinite(b[j])) {
            PyErr_SetString(PyExc_ValueError, "q1 or q2 contains NaN or inf");
            goto done;
        }
    const int64_t *rv = PyArray_DATA(rows);
    const int n_rows = (int)PyArray_DIM(rows, 0);
    for (int i = 0; i < n_rows; i++)
        if (rv[i] < 0 || rv[i] >= iv[0]) {
            PyErr_Format(PyExc_ValueError, "rows must be submodel indices below %lld",
                         (long long)iv[0]);
            goto done;
        }
    const npy_intp n_margins = PyArray_SIZE(margins);
    if (PyArray_NDIM(margins) > 1 || (n_margins != 1 && n_margins != n_rows) ||
        n_rows > 64) {
        PyErr_SetString(PyExc_ValueError, "margins must be one float or one per row, and "
                                          "rows at most 64 submodels");
        goto done;
    }
    const double *mv = PyArray_DATA(margins);
    for (int i = 0; i < n_rows; i++) {
        margin_buffer[i] = mv[n_margins == 1 ? 0 : i];
        if (!isfinite(margin_buffer[i])) {
            PyErr_SetString(PyExc_ValueError, "margins must be finite");
            goto done;
        }
    }
    long evaluations = 0;
    int status;
    const double *params = PyArray_DATA((PyArrayObject *)args[2]);
    Py_BEGIN_ALLOW_THREADS
    status = certify_segment(a, b, params, iv, rv, n_rows, margin_buffer, min_length,
                             &evaluations);
    Py_END_ALLOW_THREADS
    if (status < 0) {
        PyErr_SetString(PyExc_ValueError, "segment too long for min_length (bisection "
                                          "deeper than the certifier's stack)");
        goto done;
    }
    out = Py_BuildValue("(Nl)", PyBool_FromLong(status), evaluations);
done:
    Py_XDECREF(q1);
    Py_XDECREF(q2);
    Py_XDECREF(rows);
    Py_XDECREF(margins);
    return out;
}
