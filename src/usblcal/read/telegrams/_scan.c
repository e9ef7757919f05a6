/* usblcal.read.telegrams._scan: the compiled splitter and caster of the log reader.
 *
 * configure(...) takes, once at import (engine_compiled), the tables of rules.py: the codes
 * Python gives the field operations (rules.SCANNER_OPS, by name), the limits of the hhmmss
 * and ddmm conversions, the bits of the per-line flags, how many fields have mask bits and
 * the longest line read (rules.MAX_LINE: a longer line gets no prefix, stamp, checksum or
 * telegram, code -1; Python counts it line_too_long from its starts and ends).
 *
 * scan(job) / start(job) read a chunk of whole lines (it ends in '\n') into arrays the caller
 * allocated (numpy, through the buffer protocol; no numpy headers are needed), with the GIL
 * released. job is one object (engine_compiled.ScanJob) whose attributes are read once:
 * buf, prefix_spaces, room, capacity, stamp_mode, templates, caps, tables (the registry:
 * n_fields, fields_per_code, field_specs, address, talker, literal, lead) and arrays (one
 * attribute per entry of ARRAYS below, exported as _scan.ARRAYS for Python to allocate).
 *
 * Pass 1, per line i:  starts, ends (int64; a trailing '\r' excluded), s0 (the sentence's
 *   start, after the logger prefix that ends at the k-th space), flags (the configured
 *   flags), stamps (float64 epoch seconds of the logger stamp, NaN where it is not of the
 *   templates), code (int16: the telegram, by its address, as the Python registry matches it:
 *   address, talker, literal, then lead; -1 unknown), aend (where the address ends).
 *   '$'/'!' sentences ending in '*hh' have the XOR of the bytes between lead and star checked.
 * Pass 2: the lines of each telegram are put side by side (a counting sort: counts per code,
 *   line_of per position p), and telegram by telegram each line's data fields are split on
 *   commas (no quoting) into column p of the (field x position) arrays: offset, length (where
 *   the field is), values (float64: numbers, for the telegram's numeric fields), packed (the
 *   first 8 bytes, for its text fields), ndata (the sentence's data fields; trailing empty
 *   ones of a sentence without checksum not counted), and bit masks for the first 32 fields:
 *   empty, bad (not a number, not whole, not one of the choices) and out of range. Each
 *   field is read as its FieldSpec says: numbers converted as tables._by_kind converts them
 *   (hhmmss, ddmm), ranges checked.
 * Numbers follow [+-]?(d+(.d*)?|.d+)([eE][+-]?d+)?; up to 15 digits without exponent they
 * are m / 10^f of exact integers (so correctly rounded, like strtod, which does the rest).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__unix__) || defined(__APPLE__)
#include <pthread.h>
#define HAVE_PTHREAD 1
#endif
#if defined(__SSE2__)
#include <emmintrin.h>
#define HAVE_SSE2 1
#endif

/* Words are read little-endian (load8: the first byte in the lowest bits; the digit, text and
 * checksum tricks depend on it). The extension is optional: where this fails to compile the
 * numpy reader is used; a compiler without these macros gets the check at import (PyInit). */
#if defined(__BYTE_ORDER__) && defined(__ORDER_LITTLE_ENDIAN__)
#if __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the compiled reader assumes a little-endian machine (usblcal then uses its numpy reader)"
#endif
#endif

#if defined(__GNUC__)
#define ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE inline
#endif

/* ---------------------------------------------------------------- the tables Python gives */

/* What the scanner does with a field: the operations of rules.SCANNER_OPS, by name. A field
 * spec comes with Python's code for its operation; state_setup maps it to these. */
enum { OP_NONE, OP_NUMBER, OP_TEXT, OP_WHOLE, OP_HMS, OP_DDMM, OP_RAW, N_OPS };
static const char *const OP_NAMES[N_OPS] = {"none", "number", "text", "whole", "hms", "ddmm", "raw"};
#define MAX_OP_CODES 64
#define MASK_BITS 32 /* fields with a bit in the uint32 masks */
#define MAX_CHOICES 4
#define MAX_CHOICE_BYTES 8

typedef struct {
    int ready;
    int n_codes;                 /* Python's operation codes: 0 .. n_codes - 1 */
    uint8_t op_of[MAX_OP_CODES]; /* Python's code -> OP_* */
    double hms_h, hms_m, hms_s;  /* hhmmss: the largest hour and minute, the bound of the seconds */
    double ddmm_min;             /* ddmm: the bound of the minutes */
    uint8_t blank, layout_bad, has_ck, ck_ok; /* the per-line flags */
    Py_ssize_t max_line;         /* a longer line is not read (no prefix, checksum or telegram) */
} Config;

/* set by configure() (with the GIL); each scan takes a copy when it is set up */
static Config CONFIG;

static const double P10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                               1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
static const int64_t I10[16] = {1LL, 10LL, 100LL, 1000LL, 10000LL, 100000LL, 1000000LL, 10000000LL,
                                100000000LL, 1000000000LL, 10000000000LL, 100000000000LL, 1000000000000LL,
                                10000000000000LL, 100000000000000LL, 1000000000000000LL};
/* '0' in the low 8-k bytes: the padding of k digits shifted up to the top of a word */
static const uint64_t PAD0[9] = {0x3030303030303030ull, 0x30303030303030ull, 0x303030303030ull, 0x3030303030ull,
                                 0x30303030ull,         0x303030ull,         0x3030ull,         0x30ull,
                                 0x0ull};

