/* What the compiled kernels share: the small helpers every stage's kernels use.
 *
 * Each helper does the arithmetic of its numba twin operation by operation and in the
 * same order (the build turns off FMA contraction and fast-math), so the kernels give the
 * same bits:
 *
 *   _rotation     -> rotation()       _bilinear     -> bilinear()
 *   _turned       -> turned()         _gather_sum   -> gather_sum_f32/f64()
 *   _cell         -> cell_clamp()     _gather_dot   -> gather_dot_f32/f64()
 *   _raster_at    -> raster_at()      _cell_score   -> cell_score()
 *   _tallied      -> tallied()        _missed_share -> missed_share()
 *
 * A raster is read in its own precision: float32 values are widened to float64 where
 * numba widens them (a float32 times a float64), and differences of two float32 values
 * (the bilinear slopes) are float32 differences, as numba computes them.
 */
#ifndef MAPMATCH_NATIVE_COMMON_H
#define MAPMATCH_NATIVE_COMMON_H

#include "buffers.h"

#include <math.h>
#include <stdlib.h>

/* math.pi / 180.0 as Python computes it (0x1.1df46a2529d39p-6) */
#define DEG 0.017453292519943295

/* ------------------------------------------------------------------ instruction sets */
/* The kernels are compiled twice, for the x86-64 baseline (SSE2) and for SSE4.1, and one
 * build is chosen when the module is imported, from the CPU's features (no -march flag:
 * the build runs on any x86-64). With SSE4.1 the compiler rounds with roundsd where it
 * otherwise emulates rint() with SSE2, and selects with blendvpd where it otherwise
 * branches (numba, compiling for the host CPU, uses roundsd too). Both are exact and
 * nothing else changes (no FMA: that is another instruction set, and contraction is off),
 * so the two builds give the same bits. MAPMATCH_NATIVE_ISA=baseline forces the SSE2
 * build (the tests compare both with numba). */
#if (defined(__GNUC__) || defined(__clang__)) && (defined(__x86_64__) || defined(__i386__)) && !defined(__SSE4_1__)
#define MM_SSE41 __attribute__((target("sse4.1")))
static inline int cpu_has_sse41(void)
{
    __builtin_cpu_init();
    return __builtin_cpu_supports("sse4.1") != 0;
}
#else
#define MM_SSE41
static inline int cpu_has_sse41(void) { return 0; }
#endif

static int isa_sse41 = 0; /* this module's choice */

