/* usblcal.read.telegrams._scan: the compiled splitter and caster of the log reader.
 *
 * scan() reads a chunk of whole lines (it ends in '\n') into arrays the caller allocated
 * (numpy, through the buffer protocol; no numpy headers are needed), with the GIL released.
 *
 * Pass 1, per line i:  starts, ends (int64; a trailing '\r' excluded), s0 (the sentence's
 *   start, after the logger prefix that ends at the k-th space), flags (FLAG_*), stamps
 *   (float64 epoch seconds of the logger stamp, NaN where it is not of the templates), code
 *   (int16: the telegram, by its address, as the Python registry matches it: address,
 *   talker, literal, then lead; -1 unknown), aend (where the address ends). '$'/'!'
 *   sentences ending in '*hh' have the XOR of the bytes between lead and star checked.
 * Pass 2: the lines of each telegram are put side by side (a counting sort: counts per code,
 *   line_of per position p), and telegram by telegram each line's data fields are split on
 *   commas (no quoting) into column p of the (field x position) arrays: off, flen (where the
 *   field is), vals (float64: numbers, for the telegram's numeric fields), packed (the first
 *   8 bytes, for its text fields), ndata (the sentence's data fields; trailing empty ones
 *   of a sentence without checksum not counted), and bit masks for the first 32 fields:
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

#define FLAG_BLANK 1
#define FLAG_LAYOUT_BAD 2
#define FLAG_HAS_CK 4
#define FLAG_CK_OK 8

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

/* Spec tables from a Python sequence of (code, bytes) pairs. */
static int read_specs(PyObject *seq, Spec **out, Py_ssize_t *n) {
    Py_ssize_t i, m;
    PyObject *fast = PySequence_Fast(seq, "specs must be a sequence of (code, bytes)");
    if (!fast) return -1;
    m = PySequence_Fast_GET_SIZE(fast);
    *out = (Spec *)PyMem_RawCalloc((size_t)(m ? m : 1), sizeof(Spec));
    if (!*out) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    for (i = 0; i < m; i++) {
        PyObject *it = PySequence_Fast_GET_ITEM(fast, i);
        int code;
        char *s;
        Py_ssize_t len;
        if (!PyArg_ParseTuple(it, "iy#", &code, &s, &len)) {
            Py_DECREF(fast);
            return -1;
        }
        (*out)[i].s = (const unsigned char *)s; /* kept alive by the caller's tuple */
        (*out)[i].len = len;
        (*out)[i].code = code;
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

static int get_buf(PyObject *o, Py_buffer *v, Py_ssize_t bytes, const char *name) {
    if (PyObject_GetBuffer(o, v, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return -1;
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
 * tables, _field_specs): the kind, its range, and the allowed texts. */
#define KIND_NONE 0
#define KIND_NUMBER 1 /* f: a number */
#define KIND_TEXT 2   /* s (and hex, signed: parsed in Python from the text) */
#define KIND_INT 3    /* i: a whole number */
#define KIND_HMS 4    /* hhmmss.sss -> seconds of day */
#define KIND_LAT 5    /* ddmm.mmmm -> degrees */
#define KIND_LON 6    /* dddmm.mmmm -> degrees */
#define KIND_RAW 7    /* a number, converted and range-checked in Python (date6; fields past 32) */
typedef struct {
    uint8_t kind, nchoices, clen[4], pad[2]; /* pad[0]: keep where the field is (set by state_setup) */
    double lo, hi;      /* NaN: no bound */
    uint64_t choice[4]; /* packed as pack_text packs (nchoices = 0: not checked here) */
} FieldSpec;

/* one data field [fs, fend): where it is, and its number or its packed text by its kind (the
 * other array is left as it was: it is not read for that field); *bad and *range get the
 * field's bit when it is not valid (not a number, not whole, not a choice) / out of range.
 * The conversions are those of tables._by_kind, operation for operation. */
static ALWAYS_INLINE void put_field(const unsigned char *d, Py_ssize_t size, Py_ssize_t fs, Py_ssize_t fend,
                             const FieldSpec *fsp, uint32_t bit, double *V, uint64_t *P, uint32_t *O, uint16_t *Lf,
                             uint32_t *bad, uint32_t *range) {
    Py_ssize_t len = fend - fs;
    int wide = fs + 32 <= size;
    const int kind = fsp->kind;
    if (fsp->pad[0]) { /* where it is: kept for text and unconverted fields only */
        *O = (uint32_t)fs;
        *Lf = (uint16_t)(len > 65535 ? 65535 : len);
    }
    if (kind == KIND_TEXT) {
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
            case KIND_INT:
                if (v != floor(v)) *bad |= bit;
                break;
            case KIND_HMS: {
                double h = floor(v / 10000.0), mi = floor(v / 100.0) - 100.0 * h;
                double sec = v - 10000.0 * h - 100.0 * mi;
                if (v < 0 || h > 23 || mi > 59 || sec >= 61) *range |= bit;
                v = 3600.0 * h + 60.0 * mi + sec;
                break;
            }
            case KIND_LAT:
            case KIND_LON: {
                double a = fabs(v), deg = floor(a / 100.0), minutes = a - 100.0 * deg;
                if (minutes >= 60.0 || v < 0 || deg > (kind == KIND_LAT ? 90 : 180)) *range |= bit;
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

/* Everything one scan needs, taken from the Python arguments while holding the GIL; the scan
 * itself (run_state) uses no Python API, so it can run in a thread of its own. */
enum { NB = 20 };
typedef struct {
    Py_buffer buf;
    int have_buf;
    Py_buffer v[NB];
    int nv;
    PyObject *keep; /* the argument tuple: keeps the spec and template bytes alive */
    Specs sp;
    Spec *tmpl;
    Py_ssize_t n_tmpl;
    Slot *cache;
    Tmpl *ctm;
    const unsigned char *nfields_of;
    FieldSpec *specs; /* a copy, with pad[0] set */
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
    PyMem_RawFree(S->sp.address);
    PyMem_RawFree(S->sp.talker);
    PyMem_RawFree(S->sp.literal);
    PyMem_RawFree(S->sp.lead);
    PyMem_RawFree(S->tmpl);
    PyMem_RawFree(S->specs);
    S->specs = NULL;
    S->cache = NULL;
    S->ctm = NULL;
    S->tmpl = NULL;
    memset(&S->sp, 0, sizeof(S->sp));
    if (S->have_buf) PyBuffer_Release(&S->buf);
    S->have_buf = 0;
    Py_CLEAR(S->keep);
}

static int state_setup(ScanState *S, PyObject *args) {
    static const char *names[NB] = {"starts", "ends", "s0", "flags", "code", "stamps", "counts", "line_of",
                                    "ndata", "vals", "packed", "off", "flen", "aend", "empty_bits", "bad_bits",
                                    "caps", "base", "range_bits", "known_flags"};
    PyObject *o_address, *o_talker, *o_literal, *o_lead, *o_templates;
    PyObject *o[NB];
    Py_ssize_t n_nfields = 0, n_specs = 0;
    const char *specs_bytes = NULL;
    int i;
    memset(S, 0, sizeof(*S));
    if (!PyArg_ParseTuple(args, "y*innniiy#y#OOOOOOOOOOOOOOOOOOOOOOOOO", &S->buf, &S->k, &S->n, &S->cap, &S->nf,
                          &S->stamp_mode, &S->ncodes, &S->nfields_of, &n_nfields, &specs_bytes, &n_specs, &o_templates,
                          &o_address, &o_talker, &o_literal, &o_lead, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15], &o[16],
                          &o[17], &o[18], &o[19]))
        return -1;
    S->have_buf = 1;
    Py_INCREF(args);
    S->keep = args;
    if (S->nf < 1 || S->nf > MAX_FIELDS || S->n < 0 || S->cap < S->n || S->k < 0 || S->stamp_mode < 0 ||
        S->stamp_mode > 2 || S->ncodes < 0 || S->ncodes > MAX_CODES || n_nfields != S->ncodes ||
        n_specs != (Py_ssize_t)S->ncodes * S->nf * (Py_ssize_t)sizeof(FieldSpec)) {
        PyErr_SetString(PyExc_ValueError, "bad sizes");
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
    {
        Py_ssize_t n = S->n, cap = S->cap, nf = S->nf;
        /* per line (n): starts ends s0 flags code stamps aend; per position of a known telegram's
         * line (cap: positions go up to the capacities' sum, not only up to n): line_of ndata
         * and the masks and flags; per (field, position): vals packed off flen */
        Py_ssize_t need[NB] = {8 * n, 8 * n, 8 * n, n, 2 * n, 8 * n, 8 * (Py_ssize_t)S->ncodes, 8 * cap, 2 * cap,
                               8 * cap * nf, 8 * cap * nf, 4 * cap * nf, 2 * cap * nf, 8 * n, 4 * cap, 4 * cap,
                               8 * (Py_ssize_t)S->ncodes, 8 * (Py_ssize_t)S->ncodes, 4 * cap, cap};
        for (i = 0; i < NB; i++) {
            if (i == 16 && o[i] == Py_None) continue; /* caps: None = exact counts */
            if (get_buf(o[i], &S->v[i], need[i], names[i]) < 0) return -1;
            S->nv = i + 1;
        }
        S->base = (int64_t *)S->v[17].buf;
        if (o[16] != Py_None) {
            int64_t tot = 0, *caps = (int64_t *)S->v[16].buf;
            for (i = 0; i < S->ncodes; i++) {
                if (caps[i] < 0 || caps[i] > (int64_t)cap - tot) break; /* no sum past cap (nor overflow) */
                tot += caps[i];
            }
            if (i == S->ncodes && tot <= cap) S->caps = caps; /* else: exact counts */
        }
    }
    if (read_specs(o_address, &S->sp.address, &S->sp.n_address) < 0 ||
        read_specs(o_talker, &S->sp.talker, &S->sp.n_talker) < 0 ||
        read_specs(o_literal, &S->sp.literal, &S->sp.n_literal) < 0 ||
        read_specs(o_lead, &S->sp.lead, &S->sp.n_lead) < 0 || read_specs(o_templates, &S->tmpl, &S->n_tmpl) < 0)
        return -1;
    S->specs = (FieldSpec *)PyMem_RawMalloc((size_t)n_specs + 1);
    if (!S->specs) {
        PyErr_NoMemory();
        return -1;
    }
    memcpy(S->specs, specs_bytes, (size_t)n_specs);
    for (i = 0; i < S->ncodes * S->nf; i++) {
        int kd = S->specs[i].kind;
        S->specs[i].pad[0] = kd == KIND_TEXT || kd == KIND_RAW || kd == KIND_NONE;
    }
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
    Py_ssize_t fe = (X->flags[ii] & FLAG_HAS_CK) ? X->ends[ii] - 3 : X->ends[ii], q = (Py_ssize_t)X->aend[ii];
    int j, cnt = 0, last = 0;
    uint32_t em = 0, bm = 0, rm = 0, scratch = 0;
    X->line_of[p] = ii;
    X->kflags[p] = X->flags[ii];
    while (q < fe) { /* d[q] == ',' : a field starts at q+1 */
        Py_ssize_t fs = q + 1, fend = next_comma(d, fs, fe, size);
        if (cnt < nfc) {
            Py_ssize_t at = (Py_ssize_t)cnt * cap + p;
            uint32_t bit = cnt < 32 ? 1u << cnt : 0;
            put_field(d, size, fs, fend, &fsp[cnt], bit, X->vals + at, X->packed + at, X->off + at, X->flen + at,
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
        if (kind == KIND_TEXT) {
            X->packed[at] = 0;
        } else {
            X->vals[at] = NAN;
        }
        if (fsp[j].pad[0]) {
            X->off[at] = 0;
            X->flen[at] = 0;
        }
        if (j < 32) em |= 1u << j;
    }
    X->emask[p] = em;
    X->bmask[p] = bm;
    X->rmask[p] = rm;
    {
        int nd = (X->flags[ii] & FLAG_HAS_CK) ? cnt : last;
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
        int64_t *starts = (int64_t *)v[0].buf, *ends = (int64_t *)v[1].buf, *s0 = (int64_t *)v[2].buf;
        uint8_t *flags = (uint8_t *)v[3].buf;
        int16_t *code = (int16_t *)v[4].buf;
        double *stamps = (double *)v[5].buf;
        int64_t *counts = (int64_t *)v[6].buf, *line_of = (int64_t *)v[7].buf;
        int16_t *ndata = (int16_t *)v[8].buf;
        double *vals = (double *)v[9].buf;
        uint64_t *packed = (uint64_t *)v[10].buf;
        uint32_t *off = (uint32_t *)v[11].buf;
        uint16_t *flen = (uint16_t *)v[12].buf;
        int64_t *aend = (int64_t *)v[13].buf;
        uint32_t *emask = (uint32_t *)v[14].buf, *bmask = (uint32_t *)v[15].buf, *rmask = (uint32_t *)v[18].buf;
        uint8_t *kflags = (uint8_t *)v[19].buf;
        Py_ssize_t pos = 0;
        int c_;
        /* pass 1: lines, prefix and stamp, checksum, telegram code; with capacities per telegram
         * given (caps), each block of BLOCK_BYTES gets its pass 2 at once, while it is in cache */
        PlaceCtx X0 = {d, size, cap, nf, ends, flags, aend, nfields_of, specs, vals, packed, off, flen,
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
            if (en == st) {
                fl |= FLAG_BLANK;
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
                    fl |= FLAG_LAYOUT_BAD;
                }
            }
            s0[i_] = s;
            stamps[i_] = stamp;
            fe = en;
            aend[i_] = s;
            if (!(fl & (FLAG_BLANK | FLAG_LAYOUT_BAD))) {
                Py_ssize_t L = en - s;
                if (L >= 4 && (d[s] == '$' || d[s] == '!') && d[en - 3] == '*') {
                    int h1 = hexval(d[en - 2]), h2 = hexval(d[en - 1]);
                    if (h1 >= 0 && h2 >= 0) {
                        fl |= FLAG_HAS_CK;
                        if (xor_range(d, s + 1, en - 3, size) == (unsigned char)(h1 * 16 + h2)) fl |= FLAG_CK_OK;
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

static PyObject *scan(PyObject *self, PyObject *args) {
    ScanState S;
    Py_ssize_t lines;
    (void)self;
    if (state_setup(&S, args) < 0) {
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

static PyObject *start(PyObject *self, PyObject *args) {
    JobObject *j;
    (void)self;
    j = PyObject_New(JobObject, &JobType);
    if (!j) return NULL;
    j->state = 0;
    if (state_setup(&j->S, args) < 0) {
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

static PyMethodDef methods[] = {
    {"scan", scan, METH_VARARGS,
     "scan(buf, prefix_spaces, n_lines (room), capacity, n_fields, stamp_mode, n_codes, fields_per_code, field_specs, templates, address, talker, "
     "literal, lead, starts, ends, s0, flags, code, stamps, counts, line_of, ndata, vals, packed, off, flen, aend, "
     "empty_bits, bad_bits, caps or None, base, range_bits, known_flags)"
     " -> lines scanned"},
    {"count_lines", count_lines, METH_VARARGS, "count_lines(buf) -> number of newlines (GIL released)"},
    {"start", start, METH_VARARGS,
     "start(same arguments as scan) -> Job: the scan runs in a thread of its own (no GIL); Job.wait() gives "
     "the lines scanned. The arrays must not be touched until then. A result above n_lines (the room of the "
     "arrays) means the chunk has that many lines and nothing was scanned."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_scan",
                                    "Compiled line splitter and number caster of the telegram reader.", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__scan(void) {
    PyObject *m;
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
    if (PyModule_AddIntConstant(m, "FLAG_BLANK", FLAG_BLANK) < 0 ||
        PyModule_AddIntConstant(m, "FLAG_LAYOUT_BAD", FLAG_LAYOUT_BAD) < 0 ||
        PyModule_AddIntConstant(m, "FLAG_HAS_CK", FLAG_HAS_CK) < 0 ||
        PyModule_AddIntConstant(m, "FLAG_CK_OK", FLAG_CK_OK) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
