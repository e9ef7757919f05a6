/* usblcal.correct._linepass: the line-method estimator's per-fix work on a line, in compiled loops.
 *
 * The numpy path (correct/course.line_geometry, estimate/line.line_moments, the closed-form
 * start and refraction.geometry_check) makes a dozen passes over each line's fixes, each
 * through arrays as long as the line. Here one line is done in two loops over its fixes,
 * block by block (NB fixes at a time, the blocks' arrays in the first-level cache):
 *
 * attitude(): per fix the sines and cosines of heading, pitch and roll (the polynomial of
 *   frames.sincos_deg, operation for operation: the same doubles), the body -> n matrix
 *   (frames.attitude2C_nb9's formulas, entry-major into C9), the transceiver position
 *   p + C_nb l (into p3, (3, N)), a copy of the attitude when asked; the sums for the
 *   centroid of the track (about the first fix, so large grid coordinates lose nothing) and
 *   the closed-form start's sum of r g^T over every k-th fix (g = C_nb^T (T - p) - l,
 *   line.LineMethodEstimator.start_). Then, over the stored track, the centred scatter of the
 *   horizontal track and its covariances with time (geometry.principal_axis; Python takes
 *   the 2 x 2 eigenvector).
 * course(): given the course, per fix the body -> course matrix A = Rz(theta) C_nb (into
 *   A9, or with A9 None only block by block, for the moments), the cross-track e and heave
 *   w, the extents of the track along and across its axis, the refraction geometry check's
 *   counts, sums and extremes, and the line method's moments: the sums of the 29 features (X block
 *   A_x. (x) r, Z block, e, w, Y block), of e and w times the Y features, and of the pair
 *   products that give the symmetric part of the second moments (see "moments" below;
 *   Python takes the covariances from them, line.moments_of_sums).
 * moments(): the moments alone, from a line's stored A9, e, w and its fixes.
 * stats(): the iterations' five quadratic forms of the moments at one misalignment.
 *
 * Arrays come through the buffer protocol (numpy; no numpy headers), contiguous float64;
 * the loops run with the GIL released. Build flags: -ffp-contract=off (no fused
 * multiply-adds, so the doubles are those of numpy's separate products and sums) and
 * -fno-math-errno (sqrt of lanes vectorises; its argument is never negative).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define NB 64      /* fixes per block */
#define NL 4       /* lanes of the accumulators (independent partial sums, vectorisable) */

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
/* the same code compiled twice, for the machine's wide vectors when it has them: the lanes
 * are explicit, so either version gives the same doubles */
#define CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CLONES
#endif

#if defined(_MSC_VER) && !defined(restrict)
#define restrict __restrict
#endif

#if defined(__GNUC__)
#define ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE inline
#endif

/* explicit vector lanes where the compiler has GCC's vector extensions (GCC, clang), else
 * plain loops; -DLINEPASS_SCALAR builds the plain loops with those compilers too (to test
 * that path: the same doubles where said, the sums to their last units) */
#if defined(__GNUC__) && !defined(LINEPASS_SCALAR)
#define LANES 1
#else
#define LANES 0
#endif

/* fdlibm's __kernel_sin coefficients, as frames._S */
static const double S0 = -1.66666666666666324348e-01, S1 = 8.33333333332248946124e-03,
                    S2 = -1.98412698298579493134e-04, S3 = 2.75573137070700676789e-06,
                    S4 = -2.50507602534068634195e-08, S5 = 1.58969099521155010221e-10;
static const double ROUND = 6755399441055744.0; /* 1.5 * 2^52: x + ROUND - ROUND rounds half to even */

/* frames.sincos_deg up to the cosine, for doubles or lanes of them: k = rint(a / 90) (to
 * nearest, ties to even, as numpy.rint), r = (a - 90 k) in radians, p = sin r (the polynomial,
 * Horner, in frames._sincos_kernel's order) */
#define SIN_REDUCED(a, k, r, z, p)                                                                                    \
    do {                                                                                                              \
        k = (a * (1.0 / 90.0) + ROUND) - ROUND;                                                                       \
        r = k * -90.0;                                                                                                \
        r += a;                                                                                                       \
        r *= M_PI / 180.0;                                                                                            \
        z = r * r;                                                                                                    \
        p = z * S5;                                                                                                   \
        p += S4, p *= z, p += S3, p *= z, p += S2, p *= z, p += S1, p *= z, p += S0, p *= z;                          \
        p *= r;                                                                                                       \
        p += r;                                                                                                       \
    } while (0)

/* (sin, cos) of a in degrees, as frames.sincos_deg gives them for an array whose angles are
 * all finite and at most 1e9 degrees (its operations in its order) */
static ALWAYS_INLINE void sincos_deg(double a, double *s_out, double *c_out) {
    double k, r, z, p, s, c, sa, ca;
    long q;
    SIN_REDUCED(a, k, r, z, p);
    s = p;
    c = sqrt(1.0 - p * p);
    q = (long)k & 3;
    sa = (q & 1) ? c : s;
    ca = (q & 1) ? s : c;
    *s_out = (q & 2) ? -sa : sa;
    *c_out = (q == 1 || q == 2) ? -ca : ca;
}

/* whether frames.sincos_deg takes the polynomial for the array a (N): every angle finite and at
 * most 1e9 degrees (else it takes the library's sine and cosine for the whole array) */
static int polynomial_ok(const double *a, Py_ssize_t n) {
    Py_ssize_t i;
    int ok = 1;
    for (i = 0; i < n; i++) ok &= fabs(a[i]) <= 1e9;
    return ok;
}