static int hexval(unsigned char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

static inline uint64_t load8(const unsigned char *p) {
    uint64_t w;
    memcpy(&w, p, 8);
    return w;
}

/* The value of k (1..8) ASCII digits at the low bytes of w (first digit lowest; the bytes
 * are known to be digits): shifted up and padded with '0's, then the 8-digit SWAR reduction
 * (three multiplies). */
static inline int64_t digits8_known(uint64_t w, int k) {
    uint64_t x;
    w = (w << (8 * (8 - k))) | PAD0[k];
    x = w - 0x3030303030303030ull;
    x = x * 10 + (x >> 8);
    x = (((x & 0x000000FF000000FFull) * (100 + (1000000ull << 32))) +
         (((x >> 16) & 0x000000FF000000FFull) * (1 + (10000ull << 32)))) >> 32;
    return (int64_t)x;
}

/* k (0..16) digits known to be digits at p (p[0..16) readable) */
static inline int64_t digits16_known(const unsigned char *p, int k) {
    if (k == 0) return 0;
    if (k <= 8) return digits8_known(load8(p), k);
    return digits8_known(load8(p), k - 8) * 100000000 + digits8_known(load8(p + k - 8), 8);
}

/* A decimal number filling exactly p[0..len); NaN when it is not one. */
static double parse_num(const unsigned char *p, Py_ssize_t len) {
    Py_ssize_t i = 0;
    int neg = 0;
    uint64_t m = 0;
    int ndig = 0, frac = 0, intd = 0, fracd = 0, big = 0;
    if (len <= 0) return NAN;
    if (p[0] == '+' || p[0] == '-') {
        neg = p[0] == '-';
        i = 1;
    }
    while (i < len && p[i] >= '0' && p[i] <= '9') {
        if (ndig < 19) {
            m = m * 10 + (uint64_t)(p[i] - '0');
            if (m) ndig++;
        } else {
            big = 1;
        }
        intd++;
        i++;
    }
    if (i < len && p[i] == '.') {
        i++;
        while (i < len && p[i] >= '0' && p[i] <= '9') {
            if (ndig < 19) {
                m = m * 10 + (uint64_t)(p[i] - '0');
                if (m) ndig++;
                frac++;
            } else {
                big = 1;
            }
            fracd++;
            i++;
        }
    }
    if (intd + fracd == 0) return NAN;
    if (i < len) {
        /* exponent: validated here, converted by strtod */
        if (p[i] != 'e' && p[i] != 'E') return NAN;
        Py_ssize_t j = i + 1;
        if (j < len && (p[j] == '+' || p[j] == '-')) j++;
        if (j >= len) return NAN;
        while (j < len && p[j] >= '0' && p[j] <= '9') j++;
        if (j != len) return NAN;
        big = 1;
    }
    if (!big && m < ((uint64_t)1 << 53) && frac <= 22) {
        double v = (double)m / P10[frac];
        return neg ? -v : v;
    }
    {
        char tmp[128];
        char *end;
        double v;
        if (len >= (Py_ssize_t)sizeof(tmp)) {
            char *h = (char *)malloc((size_t)len + 1);
            if (!h) return NAN;
            memcpy(h, p, (size_t)len);
            h[len] = 0;
            v = strtod(h, &end);
            free(h);
            return v;
        }
        memcpy(tmp, p, (size_t)len);
        tmp[len] = 0;
        v = strtod(tmp, &end);
        return v;
    }
}

/* ---------------------------------------------------------------- telegram matching */

typedef struct {
    const unsigned char *s;
    Py_ssize_t len;
    int code;
} Spec;

typedef struct {
    Spec *address, *talker, *literal, *lead;
    Py_ssize_t n_address, n_talker, n_literal, n_lead;
} Specs;

#define CACHE 256
typedef struct {
    uint64_t w0, w1;
    int len; /* -1: empty slot */
    int code;
} Slot;

static int match_code(const Specs *sp, const unsigned char *a, Py_ssize_t len) {
    Py_ssize_t i;
    if (len > 0 && (a[0] == '$' || a[0] == '!')) {
        const unsigned char *body = a + 1;
        Py_ssize_t bl = len - 1;
        for (i = 0; i < sp->n_address; i++)
            if (sp->address[i].len == bl && memcmp(sp->address[i].s, body, (size_t)bl) == 0) return sp->address[i].code;
        if (bl == 5)
            for (i = 0; i < sp->n_talker; i++)
                if (sp->talker[i].len == 3 && memcmp(sp->talker[i].s, body + 2, 3) == 0) return sp->talker[i].code;
    }
    for (i = 0; i < sp->n_literal; i++)
        if (sp->literal[i].len == len && memcmp(sp->literal[i].s, a, (size_t)len) == 0) return sp->literal[i].code;
    for (i = 0; i < sp->n_lead; i++)
        if (sp->lead[i].len <= len && memcmp(sp->lead[i].s, a, (size_t)sp->lead[i].len) == 0) return sp->lead[i].code;
    return -1;
}

/* The code of address a[0..len): addresses of up to 16 bytes are looked up in a small hash
 * table keyed by their bytes (two words); a may be read up to 16 bytes on (avail: how many
 * bytes from a are inside the buffer). */
static int cached_code(const Specs *sp, Slot *cache, const unsigned char *a, Py_ssize_t len, Py_ssize_t avail) {
    uint64_t w0 = 0, w1 = 0, h;
    Slot *s;
    if (len > 16 || len <= 0) return match_code(sp, a, len);
    if (avail >= 16) {
        w0 = load8(a);
        w1 = load8(a + 8);
        if (len < 8) {
            w0 &= (1ull << (8 * len)) - 1;
            w1 = 0;
        } else if (len < 16) {
            w1 &= len == 8 ? 0 : (1ull << (8 * (len - 8))) - 1;
        }
    } else {
        memcpy(&w0, a, (size_t)(len < 8 ? len : 8));
        if (len > 8) memcpy(&w1, a + 8, (size_t)(len - 8));
    }
    h = ((w0 * 0x9E3779B97F4A7C15ull) ^ (w1 * 0xC2B2AE3D27D4EB4Full) ^ (uint64_t)len) >> 56;
    s = &cache[h % CACHE];
    if (s->len == len && s->w0 == w0 && s->w1 == w1) return s->code;
    s->len = (int)len;
    s->w0 = w0;
    s->w1 = w1;
    s->code = match_code(sp, a, len);
    return s->code;
}

/* A spec table from a Python sequence of (code, bytes) pairs (with_code) or of bytes (code 0):
 * one block, the Spec array followed by copies of the bytes (so nothing Python holds needs to
 * stay alive, or unchanged, while a scan runs). */
static int read_specs(PyObject *seq, Spec **out, Py_ssize_t *n, int with_code, const char *what) {
    Py_ssize_t i, m, total = 0;
    unsigned char *bytes;
    PyObject *fast = PySequence_Fast(seq, what);
    if (!fast) return -1;
    m = PySequence_Fast_GET_SIZE(fast);
    for (i = 0; i < m; i++) {
        PyObject *it = PySequence_Fast_GET_ITEM(fast, i), *b = it;
        if (with_code && (!PyTuple_Check(it) || PyTuple_GET_SIZE(it) != 2)) b = NULL;
        else if (with_code) b = PyTuple_GET_ITEM(it, 1);
        if (!b || !PyBytes_Check(b)) {
            PyErr_Format(PyExc_TypeError, "%s: item %zd is not %s", what, i, with_code ? "(code, bytes)" : "bytes");
            Py_DECREF(fast);
            return -1;
        }
        total += PyBytes_GET_SIZE(b);
    }
    *out = (Spec *)PyMem_RawCalloc(1, (size_t)m * sizeof(Spec) + (size_t)total + 1);
    if (!*out) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    bytes = (unsigned char *)(*out + m);
    for (i = 0; i < m; i++) {
        PyObject *it = PySequence_Fast_GET_ITEM(fast, i);
        PyObject *b = with_code ? PyTuple_GET_ITEM(it, 1) : it;
        int code = 0;
        if (with_code) {
            code = (int)PyLong_AsLong(PyTuple_GET_ITEM(it, 0));
            if (code == -1 && PyErr_Occurred()) {
                Py_DECREF(fast);
                return -1;
            }
        }
        (*out)[i].len = PyBytes_GET_SIZE(b);
        (*out)[i].code = code;
        (*out)[i].s = bytes;
        memcpy(bytes, PyBytes_AS_STRING(b), (size_t)(*out)[i].len);
        bytes += (*out)[i].len;
    }
    *n = m;
    Py_DECREF(fast);
    return 0;
}

/* ---------------------------------------------------------------- logger stamps */

static const int MDAYS[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};

/* days since 1970-01-01 of a civil date (proleptic Gregorian) */
static int64_t days_from_civil(int64_t y, int64_t m, int64_t d) {
    int64_t era, yoe, doy, doe;
    y -= m <= 2;
    era = (y >= 0 ? y : y - 399) / 400;
    yoe = y - era * 400;
    doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
    doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    return era * 146097 + doe - 719468;
}

/* A stamp template (YYYY MM DD HH mm SS fff and literal separators), compiled once per call:
 * where its literals and each field's digits are, so a stamp is read with fixed-count loops. */
#define TMPL_MAX 64
typedef struct {
    int L, nlit, ndig;
    int lit_pos[TMPL_MAX];
    unsigned char lit_ch[TMPL_MAX];
    int dig_pos[TMPL_MAX];
    int start[7], count[7]; /* Y M D H m S f */
    int plen;               /* bytes before the seconds (all of Y M D H m): 0 = no reuse */
    int nslit, nsdig;       /* literals and digits from plen on */
    int slit_pos[TMPL_MAX], sdig_pos[TMPL_MAX];
    unsigned char slit_ch[TMPL_MAX];
    int have_last;          /* the last valid stamp's first plen bytes, and their part of the time */
    unsigned char last[TMPL_MAX];
    double last_a;
    int nwords;             /* the same, per 8-byte word, for SWAR matching */
    uint64_t lit_mask[TMPL_MAX / 8], lit_expect[TMPL_MAX / 8], dig_mask[TMPL_MAX / 8];
    uint64_t dig_hi[TMPL_MAX / 8], dig_30[TMPL_MAX / 8], dig_06[TMPL_MAX / 8];
} Tmpl;

static int compile_tmpl(const unsigned char *t, Py_ssize_t L, Tmpl *out) {
    static const char keys[7] = {'Y', 'M', 'D', 'H', 'm', 'S', 'f'};
    Py_ssize_t i;
    int f;
    if (L <= 0 || L > TMPL_MAX) return -1;
    memset(out, 0, sizeof(*out));
    out->L = (int)L;
    for (f = 0; f < 7; f++) out->start[f] = -1;
    for (i = 0; i < L; i++) {
        const char *kp = memchr(keys, t[i], 7);
        if (!kp) {
            out->lit_pos[out->nlit] = (int)i;
            out->lit_ch[out->nlit++] = t[i];
            continue;
        }
        f = (int)(kp - keys);
        out->dig_pos[out->ndig++] = (int)i;
        if (out->start[f] < 0) out->start[f] = (int)i;
        if (out->start[f] + out->count[f] != i) return -1; /* a field's digits must be contiguous */
        out->count[f]++;
    }
    for (f = 0; f < 6; f++)
        if (out->count[f] == 0) return -1;
    out->nwords = (int)((L + 7) / 8);
    for (i = 0; i < L; i++) {
        int w = (int)(i / 8), sh = (int)(8 * (i % 8));
        if (memchr(keys, t[i], 7)) {
            out->dig_mask[w] |= 0xFFull << sh;
        } else {
            out->lit_mask[w] |= 0xFFull << sh;
            out->lit_expect[w] |= (uint64_t)t[i] << sh;
        }
    }
    out->plen = out->start[5];
    for (f = 0; f < 5; f++)
        if (out->start[f] + out->count[f] > out->plen) out->plen = 0;
    if (out->count[6] && out->start[6] < out->start[5]) out->plen = 0;
    for (i = 0; i < out->nlit; i++)
        if (out->lit_pos[i] >= out->plen) {
            out->slit_pos[out->nslit] = out->lit_pos[i];
            out->slit_ch[out->nslit++] = out->lit_ch[i];
        }
    for (i = 0; i < out->ndig; i++)
        if (out->dig_pos[i] >= out->plen) out->sdig_pos[out->nsdig++] = out->dig_pos[i];
    for (i = 0; i < out->nwords; i++) {
        out->dig_hi[i] = out->dig_mask[i] & 0xF0F0F0F0F0F0F0F0ull;
        out->dig_30[i] = out->dig_mask[i] & 0x3030303030303030ull;
        out->dig_06[i] = out->dig_mask[i] & 0x0606060606060606ull;
    }
    return 0;
}

static inline int64_t tmpl_field(const unsigned char *p, const Tmpl *t, int f) {
    const unsigned char *q = p + t->start[f];
    switch (t->count[f]) {
        case 1: return q[0] - '0';
        case 2: return (q[0] - '0') * 10 + (q[1] - '0');
        case 3: return (q[0] - '0') * 100 + (q[1] - '0') * 10 + (q[2] - '0');
        case 4: return (q[0] - '0') * 1000 + (q[1] - '0') * 100 + (q[2] - '0') * 10 + (q[3] - '0');
        default: {
            int64_t v = 0;
            int i;
            for (i = 0; i < t->count[f]; i++) v = 10 * v + (q[i] - '0');
            return v;
        }
    }
}

/* whether the stamp at p has the template's literals and digits where it says: word by word
 * (SWAR) when the words are readable (wide), else byte by byte */
static inline int tmpl_match(const unsigned char *p, const Tmpl *t, int wide) {
    int i;
    if (wide) {
        for (i = 0; i < t->nwords; i++) {
            uint64_t w = load8(p + 8 * i), x = w & t->dig_mask[i];
            if ((w & t->lit_mask[i]) != t->lit_expect[i]) return 0;
            if ((x & t->dig_hi[i]) != t->dig_30[i] || ((x + t->dig_06[i]) & t->dig_hi[i]) != t->dig_30[i]) return 0;
        }
        return 1;
    }
    for (i = 0; i < t->nlit; i++)
        if (p[t->lit_pos[i]] != t->lit_ch[i]) return 0;
    for (i = 0; i < t->ndig; i++)
        if ((unsigned)(p[t->dig_pos[i]] - '0') > 9u) return 0;
    return 1;
}

/* The stamp at p laid out as t; NaN if it does not match. The arithmetic is that of
 * layouts._template_parse, in the same order (so both engines give the same doubles). A stamp
 * that starts like the last valid one (same date, hour and minute) reuses that part. */
static double template_stamp(const unsigned char *p, Tmpl *t, int wide) {
    int64_t y, mo, da, hh, mi, ss;
    int leap, i;
    double frac, a;
    if (t->have_last && memcmp(p, t->last, (size_t)t->plen) == 0) {
        for (i = 0; i < t->nslit; i++)
            if (p[t->slit_pos[i]] != t->slit_ch[i]) return NAN;
        for (i = 0; i < t->nsdig; i++)
            if ((unsigned)(p[t->sdig_pos[i]] - '0') > 9u) return NAN;
        ss = tmpl_field(p, t, 5);
        if (ss > 60) return NAN;
        frac = t->count[6] ? (double)tmpl_field(p, t, 6) / P10[t->count[6]] : 0.0;
        return t->last_a + (double)ss + frac;
    }
    if (!tmpl_match(p, t, wide)) return NAN;
    y = tmpl_field(p, t, 0);
    mo = tmpl_field(p, t, 1);
    da = tmpl_field(p, t, 2);
    hh = tmpl_field(p, t, 3);
    mi = tmpl_field(p, t, 4);
    ss = tmpl_field(p, t, 5);
    if (mo < 1 || mo > 12 || da < 1 || da > 31 || hh > 23 || mi > 59 || ss > 60) return NAN;
    leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    if (da > MDAYS[mo - 1] + (mo == 2 && leap)) return NAN;
    frac = t->count[6] ? (double)tmpl_field(p, t, 6) / P10[t->count[6]] : 0.0;
    a = (double)(days_from_civil(y, mo, 1) + da - 1) * 86400.0 + (double)hh * 3600.0 + (double)mi * 60.0;
    if (t->plen > 0) {
        memcpy(t->last, p, (size_t)t->plen);
        t->last_a = a;
        t->have_last = 1;
    }
    return a + (double)ss + frac;
}

/* ---------------------------------------------------------------- the scan */

/* a writable C-contiguous array of items of itemsize bytes, of at least bytes bytes */
static int get_buf(PyObject *o, Py_buffer *v, Py_ssize_t bytes, Py_ssize_t itemsize, const char *name) {
    if (PyObject_GetBuffer(o, v, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return -1;
    if (v->itemsize != itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: items of %zd bytes, %zd expected", name, v->itemsize, itemsize);
        PyBuffer_Release(v);
        return -1;
    }
    if (v->len < bytes) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, %zd needed", name, v->len, bytes);
        PyBuffer_Release(v);
        return -1;
    }
    return 0;
}

/* the first min(len, 8) bytes of a field, zero-padded; control bytes (below 0x20: NUL, CR, ESC,
 * ...) and non-ASCII bytes read as '?' (as tables.gather_text and the numpy reader read them) */
static inline uint64_t pack_text(const unsigned char *p, Py_ssize_t len, int wide) {
    uint64_t w = 0, vm = len >= 8 ? ~0ull : (1ull << (8 * len)) - 1, x;
    if (wide)
        w = load8(p) & vm;
    else
        memcpy(&w, p, (size_t)(len < 8 ? len : 8));
    x = w | ~vm; /* the padding bytes 0xFF: neither below 0x20 nor (in w) at or above 0x80 */
    if ((w & 0x8080808080808080ull) | ((x - 0x2020202020202020ull) & ~x & 0x8080808080808080ull)) {
        int b, nb = len < 8 ? (int)len : 8;
        for (b = 0; b < nb; b++) {
            unsigned char c = (unsigned char)(w >> (8 * b));
            if (c < 0x20 || c >= 0x80) w = (w & ~((uint64_t)0xFF << (8 * b))) | ((uint64_t)'?' << (8 * b));
        }
    }
    return w;
}

/* A field's number. Fast path (16 bytes or fewer, at most 15 digits, no exponent, and 32
 * readable bytes): SSE2 classifies the bytes, the digit runs before and after the point are
 * reduced by digits16, and m / 10^f is exact-then-rounded. Else the validating parser. */
static ALWAYS_INLINE double field_number(const unsigned char *p, Py_ssize_t len, int wide) {
#ifdef HAVE_SSE2
    if (wide && len <= 16) {
        __m128i v = _mm_loadu_si128((const __m128i *)p);
        __m128i t = _mm_sub_epi8(v, _mm_set1_epi8('0'));
        unsigned valid = (1u << len) - 1;
        unsigned dig = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(t, _mm_set1_epi8(9)), t)) & valid;
        unsigned dot = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8('.'))) & valid;
        unsigned sign = (p[0] == '-' || p[0] == '+') ? 1u : 0u;
        unsigned other = valid & ~dig & ~dot & ~sign;
        if (other == 0 && (dot & (dot - 1)) == 0) {
            int st = (int)sign, dp = dot ? __builtin_ctz(dot) : (int)len;
            int ni = dp - st, nfr = dot ? (int)len - dp - 1 : 0;
            if (ni + nfr > 0 && ni + nfr <= 15) { /* every other byte is a digit (checked above) */
                int64_t iv = digits16_known(p + st, ni), fv = digits16_known(p + dp + 1, nfr);
                double val = (double)(iv * I10[nfr] + fv);
                if (nfr) val /= P10[nfr];
                return p[0] == '-' ? -val : val;
            }
            if (ni + nfr == 0) return NAN;
        } else if (!(valid & ((unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8('e'))) |
                              (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8('E')))))) {
            return NAN; /* a character no number has */
        }
    }
