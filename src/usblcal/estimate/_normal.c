/* usblcal.estimate._normal: the least squares' pass over straight fixes, compiled.
 *
 * One function, straight(mode, sincos, p, r, rows, lo, n, params, wparams, consts, cols, w,
 * out1, out2, out3), does for n fixes what FixBlock (estimate/lsq.py) does with numpy on its
 * short cut (straight fixes, no latency, no navigation noise), without per-fix temporaries:
 *
 *   mode 0: out1 (n)      the squared whitened norms of the residuals; out2 (21 x n or None):
 *           a scratch where each fix's intermediate results are kept for a mode 1 call on
 *           the same fixes at the same point (out3 of that call), which then skips them;
 *   mode 1: out1 (P x P), out2 (P): J^T diag(w) W^2 J and J^T diag(w) W^2 e summed over the
 *           fixes (added to what the arrays hold), w (n) the per-fix weights or None (1): with
 *           Ms = sqrt(w a2) M (M (3 x P) the derivatives of the predicted fix in b, a2 = 1 /
 *           (rho s_a)^2), beta = 1 / s_r^2 - a2 and e the residual in b, the sums of
 *           Ms^T Ms + w beta (u_b^T M)^T (u_b^T M) and -(Ms^T sqrt(w a2) e + w beta (u_b^T M)^T u_b^T e),
 *           a tile of fixes at a time in partial sums;
 *   mode 3: mode 1 and, into out3 (n), mode 0's squared norms (one pass for both);
 *   mode 2: out1 (n x 3) the raw residuals measured - predicted in t (or None), out2, out3 (n)
 *           the normalised range and angular residuals.
 *
 * The fixes are rows[0..n) of the survey (rows: int32 or int64 indices), or lo..lo+n when rows
 * is None. sincos (6 x N): the cosines and sines of each fix's attitude (frames.attitude_sincos);
 * p, r (N x 3): antenna positions (n) and raw fixes (t). params: T (3), l (3), s, C_bt (3 x 3,
 * row-major), G (3 x 3: the vectors w_c with d(C_bt^T)/d(angle c) acting in b as w_c x .);
 * wparams: None (the whitener from the measured fixes) or T, l, s, C_bt at which the fixes are
 * predicted for the whitener; consts: sigma_angle_rad, 1 / sigma_range; cols (P, int64): the
 * parameter of each column (0-2 angles, 3-5 transponder, 6 range scale, 7-9 lever arm, others
 * no effect). Buffers through the buffer protocol (no numpy headers); the loop runs without
 * the GIL. Built with -ffp-contract=off: modes 0 and 2 form the same doubles as the numpy path
 * (the same products in the same order; mode 2's along-sight residual may be summed in another
 * order than numpy's einsum), mode 1 the same per-fix factors, summed in another order than
 * numpy's matrix products (round-off: 1e-15 relative).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define MAXP 16
#define TILE 64         /* mode 1 sums its factors a tile of fixes at a time, */
#define LANES 4         /* in this many partial sums (vectorisable without reassociation) */
#define ROWS (5 * MAXP + 4)
#define SCRATCH 21      /* doubles a fix mode 0 keeps for mode 1: C_nb, d_b, e, u_b, u_b.e, a2, beta */

typedef struct {
    Py_buffer b;
    int held;
} Buf;

static int get_buf(PyObject *o, Buf *out, int writable, Py_ssize_t min_len, Py_ssize_t itemsize, const char *what) {
    out->held = 0;
    if (o == Py_None) {
        return 0;
    }
    if (PyObject_GetBuffer(o, &out->b, (writable ? PyBUF_WRITABLE : 0) | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        return -1;
    }
    out->held = 1;
    if (itemsize && out->b.itemsize != itemsize) {
        PyErr_Format(PyExc_TypeError, "%s: items of %zd bytes, expected %zd", what, out->b.itemsize, itemsize);
        return -1;
    }
    if (out->b.len < min_len * (itemsize ? itemsize : 1)) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, need %zd", what, out->b.len,
                     min_len * (itemsize ? itemsize : 1));
        return -1;
    }
    return 0;
}

static void release(Buf *b) {
    if (b->held) {
        PyBuffer_Release(&b->b);
        b->held = 0;
    }
}

typedef struct {
    int mode;
    Py_ssize_t N, n, lo, P, rsize;
    const double *sc, *p, *r, *par, *wpar, *w;
    const void *rows;
    const int64_t *cols;
    double sa, inv_r;
    double *o1, *o2, *o3;
} Job;