#if LANES
#if !defined(__clang__)
/* the lanes never cross a call (every function taking them is inlined): no ABI to keep */
#pragma GCC diagnostic ignored "-Wpsabi"
#endif
typedef double lanes __attribute__((vector_size(NL * sizeof(double))));
typedef long long lmask __attribute__((vector_size(NL * sizeof(double))));
static ALWAYS_INLINE lanes load4(const double *p) {
    lanes x;
    memcpy(&x, p, sizeof x);
    return x;
}
static ALWAYS_INLINE void store4(double *p, lanes x) { memcpy(p, &x, sizeof x); }
/* m ? a : b, lane by lane (m: a comparison's lanes, all bits set or none) */
#define SELECT4(m, a, b) ((lanes)(((lmask)(a) & (m)) | ((lmask)(b) & ~(m))))
typedef unsigned long long ubits __attribute__((vector_size(NL * sizeof(double))));
/* sincos_deg of NL angles, the same operations lane by lane (so the same doubles), for three
 * sets of NL angles a[0..3) at once: their chains of dependent operations interleaved, so
 * that the processor overlaps them.
 * The quadrant q = k mod 4 is read off the rounding's bits: a * (1/90) + ROUND holds
 * 2^51 + k in its fraction field, so its two lowest bits are k mod 4 (for any sign of k).
 * (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s) for q = 0 .. 3: where the NL angles share
 * one quadrant (pitch and roll, and mostly a line's heading) it is taken as a whole; else
 * lane by lane, the swap by a mask and the signs by their bit. */
static ALWAYS_INLINE void sincos4x3(const lanes a[3], lanes s_out[3], lanes c_out[3]) {
    static const double horner[5] = {S4, S3, S2, S1, S0}; /* p = z S5, then p += S, p *= z for each */
    lanes kr[3], r[3], z[3], p[3], c[3];
    ubits q[3];
    int j, l, h;
#pragma GCC unroll 3
    for (j = 0; j < 3; j++) { /* r = (a - 90 k) in radians, k = rint(a / 90), q = k mod 4 */
        kr[j] = a[j] * (1.0 / 90.0) + ROUND;
        q[j] = (ubits)kr[j] & 3;
        r[j] = (kr[j] - ROUND) * -90.0;
    }
#pragma GCC unroll 3
    for (j = 0; j < 3; j++) r[j] += a[j], r[j] *= M_PI / 180.0, z[j] = r[j] * r[j], p[j] = z[j] * S5;
#pragma GCC unroll 5
    for (h = 0; h < 5; h++) {
#pragma GCC unroll 3
        for (j = 0; j < 3; j++) p[j] += horner[h], p[j] *= z[j];
    }
#pragma GCC unroll 3
    for (j = 0; j < 3; j++) p[j] *= r[j], p[j] += r[j], c[j] = 1.0 - p[j] * p[j];
#pragma GCC unroll 3
    for (j = 0; j < 3; j++)
        for (l = 0; l < NL; l++) c[j][l] = sqrt(c[j][l]);
#pragma GCC unroll 3
    for (j = 0; j < 3; j++) {
        const ubits qj = q[j];
        if (qj[0] == qj[1] && qj[0] == qj[2] && qj[0] == qj[3]) {
            switch (qj[0]) {
            case 0: s_out[j] = p[j], c_out[j] = c[j]; break;
            case 1: s_out[j] = c[j], c_out[j] = -p[j]; break;
            case 2: s_out[j] = -p[j], c_out[j] = -c[j]; break;
            default: s_out[j] = -c[j], c_out[j] = p[j]; break;
            }
        } else {
            const lmask odd = -(lmask)(qj & 1); /* all bits set where q is odd */
            const ubits s_sign = (qj & 2) << 62, c_sign = ((qj ^ (qj >> 1)) & 1) << 63;
            const lanes sa = SELECT4(odd, c[j], p[j]), ca = SELECT4(odd, p[j], c[j]);
            s_out[j] = (lanes)((ubits)sa ^ s_sign);
            c_out[j] = (lanes)((ubits)ca ^ c_sign);
        }
    }
}
#endif

/* sincos_deg of a[0 .. m), m <= NB, into s and c (NB long; past m: those of 0), one angle
 * at a time: as numpy.sin, numpy.cos of numpy.deg2rad(a) where poly is 0, else the polynomial */
static ALWAYS_INLINE void sincos_block(const double *a, Py_ssize_t m, int poly, double *s, double *c) {
    Py_ssize_t i;
    if (!poly) {
        for (i = 0; i < NB; i++) {
            const double r = (i < m ? a[i] : 0.0) * (M_PI / 180.0);
            s[i] = sin(r);
            c[i] = cos(r);
        }
        return;
    }
    for (i = 0; i < NB; i++) sincos_deg(i < m ? a[i] : 0.0, s + i, c + i);
}

/* sincos_block of three angle arrays a[0..3) (heading, pitch, roll), into s[j] and c[j] */
static ALWAYS_INLINE void sincos_blocks(const double *const a[3], Py_ssize_t m, const int poly[3], double *const s[3],
                                        double *const c[3]) {
#if LANES
    if (poly[0] && poly[1] && poly[2]) {
        double buf[3][NB];
        Py_ssize_t i;
        int j;
        for (j = 0; j < 3; j++) {
            memcpy(buf[j], a[j], (size_t)m * sizeof(double));
            for (i = m; i < NB; i++) buf[j][i] = 0.0;
        }
        for (i = 0; i < NB; i += NL) {
            lanes av[3], sv[3], cv[3];
            for (j = 0; j < 3; j++) av[j] = load4(buf[j] + i);
            sincos4x3(av, sv, cv);
            for (j = 0; j < 3; j++) store4(s[j] + i, sv[j]), store4(c[j] + i, cv[j]);
        }
        return;
    }
#endif
    sincos_block(a[0], m, poly[0], s[0], c[0]);
    sincos_block(a[1], m, poly[1], s[1], c[1]);
    sincos_block(a[2], m, poly[2], s[2], c[2]);
}

/* ---------------------------------------------------------------- buffers */

typedef struct {
    Py_buffer b[12];
    int n;
} Bufs;

static void release(Bufs *B) {
    int i;
    for (i = 0; i < B->n; i++) PyBuffer_Release(&B->b[i]);
    B->n = 0;
}