#endif
    return parse_num(p, len);
}

/* What the scanner does with one field of one telegram (Python builds these from the field
 * tables and rules.KINDS, engine_compiled._field_specs): the operation, its range, the
 * largest degrees of a ddmm field, and the allowed texts. */
typedef struct {
    uint8_t kind;       /* Python's code of the operation; OP_* once state_setup has mapped it */
    uint8_t nchoices, clen[MAX_CHOICES];
    uint8_t keep;       /* keep where the field is (set by state_setup: text, raw and absent fields) */
    uint8_t pad;
    double lo, hi;      /* NaN: no bound */
    double deg_max;     /* ddmm: the largest degrees (90 for latitudes, 180 for longitudes) */
    uint64_t choice[MAX_CHOICES]; /* packed as pack_text packs (nchoices = 0: not checked here) */
} FieldSpec;

/* one data field [fs, fend): where it is, and its number or its packed text by its operation
 * (the other array is left as it was: it is not read for that field); *bad and *range get the
 * field's bit when it is not valid (not a number, not whole, not a choice) / out of range.
 * The conversions are those of tables._by_kind, operation for operation, with the limits of
 * the configuration (cf). */
static ALWAYS_INLINE void put_field(const unsigned char *d, Py_ssize_t size, Py_ssize_t fs, Py_ssize_t fend,
                                    const FieldSpec *fsp, const Config *cf, uint32_t bit, double *V, uint64_t *P,
                                    uint32_t *O, uint16_t *Lf, uint32_t *bad, uint32_t *range) {
    Py_ssize_t len = fend - fs;
    int wide = fs + 32 <= size;
    const int kind = fsp->kind;
    if (fsp->keep) { /* where it is: kept for text and unconverted fields only */
        *O = (uint32_t)fs;
        *Lf = (uint16_t)(len > 65535 ? 65535 : len);
    }
    if (kind == OP_TEXT) {
        uint64_t w = len ? pack_text(d + fs, len, wide) : 0;
        *P = w;
        if (len && fsp->nchoices) {
            int c, hit = 0;
            for (c = 0; c < fsp->nchoices; c++) hit |= fsp->clen[c] == len && fsp->choice[c] == w;
            if (!hit) *bad |= bit;
        }
        return;
    }
    {
        double v = len ? field_number(d + fs, len, wide) : NAN;
        if (!isfinite(v)) {
            *V = v;
            if (len) *bad |= bit;
            return;
        }
        switch (kind) {
            case OP_WHOLE:
                if (v != floor(v)) *bad |= bit;
                break;
            case OP_HMS: {
                double h = floor(v / 10000.0), mi = floor(v / 100.0) - 100.0 * h;
                double sec = v - 10000.0 * h - 100.0 * mi;
                if (v < 0 || h > cf->hms_h || mi > cf->hms_m || sec >= cf->hms_s) *range |= bit;
                v = 3600.0 * h + 60.0 * mi + sec;
                break;
            }
            case OP_DDMM: {
                double a = fabs(v), deg = floor(a / 100.0), minutes = a - 100.0 * deg;
                if (minutes >= cf->ddmm_min || v < 0 || deg > fsp->deg_max) *range |= bit;
                v = deg + minutes / 60.0;
                break;
            }
            default:
                break;
        }
        if (v < fsp->lo || v > fsp->hi) *range |= bit; /* false for a NaN bound */
        *V = v;
    }
}

