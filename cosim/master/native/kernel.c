/* The native stepping kernel: the master's step plan as a table of operations, run for many base steps per call.

   cosim/master/native/tables.py turns a StepPlan into `op_t` entries (one per move, FMI call, finite check,
   native component step or Python callback) in the order the Python step runs them; this file runs them with
   the same arithmetic, in the same order, so the results are byte-identical. It returns to Python at the end
   of the requested range, when the recorder's chunk is full and when anything goes wrong (a bad status, an FMI
   3.0 flag, a non-finite output, a failing native component): Python then raises or notes exactly what the
   Python step would, and resumes the step after the operation that stopped. String and Binary values an FMU
   gives are copied with their CSV fields (text_t) and recorded into a string arena per chunk, which
   cosim_format_rows writes with the numbers (cosim/master/native/texts.py).

   Built with -ffp-contract=off: `a * b + c` must round twice, as Python does. */
#define _POSIX_C_SOURCE 200809L   /* clock_gettime under -std=c99 */
#include <float.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#include <windows.h>
#else
#include <time.h>
#endif

enum { T_F64, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL };
enum { OP_MOVE, OP_LINEAR, OP_CALL, OP_STEP2, OP_STEP3, OP_CHECK, OP_NATIVE, OP_CALLBACK, OP_TEXT };
enum { R_DONE, R_FULL, R_STATUS, R_FLAG, R_NONFINITE, R_NATIVE, R_CALLBACK, R_YIELD, R_TEXT, R_PYROW, R_MEMORY };
enum { V_PYTHON, V_C };   /* a text value only Python holds (where it is fetched first), or one the kernel holds */
enum { L_FLOAT, L_INT, L_BOOL, L_TEXT };   /* where a CSV column's values are (cosim_format_rows) */
enum { CB_UNFINISHED, CB_DONE };   /* a callback returns CB_DONE when its block ran to the end and nothing asks to
                                      stop; an unfinished block (an exception escaped it) always stops the kernel */

typedef struct {
    void *p;
    int64_t type;
} val_t;

typedef struct {
    int32_t kind, comp, mult, src_type, dst_type, converts, ahead, nargs;
    void *fn, *src, *dst, *prev, *deriv;
    uint64_t a[6];
    double gain, offset, inv_h, H;
} op_t;

/* One String or Binary value an OP_TEXT fetched: a copy of its bytes and its CSV field (a String quoted as
   csv_format.csv_field quotes it, a Binary as hex), remade only when the bytes change (`version` counts changes). */
typedef struct {
    char *data, *field;
    int64_t len, cap, flen, fcap, version;
    int32_t state, binary;
} text_t;

typedef struct {
    int64_t nops;
    op_t *ops;
    double t0, h;
    int64_t every, nf, no, rows, pos;
    double *fbuf;      /* the recorder's chunk of float columns (time first), row-major */
    int64_t *obuf;     /* the other columns (integers, Booleans), row-major; Python copies them into its list */
    val_t *frec, *orec;
    volatile int64_t k, op;  /* where the kernel is (during a call) and where the last call stopped */
    int64_t status;          /* why it stopped */
    double slice;            /* seconds of wall clock before the kernel returns between two steps (0: never) */
    int64_t nt;              /* recorded text columns: the value of each (trec), per row its field and bytes in the
                                chunk's arena (cells: offset, field length, byte length; the bytes follow the
                                field), per column the version last copied there (tlast: version, offset);
                                rowc[i] = 1 for the rows the kernel wrote */
    text_t **trec;
    int64_t *cells, *tlast;
    int8_t *rowc;
    char *arena;
    int64_t alen, acap;
} kernel_t;

