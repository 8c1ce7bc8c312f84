/* mapmatch.geometry._ckernels: the inverse perspective map of a pinhole camera.
 *
 * ground_points (and the shared _rotation, exposed for the tests) of mapmatch/geometry/_kernels.py,
 * the same arithmetic in the same order.
 */
#include "common.h"

/* ground_points(uv, intrinsics, R, height, max_range, ground, valid) */
MM_INLINE PyObject *ground_points_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "ground_points"};
    PyObject *ret = NULL;
    Py_buffer *uv, *intr, *Rb, *ground, *valid;
    double height = 0, max_range = 0;
    if (check_nargs(&A, nargs, 7))
        goto done;
    if (!(uv = get_array(&A, args[0], "uv", DT_F64, 2, A_RO)) ||
        !(intr = get_array(&A, args[1], "intrinsics", DT_F64, 1, A_RO)) ||
        !(Rb = get_array(&A, args[2], "R", DT_F64, 2, A_RO)) || arg_double(&A, args[3], "height", &height) ||
        arg_double(&A, args[4], "max_range", &max_range) ||
        !(ground = get_array(&A, args[5], "ground", DT_F64, 2, A_WRITE)) ||
        !(valid = get_array(&A, args[6], "valid", DT_BOOL, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = uv->shape[0];
    if (need_dim(&A, uv, "uv", 1, 2, "pixels (u, v)") || need_dim(&A, intr, "intrinsics", 0, 4, "fx, fy, cx, cy") ||
        need_dim(&A, Rb, "R", 0, 3, "a 3 x 3 rotation") || need_dim(&A, Rb, "R", 1, 3, "a 3 x 3 rotation") ||
        need_dim(&A, ground, "ground", 0, n, "a row per pixel") || need_dim(&A, ground, "ground", 1, 2, "(x, y)") ||
        need_dim(&A, valid, "valid", 0, n, "a flag per pixel"))
        goto done;
    const double *p = (const double *)uv->buf, *in = (const double *)intr->buf, *R = (const double *)Rb->buf;
    double *pg = (double *)ground->buf;
    char *pv = (char *)valid->buf;
    int err = 0;
    Py_BEGIN_ALLOW_THREADS
    double fx = in[0], fy = in[1], cx = in[2], cy = in[3];
    /* local copies: the outputs could alias R as far as the compiler knows */
    double R0 = R[0], R1 = R[1], R2 = R[2], R3 = R[3], R4 = R[4], R5 = R[5], R6 = R[6], R7 = R[7], R8 = R[8];
    int limited = max_range >= 0;
    double mr2 = max_range * max_range;
    if (n > 0 && (fx == 0.0 || fy == 0.0)) /* (u - cx) / fx, (v - cy) / fy */
        err = E_ZERO_DIV;
    for (Py_ssize_t i = 0; i < n && !err; i++) {
        double a = (p[2 * i] - cx) / fx, b = (p[2 * i + 1] - cy) / fy;
        double rx = R0 * a + R1 * b + R2;
        double ry = R3 * a + R4 * b + R5;
        double down = -(R6 * a + R7 * b + R8);
        int ok = down > 1e-9;
        double gx = NAN, gy = NAN;
        if (ok) {
            double t = height / down;
            gx = rx * t;
            gy = ry * t;
            if (limited && gx * gx + gy * gy > mr2) {
                ok = 0;
                gx = gy = NAN;
            }
        }
        pg[2 * i] = gx;
        pg[2 * i + 1] = gy;
        pv[i] = (char)ok;
    }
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

MM_DISPATCH(ground_points)

/* _rotation(h_deg, tilt_deg, roll_deg) -> (R as 9 floats, ch, sh, ct, st), as numba returns it */
static PyObject *py_rotation(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "_rotation"};
    double h = 0, t = 0, r = 0;
    if (check_nargs(&A, nargs, 3) || arg_double(&A, args[0], "h_deg", &h) || arg_double(&A, args[1], "tilt_deg", &t) ||
        arg_double(&A, args[2], "roll_deg", &r))
        return NULL;
    rotation_t o;
    rotation(h, t, r, &o);
    return Py_BuildValue("((ddddddddd)dddd)", o.R[0], o.R[1], o.R[2], o.R[3], o.R[4], o.R[5], o.R[6], o.R[7], o.R[8],
                         o.ch, o.sh, o.ct, o.st);
}

static PyMethodDef methods[] = {
    {"ground_points", (PyCFunction)(void (*)(void))py_ground_points, METH_FASTCALL,
     "ground_points(uv, intrinsics, R, height, max_range, ground, valid): the inverse perspective map, into "
     "ground and valid."},
    {"_rotation", (PyCFunction)(void (*)(void))py_rotation, METH_FASTCALL,
     "_rotation(h_deg, tilt_deg, roll_deg) -> (R, ch, sh, ct, st): the world-from-camera rotation."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "mapmatch.geometry._ckernels",
                                    "The inverse perspective map of a pinhole camera (see mapmatch/geometry/_kernels.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return module_with_isa(&module); }
