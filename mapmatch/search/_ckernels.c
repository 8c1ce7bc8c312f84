/* mapmatch.search._ckernels: one move of the particle swarm (eq. 6-7) and the personal bests.
 *
 * swarm_move and swarm_remember of mapmatch/search/_kernels.py, in place, the same arithmetic in
 * the same order.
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
    Py_END_ALLOW_THREADS
    ret = PyLong_FromSsize_t(g);
done:
    args_release(&A);
    return ret;
}

MM_DISPATCH(swarm_remember)

static PyMethodDef methods[] = {
    {"swarm_move", (PyCFunction)(void (*)(void))py_swarm_move, METH_FASTCALL,
     "swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect): in place."},
    {"swarm_remember", (PyCFunction)(void (*)(void))py_swarm_remember, METH_FASTCALL,
     "swarm_remember(x, fx, pbest, pval) -> int: keep the personal bests (in place), the best's index."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "mapmatch.search._ckernels",
                                    "The particle swarm's move and memory (see mapmatch/search/_kernels.py).", -1, methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return module_with_isa(&module); }