/* Choose the build and name it in the module's _isa ("sse4.1" or "baseline"). */
static inline PyObject *module_with_isa(PyModuleDef *def)
{
    isa_sse41 = cpu_has_sse41();
    const char *force = getenv("MAPMATCH_NATIVE_ISA");
    if (force && strcmp(force, "baseline") == 0)
        isa_sse41 = 0;
    PyObject *m = PyModule_Create(def);
    if (m && PyModule_AddStringConstant(m, "_isa", isa_sse41 ? "sse4.1" : "baseline") != 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}

/* py_<name> calls <name>_body (an MM_INLINE function) compiled for SSE4.1 or the baseline */
#define MM_DISPATCH(name)                                                                                      \
    MM_SSE41 static PyObject *name##_sse41(PyObject *self, PyObject *const *args, Py_ssize_t nargs)            \
    {                                                                                                          \
        return name##_body(self, args, nargs);                                                                 \
    }                                                                                                          \
    static PyObject *name##_base(PyObject *self, PyObject *const *args, Py_ssize_t nargs)                      \
    {                                                                                                          \
        return name##_body(self, args, nargs);                                                                 \
    }                                                                                                          \
    static PyObject *py_##name(PyObject *self, PyObject *const *args, Py_ssize_t nargs)                        \
    {                                                                                                          \
        return isa_sse41 ? name##_sse41(self, args, nargs) : name##_base(self, args, nargs);                 \
    }

/* ------------------------------------------------------------------ rotation, rays */

/* _rotation: world-from-camera rotation (Rz . Ry . Rx . B), its 9 entries, and the
 * heading's and tilt's cosine and sine. */
typedef struct {
    double R[9];
    double ch, sh, ct, st;
} rotation_t;

MM_INLINE void rotation(double h_deg, double tilt_deg, double roll_deg, rotation_t *o)
{
    double h = h_deg * DEG, t = tilt_deg * DEG, r = roll_deg * DEG;
    double ch = cos(h), sh = sin(h), ct = cos(t), st = sin(t), cr = cos(r), sr = sin(r);
    double a = ch * st, b = sh * st;
    o->R[0] = sh * cr - a * sr;
    o->R[1] = -sh * sr - a * cr;
    o->R[2] = ch * ct;
    o->R[3] = -ch * cr - b * sr;
    o->R[4] = ch * sr - b * cr;
    o->R[5] = sh * ct;
    o->R[6] = -ct * sr;
    o->R[7] = -ct * cr;
    o->R[8] = -st;
    o->ch = ch;
    o->sh = sh;
    o->ct = ct;
    o->st = st;
}

/* Camera-frame rays (3, m) of any strides (element strides s0 between the rows, s1
 * between the columns), as numba reads an array of any layout. */
typedef struct {
    const double *p;
    Py_ssize_t s0, s1, m;
} rays_t;

/* _turned: ray j in the world frame, R . ray. */
MM_INLINE void turned(const double *R, const rays_t *rays, Py_ssize_t j, double *x, double *y, double *z)
{
    const double *c = rays->p + j * rays->s1;
    double u = c[0], v = c[rays->s0], w = c[2 * rays->s0];
    *x = R[0] * u + R[1] * v + R[2] * w;
    *y = R[3] * u + R[4] * v + R[5] * w;
    *z = R[6] * u + R[7] * v + R[8] * w;
}

static inline int get_rays(args_t *A, PyObject *obj, const char *name, rays_t *out)
{
    Py_buffer *v = get_array(A, obj, name, DT_F64, 2, A_STRIDED);
    if (!v || need_dim(A, v, name, 0, 3, "camera-frame rays, one column a pixel"))
        return -1;
    out->p = (const double *)v->buf;
    out->s0 = stride_of(v, 0);
    out->s1 = stride_of(v, 1);
    out->m = v->shape[1];
    return 0;
}

/* ------------------------------------------------------------------ rasters */

/* _cell: a rounded cell coordinate clamped into [0, last] (last = n - 1; NaN: 0), with
 * Python's min/max as numba compiles them. */
MM_INLINE double cell_clamp_to(double q, double last)
{
    return q == q ? py_min(py_max(q, 0.0), last) : 0.0;
}

MM_INLINE double cell_clamp(double q, int64_t n) { return cell_clamp_to(q, (double)n - 1.0); }

/* A 2-D raster of float32 or float64, C-contiguous, with its clamping limits. The loops
 * that read one are compiled once per dtype: the helpers below take a constant f32 flag
 * (always inlined, so the test disappears). */
typedef struct {
    const void *p;
    Py_ssize_t rows, cols;
    double rlast, clast; /* rows - 1.0, cols - 1.0: the limits of _cell */
    double rmax, cmax;   /* rows - 1.001, cols - 1.001: the limits of _bilinear */
    int f32;
} raster_t;

static inline int get_raster(args_t *A, PyObject *obj, const char *name, Py_ssize_t min_side, raster_t *out)
{
    Py_buffer *v = get_array(A, obj, name, DT_REAL, 2, A_RO);
    if (!v)
        return -1;
    if (v->shape[0] < min_side || v->shape[1] < min_side) {
        char s[96];
        shape_str(v, s, sizeof s);
        PyErr_Format(PyExc_ValueError, "%s: %s has shape %s; a raster needs at least %zd x %zd cells", A->kernel,
                     name, s, min_side, min_side);
        return -1;
    }
    out->p = v->buf;
    out->rows = v->shape[0];
    out->cols = v->shape[1];
    out->rlast = (double)out->rows - 1.0;
    out->clast = (double)out->cols - 1.0;
    out->rmax = (double)out->rows - 1.001;
    out->cmax = (double)out->cols - 1.001;
    out->f32 = v->itemsize == 4;
    return 0;
}

MM_INLINE double raster_value(const raster_t *a, Py_ssize_t i, const int f32)
{
    return f32 ? (double)((const float *)a->p)[i] : ((const double *)a->p)[i];
}

/* _raster_at: a at a rounded (row, col) position, clamped into the raster (NaN: 0). */
MM_INLINE double raster_at(const raster_t *a, double row, double col, const int f32)
{
    Py_ssize_t r = (Py_ssize_t)cell_clamp_to(row, a->rlast), c = (Py_ssize_t)cell_clamp_to(col, a->clast);
    return raster_value(a, r * a->cols + c, f32);
}

/* _tallied: one footprint sample's share of the negative evidence. */
MM_INLINE void tallied(const raster_t *l, double row, double col, double unseen, double *expected, double *missed,
                       const int f32)
{
    double v = raster_at(l, row, col, f32);
    *expected = *expected + v;
    *missed = *missed + v * unseen;
}

/* _bilinear: the bilinear value of a at (column, row), clamped inside, and its slopes per
 * cell along columns (dc) and rows (dr). Needs a raster of at least 2 x 2 cells (so that
 * cmax, rmax >= 0.999: a position set to 0 is never above them, and the two clamps can
 * be taken one after the other as numba's if / elif does). */
MM_INLINE double bilinear(const raster_t *a, double qc, double qr, double *dc, double *dr, const int f32)
{
    qc = qc >= 0.0 ? qc : 0.0; /* also NaN */
    qc = py_min(qc, a->cmax);  /* qc > cmax: cmax */
    qr = qr >= 0.0 ? qr : 0.0;
    qr = py_min(qr, a->rmax);
    Py_ssize_t c0 = (Py_ssize_t)qc, r0 = (Py_ssize_t)qr;
    double fx = qc - (double)c0, fy = qr - (double)r0;
    Py_ssize_t i = r0 * a->cols + c0;
    double top, bot;
    if (f32) {
        const float *p = (const float *)a->p;
        float v00 = p[i], v01 = p[i + 1], v10 = p[i + a->cols], v11 = p[i + a->cols + 1];
        top = (double)v00 * (1.0 - fx) + (double)v01 * fx;
        bot = (double)v10 * (1.0 - fx) + (double)v11 * fx;
        /* float32 - float32 is a float32 difference in numba too */
        *dc = (double)(float)(v01 - v00) * (1.0 - fy) + (double)(float)(v11 - v10) * fy;
    } else {
        const double *p = (const double *)a->p;
        double v00 = p[i], v01 = p[i + 1], v10 = p[i + a->cols], v11 = p[i + a->cols + 1];
        top = v00 * (1.0 - fx) + v01 * fx;
        bot = v10 * (1.0 - fx) + v11 * fx;
        *dc = (v01 - v00) * (1.0 - fy) + (v11 - v10) * fy;
    }
    *dr = bot - top;
    return top * (1.0 - fy) + bot * fy;
}

/* ------------------------------------------------------------------ flat gathers */

/* A flattened raster of float32 or float64. */
typedef struct {
    const void *p;
    Py_ssize_t size;
    int f32;
} flat_t;

static inline int get_flat(args_t *A, PyObject *obj, const char *name, flat_t *out)
{
    Py_buffer *v = get_array(A, obj, name, DT_REAL, 1, A_RO);
    if (!v)
        return -1;
    out->p = v->buf;
    out->size = v->shape[0];
    out->f32 = v->itemsize == 4;
    return 0;
}

/* _gather_sum and _gather_dot: four running sums in a fixed order (see kernels.py); the
 * flat indices b + off[j] must lie inside a (the callers check, see flat_range_ok). */
#define DEFINE_GATHERS(SFX, T)                                                                                 \
    MM_INLINE double gather_sum_##SFX(const T *a, int64_t b, const int64_t *off, Py_ssize_t k)             \
    {                                                                                                          \
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;                                                         \
        Py_ssize_t j = 0;                                                                                      \
        for (; j + 4 <= k; j += 4) {                                                                           \
            s0 += a[b + off[j]];                                                                               \
            s1 += a[b + off[j + 1]];                                                                           \
            s2 += a[b + off[j + 2]];                                                                           \
            s3 += a[b + off[j + 3]];                                                                           \
        }                                                                                                      \
        for (; j < k; j++)                                                                                     \
            s0 += a[b + off[j]];                                                                               \
        return (s0 + s1) + (s2 + s3);                                                                          \
    }                                                                                                          \
    MM_INLINE double gather_dot_##SFX(const T *a, int64_t b, const int64_t *off, const double *w,          \
                                          Py_ssize_t k)                                                        \
    {                                                                                                          \
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;                                                         \
        Py_ssize_t j = 0;                                                                                      \
        for (; j + 4 <= k; j += 4) {                                                                           \
            s0 += a[b + off[j]] * w[j];                                                                        \
            s1 += a[b + off[j + 1]] * w[j + 1];                                                                \
            s2 += a[b + off[j + 2]] * w[j + 2];                                                                \
            s3 += a[b + off[j + 3]] * w[j + 3];                                                                \
        }                                                                                                      \
        for (; j < k; j++)                                                                                     \
            s0 += a[b + off[j]] * w[j];                                                                        \
        return (s0 + s1) + (s2 + s3);                                                                          \
    }                                                                                                          \
    /* _gather_dot and _gather_sum of the same cells in one pass: each sum takes the same */                  \
    /* terms in the same order as on its own, so the results are the same bits */                             \
    MM_INLINE void gather_both_##SFX(const T *a, int64_t b, const int64_t *off, const double *w,           \
                                         Py_ssize_t k, double *dot, double *sum)                               \
    {                                                                                                          \
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0, t0 = 0.0, t1 = 0.0, t2 = 0.0, t3 = 0.0;                 \
        Py_ssize_t j = 0;                                                                                      \
        for (; j + 4 <= k; j += 4) {                                                                           \
            T v0 = a[b + off[j]], v1 = a[b + off[j + 1]], v2 = a[b + off[j + 2]], v3 = a[b + off[j + 3]];      \
            s0 += v0 * w[j];                                                                                   \
            s1 += v1 * w[j + 1];                                                                               \
            s2 += v2 * w[j + 2];                                                                               \
            s3 += v3 * w[j + 3];                                                                               \
            t0 += v0;                                                                                          \
            t1 += v1;                                                                                          \
            t2 += v2;                                                                                          \
            t3 += v3;                                                                                          \
        }                                                                                                      \
        for (; j < k; j++) {                                                                                   \
            T v0 = a[b + off[j]];                                                                              \
            s0 += v0 * w[j];                                                                                   \
            t0 += v0;                                                                                          \
        }                                                                                                      \
        *dot = (s0 + s1) + (s2 + s3);                                                                          \
        *sum = (t0 + t1) + (t2 + t3);                                                                          \
    }

