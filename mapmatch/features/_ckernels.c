/* mapmatch.features._ckernels.line_runs: the "white between green" run test.
 *
 * line_runs of mapmatch/features/runs.py: each white cell's run along an axis, no longer
 * than its row's limit, ended by green on both sides? A feature extractor's thin-band test
 * (a painted line between carpet), kept in the core so that plugins stay pure Python.
 */
#include "buffers.h"

#include <stdlib.h>

/* A limit per row of any integer dtype (the extractor's are int16), as int64. */
static int64_t read_int(const Py_buffer *v, Py_ssize_t i)
{
    const char *p = (const char *)v->buf;
    char kind = buf_kind(v);
    switch (v->itemsize) {
    case 1: return kind == 'u' ? (int64_t)((const uint8_t *)p)[i] : (int64_t)((const int8_t *)p)[i];
    case 2: return kind == 'u' ? (int64_t)((const uint16_t *)p)[i] : (int64_t)((const int16_t *)p)[i];
    case 4: return kind == 'u' ? (int64_t)((const uint32_t *)p)[i] : (int64_t)((const int32_t *)p)[i];
    default: return ((const int64_t *)p)[i];
    }
}

/* line_runs(white, green, limit, axis, short, ends) */
static PyObject *py_line_runs(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "line_runs"};
    PyObject *ret = NULL;
    Py_buffer *white, *green, *limit, *shortb, *endsb;
    int64_t axis = 0;
    int64_t *lim = NULL;
    if (check_nargs(&A, nargs, 6))
        goto done;
    if (!(white = get_array(&A, args[0], "white", DT_BOOL, 2, A_RO)) ||
        !(green = get_array(&A, args[1], "green", DT_BOOL, 2, A_RO)) ||
        !(limit = get_array(&A, args[2], "limit", DT_INT, 1, A_RO)) || arg_int64(&A, args[3], "axis", &axis) ||
        !(shortb = get_array(&A, args[4], "short", DT_BOOL, 2, A_WRITE)) ||
        !(endsb = get_array(&A, args[5], "ends", DT_BOOL, 2, A_WRITE)))
        goto done;
    Py_ssize_t rows = white->shape[0], cols = white->shape[1];
    if (need_dim(&A, green, "green", 0, rows, "as white") || need_dim(&A, green, "green", 1, cols, "as white") ||
        need_dim(&A, limit, "limit", 0, rows, "a limit per row") ||
        need_dim(&A, shortb, "short", 0, rows, "as white") || need_dim(&A, shortb, "short", 1, cols, "as white") ||
        need_dim(&A, endsb, "ends", 0, rows, "as white") || need_dim(&A, endsb, "ends", 1, cols, "as white"))
        goto done;
    lim = (int64_t *)malloc((size_t)(rows > 0 ? rows : 1) * sizeof(int64_t));
    if (!lim) {
        PyErr_NoMemory();
        goto done;
    }
    const char *W = (const char *)white->buf, *G = (const char *)green->buf;
    char *S = (char *)shortb->buf, *E = (char *)endsb->buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = 0; r < rows; r++)
        lim[r] = read_int(limit, r);
    Py_ssize_t lines = axis == 0 ? cols : rows, n = axis == 0 ? rows : cols;
    /* element (line a, position k) is at a * da + k * dk */
    Py_ssize_t da = axis == 0 ? 1 : cols, dk = axis == 0 ? cols : 1;
    for (Py_ssize_t a = 0; a < lines; a++) {
        const char *w = W + a * da, *g = G + a * da;
        Py_ssize_t k = 0;
        while (k < n) {
            if (!w[k * dk]) {
                k++;
                continue;
            }
            Py_ssize_t s = k;
            while (k < n && w[k * dk])
                k++;
            Py_ssize_t e = k - 1; /* the run is cells s..e of this line */
            int before = s == 0 || g[(s - 1) * dk];
            int after = e == n - 1 || g[(e + 1) * dk];
            int64_t length = (int64_t)(e - s + 1);
            for (Py_ssize_t q = s; q <= e; q++) {
                Py_ssize_t r = axis == 0 ? q : a;
                Py_ssize_t i = a * da + q * dk;
                S[i] = length <= lim[r];
                E[i] = before && after;
            }
        }
    }
    Py_END_ALLOW_THREADS
    ret = Py_NewRef(Py_None);
done:
    free(lim);
    args_release(&A);
    return ret;
}

static PyMethodDef methods[] = {
    {"line_runs", (PyCFunction)(void (*)(void))py_line_runs, METH_FASTCALL,
     "line_runs(white, green, limit, axis, short, ends): the run test of each white cell, into short and ends "
     "(both zeroed by the caller)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "mapmatch.features._ckernels",
                                    "White runs between green, per row or column (see mapmatch/features/runs.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return PyModule_Create(&module); }