/* the first byte ch in [from, to), or to (inlined: the spans are short, a libc call costs more) */
static inline Py_ssize_t find_byte(const unsigned char *d, Py_ssize_t from, Py_ssize_t to, Py_ssize_t size,
                                   unsigned char ch) {
#ifdef HAVE_SSE2
    const __m128i c16 = _mm_set1_epi8((char)ch);
    while (from < to && from + 16 <= size) {
        unsigned m = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_loadu_si128((const __m128i *)(d + from)), c16));
        if (m) {
            Py_ssize_t c = from + __builtin_ctz(m);
            return c < to ? c : to;
        }
        from += 16;
    }
    if (from >= to) return to;
#endif
    while (from < to && d[from] != ch) from++;
    return from;
}

/* the next comma in [from, fe), or fe */
static inline Py_ssize_t next_comma(const unsigned char *d, Py_ssize_t from, Py_ssize_t fe, Py_ssize_t size) {
    return find_byte(d, from, fe, size, ',');
}

/* XOR of d[from..to) (size: the buffer's, for the last word's read) */
static inline unsigned char xor_range(const unsigned char *d, Py_ssize_t from, Py_ssize_t to, Py_ssize_t size) {
    uint64_t x = 0;
    unsigned char r;
    while (from + 8 <= to) {
        x ^= load8(d + from);
        from += 8;
    }
    if (from < to && from + 8 <= size) { /* the last 1..7 bytes, masked from one word */
        x ^= load8(d + from) & ((1ull << (8 * (to - from))) - 1);
        from = to;
    }
    x ^= x >> 32;
    x ^= x >> 16;
    x ^= x >> 8;
    r = (unsigned char)x;
    while (from < to) r ^= d[from++];
    return r;
}

/* The arrays a scan writes, as attributes of job.arrays: name, extent (per line: room; per
 * position of a known telegram's line: capacity; per (field, position): n_fields x capacity;
 * per telegram: its count), item size and numpy type. Exported as _scan.ARRAYS. */
enum { EXT_LINE, EXT_POSITION, EXT_FIELD, EXT_CODE };
static const char *const EXT_NAMES[4] = {"line", "position", "field", "code"};
typedef struct {
    const char *name;
    int extent, itemsize;
    const char *dtype;
} ArraySpec;
enum { A_STARTS, A_ENDS, A_S0, A_AEND, A_FLAGS, A_CODE, A_STAMPS, A_VALUES, A_PACKED, A_OFFSET, A_LENGTH,
       A_NDATA, A_LINE_OF, A_EMPTY, A_BAD, A_RANGE, A_KFLAGS, A_COUNTS, A_BASE, NA };
static const ArraySpec ARRAYS[NA] = {
    {"starts", EXT_LINE, 8, "<i8"},         {"ends", EXT_LINE, 8, "<i8"},
    {"s0", EXT_LINE, 8, "<i8"},             {"aend", EXT_LINE, 8, "<i8"},
    {"flags", EXT_LINE, 1, "u1"},           {"code", EXT_LINE, 2, "<i2"},
    {"stamps", EXT_LINE, 8, "<f8"},         {"values", EXT_FIELD, 8, "<f8"},
    {"packed", EXT_FIELD, 8, "<u8"},        {"offset", EXT_FIELD, 4, "<u4"},
    {"length", EXT_FIELD, 2, "<u2"},        {"ndata", EXT_POSITION, 2, "<i2"},
    {"line_of", EXT_POSITION, 8, "<i8"},    {"empty_bits", EXT_POSITION, 4, "<u4"},
    {"bad_bits", EXT_POSITION, 4, "<u4"},   {"range_bits", EXT_POSITION, 4, "<u4"},
    {"known_flags", EXT_POSITION, 1, "u1"}, {"counts", EXT_CODE, 8, "<i8"},
    {"base", EXT_CODE, 8, "<i8"},
};

