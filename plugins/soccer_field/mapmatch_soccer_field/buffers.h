/* Argument checking for the compiled kernels: buffers, their formats and shapes, scalars.
 *
 * Plain CPython C API and the buffer protocol, no numpy headers. Every array argument is
 * taken with PyObject_GetBuffer and checked: its format (the kernels' dtype), its number
 * of dimensions and, in the kernels, its shape. A wrong dtype, layout or a read-only
 * output raises TypeError (the Python wrappers, each stage's _kernels.py, then convert
 * the inputs once and call again); a wrong number of dimensions or a wrong shape raises
 * ValueError. Nothing is read outside a buffer.
 *
 * This file is shared, byte for byte, by mapmatch/_native/ and
 * plugins/soccer_field/mapmatch_soccer_field/ (a test checks that the two copies
 * are the same): the plugin is its own distribution and builds without the core's sources.
 */
#ifndef MAPMATCH_NATIVE_BUFFERS_H
#define MAPMATCH_NATIVE_BUFFERS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* Helpers of the loops: always inlined, so that each build of a kernel (see common.h)
 * and each dtype it is compiled for gets its own copy. */
#if defined(__GNUC__) || defined(__clang__)
#define MM_INLINE static inline __attribute__((always_inline))
#elif defined(_MSC_VER)
#define MM_INLINE static __forceinline
#else
#define MM_INLINE static inline
#endif

/* dtypes the kernels take */
enum {
    DT_F64 = 1,    /* float64 */
    DT_F32 = 2,    /* float32 */
    DT_REAL = 3,   /* float32 or float64 (a raster, read in its own precision) */
    DT_I64 = 4,    /* int64 */
    DT_BOOL = 8,   /* bool */
    DT_INT = 16    /* a signed integer of 8 to 64 bits or an unsigned one of 8 to 32 bits */
};

/* flags of get_array */
enum {
    A_RO = 0,
    A_WRITE = 1,   /* written in place: must be writable */
    A_STRIDED = 2  /* any strides (multiples of the item size); otherwise C-contiguous */
};

#define MAX_ARGS 16

/* The buffers a kernel holds (released together) and the kernel's name for messages. */
typedef struct {
    const char *kernel;
    int n;
    Py_buffer view[MAX_ARGS];
} args_t;

static inline void args_release(args_t *A)
{
    for (int i = 0; i < A->n; i++)
        PyBuffer_Release(&A->view[i]);
    A->n = 0;
}

/* The element type of a buffer: 'f' float, 'i' signed, 'u' unsigned, 'b' bool; 0 if none
 * (a struct, a non-native byte order, several items). */
static inline char buf_kind(const Py_buffer *v)
{
    const char *f = v->format ? v->format : "B";
    if (*f == '@' || *f == '=' || *f == '<' || *f == '>' || *f == '!') {
#if PY_LITTLE_ENDIAN
        if (*f == '>' || *f == '!')
            return 0;
#else
        if (*f == '<')
            return 0;
#endif
        f++;
    }
    if (f[0] == '\0' || f[1] != '\0')
        return 0;
    switch (f[0]) {
    case 'f': case 'd': case 'e': return 'f';
    case 'b': case 'h': case 'i': case 'l': case 'q': case 'n': return 'i';
    case 'B': case 'H': case 'I': case 'L': case 'Q': case 'N': return 'u';
    case '?': return 'b';
    default: return 0;
    }
}

static inline void buf_dtype_name(const Py_buffer *v, char *out, size_t size)
{
    switch (buf_kind(v)) {
    case 'f': snprintf(out, size, "float%d", (int)(8 * v->itemsize)); break;
    case 'i': snprintf(out, size, "int%d", (int)(8 * v->itemsize)); break;
    case 'u': snprintf(out, size, "uint%d", (int)(8 * v->itemsize)); break;
    case 'b': snprintf(out, size, "bool"); break;
    default: snprintf(out, size, "format '%s'", v->format ? v->format : "B"); break;
    }
}

static inline int dtype_ok(const Py_buffer *v, int want)
{
    char k = buf_kind(v);
    Py_ssize_t s = v->itemsize;
    if ((want & DT_F64) && k == 'f' && s == 8)
        return 1;
    if ((want & DT_F32) && k == 'f' && s == 4)
        return 1;
    if ((want & DT_I64) && k == 'i' && s == 8)
        return 1;
    if ((want & DT_BOOL) && k == 'b' && s == 1)
        return 1;
    if ((want & DT_INT) && ((k == 'i' && (s == 1 || s == 2 || s == 4 || s == 8)) ||
                            (k == 'u' && (s == 1 || s == 2 || s == 4))))
        return 1;
    return 0;
}

static inline const char *dtype_wanted(int want)
{
    switch (want) {
    case DT_F64: return "float64";
    case DT_F32: return "float32";
    case DT_REAL: return "float32 or float64";
    case DT_I64: return "int64";
    case DT_BOOL: return "bool";
    case DT_INT: return "integer";
    default: return "numeric";
    }
}

