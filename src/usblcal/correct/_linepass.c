/* usblcal.correct._linepass: the seed estimator's per-fix work on a line, in compiled loops.
 *
 * The numpy path (correct/course.line_geometry, estimate/seed.line_moments, the closed-form
 * start and refraction.geometry_check) makes a dozen passes over each line's fixes, each
 * through arrays as long as the line. Here one line is done in two loops over its fixes,
 * block by block (NB fixes at a time, the blocks' arrays in the first-level cache):
 *
 * attitude(): per fix the sines and cosines of heading, pitch and roll (the polynomial of
 *   frames.sincos_deg, operation for operation: the same doubles), the body -> n matrix
 *   (frames.attitude2C_nb9's formulas, entry-major into C9), the transceiver position
 *   p + C_nb l (into p3, (3, N)); the sums for the centroid of the track (about the first
 *   fix, so large grid coordinates lose nothing) and the closed-form start's sum of r g^T
 *   over every k-th fix (g = C_nb^T (T - p) - l, seed.SeedEstimator.start_).
 *   Then, over the stored track, the centred scatter of the horizontal track and its
 *   covariances with time (geometry.principal_axis; Python takes the 2 x 2 eigenvector).
 * course(): given the course, per fix the body -> course matrix A = Rz(theta) C_nb (into
 *   A9, or with A9 None only block by block, for the moments), the cross-track e and heave w, the extents of the track along and across its axis,
 *   the refraction geometry check's counts, sums and extremes, and the seed's moments: the
 *   sums of the 29 features (X block A_x. (x) r, Z block, e, w, Y block) and of their
 *   products with the 9 Y features less a reference (the Y features of the mean fix turned
 *   by the middle fix's matrix: near their mean, so the sums are as good as centred ones;
 *   of Y with Y only the upper triangle; Python takes the covariances from them,
 *   seed.moments_from_sums).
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
#define NF 29      /* features: X 0-8, Z 9-17, e 18, w 19, Y 20-28 */
#define NY 9       /* Y features (the products are taken with these) */
#define NL 4       /* lanes of the accumulators (independent partial sums, vectorisable) */
#define M_SIZE (NF * (NY + 1) + NY) /* moments out: NF rows of (9 products, 1 sum), then the reference */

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

#if defined(__GNUC__)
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
/* sincos_deg of the NL angles at ap: the same operations lane by lane, so the same doubles */
static ALWAYS_INLINE void sincos4(const double *ap, lanes *s_out, lanes *c_out) {
    const lanes a = load4(ap);
    lanes k, r, z, p, c, q, m, sa, ca;
    int l;
    SIN_REDUCED(a, k, r, z, p);
    c = 1.0 - p * p;
    for (l = 0; l < NL; l++) c[l] = sqrt(c[l]);
    m = ((k * 0.25 - 0.375) + ROUND) - ROUND; /* floor(k / 4) for whole k */
    q = k - 4.0 * m;                          /* k mod 4: 0, 1, 2, 3 */
    sa = SELECT4((q == 1.0) | (q == 3.0), c, p);
    ca = SELECT4((q == 1.0) | (q == 3.0), p, c);
    *s_out = SELECT4(q >= 2.0, -sa, sa);
    *c_out = SELECT4((q == 1.0) | (q == 2.0), -ca, ca);
}
#endif