/* Everything one scan needs, taken from the job while holding the GIL; the scan itself
 * (run_state) uses no Python API, so it can run in a thread of its own. */
typedef struct {
    Py_buffer buf;
    int have_buf;
    Py_buffer v[NA];
    int nv;
    Py_buffer caps_buf;
    int have_caps;
    Config cf; /* the configuration when the scan was set up */
    Specs sp;
    Spec *tmpl;
    Py_ssize_t n_tmpl;
    Slot *cache;
    Tmpl *ctm;
    unsigned char *nfields_of; /* a copy: each telegram's field count */
    FieldSpec *specs;          /* a copy, with kind mapped to OP_* and keep set */
    int k, nf, stamp_mode, ncodes;
    Py_ssize_t n, cap;
    Py_ssize_t lines; /* the result: lines scanned (more than n: the count, nothing scanned) */
    const int64_t *caps; /* capacity of each telegram's region (NULL: exact counts, two passes) */
    int64_t *base;       /* where each telegram's region starts (output) */
    int overflow;
} ScanState;

#define MAX_CODES 4096
#define MAX_FIELDS 4096

static void state_release(ScanState *S) {
    int i;
    PyMem_RawFree(S->cache);
    PyMem_RawFree(S->ctm);
    for (i = 0; i < S->nv; i++)
        if (S->v[i].obj) PyBuffer_Release(&S->v[i]);
    S->nv = 0;
    if (S->have_caps) PyBuffer_Release(&S->caps_buf);
    S->have_caps = 0;
    PyMem_RawFree(S->sp.address);
    PyMem_RawFree(S->sp.talker);
    PyMem_RawFree(S->sp.literal);
    PyMem_RawFree(S->sp.lead);
    PyMem_RawFree(S->tmpl);
    PyMem_RawFree(S->specs);
    PyMem_RawFree(S->nfields_of);
    S->specs = NULL;
    S->nfields_of = NULL;
    S->cache = NULL;
    S->ctm = NULL;
    S->tmpl = NULL;
    memset(&S->sp, 0, sizeof(S->sp));
    if (S->have_buf) PyBuffer_Release(&S->buf);
    S->have_buf = 0;
}

/* obj.name as a C integer (-1 with an exception set on failure: check PyErr_Occurred) */
static Py_ssize_t attr_ssize(PyObject *obj, const char *name) {
    Py_ssize_t v;
    PyObject *o = PyObject_GetAttrString(obj, name);
    if (!o) return -1;
    v = PyNumber_AsSsize_t(o, PyExc_OverflowError);
    Py_DECREF(o);
    return v;
}

/* obj.name, which must be bytes: a copy of it in *out (*len bytes) */
static int attr_bytes(PyObject *obj, const char *name, unsigned char **out, Py_ssize_t *len) {
    PyObject *o = PyObject_GetAttrString(obj, name);
    if (!o) return -1;
    if (!PyBytes_Check(o)) {
        PyErr_Format(PyExc_TypeError, "tables.%s must be bytes", name);
        Py_DECREF(o);
        return -1;
    }
    *len = PyBytes_GET_SIZE(o);
    *out = (unsigned char *)PyMem_RawMalloc((size_t)*len + 1);
    if (!*out) {
        Py_DECREF(o);
        PyErr_NoMemory();
        return -1;
    }
    memcpy(*out, PyBytes_AS_STRING(o), (size_t)*len);
    Py_DECREF(o);
    return 0;
}

/* obj.name read as a spec table (read_specs) */
static int attr_specs(PyObject *obj, const char *name, Spec **out, Py_ssize_t *n, int with_code) {
    int r;
    PyObject *o = PyObject_GetAttrString(obj, name);
    if (!o) return -1;
    r = read_specs(o, out, n, with_code, name);
    Py_DECREF(o);
    return r;
}

/* the registry's tables from job.tables */
static int setup_tables(ScanState *S, PyObject *tables) {
    Py_ssize_t n_nfields = 0, n_specs = 0, i;
    unsigned char *specs_bytes = NULL;
    S->nf = (int)attr_ssize(tables, "n_fields");
    if (S->nf == -1 && PyErr_Occurred()) return -1;
    if (attr_bytes(tables, "fields_per_code", &S->nfields_of, &n_nfields) < 0) return -1;
    S->ncodes = (int)(n_nfields > MAX_CODES ? MAX_CODES + 1 : n_nfields);
    if (S->nf < 1 || S->nf > MAX_FIELDS || S->ncodes > MAX_CODES) {
        PyErr_Format(PyExc_ValueError, "tables: %d fields of %zd telegrams (at most %d of %d)", S->nf, n_nfields,
                     MAX_FIELDS, MAX_CODES);
        return -1;
    }
    if (attr_bytes(tables, "field_specs", &specs_bytes, &n_specs) < 0) return -1;
    S->specs = (FieldSpec *)specs_bytes;
    if (n_specs != (Py_ssize_t)S->ncodes * S->nf * (Py_ssize_t)sizeof(FieldSpec)) {
        PyErr_Format(PyExc_ValueError, "tables.field_specs: %zd bytes, %zd expected (%d telegrams of %d fields)",
                     n_specs, (Py_ssize_t)S->ncodes * S->nf * (Py_ssize_t)sizeof(FieldSpec), S->ncodes, S->nf);
        return -1;
    }
    for (i = 0; i < (Py_ssize_t)S->ncodes * S->nf; i++) {
        int code = S->specs[i].kind, op;
        if (code >= S->cf.n_codes) {
            PyErr_Format(PyExc_ValueError, "tables.field_specs: operation code %d not configured", code);
            return -1;
        }
        op = S->cf.op_of[code];
        if (S->specs[i].nchoices > MAX_CHOICES) {
            PyErr_Format(PyExc_ValueError, "tables.field_specs: %d choices (at most %d)", S->specs[i].nchoices,
                         MAX_CHOICES);
            return -1;
        }
        S->specs[i].kind = (uint8_t)op;
        S->specs[i].keep = op == OP_TEXT || op == OP_RAW || op == OP_NONE;
    }
    if (attr_specs(tables, "address", &S->sp.address, &S->sp.n_address, 1) < 0 ||
        attr_specs(tables, "talker", &S->sp.talker, &S->sp.n_talker, 1) < 0 ||
        attr_specs(tables, "literal", &S->sp.literal, &S->sp.n_literal, 1) < 0 ||
        attr_specs(tables, "lead", &S->sp.lead, &S->sp.n_lead, 1) < 0)
        return -1;
    return 0;
}

/* the arrays from job.arrays, each checked against ARRAYS for its item size and length */
static int setup_arrays(ScanState *S, PyObject *arrays) {
    int i;
    for (i = 0; i < NA; i++) {
        const ArraySpec *a = &ARRAYS[i];
        Py_ssize_t items = a->extent == EXT_LINE ? S->n : a->extent == EXT_POSITION ? S->cap
                           : a->extent == EXT_FIELD ? S->cap * S->nf : (Py_ssize_t)S->ncodes;
        PyObject *o = PyObject_GetAttrString(arrays, a->name);
        int r;
        if (!o) return -1;
        r = get_buf(o, &S->v[i], items * a->itemsize, a->itemsize, a->name);
        Py_DECREF(o);
        if (r < 0) return -1;
        S->nv = i + 1;
    }
    S->base = (int64_t *)S->v[A_BASE].buf;
    return 0;
}