DEFINE_GATHERS(f32, float)
DEFINE_GATHERS(f64, double)

MM_INLINE double gather_sum(const flat_t *a, int64_t b, const int64_t *off, Py_ssize_t k)
{
    return a->f32 ? gather_sum_f32((const float *)a->p, b, off, k) : gather_sum_f64((const double *)a->p, b, off, k);
}

MM_INLINE double gather_dot(const flat_t *a, int64_t b, const int64_t *off, const double *w, Py_ssize_t k)
{
    return a->f32 ? gather_dot_f32((const float *)a->p, b, off, w, k)
                  : gather_dot_f64((const double *)a->p, b, off, w, k);
}

MM_INLINE void gather_both(const flat_t *a, int64_t b, const int64_t *off, const double *w, Py_ssize_t k,
                               double *dot, double *sum)
{
    if (a->f32)
        gather_both_f32((const float *)a->p, b, off, w, k, dot, sum);
    else
        gather_both_f64((const double *)a->p, b, off, w, k, dot, sum);
}

/* _cell_score: eq. (11) with the camera on flat cell b, the mean of a at b + off (uniform)
 * or its w-weighted sum. */
MM_INLINE double cell_score(const flat_t *a, int64_t b, const int64_t *off, const double *w, Py_ssize_t k,
                                int uniform, int *err)
{
    if (uniform) {
        if (k == 0) {
            *err = E_ZERO_DIV;
            return 0.0;
        }
        return gather_sum(a, b, off, k) / (double)k;
    }
    return gather_dot(a, b, off, w, k);
}