/* C_nb (row-major 9) of the cosines and sines of fix j: frames.sincos2C_nb9's products. */
static inline void rotation(const double *sc, Py_ssize_t N, Py_ssize_t j, double *C) {
    double cz = sc[j], sz = sc[N + j], cx = sc[2 * N + j], sx = sc[3 * N + j], cy = sc[4 * N + j],
           sy = sc[5 * N + j];
    double szsx = sz * sx, czsx = cz * sx;
    C[0] = cz * cy - szsx * sy;
    C[1] = -(sz * cx);
    C[2] = cz * sy + szsx * cy;
    C[3] = sz * cy + czsx * sy;
    C[4] = cz * cx;
    C[5] = sz * sy - czsx * cy;
    C[6] = -(cx * sy);
    C[7] = sx;
    C[8] = cx * cy;
}

/* d_b = C_nb^T (T - p) - l (b) of fix j (lsq.FixBlock._straight_parts). */
static inline void body_vector(const double *C, const double *pj, const double *T, const double *lev, double *d) {
    double dT0 = T[0] - pj[0], dT1 = T[1] - pj[1], dT2 = T[2] - pj[2];
    for (int i = 0; i < 3; i++) {
        d[i] = C[i] * dT0 + C[3 + i] * dT1 + C[6 + i] * dT2 - lev[i];
    }
}

/* u and 1 / (rho s_a) of the vector v (lsq.fix_whitener); 0 when |v| is not finite or 0. */
static inline int whitener(const double *v, double sa, double *u, double *ia) {
    double rho = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double d = rho > 0 ? rho : 1.0;
    u[0] = v[0] / d;
    u[1] = v[1] / d;
    u[2] = v[2] / d;
    double sig = rho * sa;
    *ia = 1.0 / (sig > 0 ? sig : INFINITY);
    return isfinite(rho) && rho > 0;
}

/* sum over the m (a multiple of LANES) fixes of a tile of x0 y0 + x1 y1 + x2 y2 + u v, in LANES
   partial sums added at the end (the order the results are pinned to) */
static inline double tile_dot(Py_ssize_t m, const double *x0, const double *x1, const double *x2, const double *u,
                              const double *y0, const double *y1, const double *y2, const double *v) {
    double acc[LANES] = {0.0};
    for (Py_ssize_t q = 0; q < m; q += LANES) {
        for (int l = 0; l < LANES; l++) {
            acc[l] += x0[q + l] * y0[q + l] + x1[q + l] * y1[q + l] + x2[q + l] * y2[q + l] + u[q + l] * v[q + l];
        }
    }
    double sum = 0.0;
    for (int l = 0; l < LANES; l++) sum += acc[l];
    return sum;
}