static int state_setup(ScanState *S, PyObject *job) {
    PyObject *o;
    int i, r;
    memset(S, 0, sizeof(*S));
    if (!CONFIG.ready) {
        PyErr_SetString(PyExc_RuntimeError, "the scanner is not configured (engine_compiled calls configure())");
        return -1;
    }
    S->cf = CONFIG;
    o = PyObject_GetAttrString(job, "buf");
    if (!o) return -1;
    r = PyObject_GetBuffer(o, &S->buf, PyBUF_SIMPLE);
    Py_DECREF(o);
    if (r < 0) return -1;
    S->have_buf = 1;
    S->k = (int)attr_ssize(job, "prefix_spaces");
    if (S->k == -1 && PyErr_Occurred()) return -1;
    S->n = attr_ssize(job, "room");
    if (S->n == -1 && PyErr_Occurred()) return -1;
    S->cap = attr_ssize(job, "capacity");
    if (S->cap == -1 && PyErr_Occurred()) return -1;
    S->stamp_mode = (int)attr_ssize(job, "stamp_mode");
    if (S->stamp_mode == -1 && PyErr_Occurred()) return -1;
    o = PyObject_GetAttrString(job, "tables");
    if (!o) return -1;
    r = setup_tables(S, o);
    Py_DECREF(o);
    if (r < 0) return -1;
    if (S->n < 0 || S->cap < S->n || S->k < 0 || S->stamp_mode < 0 || S->stamp_mode > 2) {
        PyErr_Format(PyExc_ValueError, "bad sizes: room %zd, capacity %zd, prefix_spaces %d, stamp_mode %d", S->n,
                     S->cap, S->k, S->stamp_mode);
        return -1;
    }
    /* the largest product below, 8 * cap * nf bytes, must not overflow (nf <= MAX_FIELDS) */
    if (S->cap > PY_SSIZE_T_MAX / 8 / S->nf) {
        PyErr_SetString(PyExc_ValueError, "capacity too large: its arrays' sizes overflow");
        return -1;
    }
    if (S->buf.len >= (Py_ssize_t)0xFFFFFFFF) {
        PyErr_SetString(PyExc_ValueError, "chunk of 4 GiB or more");
        return -1;
    }
    o = PyObject_GetAttrString(job, "arrays");
    if (!o) return -1;
    r = setup_arrays(S, o);
    Py_DECREF(o);
    if (r < 0) return -1;
    o = PyObject_GetAttrString(job, "caps");
    if (!o) return -1;
    if (o != Py_None) { /* None: exact counts */
        r = get_buf(o, &S->caps_buf, 8 * (Py_ssize_t)S->ncodes, 8, "caps");
        Py_DECREF(o);
        if (r < 0) return -1;
        S->have_caps = 1;
        {
            int64_t tot = 0, *caps = (int64_t *)S->caps_buf.buf;
            for (i = 0; i < S->ncodes; i++) {
                if (caps[i] < 0 || caps[i] > (int64_t)S->cap - tot) break; /* no sum past cap (nor overflow) */
                tot += caps[i];
            }
            if (i == S->ncodes && tot <= S->cap) S->caps = caps; /* else: exact counts */
        }
    } else {
        Py_DECREF(o);
    }
    if (attr_specs(job, "templates", &S->tmpl, &S->n_tmpl, 0) < 0) return -1;
    S->cache = (Slot *)PyMem_RawMalloc(CACHE * sizeof(Slot));
    S->ctm = (Tmpl *)PyMem_RawMalloc(sizeof(Tmpl) * (size_t)(S->n_tmpl ? S->n_tmpl : 1));
    if (!S->cache || !S->ctm) {
        PyErr_NoMemory();
        return -1;
    }
    for (i = 0; i < CACHE; i++) S->cache[i].len = -1;
    for (i = 0; i < S->n_tmpl; i++)
        if (compile_tmpl(S->tmpl[i].s, S->tmpl[i].len, &S->ctm[i]) < 0) {
            PyErr_Format(PyExc_ValueError, "stamp template %d is not of YYYY MM DD HH mm SS [f..] and separators", i);
            return -1;
        }
    return 0;
}

/* where pass 2 writes: the chunk, its per-line arrays and the (field x position) arrays */
typedef struct {
    const unsigned char *d;
    Py_ssize_t size, cap;
    int nf;
    const int64_t *ends;
    const uint8_t *flags;
    const int64_t *aend;
    const unsigned char *nfields_of;
    const FieldSpec *specs;
    const Config *cf;
    double *vals;
    uint64_t *packed;
    uint32_t *off;
    uint16_t *flen;
    uint32_t *emask, *bmask, *rmask;
    int16_t *ndata;
    int64_t *line_of;
    uint8_t *kflags; /* the line's flags, per position */
} PlaceCtx;

/* pass 2 for line ii of telegram cd: its data fields into column p */
static inline void place_line(const PlaceCtx *X, Py_ssize_t ii, Py_ssize_t p, int cd) {
    const unsigned char *d = X->d;
    const Py_ssize_t size = X->size, cap = X->cap;
    const int nf = X->nf;
    const int nfc = X->nfields_of[cd] < nf ? X->nfields_of[cd] : nf;
    const FieldSpec *fsp = X->specs + (Py_ssize_t)cd * nf;
    const int has_ck = (X->flags[ii] & X->cf->has_ck) != 0;
    Py_ssize_t fe = has_ck ? X->ends[ii] - 3 : X->ends[ii], q = (Py_ssize_t)X->aend[ii];
    int j, cnt = 0, last = 0;
    uint32_t em = 0, bm = 0, rm = 0, scratch = 0;
    X->line_of[p] = ii;
    X->kflags[p] = X->flags[ii];
    while (q < fe) { /* d[q] == ',' : a field starts at q+1 */
        Py_ssize_t fs = q + 1, fend = next_comma(d, fs, fe, size);
        if (cnt < nfc) {
            Py_ssize_t at = (Py_ssize_t)cnt * cap + p;
            uint32_t bit = cnt < MASK_BITS ? 1u << cnt : 0;
            put_field(d, size, fs, fend, &fsp[cnt], X->cf, bit, X->vals + at, X->packed + at, X->off + at, X->flen + at,
                      bit ? &bm : &scratch, bit ? &rm : &scratch);
            if (fend == fs) em |= bit;
        }
        cnt++;
        if (fend > fs) last = cnt;
        q = fend;
    }
    for (j = cnt; j < nfc; j++) { /* past the end of the sentence: empty */
        Py_ssize_t at = (Py_ssize_t)j * cap + p;
        int kind = fsp[j].kind;
        if (kind == OP_TEXT) {
            X->packed[at] = 0;
        } else {
            X->vals[at] = NAN;
        }
        if (fsp[j].keep) {
            X->off[at] = 0;
            X->flen[at] = 0;
        }
        if (j < MASK_BITS) em |= 1u << j;
    }
    X->emask[p] = em;
    X->bmask[p] = bm;
    X->rmask[p] = rm;
    {
        int nd = has_ck ? cnt : last;
        X->ndata[p] = (int16_t)(nd > 32767 ? 32767 : nd);
    }
}

/* lines a block of pass 1 has before its pass 2 (so the block's lines are re-read from L2) */
#define BLOCK_BYTES (192 * 1024)

/* pass 2 for lines [from, to) in the regions of S->caps (nxb: each telegram's next column);
 * sets S->overflow, and stops, at the first line its region has no room for */
static Py_ssize_t place_block(const PlaceCtx *X, ScanState *S, const int16_t *code, int64_t *nxb, Py_ssize_t from,
                              Py_ssize_t to) {
    for (; from < to; from++) {
        int cd = code[from];
        if (cd < 0) continue;
        if (nxb[cd] >= S->base[cd] + S->caps[cd]) {
            S->overflow = 1;
            break;
        }
        place_line(X, from, (Py_ssize_t)nxb[cd]++, cd);
    }
    return from;
}