/* _missed_share: the negative evidence with the camera on flat cell b,
 * sum(unseen . L) / (sum(L) + epsilon). */
MM_INLINE double missed_share(const flat_t *l, int64_t b, const int64_t *off, const double *unseen,
                                  Py_ssize_t k, double epsilon, int *err)
{
    double dot, sum;
    gather_both(l, b, off, unseen, k, &dot, &sum);
    double den = sum + epsilon;
    if (den == 0.0) {
        *err = E_ZERO_DIV;
        return 0.0;
    }
    return dot / den;
}

/* Smallest and largest of k offsets (0 and -1 when k is 0: no cell is read). */
MM_INLINE void offset_range(const int64_t *off, Py_ssize_t k, int64_t *lo, int64_t *hi)
{
    int64_t a = 0, z = -1;
    if (k > 0) {
        a = z = off[0];
        for (Py_ssize_t j = 1; j < k; j++) {
            if (off[j] < a)
                a = off[j];
            if (off[j] > z)
                z = off[j];
        }
    }
    *lo = a;
    *hi = z;
}

/* Whether every b + off[j] (off within [lo, hi]) lies inside [0, size) without wrapping. */
MM_INLINE int flat_range_ok(int64_t b, int64_t lo, int64_t hi, Py_ssize_t size)
{
    if (hi < lo)
        return 1; /* no offsets */
    return b >= 0 && b < (int64_t)size && lo >= -b && hi < (int64_t)size - b;
}