/* a C-contiguous float64 buffer of exactly count items (writable when asked) */
static double *get(Bufs *B, PyObject *o, Py_ssize_t count, int writable, const char *name) {
    Py_buffer *v = &B->b[B->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, v, flags) < 0) return NULL;
    B->n++;
    if (v->itemsize != 8 || (v->format && strcmp(v->format, "d") != 0)) {
        PyErr_Format(PyExc_TypeError, "%s: float64 items expected", name);
        return NULL;
    }
    if (v->len != count * 8) {
        PyErr_Format(PyExc_ValueError, "%s: %zd items, %zd expected", name, v->len / 8, count);
        return NULL;
    }
    return (double *)v->buf;
}

static PyObject *tuple_of(const double *v, int k) {
    int i;
    PyObject *res = PyTuple_New(k);
    if (!res) return NULL;
    for (i = 0; i < k; i++) {
        PyObject *x = PyFloat_FromDouble(v[i]);
        if (!x) {
            Py_DECREF(res);
            return NULL;
        }
        PyTuple_SET_ITEM(res, i, x);
    }
    return res;
}

/* ---------------------------------------------------------------- attitude */

typedef struct {
    const double *h, *pt, *rl, *p, *t, *r; /* heading, pitch, roll (N); p_n, r_t (N, 3); time (N) */
    double *C9, *p3, *keep;                /* out: (9, N), (3, N); a copy of heading, pitch, roll (3, N) or NULL */
    double lever[3], T[3];
    Py_ssize_t n, kstep;
    double out[17]; /* B (3), Sxx, Sxy, Syy, Sxt, Syt, H (9, row-major: sum r_a g_b) */
} Att;

CLONES static void attitude_loop(Att *A) {
    const Py_ssize_t n = A->n;
    const double l0 = A->lever[0], l1 = A->lever[1], l2 = A->lever[2];
    const int lever = l0 != 0.0 || l1 != 0.0 || l2 != 0.0;
    double *C9 = A->C9, *p3 = A->p3;
    double sp[3] = {0, 0, 0}, st = 0.0, H[9] = {0};
    double p0[3] = {0, 0, 0}, t0 = A->t[0], B[3], tm, Sxx = 0, Sxy = 0, Syy = 0, Sxt = 0, Syt = 0;
    Py_ssize_t i0, i, a, b, sample = 0;
    const int poly[3] = {polynomial_ok(A->h, n), polynomial_ok(A->pt, n), polynomial_ok(A->rl, n)};
    for (i0 = 0; i0 < n; i0 += NB) {
        const Py_ssize_t i1 = i0 + NB < n ? i0 + NB : n;
        double bsp[3] = {0, 0, 0}, bst = 0.0;
        double sh[NB], ch[NB], sx[NB], cx[NB], sy[NB], cy[NB], Ct[9][NB], pt[3][NB];
        const Py_ssize_t m = i1 - i0;
        const int full = m == NB; /* a whole block goes straight into C9 and p3, the last one through Ct, pt */
        double *restrict Cb[9], *restrict pb[3];
        Py_ssize_t j;
        for (a = 0; a < 9; a++) Cb[a] = full ? C9 + a * n + i0 : Ct[a];
        for (a = 0; a < 3; a++) pb[a] = full ? p3 + a * n + i0 : pt[a];
        {
            const double *const ang[3] = {A->h + i0, A->pt + i0, A->rl + i0};
            double *const so[3] = {sh, sx, sy}, *const co[3] = {ch, cx, cy};
            sincos_blocks(ang, i1 - i0, poly, so, co);
        }
        if (A->keep) {
            memcpy(A->keep + i0, A->h + i0, (size_t)m * sizeof(double));
            memcpy(A->keep + n + i0, A->pt + i0, (size_t)m * sizeof(double));
            memcpy(A->keep + 2 * n + i0, A->rl + i0, (size_t)m * sizeof(double));
        }
        j = 0;
#if LANES
        for (; j < NB; j += NL) { /* frames.attitude2C_nb9, its operations in its order, lane by lane */
            const lanes vsh = load4(sh + j), vch = load4(ch + j), vsx = load4(sx + j), vcx = load4(cx + j);
            const lanes vsy = load4(sy + j), vcy = load4(cy + j);
            const lanes sz = -vsh, sxsy = vsx * vsy, sxcy = vsx * vcy;
            store4(Cb[0] + j, vch * vcy - sz * sxsy);
            store4(Cb[1] + j, vsh * vcx);
            store4(Cb[2] + j, vch * vsy + sz * sxcy);
            store4(Cb[3] + j, sz * vcy + vch * sxsy);
            store4(Cb[4] + j, vch * vcx);
            store4(Cb[5] + j, sz * vsy - vch * sxcy);
            store4(Cb[6] + j, -(vcx * vsy));
            store4(Cb[7] + j, vsx);
            store4(Cb[8] + j, vcx * vcy);
        }
#endif
        for (; j < NB; j++) { /* frames.attitude2C_nb9, its operations in its order */
            const double sz = -sh[j], sxsy = sx[j] * sy[j], sxcy = sx[j] * cy[j];
            Cb[0][j] = ch[j] * cy[j] - sz * sxsy;
            Cb[1][j] = sh[j] * cx[j];
            Cb[2][j] = ch[j] * sy[j] + sz * sxcy;
            Cb[3][j] = sz * cy[j] + ch[j] * sxsy;
            Cb[4][j] = ch[j] * cx[j];
            Cb[5][j] = sz * sy[j] - ch[j] * sxcy;
            Cb[6][j] = -(cx[j] * sy[j]);
            Cb[7][j] = sx[j];
            Cb[8][j] = cx[j] * cy[j];
        }
        if (!full)
            for (a = 0; a < 9; a++) memcpy(C9 + a * n + i0, Cb[a], (size_t)m * sizeof(double));
        for (j = 0; j < m; j++)
            for (a = 0; a < 3; a++) pb[a][j] = A->p[3 * (i0 + j) + a];
        if (lever) /* the transceiver: p + C_nb l */
            for (a = 0; a < 3; a++) {
                double *restrict q = pb[a];
                const double *restrict c0 = Cb[3 * a], *restrict c1 = Cb[3 * a + 1], *restrict c2 = Cb[3 * a + 2];
                j = 0;
#if LANES
                for (; j + NL <= m; j += NL)
                    store4(q + j, load4(q + j) + ((l0 * load4(c0 + j) + l1 * load4(c1 + j)) + l2 * load4(c2 + j)));
#endif
                for (; j < m; j++) q[j] += (l0 * c0[j] + l1 * c1[j]) + l2 * c2[j];
            }
        if (!full)
            for (a = 0; a < 3; a++) memcpy(p3 + a * n + i0, pb[a], (size_t)m * sizeof(double));
        if (i0 == 0) p0[0] = pb[0][0], p0[1] = pb[1][0], p0[2] = pb[2][0];
        j = 0;
#if LANES
        { /* the block's sums about the first fix, in NL lanes */
            const lanes zero = {0.0, 0.0, 0.0, 0.0};
            lanes v0 = zero, v1 = zero, v2 = zero, vt = zero;
            for (; j + NL <= m; j += NL) {
                v0 += load4(pb[0] + j) - p0[0];
                v1 += load4(pb[1] + j) - p0[1];
                v2 += load4(pb[2] + j) - p0[2];
                vt += load4(A->t + i0 + j) - t0;
            }
            bsp[0] = (v0[0] + v0[1]) + (v0[2] + v0[3]);
            bsp[1] = (v1[0] + v1[1]) + (v1[2] + v1[3]);
            bsp[2] = (v2[0] + v2[1]) + (v2[2] + v2[3]);
            bst = (vt[0] + vt[1]) + (vt[2] + vt[3]);
        }
#endif
        for (; j < m; j++) {
            for (a = 0; a < 3; a++) bsp[a] += pb[a][j] - p0[a];
            bst += A->t[i0 + j] - t0;
        }
        for (; A->r && sample < i0 + m; sample += A->kstep) { /* the closed form's sample, every kstep-th fix */
            const Py_ssize_t jj = sample - i0;
            double d[3], g[3];
            for (a = 0; a < 3; a++) d[a] = A->T[a] - A->p[3 * sample + a];
            for (b = 0; b < 3; b++) g[b] = (Cb[b][jj] * d[0] + Cb[3 + b][jj] * d[1] + Cb[6 + b][jj] * d[2]) - A->lever[b];
            for (a = 0; a < 3; a++) /* H += r g^T */
                for (b = 0; b < 3; b++) H[3 * a + b] += A->r[3 * sample + a] * g[b];
        }
        for (a = 0; a < 3; a++) sp[a] += bsp[a];
        st += bst;
    }
    for (a = 0; a < 3; a++) B[a] = p0[a] + sp[a] / (double)n;
    tm = t0 + st / (double)n;
    i = 0;
#if LANES
    { /* centred scatter of the horizontal track, and with time: in NL lanes, then the rest */
        const lanes zero = {0.0, 0.0, 0.0, 0.0};
        lanes vxx = zero, vxy = zero, vyy = zero, vxt = zero, vyt = zero;
        for (; i + NL <= n; i += NL) {
            const lanes x = load4(p3 + i) - B[0], y = load4(p3 + n + i) - B[1], dt = load4(A->t + i) - tm;
            vxx += x * x;
            vxy += x * y;
            vyy += y * y;
            vxt += x * dt;
            vyt += y * dt;
        }
        Sxx = (vxx[0] + vxx[1]) + (vxx[2] + vxx[3]);
        Sxy = (vxy[0] + vxy[1]) + (vxy[2] + vxy[3]);
        Syy = (vyy[0] + vyy[1]) + (vyy[2] + vyy[3]);
        Sxt = (vxt[0] + vxt[1]) + (vxt[2] + vxt[3]);
        Syt = (vyt[0] + vyt[1]) + (vyt[2] + vyt[3]);
    }
#endif
    for (; i < n; i++) { /* centred scatter of the horizontal track, and with time */
        const double x = p3[i] - B[0], y = p3[n + i] - B[1], dt = A->t[i] - tm;
        Sxx += x * x;
        Sxy += x * y;
        Syy += y * y;
        Sxt += x * dt;
        Syt += y * dt;
    }
    A->out[0] = B[0], A->out[1] = B[1], A->out[2] = B[2];
    A->out[3] = Sxx, A->out[4] = Sxy, A->out[5] = Syy, A->out[6] = Sxt, A->out[7] = Syt;
    for (a = 0; a < 9; a++) A->out[8 + a] = H[a];
}

