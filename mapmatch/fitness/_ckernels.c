/* mapmatch.fitness._ckernels: the swarm's objective on map cells and the negative evidence.
 *
 * cell_scores, missed_shares, penalised_cells, unseen_samples, missed_poses and
 * missed_attitude_poses of mapmatch/fitness/_kernels.py, the same arithmetic in the same order.
 * Outputs are allocated by the caller (mapmatch/native_kernels.py) and passed last.
 */
#include "common.h"

#include <stdlib.h>


/* cell_scores(wflat, base, off, weights, hidx, uniform, out) */
MM_INLINE PyObject *cell_scores_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "cell_scores"};
    PyObject *ret = NULL;
    flat_t wf;
    Py_buffer *base, *off, *weights, *hidx, *out;
    int uniform = 0, err = 0;
    int64_t *lo = NULL, *idx = NULL;
    if (check_nargs(&A, nargs, 7) || get_flat(&A, args[0], "wflat", &wf))
        goto done;
    if (!(base = get_array(&A, args[1], "base", DT_I64, 1, A_RO)) ||
        !(off = get_array(&A, args[2], "off", DT_I64, 2, A_RO)) ||
        !(weights = get_array(&A, args[3], "weights", DT_F64, 2, A_RO)) ||
        !(hidx = get_array(&A, args[4], "hidx", DT_I64, 1, A_RO)) || arg_bool(&A, args[5], "uniform", &uniform) ||
        !(out = get_array(&A, args[6], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = base->shape[0], H = off->shape[0], k = off->shape[1];
    if (need_dim(&A, weights, "weights", 0, H, "a row per heading, as off") ||
        need_dim(&A, weights, "weights", 1, k, "a weight per offset, as off") ||
        need_dim(&A, hidx, "hidx", 0, n, "a heading row per candidate") ||
        need_dim(&A, out, "out", 0, n, "a score per candidate"))
        goto done;
    lo = (int64_t *)malloc((size_t)(2 * H + 1) * sizeof(int64_t));
    if (!lo) {
        PyErr_NoMemory();
        goto done;
    }
    const int64_t *pb = (const int64_t *)base->buf, *po = (const int64_t *)off->buf, *ph = (const int64_t *)hidx->buf;
    const double *pw = (const double *)weights->buf;
    double *po_ = (double *)out->buf;
    Py_BEGIN_ALLOW_THREADS
    int64_t *hi = lo + H;
    for (Py_ssize_t h = 0; h < H; h++)
        offset_range(po + h * k, k, &lo[h], &hi[h]);
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t b = pb[i], h = ph[i];
        if (h < 0) /* numba counts a negative index from the end */
            h += (int64_t)H;
        if (h < 0 || h >= (int64_t)H) {
            err = E_INDEX;
            break;
        }
        const int64_t *o = po + h * k;
        if (!flat_range_ok(b, lo[h], hi[h], wf.size)) {
            if (!(o = slow_offsets(b, o, k, wf.size, &idx, k, &err)))
                break;
            b = 0;
        }
        po_[i] = cell_score(&wf, b, o, pw + h * k, k, uniform, &err);
        if (err)
            break;
    }
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    free(lo);
    free(idx);
    args_release(&A);
    return ret;
}

MM_DISPATCH(cell_scores)

/* missed_shares(lflat, base, off, unseen, epsilon, out) */
MM_INLINE PyObject *missed_shares_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "missed_shares"};
    PyObject *ret = NULL;
    flat_t lf;
    Py_buffer *base, *off, *unseen, *out;
    double epsilon = 0;
    int err = 0;
    int64_t *idx = NULL;
    if (check_nargs(&A, nargs, 6) || get_flat(&A, args[0], "lflat", &lf))
        goto done;
    if (!(base = get_array(&A, args[1], "base", DT_I64, 1, A_RO)) ||
        !(off = get_array(&A, args[2], "off", DT_I64, 1, A_RO)) ||
        !(unseen = get_array(&A, args[3], "unseen", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[4], "epsilon", &epsilon) || !(out = get_array(&A, args[5], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = base->shape[0], k = off->shape[0];
    if (need_dim(&A, unseen, "unseen", 0, k, "a value per offset") ||
        need_dim(&A, out, "out", 0, n, "a value per candidate"))
        goto done;
    const int64_t *pb = (const int64_t *)base->buf, *po = (const int64_t *)off->buf;
    const double *pu = (const double *)unseen->buf;
    double *pout = (double *)out->buf;
    Py_BEGIN_ALLOW_THREADS
    int64_t lo = 0, hi = 0;
    offset_range(po, k, &lo, &hi);
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t b = pb[i];
        const int64_t *o = po;
        if (!flat_range_ok(b, lo, hi, lf.size)) {
            if (!(o = slow_offsets(b, po, k, lf.size, &idx, k, &err)))
                break;
            b = 0;
        }
        pout[i] = missed_share(&lf, b, o, pu, k, epsilon, &err);
        if (err)
            break;
    }
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    free(idx);
    args_release(&A);
    return ret;
}

MM_DISPATCH(missed_shares)

/* penalised_cells(X, geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight, out) */
MM_INLINE PyObject *penalised_cells_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "penalised_cells"};
    PyObject *ret = NULL;
    flat_t wf, lf;
    Py_buffer *X, *geo, *off, *weights, *foff, *unseen, *out;
    double epsilon = 0, weight = 0;
    int uniform = 0, err = 0;
    int64_t *idx = NULL;
    if (check_nargs(&A, nargs, 12))
        goto done;
    if (!(X = get_array(&A, args[0], "X", DT_F64, 2, A_RO)) || !(geo = get_array(&A, args[1], "geo", DT_F64, 1, A_RO)) ||
        get_flat(&A, args[2], "wflat", &wf) || !(off = get_array(&A, args[3], "off", DT_I64, 1, A_RO)) ||
        !(weights = get_array(&A, args[4], "weights", DT_F64, 1, A_RO)) || arg_bool(&A, args[5], "uniform", &uniform) ||
        get_flat(&A, args[6], "lflat", &lf) || !(foff = get_array(&A, args[7], "foff", DT_I64, 1, A_RO)) ||
        !(unseen = get_array(&A, args[8], "unseen", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[9], "epsilon", &epsilon) || arg_double(&A, args[10], "weight", &weight) ||
        !(out = get_array(&A, args[11], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = X->shape[0], d = X->shape[1], k = off->shape[0], kf = foff->shape[0];
    if (need_dim_min(&A, X, "X", 1, 2, "candidates (x, y, ...)") ||
        need_dim(&A, geo, "geo", 0, 6, "x0, y0, cell, rows, cols, pad") ||
        need_dim(&A, weights, "weights", 0, k, "a weight per offset") ||
        need_dim(&A, unseen, "unseen", 0, kf, "a value per footprint offset") ||
        need_dim(&A, out, "out", 0, n, "a value per candidate"))
        goto done;
    const double *px = (const double *)X->buf, *g = (const double *)geo->buf;
    double *pout = (double *)out->buf;
    cells_t T = {.x0 = g[0], .y0 = g[1], .cell = g[2], .rows = trunc_i64(g[3]), .cols = trunc_i64(g[4]),
                 .pad = trunc_i64(g[5]), .wf = wf, .lf = lf, .po = (const int64_t *)off->buf,
                 .pf = (const int64_t *)foff->buf, .pw = (const double *)weights->buf,
                 .pu = (const double *)unseen->buf, .k = k, .kf = kf, .uniform = uniform, .epsilon = epsilon,
                 .weight = weight};
    Py_BEGIN_ALLOW_THREADS
    cells_ranges(&T);
    for (Py_ssize_t i = 0; i < n; i++) {
        pout[i] = penalised_score(&T, px[i * d], px[i * d + 1], &err);
        if (err)
            break;
    }
    idx = T.idx;
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    free(idx);
    args_release(&A);
    return ret;
}

MM_DISPATCH(penalised_cells)

/* numba's array.max() of a float array: the first NaN, else the largest (first of equals) */
static double array_max(const double *a, Py_ssize_t n)
{
    double m = a[0];
    if (m != m)
        return m;
    for (Py_ssize_t i = 1; i < n; i++) {
        double v = a[i];
        if (v != v)
            return v;
        if (v > m)
            m = v;
    }
    return m;
}

/* unseen_samples(points, cell, samples, tolerance, out) */
MM_INLINE PyObject *unseen_samples_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "unseen_samples"};
    PyObject *ret = NULL;
    Py_buffer *points, *samples, *tolerance, *out;
    double cell = 0;
    int err = 0;
    if (check_nargs(&A, nargs, 5))
        goto done;
    if (!(points = get_array(&A, args[0], "points", DT_F64, 2, A_RO)) || arg_double(&A, args[1], "cell", &cell) ||
        !(samples = get_array(&A, args[2], "samples", DT_F64, 2, A_RO)) ||
        !(tolerance = get_array(&A, args[3], "tolerance", DT_F64, 1, A_RO)) ||
        !(out = get_array(&A, args[4], "out", DT_BOOL, 1, A_WRITE)))
        goto done;
    Py_ssize_t m = points->shape[0], k = samples->shape[0];
    if (need_dim(&A, points, "points", 1, 2, "(x, y) rows") || need_dim(&A, samples, "samples", 1, 2, "(x, y) rows") ||
        need_dim(&A, tolerance, "tolerance", 0, k, "a tolerance per sample") ||
        need_dim(&A, out, "out", 0, k, "a flag per sample"))
        goto done;
    const double *pp = (const double *)points->buf, *ps = (const double *)samples->buf,
                 *pt = (const double *)tolerance->buf;
    char *pout = (char *)out->buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t s = 0; s < k; s++)
        pout[s] = 1;
    unsigned char *raster = NULL;
    if (k > 0) {
        double reach = 0.0;
        for (Py_ssize_t s = 0; s < k; s++)
            if (fabs(ps[2 * s]) < INFINITY && fabs(ps[2 * s + 1]) < INFINITY) /* NaN or inf: unseen */
                reach = py_max(py_max(reach, fabs(ps[2 * s])), fabs(ps[2 * s + 1]));
        if (cell == 0.0) {
            err = E_ZERO_DIV;
            goto loop_end;
        }
        double q = ceil(reach / cell + py_max(array_max(pt, k), 0.0) / cell);
        /* NaN, infinite or huge: numba's int() gives an undefined value and its np.zeros
         * then fails with "negative dimensions not allowed" (measured) */
        if (!(q > -4611686018427387904.0 && q < 4611686018427387904.0)) {
            err = E_NEGATIVE_DIM;
            goto loop_end;
        }
        int64_t R = (int64_t)q + 1;
        int64_t n = 2 * R + 1;
        if (n < 0) {
            err = E_NEGATIVE_DIM;
            goto loop_end;
        }
        if (n > ((int64_t)1 << 31)) {
            err = E_TOO_BIG;
            goto loop_end;
        }
        raster = (unsigned char *)calloc((size_t)(n > 0 ? n * n : 1), 1);
        if (!raster) {
            err = E_NO_MEMORY;
            goto loop_end;
        }
        for (Py_ssize_t i = 0; i < m; i++) {
            double c = rint(pp[2 * i] / cell), r = rint(pp[2 * i + 1] / cell);
            if (fabs(c) <= (double)R && fabs(r) <= (double)R) /* also false for NaN */
                raster[((int64_t)r + R) * n + (int64_t)c + R] = 1;
        }
        for (Py_ssize_t s = 0; s < k; s++) {
            double sx = ps[2 * s], sy = ps[2 * s + 1];
            if (!(fabs(sx) < INFINITY && fabs(sy) < INFINITY))
                continue;
            /* |sample / cell| <= R here (R was sized by these samples), so int() is exact */
            int64_t c0 = trunc_i64(rint(sx / cell)) + R, r0 = trunc_i64(rint(sy / cell)) + R;
            double rad = pt[s] / cell;
            int64_t span = rad > 0 ? (rad < 4611686018427387904.0 ? (int64_t)rad : ((int64_t)1 << 62)) : -1;
            /* numba walks dr, dc over -span..span and tests 0 <= r, c < n; walking only the
             * part inside the raster visits the same hits in the same order */
            int64_t dr0 = -span > -r0 ? -span : -r0, dr1 = span < n - 1 - r0 ? span : n - 1 - r0;
            int64_t dc0 = -span > -c0 ? -span : -c0, dc1 = span < n - 1 - c0 ? span : n - 1 - c0;
            int found = 0;
            for (int64_t dr = dr0; dr <= dr1 && !found; dr++)
                for (int64_t dc = dc0; dc <= dc1; dc++)
                    if ((double)(dr * dr + dc * dc) <= rad * rad && raster[(r0 + dr) * n + c0 + dc]) {
                        found = 1;
                        break;
                    }
            pout[s] = !found;
        }
    }
loop_end:
    free(raster);
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    args_release(&A);
    return ret;
}

MM_DISPATCH(unseen_samples)

/* the loop of missed_poses, compiled once per dtype of the raster */
MM_INLINE int missed_poses_loop(const double *px, Py_ssize_t n, Py_ssize_t d, const double *g, const raster_t *L,
                                const double *ps, const double *pu, Py_ssize_t k, double epsilon, double *pout,
                                const int f32)
{
    double x0 = g[0], y0 = g[1], cell = g[2], pad = g[3];
    if (n > 0 && cell == 0.0) /* (x - x0) / cell */
        return E_ZERO_DIV;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *x = px + i * d;
        double h = x[2] * DEG;
        double c = cos(h), s = sin(h);
        double cx = (x[0] - x0) / cell - 0.5 + pad;
        double cy = (x[1] - y0) / cell - 0.5 + pad;
        double expected = 0.0, missed = 0.0;
        for (Py_ssize_t j = 0; j < k; j++) {
            double col = rint(cx + c * ps[2 * j] - s * ps[2 * j + 1]);
            double row = rint(cy + s * ps[2 * j] + c * ps[2 * j + 1]);
            tallied(L, row, col, pu[j], &expected, &missed, f32);
        }
        double den = expected + epsilon;
        if (den == 0.0)
            return E_ZERO_DIV;
        pout[i] = missed / den;
    }
    return 0;
}