/* The scan proper: no Python API (runs with the GIL released, in any thread). */
static void run_state(ScanState *S) {
    const Py_buffer buf = S->buf;
    const int k = S->k, nf = S->nf, stamp_mode = S->stamp_mode, ncodes = S->ncodes;
    const Py_ssize_t n = S->n, cap = S->cap, n_tmpl = S->n_tmpl;
    const unsigned char *nfields_of = S->nfields_of;
    const FieldSpec *specs = S->specs;
    Py_buffer *v = S->v;
    Specs sp = S->sp;
    Spec *tmpl = S->tmpl;
    Slot *cache = S->cache;
    Tmpl *ctm = S->ctm;
    Py_ssize_t lines = 0;
    {
        const unsigned char *d = (const unsigned char *)buf.buf;
        const Py_ssize_t size = buf.len;
        int64_t *starts = (int64_t *)v[A_STARTS].buf, *ends = (int64_t *)v[A_ENDS].buf, *s0 = (int64_t *)v[A_S0].buf;
        uint8_t *flags = (uint8_t *)v[A_FLAGS].buf;
        int16_t *code = (int16_t *)v[A_CODE].buf;
        double *stamps = (double *)v[A_STAMPS].buf;
        int64_t *counts = (int64_t *)v[A_COUNTS].buf, *line_of = (int64_t *)v[A_LINE_OF].buf;
        int16_t *ndata = (int16_t *)v[A_NDATA].buf;
        double *vals = (double *)v[A_VALUES].buf;
        uint64_t *packed = (uint64_t *)v[A_PACKED].buf;
        uint32_t *off = (uint32_t *)v[A_OFFSET].buf;
        uint16_t *flen = (uint16_t *)v[A_LENGTH].buf;
        int64_t *aend = (int64_t *)v[A_AEND].buf;
        uint32_t *emask = (uint32_t *)v[A_EMPTY].buf, *bmask = (uint32_t *)v[A_BAD].buf;
        uint32_t *rmask = (uint32_t *)v[A_RANGE].buf;
        uint8_t *kflags = (uint8_t *)v[A_KFLAGS].buf;
        const uint8_t F_BLANK = S->cf.blank, F_LAYOUT_BAD = S->cf.layout_bad, F_HAS_CK = S->cf.has_ck;
        const uint8_t F_CK_OK = S->cf.ck_ok;
        Py_ssize_t pos = 0;
        int c_;
        /* pass 1: lines, prefix and stamp, checksum, telegram code; with capacities per telegram
         * given (caps), each block of BLOCK_BYTES gets its pass 2 at once, while it is in cache */
        PlaceCtx X0 = {d, size, cap, nf, ends, flags, aend, nfields_of, specs, &S->cf, vals, packed, off, flen,
                       emask, bmask, rmask, ndata, line_of, kflags};
        int64_t nxb[MAX_CODES];
        Py_ssize_t placed = 0, block_start = 0;
        S->overflow = 0;
        for (c_ = 0; c_ < ncodes; c_++) counts[c_] = 0;
        if (S->caps) {
            int64_t acc = 0;
            for (c_ = 0; c_ < ncodes; c_++) {
                S->base[c_] = nxb[c_] = acc;
                acc += S->caps[c_];
            }
        }
        while (pos < size) {
            if (lines == n) {
                /* more lines than the arrays have room for: the result is the count of lines
                 * (the caller scans again with room enough) */
                Py_ssize_t count = lines;
                while (pos < size) {
                    pos = find_byte(d, pos, size, size, '\n') + 1;
                    count++;
                }
                S->lines = count;
                return;
            }
            if (S->caps && !S->overflow && pos - block_start >= BLOCK_BYTES) {
                placed = place_block(&X0, S, code, nxb, placed, lines);
                block_start = pos;
            }
            Py_ssize_t st = pos, en = find_byte(d, pos, size, size, '\n'), s, fe, q, i_ = lines;
            uint8_t fl = 0;
            int cd = -1;
            double stamp = NAN;
            pos = en + 1;
            if (en > st && d[en - 1] == '\r') en--;
            starts[i_] = st;
            ends[i_] = en;
            s = st;
            if (en - st > S->cf.max_line) {
                /* too long (line_too_long, counted by Python from its length): not read */
                s0[i_] = st;
                stamps[i_] = NAN;
                aend[i_] = st;
                flags[i_] = 0;
                code[i_] = -1;
                lines++;
                continue;
            }
            if (en == st) {
                fl |= F_BLANK;
            } else if (k > 0) {
                int spaces = 0;
                q = st;
                while (q < en) {
                    q = find_byte(d, q, en, size, ' ');
                    if (q >= en) break;
                    if (++spaces == k) break;
                    q++;
                }
                if (spaces == k) {
                    s = q + 1;
                    /* the stamp: mode 1 = template by the prefix's length from the line start;
                     * mode 2 = the template's length ending at the prefix's last space */
                    if (stamp_mode == 1) {
                        Py_ssize_t plen = q - st, t;
                        for (t = 0; t < n_tmpl; t++)
                            if (tmpl[t].len == plen) {
                                stamp = template_stamp(d + st, &ctm[t], st + 8 * ctm[t].nwords <= size);
                                break;
                            }
                    } else if (stamp_mode == 2 && n_tmpl > 0) {
                        Py_ssize_t L = tmpl[0].len, b = q - L;
                        if (b >= st && b > 0 && d[b - 1] == ' ')
                            stamp = template_stamp(d + b, &ctm[0], b + 8 * ctm[0].nwords <= size);
                    }
                } else {
                    fl |= F_LAYOUT_BAD;
                }
            }
            s0[i_] = s;
            stamps[i_] = stamp;
            fe = en;
            aend[i_] = s;
            if (!(fl & (F_BLANK | F_LAYOUT_BAD))) {
                Py_ssize_t L = en - s;
                if (L >= 4 && (d[s] == '$' || d[s] == '!') && d[en - 3] == '*') {
                    int h1 = hexval(d[en - 2]), h2 = hexval(d[en - 1]);
                    if (h1 >= 0 && h2 >= 0) {
                        fl |= F_HAS_CK;
                        if (xor_range(d, s + 1, en - 3, size) == (unsigned char)(h1 * 16 + h2)) fl |= F_CK_OK;
                        fe = en - 3;
                    }
                }
                {
                    Py_ssize_t ae = next_comma(d, s, fe, size);
                    aend[i_] = ae;
                    cd = cached_code(&sp, cache, d + s, ae - s, size - s);
                    if (cd >= ncodes) cd = -1;
                    if (cd >= 0) counts[cd]++;
                }
            }
            flags[i_] = fl;
            code[i_] = (int16_t)cd;
            lines++;
        }
        if (S->caps && !S->overflow) placed = place_block(&X0, S, code, nxb, placed, lines);
        /* pass 2: with caps, the lines were placed block by block during pass 1, in regions of
         * those capacities; without, or if one overflowed, all are placed here, in regions of
         * the exact counts */
        if (!S->caps || S->overflow) {
            int64_t acc = 0;
            Py_ssize_t li;
            for (c_ = 0; c_ < ncodes; c_++) {
                S->base[c_] = nxb[c_] = acc;
                acc += counts[c_];
            }
            for (li = 0; li < lines; li++)
                if (code[li] >= 0) place_line(&X0, li, (Py_ssize_t)nxb[code[li]]++, code[li]);
        }
    }
    S->lines = lines;
}