static PyObject *attitude(PyObject *self, PyObject *args) {
    PyObject *oh, *opt, *orl, *op, *ot, *orr, *oC9, *op3, *okeep = Py_None;
    Att A;
    Bufs B = {.n = 0};
    (void)self;
    A.r = NULL;
    A.keep = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOO(ddd)(ddd)nOO|O", &oh, &opt, &orl, &op, &ot, &orr, &A.lever[0], &A.lever[1],
                          &A.lever[2], &A.T[0], &A.T[1], &A.T[2], &A.kstep, &oC9, &op3, &okeep))
        return NULL;
    if (PyObject_GetBuffer(oh, &B.b[0], PyBUF_C_CONTIGUOUS) < 0) return NULL;
    A.n = B.b[0].len / 8;
    PyBuffer_Release(&B.b[0]);
    if (A.n < 1 || A.kstep < 1) {
        PyErr_SetString(PyExc_ValueError, "attitude: at least one fix and a step of at least 1 are needed");
        return NULL;
    }
    if (!(A.h = get(&B, oh, A.n, 0, "heading")) || !(A.pt = get(&B, opt, A.n, 0, "pitch")) ||
        !(A.rl = get(&B, orl, A.n, 0, "roll")) || !(A.p = get(&B, op, 3 * A.n, 0, "p_n")) ||
        !(A.t = get(&B, ot, A.n, 0, "time")) || (orr != Py_None && !(A.r = get(&B, orr, 3 * A.n, 0, "r_t"))) ||
        !(A.C9 = get(&B, oC9, 9 * A.n, 1, "C9")) || !(A.p3 = get(&B, op3, 3 * A.n, 1, "p3")) ||
        (okeep != Py_None && !(A.keep = get(&B, okeep, 3 * A.n, 1, "attitude copy")))) {
        release(&B);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS attitude_loop(&A);
    Py_END_ALLOW_THREADS release(&B);
    return tuple_of(A.out, 17);
}