static void run(const Job *jb) {
    const double *T = jb->par, *lev = jb->par + 3, s = jb->par[6], *Cbt = jb->par + 7, *G = jb->par + 16;
    const Py_ssize_t N = jb->N, P = jb->P;
    const double ir2 = jb->inv_r * jb->inv_r;
    double tile[ROWS][TILE];    /* mode 1: rows 3c + k: Ms; 3P + c: u^T M; 4P + c: w beta u^T M; 5P..: aux */
    double A[MAXP * MAXP], g[MAXP];
    memset(A, 0, sizeof(A));
    memset(g, 0, sizeof(g));
    const Py_ssize_t n = jb->n;
    for (Py_ssize_t i = 0; i < jb->n; i++) {
        double C[9], d[3], e[3], ub[3], ue, a2, beta;
        if (jb->mode == 1 && jb->o3) {      /* the fix as mode 0 left it in the scratch */
            const double *q = jb->o3 + SCRATCH * i;
            memcpy(C, q, 9 * sizeof(double));
            memcpy(d, q + 9, 3 * sizeof(double));
            memcpy(e, q + 12, 3 * sizeof(double));
            memcpy(ub, q + 15, 3 * sizeof(double));
            ue = q[18];
            a2 = q[19];
            beta = q[20];
        } else {
        Py_ssize_t j = jb->rows == NULL ? jb->lo + i
                       : (jb->rsize == 4 ? (Py_ssize_t)((const int32_t *)jb->rows)[i]
                                         : (Py_ssize_t)((const int64_t *)jb->rows)[i]);
        double u[3], ia;
        const double *pj = jb->p + 3 * j, *rj = jb->r + 3 * j;
        rotation(jb->sc, N, j, C);
        body_vector(C, pj, T, lev, d);
        int from_pred = 0;
        if (jb->wpar) {        /* the whitener of the fix predicted at wparams */
            const double *Tw = jb->wpar, *lw = jb->wpar + 3, sw = jb->wpar[6], *Cw = jb->wpar + 7;
            double dw[3], pred[3];
            body_vector(C, pj, Tw, lw, dw);
            for (int k = 0; k < 3; k++) {
                pred[k] = sw * (Cw[k] * dw[0] + Cw[3 + k] * dw[1] + Cw[6 + k] * dw[2]);
            }
            from_pred = whitener(pred, jb->sa, u, &ia);
        }
        if (!from_pred) {
            whitener(rj, jb->sa, u, &ia);
        }
        if (jb->mode == 2) {   /* raw residual in t, normalised range and angular residuals */
            double e[3], along, c0, c1, c2;
            for (int k = 0; k < 3; k++) {
                e[k] = rj[k] - s * (Cbt[k] * d[0] + Cbt[3 + k] * d[1] + Cbt[6 + k] * d[2]);
            }
            along = u[0] * e[0] + u[1] * e[1] + u[2] * e[2];
            c0 = e[0] - along * u[0];
            c1 = e[1] - along * u[1];
            c2 = e[2] - along * u[2];
            if (jb->o1) {
                jb->o1[3 * i] = e[0];
                jb->o1[3 * i + 1] = e[1];
                jb->o1[3 * i + 2] = e[2];
            }
            jb->o2[i] = fabs(along) * jb->inv_r;
            jb->o3[i] = sqrt(c0 * c0 + c1 * c1 + c2 * c2) * ia;
            continue;
        }
        /* in b: e = C_bt r - s d_b, u_b = C_bt u */
        for (int k = 0; k < 3; k++) {
            e[k] = Cbt[3 * k] * rj[0] + Cbt[3 * k + 1] * rj[1] + Cbt[3 * k + 2] * rj[2] - s * d[k];
            ub[k] = Cbt[3 * k] * u[0] + Cbt[3 * k + 1] * u[1] + Cbt[3 * k + 2] * u[2];
        }
        ue = ub[0] * e[0] + ub[1] * e[1] + ub[2] * e[2];
        a2 = ia * ia;
        beta = ir2 - a2;
        if (jb->mode != 1) {
            double sq = a2 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) + beta * ue * ue;
            if (jb->mode == 0) {
                jb->o1[i] = sq;
                if (jb->o2) {               /* keep the fix for mode 1 */
                    double *q = jb->o2 + SCRATCH * i;
                    memcpy(q, C, 9 * sizeof(double));
                    memcpy(q + 9, d, 3 * sizeof(double));
                    memcpy(q + 12, e, 3 * sizeof(double));
                    memcpy(q + 15, ub, 3 * sizeof(double));
                    q[18] = ue;
                    q[19] = a2;
                    q[20] = beta;
                }
                continue;
            }
            jb->o3[i] = sq;
        }
        }
        double w1 = jb->w ? jb->w[i] * a2 : a2, w2 = jb->w ? jb->w[i] * beta : beta, sw1 = sqrt(w1);
        const Py_ssize_t t = i % TILE;
        double M[3][MAXP];
        for (Py_ssize_t c = 0; c < P; c++) {
            int64_t k = jb->cols[c];
            if (k >= 0 && k <= 2) {            /* s C_bt (dC_bt/d angle)^T d_b = w x d_b */
                const double *wv = G + 3 * k;
                M[0][c] = wv[1] * d[2] - wv[2] * d[1];
                M[1][c] = wv[2] * d[0] - wv[0] * d[2];
                M[2][c] = wv[0] * d[1] - wv[1] * d[0];
            } else if (k >= 3 && k <= 5) {     /* s C_nb^T e_(k-3): row k - 3 of C_nb */
                M[0][c] = C[3 * (k - 3)] * s;
                M[1][c] = C[3 * (k - 3) + 1] * s;
                M[2][c] = C[3 * (k - 3) + 2] * s;
            } else if (k == 6) {
                M[0][c] = d[0];
                M[1][c] = d[1];
                M[2][c] = d[2];
            } else if (k >= 7 && k <= 9) {
                M[0][c] = k == 7 ? -s : 0.0;
                M[1][c] = k == 8 ? -s : 0.0;
                M[2][c] = k == 9 ? -s : 0.0;
            } else {
                M[0][c] = M[1][c] = M[2][c] = 0.0;
            }
            double um = ub[0] * M[0][c] + ub[1] * M[1][c] + ub[2] * M[2][c];
            tile[3 * c][t] = M[0][c] * sw1;
            tile[3 * c + 1][t] = M[1][c] * sw1;
            tile[3 * c + 2][t] = M[2][c] * sw1;
            tile[3 * P + c][t] = um;
            tile[4 * P + c][t] = um * w2;
        }
        tile[5 * P][t] = e[0] * sw1;
        tile[5 * P + 1][t] = e[1] * sw1;
        tile[5 * P + 2][t] = e[2] * sw1;
        tile[5 * P + 3][t] = w2 * ue;
        if (t == TILE - 1 || i == n - 1) {      /* the tile's sums, in LANES partial sums each */
            Py_ssize_t m = t + 1;
            for (; m % LANES; m++) {           /* pad with zeros */
                for (Py_ssize_t q = 0; q < 5 * P + 4; q++) tile[q][m] = 0.0;
            }
            for (Py_ssize_t a = 0; a < P; a++) {
                const double *x0 = tile[3 * a], *x1 = tile[3 * a + 1], *x2 = tile[3 * a + 2], *wu = tile[4 * P + a];
                for (Py_ssize_t b = a; b < P; b++)
                    A[a * P + b] += tile_dot(m, x0, x1, x2, wu, tile[3 * b], tile[3 * b + 1], tile[3 * b + 2],
                                             tile[3 * P + b]);
                g[a] -= tile_dot(m, x0, x1, x2, tile[3 * P + a], tile[5 * P], tile[5 * P + 1], tile[5 * P + 2],
                                 tile[5 * P + 3]);
            }
        }
    }
    if (jb->mode == 1 || jb->mode == 3) {        /* added to the caller's arrays, A symmetric */
        for (Py_ssize_t a = 0; a < P; a++) {
            for (Py_ssize_t b = a; b < P; b++) {
                jb->o1[a * P + b] += A[a * P + b];
                if (b != a) jb->o1[b * P + a] += A[a * P + b];
            }
            jb->o2[a] += g[a];
        }
    }
}