/* sincos_deg of a[0 .. m), m <= NB, into s and c (NB long; past m: those of 0) */
static ALWAYS_INLINE void sincos_block(const double *a, Py_ssize_t m, int poly, double *s, double *c) {
    Py_ssize_t i;
    if (!poly) { /* as numpy.sin, numpy.cos of numpy.deg2rad(a) */
        for (i = 0; i < NB; i++) {
            const double r = (i < m ? a[i] : 0.0) * (M_PI / 180.0);
            s[i] = sin(r);
            c[i] = cos(r);
        }
        return;
    }
#if defined(__GNUC__)
    {
        double buf[NB];
        memcpy(buf, a, (size_t)m * sizeof(double));
        for (i = m; i < NB; i++) buf[i] = 0.0;
        for (i = 0; i < NB; i += NL) {
            lanes sv, cv;
            sincos4(buf + i, &sv, &cv);
            memcpy(s + i, &sv, sizeof sv);
            memcpy(c + i, &cv, sizeof cv);
        }
    }
#else
    for (i = 0; i < NB; i++) sincos_deg(i < m ? a[i] : 0.0, s + i, c + i);
#endif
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
    double *C9, *p3;                       /* out: (9, N), (3, N) */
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
    const int poly_h = polynomial_ok(A->h, n), poly_p = polynomial_ok(A->pt, n), poly_r = polynomial_ok(A->rl, n);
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
        sincos_block(A->h + i0, i1 - i0, poly_h, sh, ch);
        sincos_block(A->pt + i0, i1 - i0, poly_p, sx, cx);
        sincos_block(A->rl + i0, i1 - i0, poly_r, sy, cy);
        j = 0;
#if defined(__GNUC__)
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
#if defined(__GNUC__)
                for (; j + NL <= m; j += NL)
                    store4(q + j, load4(q + j) + ((l0 * load4(c0 + j) + l1 * load4(c1 + j)) + l2 * load4(c2 + j)));
#endif
                for (; j < m; j++) q[j] += (l0 * c0[j] + l1 * c1[j]) + l2 * c2[j];
            }
        if (!full)
            for (a = 0; a < 3; a++) memcpy(p3 + a * n + i0, pb[a], (size_t)m * sizeof(double));
        if (i0 == 0) p0[0] = pb[0][0], p0[1] = pb[1][0], p0[2] = pb[2][0];
        for (j = 0; j < m; j++) {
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
#if defined(__GNUC__)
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
    PyObject *oh, *opt, *orl, *op, *ot, *orr, *oC9, *op3;
    Att A;
    Bufs B = {.n = 0};
    (void)self;
    A.r = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOO(ddd)(ddd)nOO", &oh, &opt, &orl, &op, &ot, &orr, &A.lever[0], &A.lever[1],
                          &A.lever[2], &A.T[0], &A.T[1], &A.T[2], &A.kstep, &oC9, &op3))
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
        !(A.C9 = get(&B, oC9, 9 * A.n, 1, "C9")) || !(A.p3 = get(&B, op3, 3 * A.n, 1, "p3"))) {
        release(&B);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS attitude_loop(&A);
    Py_END_ALLOW_THREADS release(&B);
    return tuple_of(A.out, 17);
}

/* ---------------------------------------------------------------- moments */

/* the sums of one block's features F (NF x NB, zero past the block's fixes) and of their
 * products with Yc (the Y features less the reference), into the lane accumulators P:
 * lane l of P[j][k] sums the fixes i = l (mod NL) (P[j][NY]: the sums of F_j) */
#if defined(__GNUC__)
typedef lanes acc_t; /* acc_t P[NF][NY + 1]: lane l is P[j][k][l] */
/* row j of the block's sums, the products with the Y features k0 .. NY - 1 only */
static ALWAYS_INLINE void block_row(const double *f, double Yc[NY][NB], acc_t *P, const int k0) {
    lanes acc[NY + 1];
    int k, i;
#pragma GCC unroll 10
    for (k = k0; k <= NY; k++) acc[k] = P[k];
    for (i = 0; i < NB; i += NL) {
        const lanes x = load4(f + i);
#pragma GCC unroll 9
        for (k = k0; k < NY; k++) acc[k] += x * load4(&Yc[k][i]);
        acc[NY] += x;
    }
#pragma GCC unroll 10
    for (k = k0; k <= NY; k++) P[k] = acc[k];
}
static ALWAYS_INLINE void block_moments(double F[NF][NB], double Yc[NY][NB], acc_t P[NF][NY + 1]) {
    int j;
    for (j = 0; j < 20; j++) block_row(F[j], Yc, P[j], 0);
    /* Y with Y: the upper triangle (the covariances are symmetric; Python fills the rest) */
    block_row(F[20], Yc, P[20], 0);
    block_row(F[21], Yc, P[21], 1);
    block_row(F[22], Yc, P[22], 2);
    block_row(F[23], Yc, P[23], 3);
    block_row(F[24], Yc, P[24], 4);
    block_row(F[25], Yc, P[25], 5);
    block_row(F[26], Yc, P[26], 6);
    block_row(F[27], Yc, P[27], 7);
    block_row(F[28], Yc, P[28], 8);
}
#else
typedef double acc_t[NL];
static ALWAYS_INLINE void block_moments(double F[NF][NB], double Yc[NY][NB], acc_t P[NF][NY + 1]) {
    int j, k, l, i;
    for (j = 0; j < NF; j++)
        for (i = 0; i < NB; i += NL)
            for (l = 0; l < NL; l++) {
                const double f = F[j][i + l];
                for (k = j < 20 ? 0 : j - 20; k < NY; k++) P[j][k][l] += f * Yc[k][i + l];
                P[j][NY][l] += f;
            }
}
#endif