/* The flat indices b + off[j] as numba reads them (wrapping addition, a negative index
 * counts from the end once) into idx, or -1 when one lies outside the array (numba would
 * read past it). */
static inline int resolve_indices(int64_t b, const int64_t *off, Py_ssize_t k, Py_ssize_t size, int64_t *idx)
{
    for (Py_ssize_t j = 0; j < k; j++) {
        int64_t i = wadd(b, off[j]);
        if (i < 0)
            i = wadd(i, (int64_t)size);
        if (i < 0 || i >= (int64_t)size)
            return -1;
        idx[j] = i;
    }
    return 0;
}

/* Flat indices for a candidate whose cells do not all lie plainly inside the raster:
 * resolved as numba reads them (see resolve_indices) into *idx (allocated on first use). */
static inline const int64_t *slow_offsets(int64_t b, const int64_t *off, Py_ssize_t k, Py_ssize_t size, int64_t **idx,
                                          Py_ssize_t cap, int *err)
{
    if (!*idx) {
        *idx = (int64_t *)malloc((size_t)(cap > 0 ? cap : 1) * sizeof(int64_t));
        if (!*idx) {
            *err = E_NO_MEMORY;
            return NULL;
        }
    }
    if (resolve_indices(b, off, k, size, *idx)) {
        *err = E_INDEX;
        return NULL;
    }
    return *idx;
}

/* ------------------------------------------------------------------ eq. (11) less the negative evidence */

/* What penalised_cells reads: the grid's geometry (x0, y0, cell, rows, cols, pad), w and the
 * search matrix's offsets and weights, the feature raster L and the footprint's offsets and
 * unseen flags, epsilon and the weight; the offsets' ranges; a scratch index buffer. */
typedef struct {
    double x0, y0, cell;
    int64_t rows, cols, pad, width;
    flat_t wf, lf;
    const int64_t *po, *pf;
    const double *pw, *pu;
    Py_ssize_t k, kf;
    int uniform;
    double epsilon, weight;
    int64_t wlo, whi, llo, lhi;
    int64_t *idx; /* freed by the caller */
} cells_t;

/* The offsets' ranges of T (after its other fields are set). */
MM_INLINE void cells_ranges(cells_t *T)
{
    T->width = wadd(T->cols, wmul(2, T->pad));
    offset_range(T->po, T->k, &T->wlo, &T->whi);
    offset_range(T->pf, T->kf, &T->llo, &T->lhi);
    T->idx = NULL;
}

/* One candidate (px, py): rounded to its cell (half to even) and clamped onto the grid, then
 * cell_score minus weight x missed_share; *err set on an error (the result is then 0). */
MM_INLINE double penalised_score(cells_t *T, double px, double py, int *err)
{
    if (T->cell == 0.0) {
        *err = E_ZERO_DIV;
        return 0.0;
    }
    double c = rint((px - T->x0) / T->cell - 0.5);
    double r = rint((py - T->y0) / T->cell - 0.5);
    int64_t b = wadd(wadd(wmul(wadd(trunc_i64(cell_clamp(r, T->rows)), T->pad), T->width),
                          trunc_i64(cell_clamp(c, T->cols))), T->pad);
    const int64_t *o = T->po, *of = T->pf;
    int64_t bw = b, bl = b;
    Py_ssize_t cap = T->k > T->kf ? T->k : T->kf;
    if (!flat_range_ok(b, T->wlo, T->whi, T->wf.size)) {
        if (!(o = slow_offsets(b, T->po, T->k, T->wf.size, &T->idx, cap, err)))
            return 0.0;
        bw = 0;
    }
    double s = cell_score(&T->wf, bw, o, T->pw, T->k, T->uniform, err);
    if (*err)
        return 0.0;
    if (!flat_range_ok(b, T->llo, T->lhi, T->lf.size)) {
        if (!(of = slow_offsets(b, T->pf, T->kf, T->lf.size, &T->idx, cap, err)))
            return 0.0;
        bl = 0;
    }
    double m = missed_share(&T->lf, bl, of, T->pu, T->kf, T->epsilon, err);
    if (*err)
        return 0.0;
    return s - T->weight * m;
}

#endif /* MAPMATCH_NATIVE_COMMON_H */