static PyObject *straight(PyObject *Py_UNUSED(self), PyObject *args) {
    int mode;
    PyObject *o_sc, *o_p, *o_r, *o_rows, *o_par, *o_wpar, *o_con, *o_cols, *o_w, *o1, *o2, *o3;
    Py_ssize_t lo, n;
    if (!PyArg_ParseTuple(args, "iOOOOnnOOOOOOOO", &mode, &o_sc, &o_p, &o_r, &o_rows, &lo, &n, &o_par, &o_wpar,
                          &o_con, &o_cols, &o_w, &o1, &o2, &o3)) {
        return NULL;
    }
    Buf sc, p, r, rows, par, wpar, con, cols, w, b1, b2, b3;
    memset(&sc, 0, sizeof(Buf)); memset(&p, 0, sizeof(Buf)); memset(&r, 0, sizeof(Buf));
    memset(&rows, 0, sizeof(Buf)); memset(&par, 0, sizeof(Buf)); memset(&wpar, 0, sizeof(Buf));
    memset(&con, 0, sizeof(Buf)); memset(&cols, 0, sizeof(Buf)); memset(&w, 0, sizeof(Buf));
    memset(&b1, 0, sizeof(Buf)); memset(&b2, 0, sizeof(Buf)); memset(&b3, 0, sizeof(Buf));
    PyObject *result = NULL;
    Py_ssize_t P = 0, N = 0, rsize = 0;
    if (mode < 0 || mode > 3) {
        PyErr_SetString(PyExc_ValueError, "mode must be 0, 1, 2 or 3");
        goto done;
    }
    if (n < 0 || lo < 0) {
        PyErr_SetString(PyExc_ValueError, "negative row range");
        goto done;
    }
    if (get_buf(o_sc, &sc, 0, 0, 8, "sincos") < 0 || !sc.held) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "sincos is required");
        goto done;
    }
    N = sc.b.len / 8 / 6;
    if (get_buf(o_p, &p, 0, 3 * N, 8, "p") < 0 || get_buf(o_r, &r, 0, 3 * N, 8, "r") < 0 || !p.held || !r.held) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "p and r are required");
        goto done;
    }
    if (get_buf(o_rows, &rows, 0, n, 0, "rows") < 0) goto done;
    if (rows.held) {
        rsize = rows.b.itemsize;
        if ((rsize != 4 && rsize != 8) || rows.b.len < n * rsize) {
            PyErr_SetString(PyExc_TypeError, "rows: int32 or int64 indices, at least n of them");
            goto done;
        }
    } else if (lo + n > N) {
        PyErr_SetString(PyExc_IndexError, "rows beyond the survey");
        goto done;
    }
    if (get_buf(o_par, &par, 0, (mode == 1 || mode == 3) ? 25 : 16, 8, "params") < 0 || !par.held) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "params is required");
        goto done;
    }
    if (get_buf(o_wpar, &wpar, 0, 16, 8, "wparams") < 0) goto done;
    if (get_buf(o_con, &con, 0, 2, 8, "consts") < 0 || !con.held) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "consts is required");
        goto done;
    }
    if (mode == 1 || mode == 3) {
        if (get_buf(o_cols, &cols, 0, 0, 8, "cols") < 0 || !cols.held) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "cols is required");
            goto done;
        }
        P = cols.b.len / 8;
        if (P > MAXP) {
            PyErr_SetString(PyExc_ValueError, "too many columns");
            goto done;
        }
        if (get_buf(o_w, &w, 0, n, 8, "w") < 0) goto done;
        if (get_buf(o1, &b1, 1, P * P, 8, "A") < 0 || get_buf(o2, &b2, 1, P, 8, "g") < 0 || !b1.held || !b2.held) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "A and g are required");
            goto done;
        }
        if (mode == 3 && (get_buf(o3, &b3, 1, n, 8, "sq") < 0 || !b3.held)) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "sq is required");
            goto done;
        }
        if (mode == 1 && get_buf(o3, &b3, 0, SCRATCH * n, 8, "scratch") < 0) goto done;
    } else if (mode == 0) {
        if (get_buf(o1, &b1, 1, n, 8, "sq") < 0 || !b1.held) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "sq is required");
            goto done;
        }
        if (get_buf(o2, &b2, 1, SCRATCH * n, 8, "scratch") < 0) goto done;
    } else {
        if (get_buf(o1, &b1, 1, 3 * n, 8, "e") < 0 || get_buf(o2, &b2, 1, n, 8, "zr") < 0 ||
            get_buf(o3, &b3, 1, n, 8, "za") < 0 || !b2.held || !b3.held) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "zr and za are required");
            goto done;
        }
    }
    {
        Job job;
        job.mode = mode;
        job.N = N;
        job.n = n;
        job.lo = lo;
        job.sc = (const double *)sc.b.buf;
        job.p = (const double *)p.b.buf;
        job.r = (const double *)r.b.buf;
        job.rows = rows.held ? rows.b.buf : NULL;
        job.rsize = rsize;
        job.par = (const double *)par.b.buf;
        job.wpar = wpar.held ? (const double *)wpar.b.buf : NULL;
        job.sa = ((const double *)con.b.buf)[0];
        job.inv_r = ((const double *)con.b.buf)[1];
        job.P = P;
        job.cols = cols.held ? (const int64_t *)cols.b.buf : NULL;
        job.w = w.held ? (const double *)w.b.buf : NULL;
        job.o1 = b1.held ? (double *)b1.b.buf : NULL;
        job.o2 = b2.held ? (double *)b2.b.buf : NULL;
        job.o3 = b3.held ? (double *)b3.b.buf : NULL;
        if (job.rows) {         /* every row inside the survey */
            for (Py_ssize_t i = 0; i < n; i++) {
                int64_t j = rsize == 4 ? (int64_t)((const int32_t *)job.rows)[i] : ((const int64_t *)job.rows)[i];
                if (j < 0 || j >= N) {
                    PyErr_Format(PyExc_IndexError, "row %lld beyond the survey's %zd", (long long)j, N);
                    goto done;
                }
            }
        }
        Py_BEGIN_ALLOW_THREADS
        run(&job);
        Py_END_ALLOW_THREADS
    }
    result = Py_None;
    Py_INCREF(result);
done:
    release(&sc); release(&p); release(&r); release(&rows); release(&par); release(&wpar);
    release(&con); release(&cols); release(&w); release(&b1); release(&b2); release(&b3);
    return result;
}

static PyMethodDef methods[] = {
    {"straight", straight, METH_VARARGS,
     "straight(mode, sincos, p, r, rows, lo, n, params, wparams, consts, cols, w, out1, out2, out3): see the "
     "module's source"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_normal",
                                    "The least squares' pass over straight fixes, compiled (estimate/lsq.py).", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__normal(void) { return PyModule_Create(&module); }