/* ---------------------------------------------------------------- moments */

/* Of a line, with A_x, A_y, A_z the rows of a fix's body -> course matrix A = Rz(theta) C_nb
 * (frame c: x starboard of the course, y along it, z up), r its fix (frame t), e and w its
 * offsets in c (sums over the line's fixes):
 *   the 29 feature sums: X_bk = A_x[b] r_k (entry 3 b + k), Z_bk, e, w, Y_bk (NS, in that order);
 *   e Y_bk and w Y_bk (9 each);
 *   for each pair p = {b, b'} (b <= b', PAIRS) and q = {k, k'}: with r_k r_k' and
 *     X with Y: A_x[b] A_y[b'] + A_x[b'] A_y[b] (b < b'), A_x[b] A_y[b] (b = b');
 *     Y with Y: A_y[b] A_y[b'];  Z with Y: as X with Y;
 *   the sum of their product (U, 3 x 6 x 6).
 * The second moments an iteration needs are symmetric forms in the entries of C_bt: the sum of
 * X Y is sum over (b, k), (b', k') of A_x[b] A_y[b'] r_k r_k' C_bk C_b'k', and only the part of
 * its kernel symmetric in (b, k) <-> (b', k') counts, which depends on the pairs {b, b'} and
 * {k, k'} alone: 36 sums for each of X Y, Y Y and Z Y instead of 81, 45 and 81 (Python makes
 * the covariances of them, line.moments_of_sums). */
#define NS 29    /* feature sums */
#define NPAIR 6  /* unordered pairs of 0..2: 00 01 02 11 12 22 */
#define NU (3 * NPAIR) /* pair rows: X with Y, Y with Y, Z with Y */
#define M_SIZE (NS + 18 + NU * NPAIR) /* moments out: sums, e Y and w Y, U */

static const int PAIRS[NPAIR][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};

#if LANES
typedef lanes acc_t; /* lane l sums the fixes i = l (mod NL) */
#else
typedef double acc_t[NL];
#endif

typedef struct {
    acc_t s[NS], ey[9], wy[9], u[NU][NPAIR];
} Acc;

/* one block of NB fixes (zeros past the line's end: they add nothing) into the sums P. A: the
 * block's rows A_x (0-2), A_y (3-5), A_z (6-8), NB long each; rT, e, w: the fixes, offsets */
static ALWAYS_INLINE void block_moments(const double *const A[9], double rT[3][NB], const double *e,
                                        const double *w, Acc *P) {
    double U[NU][NB], RR[NPAIR][NB];
    int b, k, p, q, i;
#if !LANES
    int l;
#endif
    for (p = 0; p < NPAIR; p++) { /* the pair rows */
        const int b0 = PAIRS[p][0], b1 = PAIRS[p][1];
        const double *restrict x0 = A[b0], *restrict x1 = A[b1], *restrict y0 = A[3 + b0], *restrict y1 = A[3 + b1];
        const double *restrict z0 = A[6 + b0], *restrict z1 = A[6 + b1];
        const double *restrict r0 = rT[b0], *restrict r1 = rT[b1];
        if (b0 == b1)
            for (i = 0; i < NB; i++) U[p][i] = x0[i] * y0[i], U[12 + p][i] = z0[i] * y0[i];
        else
            for (i = 0; i < NB; i++)
                U[p][i] = x0[i] * y1[i] + x1[i] * y0[i], U[12 + p][i] = z0[i] * y1[i] + z1[i] * y0[i];
        for (i = 0; i < NB; i++) U[6 + p][i] = y0[i] * y1[i], RR[p][i] = r0[i] * r1[i];
    }
#if LANES
    for (b = 0; b < 3; b++) /* the feature sums, e Y and w Y */
        for (k = 0; k < 3; k++) {
            const int j = 3 * b + k;
            lanes sx = P->s[j], sz = P->s[9 + j], sy = P->s[20 + j], ey = P->ey[j], wy = P->wy[j];
            for (i = 0; i < NB; i += NL) {
                const lanes rk = load4(rT[k] + i), y = load4(A[3 + b] + i) * rk;
                sx += load4(A[b] + i) * rk;
                sz += load4(A[6 + b] + i) * rk;
                sy += y;
                ey += load4(e + i) * y;
                wy += load4(w + i) * y;
            }
            P->s[j] = sx, P->s[9 + j] = sz, P->s[20 + j] = sy, P->ey[j] = ey, P->wy[j] = wy;
        }
    {
        lanes se = P->s[18], sw = P->s[19];
        for (i = 0; i < NB; i += NL) se += load4(e + i), sw += load4(w + i);
        P->s[18] = se, P->s[19] = sw;
    }
    for (p = 0; p < NU; p += 2) { /* U: two pair rows at a time with the six r r rows */
        lanes a0[NPAIR], a1[NPAIR];
#pragma GCC unroll 6
        for (q = 0; q < NPAIR; q++) a0[q] = P->u[p][q], a1[q] = P->u[p + 1][q];
        for (i = 0; i < NB; i += NL) {
            const lanes f0 = load4(U[p] + i), f1 = load4(U[p + 1] + i);
#pragma GCC unroll 6
            for (q = 0; q < NPAIR; q++) {
                const lanes rr = load4(RR[q] + i);
                a0[q] += f0 * rr;
                a1[q] += f1 * rr;
            }
        }
#pragma GCC unroll 6
        for (q = 0; q < NPAIR; q++) P->u[p][q] = a0[q], P->u[p + 1][q] = a1[q];
    }
#else /* the same loops over plain arrays of NL partial sums (a compiler may vectorise them) */
    for (b = 0; b < 3; b++)
        for (k = 0; k < 3; k++) {
            const int j = 3 * b + k;
            for (i = 0; i < NB; i += NL)
                for (l = 0; l < NL; l++) {
                    const double rk = rT[k][i + l], y = A[3 + b][i + l] * rk;
                    P->s[j][l] += A[b][i + l] * rk;
                    P->s[9 + j][l] += A[6 + b][i + l] * rk;
                    P->s[20 + j][l] += y;
                    P->ey[j][l] += e[i + l] * y;
                    P->wy[j][l] += w[i + l] * y;
                }
        }
    for (i = 0; i < NB; i += NL)
        for (l = 0; l < NL; l++) P->s[18][l] += e[i + l], P->s[19][l] += w[i + l];
    for (p = 0; p < NU; p++) {
        double acc[NPAIR][NL];
        memcpy(acc, P->u[p], sizeof acc);
        for (i = 0; i < NB; i += NL)
            for (q = 0; q < NPAIR; q++)
                for (l = 0; l < NL; l++) acc[q][l] += U[p][i + l] * RR[q][i + l];
        memcpy(P->u[p], acc, sizeof acc);
    }
#endif
}

