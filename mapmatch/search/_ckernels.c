/* mapmatch.search._ckernels: one move of the particle swarm (eq. 6-7) and the personal bests.
 *
 * swarm_move and swarm_remember of mapmatch/search/_kernels.py, in place, the same arithmetic in
 * the same order; swarm_cells, whole rounds of both with the penalised fitness on map cells
 * (penalised_cells of mapmatch/fitness/_kernels.py) in between.
 */
#include "common.h"

#include <stdlib.h>

/* A short float64 vector of any stride, as numba reads one (the box's columns arrive as
 * views); copied into dst when strided. */
static const double *small_vector(args_t *A, PyObject *obj, const char *name, Py_ssize_t *len, double **copy)
{
    Py_buffer *v = get_array(A, obj, name, DT_F64, 1, A_STRIDED);
    if (!v)
        return NULL;
    *len = v->shape[0];
    Py_ssize_t s = stride_of(v, 0);
    if (s == 1 || v->shape[0] <= 1)
        return (const double *)v->buf;
    double *c = (double *)malloc((size_t)v->shape[0] * sizeof(double));
    if (!c) {
        PyErr_NoMemory();
        return NULL;
    }
    for (Py_ssize_t i = 0; i < v->shape[0]; i++)
        c[i] = ((const double *)v->buf)[i * s];
    *copy = c;
    return c;
}

/* One move of the swarm (the loop of swarm_move): x, v (n, d) in place, r the round's two draws. */
MM_INLINE void move_swarm(double *px, double *pv, const double *pb, const double *pf, const double *gbest,
                          const double *pr, Py_ssize_t n, Py_ssize_t d, double inertia, double c1, double c2,
                          const double *lo, const double *hi, const double *vmax, Py_ssize_t nvmax,
                          int64_t neighbours, int reflect)
{
    const double *r0 = pr, *r1 = pr + n * d;
    int64_t ring = range_count(wsub(1, neighbours), wadd(neighbours, 1)); /* range(1 - k, k + 1) */
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t g = pymod(wsub((int64_t)i, neighbours), (int64_t)n);
        for (int64_t q = 0; q < ring; q++) {
            int64_t o = wadd(wsub(1, neighbours), q);
            int64_t j = pymod(wadd((int64_t)i, o), (int64_t)n);
            if (pf[j] > pf[g])
                g = j;
        }
        for (Py_ssize_t a = 0; a < d; a++) {
            Py_ssize_t ia = i * d + a;
            double guide = neighbours == 0 ? gbest[a] : pb[g * d + a];
            double va = inertia * pv[ia] + c1 * r0[ia] * (pb[ia] - px[ia]) + c2 * r1[ia] * (guide - px[ia]);
            if (nvmax > 0)
                va = py_min(py_max(va, -vmax[a]), vmax[a]);
            double xa = px[ia] + va;
            if (xa > hi[a] || xa < lo[a]) {
                if (reflect) {
                    xa = xa > hi[a] ? 2 * hi[a] - xa : 2 * lo[a] - xa;
                    va = -va;
                } else {
                    va = 0.0;
                }
            }
            px[ia] = py_min(py_max(xa, lo[a]), hi[a]);
            pv[ia] = va;
        }
    }
}

/* The personal bests (the loop of swarm_remember); returns the index of the best pval. */
MM_INLINE Py_ssize_t remember_swarm(const double *px, const double *pf, double *pb, double *pv, Py_ssize_t n,
                                    Py_ssize_t d)
{
    Py_ssize_t g = 0;
    for (Py_ssize_t i = 0; i < n; i++)
        if (pf[i] > pv[i]) {
            pv[i] = pf[i];
            for (Py_ssize_t a = 0; a < d; a++)
                pb[i * d + a] = px[i * d + a];
        }
    for (Py_ssize_t i = 0; i < n; i++) {
        if (pv[i] != pv[i]) { /* the first NaN, as np.argmax */
            g = i;
            break;
        }
        if (pv[i] > pv[g])
            g = i;
    }
    return g;
}

/* swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect) */
MM_INLINE PyObject *swarm_move_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "swarm_move"};
    PyObject *ret = NULL;
    Py_buffer *x, *v, *pbest, *pval, *r;
    const double *gbest, *lo, *hi, *vmax;
    double *copies[4] = {NULL, NULL, NULL, NULL};
    Py_ssize_t ng, nlo, nhi, nvmax;
    double inertia = 0, c1 = 0, c2 = 0;
    int64_t neighbours = 0;
    int reflect = 0;
    if (check_nargs(&A, nargs, 14))
        goto done;
    if (!(x = get_array(&A, args[0], "x", DT_F64, 2, A_WRITE)) || !(v = get_array(&A, args[1], "v", DT_F64, 2, A_WRITE)) ||
        !(pbest = get_array(&A, args[2], "pbest", DT_F64, 2, A_RO)) ||
        !(pval = get_array(&A, args[3], "pval", DT_F64, 1, A_RO)) ||
        !(gbest = small_vector(&A, args[4], "gbest", &ng, &copies[0])) ||
        !(r = get_array(&A, args[5], "r", DT_F64, 3, A_RO)) || arg_double(&A, args[6], "inertia", &inertia) ||
        arg_double(&A, args[7], "c1", &c1) || arg_double(&A, args[8], "c2", &c2) ||
        !(lo = small_vector(&A, args[9], "lo", &nlo, &copies[1])) ||
        !(hi = small_vector(&A, args[10], "hi", &nhi, &copies[2])) ||
        !(vmax = small_vector(&A, args[11], "vmax", &nvmax, &copies[3])) ||
        arg_int64(&A, args[12], "neighbours", &neighbours) || arg_bool(&A, args[13], "reflect", &reflect))
        goto done;
    Py_ssize_t n = x->shape[0], d = x->shape[1];
    if (need_dim(&A, v, "v", 0, n, "as x") || need_dim(&A, v, "v", 1, d, "as x") ||
        need_dim(&A, pbest, "pbest", 0, n, "as x") || need_dim(&A, pbest, "pbest", 1, d, "as x") ||
        need_dim(&A, pval, "pval", 0, n, "a value per particle") || need_dim(&A, r, "r", 0, 2, "two draws") ||
        need_dim(&A, r, "r", 1, n, "as x") || need_dim(&A, r, "r", 2, d, "as x"))
        goto done;
    if (ng != d || nlo != d || nhi != d || (nvmax != 0 && nvmax != d)) {
        PyErr_Format(PyExc_ValueError,
                     "swarm_move: gbest, lo and hi must have shape (%zd,) and vmax (%zd,) or (0,); got %zd, %zd, %zd "
                     "and %zd entries", d, d, ng, nlo, nhi, nvmax);
        goto done;
    }
    double *px = (double *)x->buf, *pv = (double *)v->buf;
    const double *pb = (const double *)pbest->buf, *pf = (const double *)pval->buf, *pr = (const double *)r->buf;
    Py_BEGIN_ALLOW_THREADS
    move_swarm(px, pv, pb, pf, gbest, pr, n, d, inertia, c1, c2, lo, hi, vmax, nvmax, neighbours, reflect);
    Py_END_ALLOW_THREADS
    ret = Py_NewRef(Py_None);
done:
    for (int i = 0; i < 4; i++)
        free(copies[i]);
    args_release(&A);
    return ret;
}

MM_DISPATCH(swarm_move)