static PyObject *scan(PyObject *self, PyObject *job) {
    ScanState S;
    Py_ssize_t lines;
    (void)self;
    if (state_setup(&S, job) < 0) {
        state_release(&S);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS run_state(&S);
    Py_END_ALLOW_THREADS
    lines = S.lines;
    state_release(&S);
    return PyLong_FromSsize_t(lines);
}

/* ---------------------------------------------------------------- a scan in a thread of its own */

typedef struct {
    PyObject_HEAD
    ScanState S;
    int state; /* 0 set up, 1 running in its thread, 2 done */
#ifdef HAVE_PTHREAD
    pthread_t th;
#endif
} JobObject;

#ifdef HAVE_PTHREAD
static void *job_thread(void *arg) {
    run_state(&((JobObject *)arg)->S);
    return NULL;
}
#endif

/* wait for the scan (GIL released while waiting; run here if no thread could be started,
 * unless run is 0) and free what it held; idempotent */
static void job_finish(JobObject *j, int run) {
#ifdef HAVE_PTHREAD
    if (j->state == 1) {
        Py_BEGIN_ALLOW_THREADS pthread_join(j->th, NULL);
        Py_END_ALLOW_THREADS
        j->state = 2;
    }
#endif
    if (j->state == 0 && run) {
        Py_BEGIN_ALLOW_THREADS run_state(&j->S);
        Py_END_ALLOW_THREADS
    }
    j->state = 2;
    state_release(&j->S);
}

static PyObject *job_wait(JobObject *j, PyObject *unused) {
    (void)unused;
    job_finish(j, 1);
    return PyLong_FromSsize_t(j->S.lines);
}

static void job_dealloc(JobObject *j) {
    job_finish(j, 0);
    Py_TYPE(j)->tp_free((PyObject *)j);
}

static PyMethodDef job_methods[] = {
    {"wait", (PyCFunction)job_wait, METH_NOARGS, "wait() -> lines scanned (waits for the scan's thread)"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject JobType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "usblcal.read.telegrams._scan.Job",
    .tp_basicsize = sizeof(JobObject),
    .tp_dealloc = (destructor)job_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A scan running in a thread of its own (from start()); wait() gives its result.",
    .tp_methods = job_methods,
};

static PyObject *start(PyObject *self, PyObject *job) {
    JobObject *j;
    (void)self;
    j = PyObject_New(JobObject, &JobType);
    if (!j) return NULL;
    j->state = 0;
    if (state_setup(&j->S, job) < 0) {
        j->state = 2;
        Py_DECREF(j); /* releases what was set up */
        return NULL;
    }
#ifdef HAVE_PTHREAD
    if (pthread_create(&j->th, NULL, job_thread, j) == 0) j->state = 1; /* else: run by wait() */
#endif
    return (PyObject *)j;
}

static PyObject *count_lines(PyObject *self, PyObject *args) {
    Py_buffer buf;
    (void)self;
    Py_ssize_t count = 0;
    if (!PyArg_ParseTuple(args, "y*", &buf)) return NULL;
    Py_BEGIN_ALLOW_THREADS {
        const unsigned char *d = (const unsigned char *)buf.buf, *e = d + buf.len, *p = d;
        while (p < e && (p = (const unsigned char *)memchr(p, '\n', (size_t)(e - p))) != NULL) {
            count++;
            p++;
        }
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&buf);
    return PyLong_FromSsize_t(count);
}

/* configure(ops, hms_limits, ddmm_minutes, flags, mask_fields, choices_max, choice_bytes, max_line):
 * the tables of rules.py (scanner_config()); scans set up later use them. */
static PyObject *configure(PyObject *self, PyObject *args, PyObject *kw) {
    static char *kwlist[] = {"ops", "hms_limits", "ddmm_minutes", "flags", "mask_fields", "choices_max",
                             "choice_bytes", "max_line", NULL};
    static const char *const flag_names[4] = {"blank", "layout_bad", "has_checksum", "checksum_ok"};
    PyObject *ops, *flags, *fast;
    Config C;
    Py_ssize_t i, nops;
    int mask_fields, choices_max, choice_bytes, seen = 0;
    uint8_t *flag_of[4];
    (void)self;
    memset(&C, 0, sizeof(C));
    if (!PyArg_ParseTupleAndKeywords(args, kw, "O(ddd)dO!iiin", kwlist, &ops, &C.hms_h, &C.hms_m, &C.hms_s,
                                     &C.ddmm_min, &PyDict_Type, &flags, &mask_fields, &choices_max, &choice_bytes,
                                     &C.max_line))
        return NULL;
    if (C.max_line < 1) {
        PyErr_Format(PyExc_ValueError, "max_line must be at least 1, not %zd", C.max_line);
        return NULL;
    }
    if (mask_fields != MASK_BITS || choices_max < 0 || choices_max > MAX_CHOICES || choice_bytes < 0 ||
        choice_bytes > MAX_CHOICE_BYTES) {
        PyErr_Format(PyExc_ValueError,
                     "the scanner has mask bits for %d fields and room for %d choices of %d bytes; configured: %d, "
                     "%d, %d", MASK_BITS, MAX_CHOICES, MAX_CHOICE_BYTES, mask_fields, choices_max, choice_bytes);
        return NULL;
    }
    fast = PySequence_Fast(ops, "ops must be a sequence of operation names");
    if (!fast) return NULL;
    nops = PySequence_Fast_GET_SIZE(fast);
    if (nops > MAX_OP_CODES) {
        Py_DECREF(fast);
        PyErr_Format(PyExc_ValueError, "%zd operation codes (at most %d)", nops, MAX_OP_CODES);
        return NULL;
    }
    for (i = 0; i < nops; i++) {
        const char *name = PyUnicode_AsUTF8(PySequence_Fast_GET_ITEM(fast, i));
        int op;
        if (!name) {
            Py_DECREF(fast);
            return NULL;
        }
        for (op = 0; op < N_OPS; op++)
            if (strcmp(name, OP_NAMES[op]) == 0) break;
        if (op == N_OPS) {
            PyErr_Format(PyExc_ValueError, "the compiled scanner has no field operation %R",
                         PySequence_Fast_GET_ITEM(fast, i));
            Py_DECREF(fast);
            return NULL;
        }
        C.op_of[i] = (uint8_t)op;
    }
    C.n_codes = (int)nops;
    Py_DECREF(fast);
    flag_of[0] = &C.blank;
    flag_of[1] = &C.layout_bad;
    flag_of[2] = &C.has_ck;
    flag_of[3] = &C.ck_ok;
    for (i = 0; i < 4; i++) {
        PyObject *v = PyDict_GetItemString(flags, flag_names[i]); /* borrowed */
        long b = v ? PyLong_AsLong(v) : -1;
        if (b == -1 && PyErr_Occurred()) return NULL;
        if (b <= 0 || b > 128 || (b & (b - 1)) || (seen & b)) {
            PyErr_Format(PyExc_ValueError, "flags[%s] must be a bit of its own in a byte (1, 2, 4, ... 128)",
                         flag_names[i]);
            return NULL;
        }
        seen |= (int)b;
        *flag_of[i] = (uint8_t)b;
    }
    C.ready = 1;
    CONFIG = C;
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"configure", (PyCFunction)(void (*)(void))configure, METH_VARARGS | METH_KEYWORDS,
     "configure(ops, hms_limits, ddmm_minutes, flags, mask_fields, choices_max, choice_bytes, max_line): the tables of "
     "rules.py (rules.scanner_config()), for the scans set up after it"},
    {"scan", scan, METH_O,
     "scan(job) -> lines scanned. job: an object with the attributes buf, prefix_spaces, room, capacity, "
     "stamp_mode, templates (bytes), caps (None or int64 per telegram), tables (n_fields, fields_per_code, "
     "field_specs, address, talker, literal, lead) and arrays (one per entry of ARRAYS), read once"},
    {"count_lines", count_lines, METH_VARARGS, "count_lines(buf) -> number of newlines (GIL released)"},
    {"start", start, METH_O,
     "start(job) -> Job: scan(job) in a thread of its own (no GIL); Job.wait() gives the lines scanned. The "
     "arrays must not be touched until then. A result above job.room (the room of the per-line arrays) means "
     "the chunk has that many lines and nothing was scanned."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_scan",
                                    "Compiled line splitter and number caster of the telegram reader.", -1,
                                    methods, NULL, NULL, NULL, NULL};

/* ARRAYS as a tuple of (name, extent, numpy dtype) */
static PyObject *arrays_table(void) {
    int i;
    PyObject *t = PyTuple_New(NA);
    if (!t) return NULL;
    for (i = 0; i < NA; i++) {
        PyObject *e = Py_BuildValue("(sss)", ARRAYS[i].name, EXT_NAMES[ARRAYS[i].extent], ARRAYS[i].dtype);
        if (!e) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, e);
    }
    return t;
}

PyMODINIT_FUNC PyInit__scan(void) {
    PyObject *m, *arrays;
    {
        const uint32_t one = 1;
        unsigned char first;
        memcpy(&first, &one, 1);
        if (first != 1) { /* big-endian, and the compile-time check could not tell */
            PyErr_SetString(PyExc_ImportError, "the compiled reader assumes a little-endian machine");
            return NULL;
        }
    }
    if (PyType_Ready(&JobType) < 0) return NULL;
    m = PyModule_Create(&module);
    if (!m) return NULL;
    arrays = arrays_table();
    if (!arrays || PyModule_AddObject(m, "ARRAYS", arrays) < 0) { /* stolen only on success */
        Py_XDECREF(arrays);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "FIELD_SPEC_SIZE", (long)sizeof(FieldSpec)) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