/* the features of fix i (A9 entry-major, r row-major) into column c of the block */
static ALWAYS_INLINE void features(double F[NF][NB], double Yc[NY][NB], const double *A, const double *r, double e,
                            double w, const double *ref, int c) {
    int b, k;
    for (b = 0; b < 3; b++)
        for (k = 0; k < 3; k++) {
            F[3 * b + k][c] = A[b] * r[k];
            F[9 + 3 * b + k][c] = A[6 + b] * r[k];
            F[20 + 3 * b + k][c] = A[3 + b] * r[k];
            Yc[3 * b + k][c] = F[20 + 3 * b + k][c] - ref[3 * b + k];
        }
    F[18][c] = e;
    F[19][c] = w;
}

static void moments_out(acc_t P[NF][NY + 1], const double *ref, double *M) {
    int j, k;
    for (j = 0; j < NF; j++)
        for (k = 0; k <= NY; k++) M[j * (NY + 1) + k] = (P[j][k][0] + P[j][k][1]) + (P[j][k][2] + P[j][k][3]);
    for (k = 0; k < NY; k++) M[NF * (NY + 1) + k] = ref[k];
}

/* the reference of the Y features: the mean fix r (row-major) turned by the middle fix's Y row ay */
static void reference(const double *ay, Py_ssize_t n, const double *r, double *ref) {
    double rm[3] = {0, 0, 0};
    Py_ssize_t i;
    int b, k;
    for (i = 0; i < n; i++)
        for (k = 0; k < 3; k++) rm[k] += r[3 * i + k];
    for (b = 0; b < 3; b++)
        for (k = 0; k < 3; k++) ref[3 * b + k] = ay[b] * (rm[k] / (double)n);
}

/* the tail of a block (columns m .. NB - 1): zeros add nothing */
static ALWAYS_INLINE void block_tail(double F[NF][NB], double Yc[NY][NB], int m) {
    int a, c;
    for (c = m; c < NB; c++) {
        for (a = 0; a < NF; a++) F[a][c] = 0.0;
        for (a = 0; a < NY; a++) Yc[a][c] = 0.0;
    }
}

typedef struct {
    const double *C9, *p3, *r, *A9in, *ein, *win; /* course(): C9, p3, r (or NULL); moments(): A9in, ein, win, r */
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
#if defined(__GNUC__)
    lanes vsmin, vsmax, vamin, vamax, vsTmax, vsTmin, vasum, voff2;
    lmask vnpast, vnport; /* minus the counts (a true comparison's lane is -1) */
#endif
} Extremes;