/* the lanes of every sum added, into M (M_SIZE) */
static void moments_out(const Acc *P, double *M) {
    const acc_t *v = (const acc_t *)P;
    int j;
    for (j = 0; j < M_SIZE; j++) M[j] = (v[j][0] + v[j][1]) + (v[j][2] + v[j][3]);
}

/* one row of a block (m of NB fixes) with zeros past m, as the moments read it: the row itself
 * where the block is whole, else a copy in own */
static ALWAYS_INLINE const double *padded_row(const double *v, int m, double own[NB]) {
    if (m == NB) return v;
    memcpy(own, v, (size_t)m * sizeof(double));
    memset(own + m, 0, (size_t)(NB - m) * sizeof(double));
    return own;
}

/* the block's nine rows of A, src[0..9), padded_row by padded_row */
static ALWAYS_INLINE void block_rows(const double *const src[9], int m, double own[9][NB], const double *rows[9]) {
    int a;
    for (a = 0; a < 9; a++) rows[a] = padded_row(src[a], m, own[a]);
}

/* the block's fixes r (row-major, m of them) into rT (3 x NB), with zeros past m */
static ALWAYS_INLINE void fixes_block(const double *r, int m, double rT[3][NB]) {
    int j, k;
    for (j = 0; j < m; j++)
        for (k = 0; k < 3; k++) rT[k][j] = r[3 * j + k];
    for (k = 0; k < 3; k++)
        for (j = m; j < NB; j++) rT[k][j] = 0.0;
}

typedef struct {
    const double *C9, *p3, *r; /* C9, p3, r (or NULL: no moments) */
    double *A9, *e, *w, *M;
    double B0, B1, zm, u0, u1, c, s, xc0, xc1, yc0, yc1, T0, T1, d;
    Py_ssize_t n;
    double out[10]; /* smin, smax, amin, amax, n_past, sT_max, sT_min, n_port, across_sum, max_off2 */
} Course;

/* the running extremes, counts and sum of course() over the line: NL lanes of partial results
 * (fixes in groups of NL) and the scalars (the rest), combined at the end (extremes_done);
 * extremes and counts come out the same in any order, the sum to its last units */
typedef struct {
    double smin, smax, amin, amax, sTmax, sTmin, asum, off2;
    Py_ssize_t npast, nport;
#if LANES
    lanes vsmin, vsmax, vamin, vamax, vsTmax, vsTmin, vasum, voff2;
    lmask vnpast, vnport; /* minus the counts (a true comparison's lane is -1) */
#endif
} Extremes;

static void extremes_init(Extremes *X) {
    X->smin = X->amin = X->sTmin = INFINITY;
    X->smax = X->amax = X->sTmax = -INFINITY;
    X->asum = X->off2 = 0.0;
    X->npast = X->nport = 0;
#if LANES
    {
        const lanes inf = {INFINITY, INFINITY, INFINITY, INFINITY}, zero = {0.0, 0.0, 0.0, 0.0};
        const lmask none = {0, 0, 0, 0};
        X->vsmin = X->vamin = X->vsTmin = inf;
        X->vsmax = X->vamax = X->vsTmax = -inf;
        X->vasum = X->voff2 = zero;
        X->vnpast = X->vnport = none;
    }
#endif
}

static void extremes_done(Extremes *X) {
#if LANES
    int l;
    for (l = 0; l < NL; l++) {
        X->smin = X->vsmin[l] < X->smin ? X->vsmin[l] : X->smin;
        X->smax = X->vsmax[l] > X->smax ? X->vsmax[l] : X->smax;
        X->amin = X->vamin[l] < X->amin ? X->vamin[l] : X->amin;
        X->amax = X->vamax[l] > X->amax ? X->vamax[l] : X->amax;
        X->sTmax = X->vsTmax[l] > X->sTmax ? X->vsTmax[l] : X->sTmax;
        X->sTmin = X->vsTmin[l] < X->sTmin ? X->vsTmin[l] : X->sTmin;
        X->off2 = X->voff2[l] > X->off2 ? X->voff2[l] : X->off2;
        X->npast -= (Py_ssize_t)X->vnpast[l];
        X->nport -= (Py_ssize_t)X->vnport[l];
    }
    X->asum += (X->vasum[0] + X->vasum[1]) + (X->vasum[2] + X->vasum[3]);
#else
    (void)X;
#endif
}

/* A's X and Y rows (Rz(theta) of C's X and Y rows c0, c1) of a block's m fixes, as
 * frames.rot_z_compose9: x = cos c0 - sin c1, y = sin c0 + cos c1 */
static ALWAYS_INLINE void rot_rows(const double *restrict c0, const double *restrict c1, double cth, double sth,
                                   int m, double *restrict x, double *restrict y) {
    int j = 0;
#if LANES
    for (; j + NL <= m; j += NL) {
        const lanes a = load4(c0 + j), b = load4(c1 + j);
        store4(x + j, cth * a - sth * b);
        store4(y + j, sth * a + cth * b);
    }
#endif
    for (; j < m; j++) {
        x[j] = cth * c0[j] - sth * c1[j];
        y[j] = sth * c0[j] + cth * c1[j];
    }
}

/* the cross-track e and the heave w of a block's m fixes (course.line_geometry), and into X
 * the track's extents along and across its axis and the refraction geometry check's counts,
 * sum and extremes */