/* swarm_remember(x, fx, pbest, pval) -> index of the best pval */
MM_INLINE PyObject *swarm_remember_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "swarm_remember"};
    PyObject *ret = NULL;
    Py_buffer *x, *fx, *pbest, *pval;
    if (check_nargs(&A, nargs, 4))
        goto done;
    if (!(x = get_array(&A, args[0], "x", DT_F64, 2, A_RO)) || !(fx = get_array(&A, args[1], "fx", DT_F64, 1, A_RO)) ||
        !(pbest = get_array(&A, args[2], "pbest", DT_F64, 2, A_WRITE)) ||
        !(pval = get_array(&A, args[3], "pval", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = x->shape[0], d = x->shape[1];
    if (need_dim(&A, fx, "fx", 0, n, "a score per particle") || need_dim(&A, pbest, "pbest", 0, n, "as x") ||
        need_dim(&A, pbest, "pbest", 1, d, "as x") || need_dim(&A, pval, "pval", 0, n, "a value per particle"))
        goto done;
    const double *px = (const double *)x->buf, *pf = (const double *)fx->buf;
    double *pb = (double *)pbest->buf, *pv = (double *)pval->buf;
    Py_ssize_t g = 0;
    Py_BEGIN_ALLOW_THREADS
    g = remember_swarm(px, pf, pb, pv, n, d);
    Py_END_ALLOW_THREADS
    ret = PyLong_FromSsize_t(g);
done:
    args_release(&A);
    return ret;
}

MM_DISPATCH(swarm_remember)

/* swarm_cells(x, v, pbest, pval, gbest, gval, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect,
 *             geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight, patience, stale)
 *             -> (gval, rounds, stale)
 * Rounds of the swarm on the penalised fitness of positions on map cells, all in one call: per
 * round r[t] (rounds, 2, n, d), swarm_move, penalised_cells of the positions (columns 0 and 1),
 * swarm_remember and, when the best personal best beats gval, gbest <- it (in place). The same
 * arithmetic in the same order as those kernels called one after the other. stale counts the
 * rounds since gval last improved (from the value given); with patience > 0 the rounds stop once
 * it reaches patience. Returns the best value, the rounds run and the count. */
MM_INLINE PyObject *swarm_cells_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "swarm_cells"};
    PyObject *ret = NULL;
    Py_buffer *x, *v, *pbest, *pval, *gb, *r, *geo, *off, *weights, *foff, *unseen;
    const double *lo, *hi, *vmax;
    double *copies[3] = {NULL, NULL, NULL}, *fx = NULL;
    Py_ssize_t nlo, nhi, nvmax;
    double gval = 0, inertia = 0, c1 = 0, c2 = 0, epsilon = 0, weight = 0;
    int64_t neighbours = 0, patience = 0, stale = 0;
    Py_ssize_t done_rounds = 0;
    int reflect = 0, uniform = 0, err = 0;
    flat_t wf, lf;
    cells_t T = {0};
    if (check_nargs(&A, nargs, 27))
        goto done;
    if (!(x = get_array(&A, args[0], "x", DT_F64, 2, A_WRITE)) || !(v = get_array(&A, args[1], "v", DT_F64, 2, A_WRITE)) ||
        !(pbest = get_array(&A, args[2], "pbest", DT_F64, 2, A_WRITE)) ||
        !(pval = get_array(&A, args[3], "pval", DT_F64, 1, A_WRITE)) ||
        !(gb = get_array(&A, args[4], "gbest", DT_F64, 1, A_WRITE)) || arg_double(&A, args[5], "gval", &gval) ||
        !(r = get_array(&A, args[6], "r", DT_F64, 4, A_RO)) || arg_double(&A, args[7], "inertia", &inertia) ||
        arg_double(&A, args[8], "c1", &c1) || arg_double(&A, args[9], "c2", &c2) ||
        !(lo = small_vector(&A, args[10], "lo", &nlo, &copies[0])) ||
        !(hi = small_vector(&A, args[11], "hi", &nhi, &copies[1])) ||
        !(vmax = small_vector(&A, args[12], "vmax", &nvmax, &copies[2])) ||
        arg_int64(&A, args[13], "neighbours", &neighbours) || arg_bool(&A, args[14], "reflect", &reflect) ||
        !(geo = get_array(&A, args[15], "geo", DT_F64, 1, A_RO)) || get_flat(&A, args[16], "wflat", &wf) ||
        !(off = get_array(&A, args[17], "off", DT_I64, 1, A_RO)) ||
        !(weights = get_array(&A, args[18], "weights", DT_F64, 1, A_RO)) ||
        arg_bool(&A, args[19], "uniform", &uniform) || get_flat(&A, args[20], "lflat", &lf) ||
        !(foff = get_array(&A, args[21], "foff", DT_I64, 1, A_RO)) ||
        !(unseen = get_array(&A, args[22], "unseen", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[23], "epsilon", &epsilon) || arg_double(&A, args[24], "weight", &weight) ||
        arg_int64(&A, args[25], "patience", &patience) || arg_int64(&A, args[26], "stale", &stale))
        goto done;
    Py_ssize_t n = x->shape[0], d = x->shape[1], rounds = r->shape[0], k = off->shape[0], kf = foff->shape[0];
    if (need_dim_min(&A, x, "x", 1, 2, "positions (x, y, ...)") || need_dim(&A, v, "v", 0, n, "as x") ||
        need_dim(&A, v, "v", 1, d, "as x") || need_dim(&A, pbest, "pbest", 0, n, "as x") ||
        need_dim(&A, pbest, "pbest", 1, d, "as x") || need_dim(&A, pval, "pval", 0, n, "a value per particle") ||
        need_dim(&A, gb, "gbest", 0, d, "as a row of x") || need_dim(&A, r, "r", 1, 2, "two draws a round") ||
        need_dim(&A, r, "r", 2, n, "as x") || need_dim(&A, r, "r", 3, d, "as x") ||
        need_dim(&A, geo, "geo", 0, 6, "x0, y0, cell, rows, cols, pad") ||
        need_dim(&A, weights, "weights", 0, k, "a weight per offset") ||
        need_dim(&A, unseen, "unseen", 0, kf, "a value per footprint offset"))
        goto done;
    if (nlo != d || nhi != d || (nvmax != 0 && nvmax != d)) {
        PyErr_Format(PyExc_ValueError, "swarm_cells: lo and hi must have shape (%zd,) and vmax (%zd,) or (0,)", d, d);
        goto done;
    }
    fx = (double *)malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
    if (!fx) {
        PyErr_NoMemory();
        goto done;
    }
    double *px = (double *)x->buf, *pv = (double *)v->buf, *pb = (double *)pbest->buf, *pf = (double *)pval->buf;
    double *pg = (double *)gb->buf;
    const double *pr = (const double *)r->buf, *g = (const double *)geo->buf;
    T = (cells_t){.x0 = g[0], .y0 = g[1], .cell = g[2], .rows = trunc_i64(g[3]), .cols = trunc_i64(g[4]),
                  .pad = trunc_i64(g[5]), .wf = wf, .lf = lf, .po = (const int64_t *)off->buf,
                  .pf = (const int64_t *)foff->buf, .pw = (const double *)weights->buf,
                  .pu = (const double *)unseen->buf, .k = k, .kf = kf, .uniform = uniform, .epsilon = epsilon,
                  .weight = weight};
    Py_BEGIN_ALLOW_THREADS
    cells_ranges(&T);
    for (Py_ssize_t t = 0; t < rounds && !err; t++) {
        move_swarm(px, pv, pb, pf, pg, pr + t * 2 * n * d, n, d, inertia, c1, c2, lo, hi, vmax, nvmax, neighbours,
                   reflect);
        for (Py_ssize_t i = 0; i < n; i++) {
            fx[i] = penalised_score(&T, px[i * d], px[i * d + 1], &err);
            if (err)
                break;
        }
        if (err)
            break;
        Py_ssize_t best = remember_swarm(px, fx, pb, pf, n, d);
        if (pf[best] > gval) {
            for (Py_ssize_t a = 0; a < d; a++)
                pg[a] = pb[best * d + a];
            gval = pf[best];
            stale = 0;
        } else {
            stale = wadd(stale, 1);
        }
        done_rounds = t + 1;
        if (patience > 0 && stale >= patience)
            break;
    }
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_BuildValue("(dnL)", gval, done_rounds, (long long)stale);
done:
    free(T.idx);
    free(fx);
    for (int i = 0; i < 3; i++)
        free(copies[i]);
    args_release(&A);
    return ret;
}

MM_DISPATCH(swarm_cells)

static PyMethodDef methods[] = {
    {"swarm_move", (PyCFunction)(void (*)(void))py_swarm_move, METH_FASTCALL,
     "swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect): in place."},
    {"swarm_remember", (PyCFunction)(void (*)(void))py_swarm_remember, METH_FASTCALL,
     "swarm_remember(x, fx, pbest, pval) -> int: keep the personal bests (in place), the best's index."},
    {"swarm_cells", (PyCFunction)(void (*)(void))py_swarm_cells, METH_FASTCALL,
     "swarm_cells(x, v, pbest, pval, gbest, gval, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect, geo, wflat, "
     "off, weights, uniform, lflat, foff, unseen, epsilon, weight, patience, stale) -> (gval, rounds, stale): rounds "
     "on the penalised cell fitness, stopping after patience rounds without a better gval (0: never)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "mapmatch.search._ckernels",
                                    "The particle swarm's move, memory and rounds (see mapmatch/search/_kernels.py).", -1, methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return module_with_isa(&module); }