static void extremes_init(Extremes *X) {
    X->smin = X->amin = X->sTmin = INFINITY;
    X->smax = X->amax = X->sTmax = -INFINITY;
    X->asum = X->off2 = 0.0;
    X->npast = X->nport = 0;
#if defined(__GNUC__)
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
#if defined(__GNUC__)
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
#if defined(__GNUC__)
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
#if defined(__GNUC__)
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
    const Py_ssize_t n = K->n, mid = n / 2;
    const double *C9 = K->C9, *p3 = K->p3, *r = K->r;
    const double cth = K->c, sth = K->s;
    double F[NF][NB], Yc[NY][NB], rT[3][NB], ref[NY], ay[3], Aown[6][NB];
    acc_t P[NF][NY + 1];
    Extremes X;
    Py_ssize_t i0;
    int a, b, k, j;
    extremes_init(&X);
    if (r) {
        memset(P, 0, sizeof P);
        for (a = 0; a < 3; a++) ay[a] = sth * C9[a * n + mid] + cth * C9[(3 + a) * n + mid]; /* A's Y row */
        reference(ay, n, r, ref);
    }
    for (i0 = 0; i0 < n; i0 += NB) {
        const int m = (int)(i0 + NB < n ? NB : n - i0);
        const double *x0 = p3 + i0, *y0 = p3 + n + i0, *z0 = p3 + 2 * n + i0;
        double *e = K->e + i0, *w = K->w + i0;
        const double *Ab[9]; /* this block's A: in A9, or (A9 not asked for) the block's own buffer */
        for (a = 0; a < 3; a++) { /* A = Rz(theta) C_nb, as frames.rot_z_compose9 (its Z row is C's) */
            double *ax = K->A9 ? K->A9 + a * n + i0 : Aown[a], *ay_ = K->A9 ? K->A9 + (3 + a) * n + i0 : Aown[3 + a];
            rot_rows(C9 + a * n + i0, C9 + (3 + a) * n + i0, cth, sth, m, ax, ay_);
            Ab[a] = ax, Ab[3 + a] = ay_, Ab[6 + a] = C9 + (6 + a) * n + i0;
            if (K->A9) memcpy(K->A9 + (6 + a) * n + i0, Ab[6 + a], (size_t)m * sizeof(double));
        }
        track_block(x0, y0, z0, K, m, e, w, &X);
        if (!r) continue;
        for (j = 0; j < m; j++)
            for (k = 0; k < 3; k++) rT[k][j] = r[3 * (i0 + j) + k];
        for (b = 0; b < 3; b++) /* the features: X block A_xb r_k, Z block, Y block (and Y - ref) */
            for (k = 0; k < 3; k++) {
                const double *restrict ax = Ab[b], *restrict az = Ab[6 + b], *restrict ay_ = Ab[3 + b];
                for (j = 0; j < m; j++) {
                    F[3 * b + k][j] = ax[j] * rT[k][j];
                    F[9 + 3 * b + k][j] = az[j] * rT[k][j];
                    F[20 + 3 * b + k][j] = ay_[j] * rT[k][j];
                    Yc[3 * b + k][j] = F[20 + 3 * b + k][j] - ref[3 * b + k];
                }
            }
        for (j = 0; j < m; j++) F[18][j] = e[j], F[19][j] = w[j];
        block_tail(F, Yc, m); /* zeros past the line's end add nothing */
        block_moments(F, Yc, P);
    }
    if (r) moments_out(P, ref, K->M);
    extremes_done(&X);
    K->out[0] = X.smin, K->out[1] = X.smax, K->out[2] = X.amin, K->out[3] = X.amax;
    K->out[4] = (double)X.npast, K->out[5] = X.sTmax, K->out[6] = X.sTmin, K->out[7] = (double)X.nport;
    K->out[8] = X.asum, K->out[9] = X.off2;
}

/* the moments of a line from its A9 (entry-major), e, w and fixes r (row-major) */
CLONES static void moments_loop(const double *A9, const double *e, const double *w, const double *r, Py_ssize_t n,
                                double *M) {
    double F[NF][NB], Yc[NY][NB], ref[NY], A[9], ay[3];
    acc_t P[NF][NY + 1];
    Py_ssize_t i0, i;
    int a, c = 0;
    memset(P, 0, sizeof P);
    for (a = 0; a < 3; a++) ay[a] = A9[(3 + a) * n + n / 2];
    reference(ay, n, r, ref);
    for (i0 = 0; i0 < n; i0 += NB) {
        const Py_ssize_t i1 = i0 + NB < n ? i0 + NB : n;
        for (i = i0, c = 0; i < i1; i++, c++) {
            for (a = 0; a < 9; a++) A[a] = A9[a * n + i];
            features(F, Yc, A, r + 3 * i, e[i], w[i], ref, c);
        }
        block_tail(F, Yc, c);
        block_moments(F, Yc, P);
    }
    moments_out(P, ref, M);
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

/* stats(Q, alpha, beta, gamma) -> the five quadratic forms u^T Q_l u of seed.LineMoments, u the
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
     "attitude(heading, pitch, roll, p_n, time, r_t or None, lever, T, kstep, C9, p3) -> (B_E, B_N, B_U, Sxx, "
     "Sxy, Syy, Sxt, Syt, H (9)): the body -> n matrices into C9 (9, N) and the transceiver track into p3 "
     "(3, N); the centroid of the track, its centred scatter and covariances with time, and (r_t given) the "
     "closed-form start's sum of r g^T over every kstep-th fix"},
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
                                    "Compiled per-fix loops of the seed estimator.", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__linepass(void) {
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    if (PyModule_AddIntConstant(m, "M_SIZE", M_SIZE) < 0 || PyModule_AddIntConstant(m, "N_FEATURES", NF) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