static inline void shape_str(const Py_buffer *v, char *out, size_t size)
{
    size_t k = (size_t)snprintf(out, size, "(");
    for (int d = 0; d < v->ndim && k < size; d++)
        k += (size_t)snprintf(out + k, size - k, "%s%zd", d ? ", " : "", v->shape[d]);
    if (k < size)
        snprintf(out + k, size - k, v->ndim == 1 ? ",)" : ")");
}

/* Take the buffer of argument ``name``: dtype ``want``, ``ndim`` dimensions, ``flags``.
 * Returns the view (held in A) or NULL with TypeError / ValueError set. */
static inline Py_buffer *get_array(args_t *A, PyObject *obj, const char *name, int want, int ndim, int flags)
{
    if (A->n >= MAX_ARGS) {
        PyErr_Format(PyExc_SystemError, "%s: too many buffers", A->kernel);
        return NULL;
    }
    Py_buffer *v = &A->view[A->n];
    int strided = flags & A_STRIDED, write = flags & A_WRITE;
    int req = PyBUF_FORMAT | (strided ? PyBUF_STRIDES : PyBUF_C_CONTIGUOUS) | (write ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, req) != 0) {
        /* say why: no buffer at all, not contiguous, or read-only */
        PyErr_Clear();
        Py_buffer probe;
        if (PyObject_GetBuffer(obj, &probe, PyBUF_FORMAT | PyBUF_STRIDES) != 0) {
            PyErr_Clear();
            PyErr_Format(PyExc_TypeError, "%s: %s must be a %s array, got %.100s", A->kernel, name,
                         dtype_wanted(want), Py_TYPE(obj)->tp_name);
            return NULL;
        }
        int contiguous = PyBuffer_IsContiguous(&probe, 'C');
        int readonly = probe.readonly;
        PyBuffer_Release(&probe);
        PyErr_Format(PyExc_TypeError, "%s: %s must be a %s%s array%s", A->kernel, name,
                     (!strided && !contiguous) ? "C-contiguous " : "", dtype_wanted(want),
                     (write && readonly) ? " (it is written in place; this one is read-only)" :
                     (!strided && !contiguous) ? " (this one is not C-contiguous)" : "");
        return NULL;
    }
    A->n++;
    if (!dtype_ok(v, want)) {
        char got[64];
        buf_dtype_name(v, got, sizeof got);
        PyErr_Format(PyExc_TypeError, "%s: %s must be a %s array, got %s", A->kernel, name, dtype_wanted(want), got);
        return NULL;
    }
    if (v->ndim != ndim) {
        PyErr_Format(PyExc_ValueError, "%s: %s must be %d-D, got %d-D", A->kernel, name, ndim, v->ndim);
        return NULL;
    }
    if ((uintptr_t)v->buf % (uintptr_t)v->itemsize != 0) {
        PyErr_Format(PyExc_TypeError, "%s: %s must be an aligned array", A->kernel, name);
        return NULL;
    }
    if (strided && v->strides) {
        for (int d = 0; d < ndim; d++)
            if (v->strides[d] % v->itemsize != 0) {
                PyErr_Format(PyExc_TypeError, "%s: %s has strides that are not multiples of its item size",
                             A->kernel, name);
                return NULL;
            }
    }
    return v;
}

/* Element strides of a view (C-contiguous views have no strides array). */
static inline Py_ssize_t stride_of(const Py_buffer *v, int d)
{
    if (v->strides)
        return v->strides[d] / v->itemsize;
    Py_ssize_t s = 1;
    for (int k = v->ndim - 1; k > d; k--)
        s *= v->shape[k];
    return s;
}

/* Shape checks: dimension ``d`` of ``v`` is ``n`` (or at least ``n``). */
static inline int need_dim(args_t *A, const Py_buffer *v, const char *name, int d, Py_ssize_t n, const char *what)
{
    if (v->shape[d] == n)
        return 0;
    char s[96];
    shape_str(v, s, sizeof s);
    PyErr_Format(PyExc_ValueError, "%s: %s has shape %s; its axis %d must be %zd (%s)", A->kernel, name, s, d, n,
                 what);
    return -1;
}

static inline int need_dim_min(args_t *A, const Py_buffer *v, const char *name, int d, Py_ssize_t n, const char *what)
{
    if (v->shape[d] >= n)
        return 0;
    char s[96];
    shape_str(v, s, sizeof s);
    PyErr_Format(PyExc_ValueError, "%s: %s has shape %s; its axis %d must be at least %zd (%s)", A->kernel, name, s,
                 d, n, what);
    return -1;
}