/* missed_poses(X, geo, lraster, samples, unseen, epsilon, out) */
MM_INLINE PyObject *missed_poses_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "missed_poses"};
    PyObject *ret = NULL;
    Py_buffer *X, *geo, *samples, *unseen, *out;
    raster_t L;
    double epsilon = 0;
    int err = 0;
    if (check_nargs(&A, nargs, 7))
        goto done;
    if (!(X = get_array(&A, args[0], "X", DT_F64, 2, A_RO)) || !(geo = get_array(&A, args[1], "geo", DT_F64, 1, A_RO)) ||
        get_raster(&A, args[2], "lraster", 1, &L) ||
        !(samples = get_array(&A, args[3], "samples", DT_F64, 2, A_RO)) ||
        !(unseen = get_array(&A, args[4], "unseen", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[5], "epsilon", &epsilon) || !(out = get_array(&A, args[6], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = X->shape[0], d = X->shape[1], k = samples->shape[0];
    if (need_dim_min(&A, X, "X", 1, 3, "poses (x, y, heading, ...)") ||
        need_dim(&A, geo, "geo", 0, 4, "x0, y0, cell, pad") ||
        need_dim(&A, samples, "samples", 1, 2, "(x, y) rows, in cells") ||
        need_dim(&A, unseen, "unseen", 0, k, "a value per sample") ||
        need_dim(&A, out, "out", 0, n, "a value per pose"))
        goto done;
    const double *px = (const double *)X->buf, *g = (const double *)geo->buf, *ps = (const double *)samples->buf,
                 *pu = (const double *)unseen->buf;
    double *pout = (double *)out->buf;
    Py_BEGIN_ALLOW_THREADS
    err = L.f32 ? missed_poses_loop(px, n, d, g, &L, ps, pu, k, epsilon, pout, 1)
                : missed_poses_loop(px, n, d, g, &L, ps, pu, k, epsilon, pout, 0);
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    args_release(&A);
    return ret;
}

MM_DISPATCH(missed_poses)

/* the loop of missed_attitude_poses, compiled once per dtype of the raster */
MM_INLINE int missed_attitude_loop(const double *px, Py_ssize_t n, Py_ssize_t d, const rays_t *rays, double tilt0,
                                   double roll0, double height, double x0, double y0, double cell, double pad,
                                   const raster_t *L, const double *pu, double epsilon, double *pout, const int f32)
{
    Py_ssize_t k = rays->m;
    double inv = 1.0 / cell;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *x = px + i * d;
        rotation_t rot;
        rotation(x[2], tilt0 + x[3], roll0 + x[4], &rot);
        double hs = height * x[5];
        double cx = (x[0] - x0) * inv - 0.5 + pad;
        double cy = (x[1] - y0) * inv - 0.5 + pad;
        double expected = 0.0, missed = 0.0;
        for (Py_ssize_t j = 0; j < k; j++) {
            double rx, ry, rz;
            turned(rot.R, rays, j, &rx, &ry, &rz);
            if (-rz <= 1e-6)
                continue;
            double t = hs / -rz; /* -rz > 1e-6 or NaN: never a zero divisor */
            double col = rint(cx + rx * t * inv);
            double row = rint(cy + ry * t * inv);
            tallied(L, row, col, pu[j], &expected, &missed, f32);
        }
        double den = expected + epsilon;
        if (den == 0.0)
            return E_ZERO_DIV;
        pout[i] = missed / den;
    }
    return 0;
}

/* missed_attitude_poses(X, rays, cam, geo, lraster, unseen, epsilon, out) */
MM_INLINE PyObject *missed_attitude_poses_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "missed_attitude_poses"};
    PyObject *ret = NULL;
    Py_buffer *X, *cam, *geo, *unseen, *out;
    rays_t rays;
    raster_t L;
    double epsilon = 0;
    int err = 0;
    if (check_nargs(&A, nargs, 8))
        goto done;
    if (!(X = get_array(&A, args[0], "X", DT_F64, 2, A_RO)) || get_rays(&A, args[1], "rays", &rays) ||
        !(cam = get_array(&A, args[2], "cam", DT_F64, 1, A_RO)) ||
        !(geo = get_array(&A, args[3], "geo", DT_F64, 1, A_RO)) || get_raster(&A, args[4], "lraster", 1, &L) ||
        !(unseen = get_array(&A, args[5], "unseen", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[6], "epsilon", &epsilon) || !(out = get_array(&A, args[7], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = X->shape[0], d = X->shape[1], k = rays.m;
    if (need_dim_min(&A, X, "X", 1, 6, "poses (x, y, heading, dtilt, droll, height scale)") ||
        need_dim(&A, cam, "cam", 0, 3, "tilt, roll, height") || need_dim(&A, geo, "geo", 0, 4, "x0, y0, cell, pad") ||
        need_dim(&A, unseen, "unseen", 0, k, "a value per ray") ||
        need_dim(&A, out, "out", 0, n, "a value per pose"))
        goto done;
    const double *px = (const double *)X->buf, *cm = (const double *)cam->buf, *g = (const double *)geo->buf,
                 *pu = (const double *)unseen->buf;
    double *pout = (double *)out->buf;
    double tilt0 = cm[0], roll0 = cm[1], height = cm[2];
    double x0 = g[0], y0 = g[1], cell = g[2], pad = g[3];
    if (cell == 0.0) { /* inv = 1.0 / cell comes first */
        raise_loop_error(&A, E_ZERO_DIV);
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    err = L.f32 ? missed_attitude_loop(px, n, d, &rays, tilt0, roll0, height, x0, y0, cell, pad, &L, pu, epsilon, pout, 1)
                : missed_attitude_loop(px, n, d, &rays, tilt0, roll0, height, x0, y0, cell, pad, &L, pu, epsilon, pout, 0);
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    args_release(&A);
    return ret;
}

MM_DISPATCH(missed_attitude_poses)

static PyMethodDef methods[] = {
    {"cell_scores", (PyCFunction)(void (*)(void))py_cell_scores, METH_FASTCALL,
     "cell_scores(wflat, base, off, weights, hidx, uniform, out): eq. (11) on map cells, into out."},
    {"missed_shares", (PyCFunction)(void (*)(void))py_missed_shares, METH_FASTCALL,
     "missed_shares(lflat, base, off, unseen, epsilon, out): negative evidence on map cells, into out."},
    {"penalised_cells", (PyCFunction)(void (*)(void))py_penalised_cells, METH_FASTCALL,
     "penalised_cells(X, geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight, out)."},
    {"unseen_samples", (PyCFunction)(void (*)(void))py_unseen_samples, METH_FASTCALL,
     "unseen_samples(points, cell, samples, tolerance, out): footprint samples with no point near, into out."},
    {"missed_poses", (PyCFunction)(void (*)(void))py_missed_poses, METH_FASTCALL,
     "missed_poses(X, geo, lraster, samples, unseen, epsilon, out): negative evidence of free poses."},
    {"missed_attitude_poses", (PyCFunction)(void (*)(void))py_missed_attitude_poses, METH_FASTCALL,
     "missed_attitude_poses(X, rays, cam, geo, lraster, unseen, epsilon, out): of full poses."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "mapmatch.fitness._ckernels",
    "The swarm's objective on map cells and the negative evidence (see mapmatch/fitness/_kernels.py).", -1, methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return module_with_isa(&module); }