typedef int (*call4_t)(uint64_t, uint64_t, uint64_t, uint64_t);
typedef int (*call5_t)(uint64_t, uint64_t, uint64_t, uint64_t, uint64_t);
typedef int (*step2_t)(void *, double, double, int);
typedef int (*step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int32_t (*native_t)(double, double, double *, const double *, double *);
typedef int32_t (*callback_t)(int64_t, int32_t);
typedef int (*gets2_t)(void *, const uint32_t *, size_t, const char **);
typedef int (*gets3_t)(void *, const uint32_t *, size_t, const char **, size_t);
typedef int (*getb3_t)(void *, const uint32_t *, size_t, size_t *, const uint8_t **, size_t);

static int is_float(int64_t type) { return type == T_F64 || type == T_F32; }

static double get_f(const void *p, int64_t type) {
    return type == T_F64 ? *(const double *)p : (double)*(const float *)p;
}

static int64_t get_i(const void *p, int64_t type) {
    switch (type) {
    case T_I8: return *(const int8_t *)p;
    case T_U8: return *(const uint8_t *)p;
    case T_I16: return *(const int16_t *)p;
    case T_U16: return *(const uint16_t *)p;
    case T_I32: return *(const int32_t *)p;
    case T_U32: return *(const uint32_t *)p;
    case T_I64: return *(const int64_t *)p;
    case T_U64: return (int64_t)*(const uint64_t *)p;
    case T_BOOL: return *(const bool *)p ? 1 : 0;
    default: return 0;
    }
}

static void put_i(void *p, int64_t type, int64_t v) {
    switch (type) {
    case T_I8: *(int8_t *)p = (int8_t)v; break;
    case T_U8: *(uint8_t *)p = (uint8_t)v; break;
    case T_I16: *(int16_t *)p = (int16_t)v; break;
    case T_U16: *(uint16_t *)p = (uint16_t)v; break;
    case T_I32: *(int32_t *)p = (int32_t)v; break;
    case T_U32: *(uint32_t *)p = (uint32_t)v; break;
    case T_I64: *(int64_t *)p = v; break;
    case T_U64: *(uint64_t *)p = (uint64_t)v; break;
    case T_BOOL: *(bool *)p = v != 0; break;
    default: break;
    }
}

static void move(const op_t *o) {
    if (is_float(o->dst_type)) {
        double v = get_f(o->src, o->src_type);
        if (o->converts)
            v = v * o->gain + o->offset;
        if (o->dst_type == T_F64)
            *(double *)o->dst = v;
        else
            *(float *)o->dst = (float)v;
    } else {
        put_i(o->dst, o->dst_type, get_i(o->src, o->src_type));
    }
}

static void linear(const op_t *o) {
    double v = *(const double *)o->src, *prev = (double *)o->prev;
    if (o->converts)
        v = v * o->gain + o->offset;
    *(double *)o->dst = o->ahead ? *prev : v;
    *(double *)o->deriv = (v - *prev) * o->inv_h;
    *prev = v;
}

/* Whether every checked output is finite: one sum in the common case; when the sum is not finite (a NaN or
   an infinity among the values, or finite values whose sum overflows, 1e308 + 1e308), each value on its own. */
static int finite_sum(const op_t *o) {
    const val_t *v = (const val_t *)o->src;
    double x = get_f(v[0].p, v[0].type);
    for (int32_t j = 1; j < o->nargs; j++)
        x = x + get_f(v[j].p, v[j].type);
    if (!(x - x != 0.0))
        return 1;
    for (int32_t j = 0; j < o->nargs; j++)
        if (!isfinite(get_f(v[j].p, v[j].type)))
            return 0;
    return 1;
}

/* Room for n bytes in *buf (capacity *cap, grown by doubling): 0 when out of memory. */
static int reserve(char **buf, int64_t *cap, int64_t n) {
    if (n <= *cap)
        return 1;
    int64_t c = *cap ? *cap : 64;
    while (c < n)
        c *= 2;
    char *p = realloc(*buf, (size_t)c);
    if (!p)
        return 0;
    *buf = p;
    *cap = c;
    return 1;
}

/* Whether s[0 .. n) is UTF-8 as Python's strict decoder takes it (no overlong form, surrogate or code point above
   U+10FFFF); its first and last code points. */
static int utf8(const unsigned char *s, int64_t n, uint32_t *first, uint32_t *last) {
    *first = *last = 0;
    for (int64_t i = 0; i < n;) {
        uint32_t c = s[i], cp;
        int more;
        if (c < 0x80)
            cp = c, more = 0;
        else if (c >= 0xC2 && c <= 0xDF)
            cp = c & 0x1F, more = 1;
        else if (c >= 0xE0 && c <= 0xEF)
            cp = c & 0x0F, more = 2;
        else if (c >= 0xF0 && c <= 0xF4)
            cp = c & 0x07, more = 3;
        else
            return 0;
        if (i + more >= n && more)
            return 0;
        for (int j = 1; j <= more; j++) {
            if ((s[i + j] & 0xC0) != 0x80)
                return 0;
            cp = (cp << 6) | (s[i + j] & 0x3F);
        }
        if ((more == 2 && (cp < 0x800 || (cp >= 0xD800 && cp <= 0xDFFF))) ||
            (more == 3 && (cp < 0x10000 || cp > 0x10FFFF)))
            return 0;
        if (i == 0)
            *first = cp;
        *last = cp;
        i += more + 1;
    }
    return 1;
}

/* Python's str.isspace (what str.strip removes). */
static int is_space(uint32_t c) {
    return (c >= 0x09 && c <= 0x0D) || (c >= 0x1C && c <= 0x20) || c == 0x85 || c == 0xA0 || c == 0x1680 ||
           (c >= 0x2000 && c <= 0x200A) || c == 0x2028 || c == 0x2029 || c == 0x202F || c == 0x205F || c == 0x3000;
}

/* v's field from its bytes: a String as csv_format.csv_field writes it (quoted, quotes doubled, when it holds a
   comma, quote or line break or starts or ends with white space), a Binary as lowercase hex. */
static int make_field(text_t *v, uint32_t first, uint32_t last) {
    static const char hex[] = "0123456789abcdef";
    const unsigned char *d = (const unsigned char *)v->data;
    int64_t n = v->len, quotes = 0, special = 0;
    if (v->binary) {
        if (!reserve(&v->field, &v->fcap, 2 * n + 1))
            return 0;
        for (int64_t i = 0; i < n; i++) {
            v->field[2 * i] = hex[d[i] >> 4];
            v->field[2 * i + 1] = hex[d[i] & 15];
        }
        v->flen = 2 * n;
        return 1;
    }
    for (int64_t i = 0; i < n; i++) {
        quotes += d[i] == '"';
        special += d[i] == ',' || d[i] == '"' || d[i] == '\r' || d[i] == '\n';
    }
    int quoted = special || (n && (is_space(first) || is_space(last)));
    if (!reserve(&v->field, &v->fcap, n + quotes + 3))
        return 0;
    char *f = v->field;
    if (quoted)
        *f++ = '"';
    for (int64_t i = 0; i < n; i++) {
        *f++ = (char)d[i];
        if (quoted && d[i] == '"')
            *f++ = '"';
    }
    if (quoted)
        *f++ = '"';
    v->flen = f - v->field;
    return 1;
}

/* v = the n bytes at p (a Binary when `binary`), its field remade if they changed: 1, or 0 when they are not UTF-8
   for a String (only Python holds such a value), -1 out of memory. */
static int text_store(text_t *v, const char *p, int64_t n, int binary) {
    uint32_t first, last;
    if (v->state == V_C && v->binary == binary && v->len == n && (n == 0 || memcmp(v->data, p, (size_t)n) == 0))
        return 1;
    v->version++;
    v->binary = binary;
    v->state = V_PYTHON;
    if (!binary && !utf8((const unsigned char *)p, n, &first, &last))
        return 0;
    if (!reserve(&v->data, &v->cap, n + 1))
        return -1;
    if (n)
        memcpy(v->data, p, (size_t)n);
    v->len = n;
    if (!make_field(v, first, last))
        return -1;
    v->state = V_C;
    return 1;
}

/* Whether the C string p is the String v holds (one pass, no strlen: the common case of a value that does not
   change). */
static int same_string(const text_t *v, const char *p) {
    if (v->state != V_C || v->binary)
        return 0;
    const char *d = v->data;
    int64_t i = 0, n = v->len;
    while (i < n && p[i] && p[i] == d[i])
        i++;
    return i == n && p[n] == '\0';
}

/* Python sets v (after it fetched the value itself, or restored it): the bytes at p, or with p NULL a value only
   Python holds. What text_store returns. */
int32_t cosim_text_set(text_t *v, const char *p, int64_t n, int32_t binary) {
    if (!p) {
        v->version++;
        v->state = V_PYTHON;
        return 0;
    }
    return text_store(v, p, n, binary);
}

void cosim_texts_free(text_t *v, int64_t n) {
    for (int64_t i = 0; i < n; i++) {
        free(v[i].data);
        free(v[i].field);
        v[i].data = v[i].field = NULL;
        v[i].cap = v[i].fcap = 0;
    }
}

/* A new chunk: its arena empty (no text column's field in it), no row written. */
void cosim_chunk_reset(kernel_t *K) {
    K->alen = 0;
    for (int64_t q = 0; q < K->nt; q++)
        K->tlast[2 * q] = -1;
    if (K->rowc)
        memset(K->rowc, 0, (size_t)K->rows);
}

void cosim_arena_free(kernel_t *K) {
    free(K->arena);
    K->arena = NULL;
    K->alen = K->acap = 0;
}

/* An FMU's String or Binary values, copied (its pointers are valid until its next call): a[0] the instance, a[1] the
   value references, a[2] their number, a[3] the pointers it gives, a[4] the sizes (Binary), a[5] the text_t
   values; nargs 2: fmi2GetString, 3: fmi3GetString, 4: fmi3GetBinary. R_TEXT when Python must fetch them itself
   (a bad status, a null pointer, a String that is not UTF-8), as it would have. */
static int fetch_text(kernel_t *K, const op_t *o) {
    const uint64_t *a = o->a;
    size_t n = (size_t)a[2];
    const char **ptr = (const char **)a[3];
    size_t *size = (size_t *)a[4];
    int s;
    if (o->nargs == 2)
        s = ((gets2_t)o->fn)((void *)a[0], (const uint32_t *)a[1], n, ptr);
    else if (o->nargs == 3)
        s = ((gets3_t)o->fn)((void *)a[0], (const uint32_t *)a[1], n, ptr, n);
    else
        s = ((getb3_t)o->fn)((void *)a[0], (const uint32_t *)a[1], n, size, (const uint8_t **)ptr, n);
    K->status = s;
    if (s > 1)
        return R_TEXT;
    text_t *v = (text_t *)a[5];
    for (size_t i = 0; i < n; i++) {
        if (!ptr[i])
            return R_TEXT;
        if (o->nargs != 4 && same_string(&v[i], ptr[i]))
            continue;
        int r = text_store(&v[i], ptr[i], o->nargs == 4 ? (int64_t)size[i] : (int64_t)strlen(ptr[i]), o->nargs == 4);
        if (r <= 0)
            return r < 0 ? R_MEMORY : R_TEXT;
    }
    return R_DONE;
}

/* One operation at time t of base step k: R_DONE when fine, else why it stopped (K->status says more). */
static int run_op(kernel_t *K, const op_t *o, double t, int64_t k) {
    int s;
    const uint64_t *a = o->a;
    switch (o->kind) {
    case OP_MOVE: move(o); return R_DONE;
    case OP_LINEAR: linear(o); return R_DONE;
    case OP_CALL:
        s = o->nargs == 4 ? ((call4_t)o->fn)(a[0], a[1], a[2], a[3]) : ((call5_t)o->fn)(a[0], a[1], a[2], a[3], a[4]);
        break;
    case OP_STEP2: s = ((step2_t)o->fn)((void *)a[0], t, o->H, (int)a[1]); break;
    case OP_STEP3:
        s = ((step3_t)o->fn)((void *)a[0], t, o->H, a[1] != 0, (bool *)a[2], (bool *)a[3], (bool *)a[4],
                             (double *)a[5]);
        if (s > 1)
            break;
        if (*(bool *)a[3] || *(bool *)a[4])
            return R_FLAG;
        return R_DONE;
    case OP_CHECK: return finite_sum(o) ? R_DONE : R_NONFINITE;
    case OP_NATIVE:
        K->status = ((native_t)o->fn)(t, o->H, (double *)a[0], (const double *)a[1], (double *)a[2]);
        return K->status ? R_NATIVE : R_DONE;
    case OP_CALLBACK:   /* a[1]: a flag the callback sets as its last act (its return value is undefined when an
                           exception escaped it, so the flag, not the value, says it finished) */
        *(volatile int32_t *)a[1] = 0;
        K->status = ((callback_t)o->fn)(k, (int32_t)a[0]);
        if (!*(volatile int32_t *)a[1])
            K->status = CB_UNFINISHED;
        return K->status == CB_DONE ? R_DONE : R_CALLBACK;
    case OP_TEXT: return fetch_text(K, o);
    default: return R_DONE;
    }
    K->status = s;
    return s > 1 ? R_STATUS : R_DONE;
}

/* The row of step k: R_DONE, R_PYROW (not written: a text column's value is one only Python holds, Python writes
   the row) or R_MEMORY. */
static int record(kernel_t *K, int64_t k) {
    double *row = K->fbuf + K->pos * K->nf;
    row[0] = K->t0 + (double)(k + 1) * K->h;
    for (int64_t q = 1; q < K->nf; q++)
        row[q] = get_f(K->frec[q - 1].p, K->frec[q - 1].type);
    int64_t *other = K->obuf + K->pos * K->no;
    for (int64_t q = 0; q < K->no; q++)
        other[q] = get_i(K->orec[q].p, K->orec[q].type);
    for (int64_t q = 0; q < K->nt; q++)
        if (K->trec[q]->state != V_C)
            return R_PYROW;
    int64_t *cell = K->cells + 3 * K->pos * K->nt;
    for (int64_t q = 0; q < K->nt; q++) {
        const text_t *v = K->trec[q];
        int64_t *last = K->tlast + 2 * q;
        if (last[0] != v->version) {     /* a value not in this chunk's arena yet: its field, then its bytes */
            if (!reserve(&K->arena, &K->acap, K->alen + v->flen + v->len + 1))
                return R_MEMORY;
            if (v->flen)
                memcpy(K->arena + K->alen, v->field, (size_t)v->flen);
            if (v->len)
                memcpy(K->arena + K->alen + v->flen, v->data, (size_t)v->len);
            last[0] = v->version;
            last[1] = K->alen;
            K->alen += v->flen + v->len;
        }
        cell[3 * q] = last[1];
        cell[3 * q + 1] = v->flen;
        cell[3 * q + 2] = v->len;
    }
    if (K->rowc)
        K->rowc[K->pos] = 1;
    K->pos++;
    return R_DONE;
}

static double seconds(void) {
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

/* Base steps k .. k_end - 1, the first from operation `first` on; rows recorded when `recording`. The clock is read
   every `stride` steps, a stride that doubles while a read finds less than 0.1 ms passed and halves above 0.4 ms. */
int32_t cosim_run(kernel_t *K, int64_t k, int64_t k_end, int64_t first, int32_t recording) {
    double until = K->slice > 0 ? seconds() + K->slice : 0.0, last = until - K->slice;
    int64_t stride = 1, tick = 0;
    for (; k < k_end; k++) {
        double t = K->t0 + (double)k * K->h;
        K->k = k;
        for (int64_t j = first; j < K->nops; j++) {
            const op_t *o = &K->ops[j];
            if (o->mult != 1 && k % o->mult)
                continue;
            K->op = j;
            int r = run_op(K, o, t, k);
            if (r != R_DONE) {
                K->k = k;
                K->op = j;
                return r;
            }
        }
        first = 0;
        if (recording && (k + 1) % K->every == 0) {
            int r = record(K, k);
            if (r != R_DONE) {
                K->k = k;
                return r;
            }
            if (K->pos == K->rows) {
                K->k = k;
                return R_FULL;
            }
        }
        if (until > 0 && ++tick >= stride && k + 1 < k_end) {
            double now = seconds();
            tick = 0;
            if (now >= until) {
                K->k = k;
                return R_YIELD;
            }
            if (now - last < 1e-4 && stride < (1 << 20))
                stride *= 2;
            else if (now - last > 4e-4 && stride > 1)
                stride /= 2;
            last = now;
        }
    }
    K->k = k;
    return R_DONE;
}

/* One value as printf's "%.*g" would write it, fast: the value scaled to P digits in long double arithmetic (one
   rounding, 10^k exact), rounded to an integer when the scaled value is clearly not near a tie; -1 (use printf)
   for zero, non-finite values, precisions above 17, extreme exponents and near-ties. */
#define MAXK (LDBL_MANT_DIG >= 64 ? 27 : 22)

static int fast_g(double v, int P, char *out) {
    static long double pow10[28];
    static uint64_t ipow10[19];
    if (pow10[0] == 0.0L) {
        long double p = 1.0L;
        for (int i = 0; i < 28; i++, p *= 10.0L)
            pow10[i] = p;
        uint64_t q = 1;
        for (int i = 0; i < 19; i++, q *= 10)
            ipow10[i] = q;
    }
    if (P < 1 || P > 17 || v == 0.0 || !isfinite(v))
        return -1;
    double a = fabs(v);
    int e = (int)floor(log10(a)), k = 0;
    long double s = 0.0L;
    for (int attempt = 0; attempt < 3; attempt++) {
        k = P - 1 - e;
        if (k > MAXK || k < -MAXK)
            return -1;
        s = k >= 0 ? (long double)a * pow10[k] : (long double)a / pow10[-k];
        if (s >= pow10[P])
            e++;
        else if (s < pow10[P - 1])
            e--;
        else
            break;
    }
    if (s >= pow10[P] || s < pow10[P - 1])
        return -1;
    long double r = floorl(s), frac = s - r;
    if (fabsl(frac - 0.5L) <= 8.0L * s * LDBL_EPSILON)
        return -1;
    uint64_t n = (uint64_t)r + (frac > 0.5L);
    if (n == ipow10[P]) {
        n /= 10;
        e++;
    }
    char d[20];
    for (int i = P - 1; i >= 0; i--, n /= 10)
        d[i] = (char)('0' + n % 10);
    int nd = P;
    while (nd > 1 && d[nd - 1] == '0')
        nd--;
    char *p = out;
    if (v < 0)
        *p++ = '-';
    if (e < -4 || e >= P) {
        *p++ = d[0];
        if (nd > 1) {
            *p++ = '.';
            for (int i = 1; i < nd; i++)
                *p++ = d[i];
        }
        p += sprintf(p, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    } else if (e >= 0) {
        for (int i = 0; i <= e; i++)
            *p++ = i < nd ? d[i] : '0';
        if (nd > e + 1) {
            *p++ = '.';
            for (int i = e + 1; i < nd; i++)
                *p++ = d[i];
        }
    } else {
        *p++ = '0';
        *p++ = '.';
        for (int i = 0; i < -e - 1; i++)
            *p++ = '0';
        for (int i = 0; i < nd; i++)
            *p++ = d[i];
    }
    return (int)(p - out);
}

/* Rows of doubles as CSV text, each value as printf's "%.*g" (Python's "%.*g" % x: both correctly rounded, the
   same rules for the exponent), NaN as "nan" whatever its sign. The length written, -1 when `cap` is too small. */
static char *put_int(int64_t v, char *p) {
    char d[20];
    int n = 0;
    uint64_t u = v < 0 ? 0 - (uint64_t)v : (uint64_t)v;
    do
        d[n++] = (char)('0' + u % 10);
    while (u /= 10);
    if (v < 0)
        *p++ = '-';
    while (n)
        *p++ = d[--n];
    return p;
}

static char *put_g(double v, int32_t precision, char *p, const char *end) {
    int n = fast_g(v, precision, p);
    if (n >= 0)
        return p + n;
    if (isnan(v)) {
        p[0] = 'n', p[1] = 'a', p[2] = 'n';
        return p + 3;
    }
    return p + snprintf(p, (size_t)(end - p), "%.*g", precision, v);
}

int64_t cosim_format(const double *x, int64_t rows, int64_t cols, int32_t precision, char *out, int64_t cap) {
    char *p = out, *end = out + cap;
    for (int64_t r = 0; r < rows; r++) {
        for (int64_t c = 0; c < cols; c++) {
            if (end - p < precision + 40)
                return -1;
            p = put_g(x[r * cols + c], precision, p, end);
            *p++ = c + 1 < cols ? ',' : '\n';
        }
    }
    return p - out;
}

/* Rows r0 .. r1 - 1 of the kernel's chunk (rows it wrote) as CSV text, column c from layout[2c] (L_FLOAT, L_INT,
   L_BOOL, L_TEXT) at index layout[2c + 1] of its row in fbuf, obuf or cells: floats as cosim_format writes them,
   integers in decimal, Booleans as 0 and 1 (any nonzero value is true), texts as their fields. A number the same
   (bit for bit) as in the row before is the text written there, copied. The length written, -1 when `cap` is too
   small. */
int64_t cosim_format_rows(const kernel_t *K, const int64_t *layout, int64_t ncols, int64_t r0, int64_t r1,
                          int32_t precision, char *out, int64_t cap) {
    char *p = out, *end = out + cap;
    int64_t *last = malloc(2 * (size_t)ncols * sizeof *last);   /* per column: where its text of the row before is */
    for (int64_t r = r0; r < r1; r++) {
        for (int64_t c = 0; c < ncols; c++) {
            int64_t kind = layout[2 * c], q = layout[2 * c + 1];
            const int64_t *cell = K->cells + 3 * (r * K->nt + q);
            if (end - p < (kind == L_TEXT ? cell[1] + 2 : precision + 40)) {
                free(last);
                return -1;
            }
            if (kind == L_TEXT) {
                if (cell[1])
                    memcpy(p, K->arena + cell[0], (size_t)cell[1]);
                p += cell[1];
            } else {
                int64_t stride = kind == L_FLOAT ? K->nf : K->no;
                const char *column = kind == L_FLOAT ? (const char *)(K->fbuf + q) : (const char *)(K->obuf + q);
                const void *v = column + 8 * r * stride;
                char *start = p;
                uint64_t now = 0, before = 1;
                memcpy(&now, v, 8);
                if (r > r0)
                    memcpy(&before, column + 8 * (r - 1) * stride, 8);
                if (last && r > r0 && now == before) {
                    memcpy(p, out + last[2 * c], (size_t)last[2 * c + 1]);
                    p += last[2 * c + 1];
                } else if (kind == L_FLOAT) {
                    p = put_g(*(const double *)v, precision, p, end);
                } else if (kind == L_INT) {
                    p = put_int(*(const int64_t *)v, p);
                } else {
                    *p++ = *(const int64_t *)v ? '1' : '0';
                }
                if (last)
                    last[2 * c] = start - out, last[2 * c + 1] = p - start;
            }
            *p++ = c + 1 < ncols ? ',' : '\n';
        }
    }
    free(last);
    return p - out;
}