/* Scalars, as the numba kernels were called with them (float, int, bool). */
static inline int arg_double(args_t *A, PyObject *o, const char *name, double *out)
{
    double x = PyFloat_AsDouble(o);
    if (x == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s: %s must be a real number, got %.100s", A->kernel, name,
                     Py_TYPE(o)->tp_name);
        return -1;
    }
    *out = x;
    return 0;
}

static inline int arg_int64(args_t *A, PyObject *o, const char *name, int64_t *out)
{
    long long x = PyLong_AsLongLong(o);
    if (x == -1 && PyErr_Occurred()) {
        if (PyErr_ExceptionMatches(PyExc_OverflowError))
            return -1;
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s: %s must be an integer, got %.100s", A->kernel, name,
                     Py_TYPE(o)->tp_name);
        return -1;
    }
    *out = (int64_t)x;
    return 0;
}

static inline int arg_bool(args_t *A, PyObject *o, const char *name, int *out)
{
    int t = PyObject_IsTrue(o);
    if (t < 0) {
        (void)A;
        (void)name;
        return -1;
    }
    *out = t;
    return 0;
}

static inline int check_nargs(args_t *A, Py_ssize_t nargs, Py_ssize_t want)
{
    if (nargs == want)
        return 0;
    PyErr_Format(PyExc_TypeError, "%s() takes %zd positional arguments but %zd were given", A->kernel, want, nargs);
    return -1;
}

/* Errors found with the GIL released, raised once it is held again. */
enum { E_NONE = 0, E_ZERO_DIV, E_NO_MEMORY, E_INDEX, E_NEGATIVE_DIM, E_TOO_BIG };

static inline PyObject *raise_loop_error(args_t *A, int err)
{
    switch (err) {
    case E_ZERO_DIV:
        /* numba's error model ("python") raises on a division by zero, so do we */
        PyErr_SetString(PyExc_ZeroDivisionError, "division by zero");
        break;
    case E_NO_MEMORY:
        PyErr_NoMemory();
        break;
    case E_INDEX:
        PyErr_Format(PyExc_IndexError, "%s: an index computed from the arguments lies outside an array", A->kernel);
        break;
    case E_NEGATIVE_DIM:
        PyErr_SetString(PyExc_ValueError, "negative dimensions not allowed");
        break;
    case E_TOO_BIG:
        PyErr_Format(PyExc_ValueError, "%s: the arguments ask for an array too big to allocate", A->kernel);
        break;
    default:
        PyErr_Format(PyExc_SystemError, "%s: unknown error %d", A->kernel, err);
        break;
    }
    return NULL;
}

/* Integer arithmetic as numba compiles it: two's complement, wrapping. */
MM_INLINE int64_t wadd(int64_t a, int64_t b) { return (int64_t)((uint64_t)a + (uint64_t)b); }
MM_INLINE int64_t wsub(int64_t a, int64_t b) { return (int64_t)((uint64_t)a - (uint64_t)b); }
MM_INLINE int64_t wmul(int64_t a, int64_t b) { return (int64_t)((uint64_t)a * (uint64_t)b); }

/* int(x) of a float as numba compiles it on x86-64 (cvttsd2si): truncation, and the
 * "integer indefinite" INT64_MIN for NaN and values outside the int64 range. */
MM_INLINE int64_t trunc_i64(double x)
{
    if (x >= -9223372036854775808.0 && x < 9223372036854775808.0)
        return (int64_t)x;
    return INT64_MIN;
}

/* a % n with Python's sign rule (n != 0) */
MM_INLINE int64_t pymod(int64_t a, int64_t n)
{
    if (n == -1)
        return 0;
    int64_t r = a % n;
    if (r != 0 && ((r < 0) != (n < 0)))
        r += n;
    return r;
}

/* The number of steps of ``range(start, stop)`` as numba computes it (the difference,
 * wrapping, when positive). */
MM_INLINE int64_t range_count(int64_t start, int64_t stop)
{
    int64_t d = wsub(stop, start);
    return d > 0 ? d : 0;
}

/* Python's max(a, b) and min(a, b) as numba compiles them: the second argument only when
 * it compares greater (less), so NaN and -0.0 behave as in Python. On x86-64 that is
 * exactly what MAXSD / MINSD do (maxsd x, y = x > y ? x : y), without a branch. */
#if defined(__SSE2__) || defined(_M_X64) || (defined(_M_IX86_FP) && _M_IX86_FP >= 2)
#include <emmintrin.h>
MM_INLINE double py_max(double a, double b) { return _mm_cvtsd_f64(_mm_max_sd(_mm_set_sd(b), _mm_set_sd(a))); }
MM_INLINE double py_min(double a, double b) { return _mm_cvtsd_f64(_mm_min_sd(_mm_set_sd(b), _mm_set_sd(a))); }
#else
MM_INLINE double py_max(double a, double b) { return b > a ? b : a; }
MM_INLINE double py_min(double a, double b) { return b < a ? b : a; }
#endif


#endif /* MAPMATCH_NATIVE_BUFFERS_H */