static ALWAYS_INLINE void track_block(const double *restrict x0, const double *restrict y0, const double *restrict z0,
                                      const Course *K, int m, double *restrict e, double *restrict w, Extremes *X) {
    const double B0 = K->B0, B1 = K->B1, zm = K->zm, xc0 = K->xc0, xc1 = K->xc1, u0 = K->u0, u1 = K->u1, mu0 = -K->u0;
    const double T0 = K->T0, T1 = K->T1, yc0 = K->yc0, yc1 = K->yc1, d = K->d;
    int j = 0;
#if LANES
    const lanes zero = {0.0, 0.0, 0.0, 0.0};
    for (; j + NL <= m; j += NL) {
        const lanes xv = load4(x0 + j), yv = load4(y0 + j), zv = load4(z0 + j);
        const lanes x = xv - B0, y = yv - B1;
        lanes ej = x * xc0;
        ej += y * xc1;
        store4(e + j, ej);
        store4(w + j, zv - zm);
        {
            const lanes s = x * u0 + y * u1, t = x * u1 + y * mu0; /* the principal axis' extents */
            const lanes across = -(ej + d);                        /* the refraction geometry check's */
            const lanes dx = xv - T0, dy = yv - T1;
            const lanes sT = dx * yc0 + dy * yc1, o2 = dx * dx + dy * dy;
            X->vsmin = SELECT4(s < X->vsmin, s, X->vsmin);
            X->vsmax = SELECT4(s > X->vsmax, s, X->vsmax);
            X->vamin = SELECT4(t < X->vamin, t, X->vamin);
            X->vamax = SELECT4(t > X->vamax, t, X->vamax);
            X->vnport += across < zero;
            X->vasum += across;
            X->vnpast += sT > zero;
            X->vsTmax = SELECT4(sT > X->vsTmax, sT, X->vsTmax);
            X->vsTmin = SELECT4(sT < X->vsTmin, sT, X->vsTmin);
            X->voff2 = SELECT4(o2 > X->voff2, o2, X->voff2);
        }
    }
#endif
    for (; j < m; j++) {
        const double x = x0[j] - B0, y = y0[j] - B1;
        double ej = x * xc0;
        ej += y * xc1;
        e[j] = ej;
        w[j] = z0[j] - zm;
        {
            const double s = x * u0 + y * u1, t = x * u1 + y * mu0;
            const double across = -(ej + d);
            const double dx = x0[j] - T0, dy = y0[j] - T1;
            const double sT = dx * yc0 + dy * yc1, o2 = dx * dx + dy * dy;
            X->smin = s < X->smin ? s : X->smin;
            X->smax = s > X->smax ? s : X->smax;
            X->amin = t < X->amin ? t : X->amin;
            X->amax = t > X->amax ? t : X->amax;
            X->nport += across < 0.0;
            X->asum += across;
            X->npast += sT > 0.0;
            X->sTmax = sT > X->sTmax ? sT : X->sTmax;
            X->sTmin = sT < X->sTmin ? sT : X->sTmin;
            X->off2 = o2 > X->off2 ? o2 : X->off2;
        }
    }
}

CLONES static void course_loop(Course *K) {
    const Py_ssize_t n = K->n;
    const double *C9 = K->C9, *p3 = K->p3, *r = K->r;
    const double cth = K->c, sth = K->s;
    double rT[3][NB], Aown[6][NB], pad[9][NB], eo[NB], wo[NB];
    Acc P;
    Extremes X;
    Py_ssize_t i0;
    int a;
    extremes_init(&X);
    memset(&P, 0, sizeof P);
    for (i0 = 0; i0 < n; i0 += NB) {
        const int m = (int)(i0 + NB < n ? NB : n - i0);
        const double *x0 = p3 + i0, *y0 = p3 + n + i0, *z0 = p3 + 2 * n + i0;
        double *e = K->e + i0, *w = K->w + i0;
        const double *Ab[9], *rows[9]; /* this block's A: in A9, or (A9 not asked for) the block's own buffer */
        for (a = 0; a < 3; a++) { /* A = Rz(theta) C_nb, as frames.rot_z_compose9 (its Z row is C's) */
            double *ax = K->A9 ? K->A9 + a * n + i0 : Aown[a], *ay_ = K->A9 ? K->A9 + (3 + a) * n + i0 : Aown[3 + a];
            rot_rows(C9 + a * n + i0, C9 + (3 + a) * n + i0, cth, sth, m, ax, ay_);
            Ab[a] = ax, Ab[3 + a] = ay_, Ab[6 + a] = C9 + (6 + a) * n + i0;
            if (K->A9) memcpy(K->A9 + (6 + a) * n + i0, Ab[6 + a], (size_t)m * sizeof(double));
        }
        track_block(x0, y0, z0, K, m, e, w, &X);
        if (!r) continue;
        fixes_block(r + 3 * i0, m, rT);
        block_rows(Ab, m, pad, rows);
        block_moments(rows, rT, padded_row(e, m, eo), padded_row(w, m, wo), &P);
    }
    if (r) moments_out(&P, K->M);
    extremes_done(&X);
    K->out[0] = X.smin, K->out[1] = X.smax, K->out[2] = X.amin, K->out[3] = X.amax;
    K->out[4] = (double)X.npast, K->out[5] = X.sTmax, K->out[6] = X.sTmin, K->out[7] = (double)X.nport;
    K->out[8] = X.asum, K->out[9] = X.off2;
}

/* the moments of a line from its A9 (entry-major), e, w and fixes r (row-major) */
CLONES static void moments_loop(const double *A9, const double *e, const double *w, const double *r, Py_ssize_t n,
                                double *M) {
    double rT[3][NB], pad[9][NB], eo[NB], wo[NB];
    Acc P;
    Py_ssize_t i0;
    int a;
    memset(&P, 0, sizeof P);
    for (i0 = 0; i0 < n; i0 += NB) {
        const int m = (int)(i0 + NB < n ? NB : n - i0);
        const double *src[9], *rows[9];
        for (a = 0; a < 9; a++) src[a] = A9 + a * n + i0;
        fixes_block(r + 3 * i0, m, rT);
        block_rows(src, m, pad, rows);
        block_moments(rows, rT, padded_row(e + i0, m, eo), padded_row(w + i0, m, wo), &P);
    }
    moments_out(&P, M);
}

static PyObject *course(PyObject *self, PyObject *args) {
    PyObject *oC9, *op3, *orr, *oA9, *oe, *ow, *oM;
    Course K;
    Bufs B = {.n = 0};
    Py_ssize_t n;
    (void)self;
    if (!PyArg_ParseTuple(args, "nOOO(dddddddddddddd)OOOO", &n, &oC9, &op3, &orr, &K.B0, &K.B1, &K.zm, &K.u0, &K.u1,
                          &K.c, &K.s, &K.xc0, &K.xc1, &K.yc0, &K.yc1, &K.T0, &K.T1, &K.d, &oA9, &oe, &ow, &oM))
        return NULL;
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "course: at least one fix is needed");
        return NULL;
    }
    K.n = n;
    K.r = NULL;
    K.M = NULL;
    K.A9 = NULL;
    if (!(K.C9 = get(&B, oC9, 9 * n, 0, "C9")) || !(K.p3 = get(&B, op3, 3 * n, 0, "p3")) ||
        (orr != Py_None && !(K.r = get(&B, orr, 3 * n, 0, "r_t"))) ||
        (oA9 != Py_None && !(K.A9 = get(&B, oA9, 9 * n, 1, "A9"))) ||
        !(K.e = get(&B, oe, n, 1, "e")) || !(K.w = get(&B, ow, n, 1, "w")) ||
        (orr != Py_None && !(K.M = get(&B, oM, M_SIZE, 1, "M")))) {
        release(&B);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS course_loop(&K);
    Py_END_ALLOW_THREADS release(&B);
    return tuple_of(K.out, 10);
}

static PyObject *moments(PyObject *self, PyObject *args) {
    PyObject *oA9, *oe, *ow, *orr, *oM;
    Bufs B = {.n = 0};
    const double *A9, *e, *w, *r;
    double *M;
    Py_ssize_t n;
    (void)self;
    if (!PyArg_ParseTuple(args, "nOOOOO", &n, &oA9, &oe, &ow, &orr, &oM)) return NULL;
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "moments: at least one fix is needed");
        return NULL;
    }
    if (!(A9 = get(&B, oA9, 9 * n, 0, "A9")) || !(e = get(&B, oe, n, 0, "e")) || !(w = get(&B, ow, n, 0, "w")) ||
        !(r = get(&B, orr, 3 * n, 0, "r_t")) || !(M = get(&B, oM, M_SIZE, 1, "M"))) {
        release(&B);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS moments_loop(A9, e, w, r, n, M);
    Py_END_ALLOW_THREADS release(&B);
    Py_RETURN_NONE;
}

/* stats(Q, alpha, beta, gamma) -> the five quadratic forms u^T Q_l u of line.LineMoments, u the
 * entries of C_bt = Rz(alpha) Rx(beta) Ry(gamma) (radians; frames' formula) and 1 */
static PyObject *stats(PyObject *self, PyObject *args) {
    PyObject *oQ;
    Bufs B = {.n = 0};
    const double *Q;
    double al, be, ga, u[10], out[5];
    int l, i, j;
    (void)self;
    if (!PyArg_ParseTuple(args, "Oddd", &oQ, &al, &be, &ga)) return NULL;
    if (!(Q = get(&B, oQ, 500, 0, "Q"))) {
        release(&B);
        return NULL;
    }
    {
        const double cz = cos(al), sz = sin(al), cx = cos(be), sx = sin(be), cy = cos(ga), sy = sin(ga);
        u[0] = cz * cy - sz * sx * sy, u[1] = -sz * cx, u[2] = cz * sy + sz * sx * cy;
        u[3] = sz * cy + cz * sx * sy, u[4] = cz * cx, u[5] = sz * sy - cz * sx * cy;
        u[6] = -cx * sy, u[7] = sx, u[8] = cx * cy, u[9] = 1.0;
    }
    for (l = 0; l < 5; l++) {
        double acc = 0.0;
        for (i = 0; i < 10; i++) {
            double row = 0.0;
            for (j = 0; j < 10; j++) row += Q[(l * 10 + i) * 10 + j] * u[j];
            acc += row * u[i];
        }
        out[l] = acc;
    }
    release(&B);
    return tuple_of(out, 5);
}

static PyMethodDef methods[] = {
    {"attitude", attitude, METH_VARARGS,
     "attitude(heading, pitch, roll, p_n, time, r_t or None, lever, T, kstep, C9, p3[, keep]) -> (B_E, B_N, B_U, "
     "Sxx, Sxy, Syy, Sxt, Syt, H (9)): the body -> n matrices into C9 (9, N) and the transceiver track into p3 "
     "(3, N), and a copy of heading, pitch and roll into keep (3, N) when given; the centroid of the track, its "
     "centred scatter and covariances with time, and (r_t given) the closed-form start's sum of r g^T over every "
     "kstep-th fix"},
    {"course", course, METH_VARARGS,
     "course(n, C9, p3, r_t or None, (B_E, B_N, z_mean, u_E, u_N, cos, sin, xc_E, xc_N, yc_E, yc_N, T_E, T_N, "
     "d), A9, e, w, M) -> (s min, s max, across min, across max, n past, past max, past min, n port, across "
     "sum, max offset^2): A = Rz(theta) C_nb into A9 (A9 None: A not kept), e and w; the moments into M when "
     "r_t is given"},
    {"moments", moments, METH_VARARGS, "moments(n, A9, e, w, r_t, M): the moments of a line into M"},
    {"stats", stats, METH_VARARGS,
     "stats(Q, alpha, beta, gamma) -> the five quadratic forms u^T Q_l u (Q: 5 x 10 x 10), u the entries of "
     "C_bt = Rz(alpha) Rx(beta) Ry(gamma) (radians) and 1"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_linepass",
                                    "Compiled per-fix loops of the line-method estimator.", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__linepass(void) {
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    if (PyModule_AddIntConstant(m, "M_SIZE", M_SIZE) < 0 || PyModule_AddIntConstant(m, "N_FEATURES", NS) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
