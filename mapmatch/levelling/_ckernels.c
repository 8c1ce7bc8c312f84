/* mapmatch.levelling._ckernels: the levelling's line fit and squareness cost.
 *
 * segment_fit and squareness_costs of mapmatch/levelling/_kernels.py, the same arithmetic in the
 * same order.
 */
#include "common.h"

#include <stdlib.h>

/* segment_fit(points, uv, seg, inlier_m, margin_m, max_points, out) */
MM_INLINE PyObject *segment_fit_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "segment_fit"};
    PyObject *ret = NULL;
    Py_buffer *points, *uv, *segb, *out;
    double inlier_m = 0, margin_m = 0;
    int64_t max_points = 0;
    int64_t *near = NULL;
    double *work = NULL;
    if (check_nargs(&A, nargs, 7))
        goto done;
    if (!(points = get_array(&A, args[0], "points", DT_F64, 2, A_RO)) ||
        !(uv = get_array(&A, args[1], "uv", DT_F64, 2, A_RO)) || !(segb = get_array(&A, args[2], "seg", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[3], "inlier_m", &inlier_m) || arg_double(&A, args[4], "margin_m", &margin_m) ||
        arg_int64(&A, args[5], "max_points", &max_points) || !(out = get_array(&A, args[6], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t m = points->shape[0];
    if (need_dim(&A, points, "points", 1, 2, "(x, y) rows") || need_dim(&A, uv, "uv", 0, m, "a pixel per point") ||
        need_dim(&A, uv, "uv", 1, 2, "(u, v) rows") || need_dim(&A, segb, "seg", 0, 4, "x0, y0, x1, y1") ||
        need_dim(&A, out, "out", 0, 4, "u0, v0, u1, v1"))
        goto done;
    near = (int64_t *)malloc((size_t)(m > 0 ? m : 1) * sizeof(int64_t));
    if (!near) {
        PyErr_NoMemory();
        goto done;
    }
    const double *pp = (const double *)points->buf, *pu = (const double *)uv->buf, *seg = (const double *)segb->buf;
    double *po = (double *)out->buf;
    int err = 0;
    Py_BEGIN_ALLOW_THREADS
    for (int q = 0; q < 4; q++)
        po[q] = NAN;
    double dx = seg[2] - seg[0], dy = seg[3] - seg[1];
    double length = hypot(dx, dy);
    if (length == 0.0) {
        err = E_ZERO_DIV;
        goto loop_end;
    }
    dx = dx / length;
    dy = dy / length;
    int64_t k = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        double rx = pp[2 * i] - seg[0], ry = pp[2 * i + 1] - seg[1];
        double along = rx * dx + ry * dy;
        if (fabs(ry * dx - rx * dy) < inlier_m && along > -margin_m && along < length + margin_m)
            near[k++] = i;
    }
    if (k < 10)
        goto loop_end;
    int64_t n = max_points < k ? max_points : k;
    if (n < 0) {
        err = E_NEGATIVE_DIM;
        goto loop_end;
    }
    work = (double *)malloc((size_t)(3 * n + 1) * sizeof(double));
    if (!work) {
        err = E_NO_MEMORY;
        goto loop_end;
    }
    double *u = work, *v = work + n, *w = work + 2 * n;
    double step = n > 1 ? (double)(k - 1) / (double)(n - 1) : 0.0;
    for (int64_t i = 0; i < n; i++) {
        int64_t j = i == n - 1 ? near[k - 1] : near[(int64_t)((double)i * step)];
        u[i] = pu[2 * j];
        v[i] = pu[2 * j + 1];
    }
    for (int64_t i = 0; i < n; i++)
        w[i] = 1.0;
    double cu = 0.0, cv = 0.0, vx = 0.0, vy = 0.0;
    for (int pass = 0; pass < 2; pass++) {
        double sw = 0.0, su = 0.0, sv = 0.0;
        for (int64_t i = 0; i < n; i++) {
            sw += w[i];
            su += w[i] * u[i];
            sv += w[i] * v[i];
        }
        if (sw == 0.0) {
            err = E_ZERO_DIV;
            goto loop_end;
        }
        cu = su / sw;
        cv = sv / sw;
        double suv = 0.0, suu = 0.0, svv = 0.0;
        for (int64_t i = 0; i < n; i++) {
            double a = u[i] - cu, b = v[i] - cv;
            suv += w[i] * a * b;
            suu += w[i] * a * a;
            svv += w[i] * b * b;
        }
        double ang = 0.5 * atan2(2.0 * suv, suu - svv);
        vx = cos(ang); /* the principal direction (closed form) */
        vy = sin(ang);
        double srr = 0.0;
        for (int64_t i = 0; i < n; i++) {
            double r = (u[i] - cu) * vy - (v[i] - cv) * vx;
            srr += w[i] * r * r;
        }
        /* the second pass leaves out what lies far off the first line (a foot, a crossing) */
        double cut = py_max(2.5 * sqrt(srr / sw), 1.0);
        for (int64_t i = 0; i < n; i++)
            w[i] = fabs((u[i] - cu) * vy - (v[i] - cv) * vx) <= cut ? 1.0 : 0.0;
    }
    double tmin = INFINITY, tmax = -INFINITY;
    for (int64_t i = 0; i < n; i++)
        if (w[i] > 0) {
            double t = (u[i] - cu) * vx + (v[i] - cv) * vy;
            tmin = py_min(tmin, t);
            tmax = py_max(tmax, t);
        }
    po[0] = cu + vx * tmin;
    po[1] = cv + vy * tmin;
    po[2] = cu + vx * tmax;
    po[3] = cv + vy * tmax;
loop_end:;
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    free(near);
    free(work);
    args_release(&A);
    return ret;
}

MM_DISPATCH(segment_fit)

/* squareness_costs(corrections, rays, tilt0, roll0, height, robust, prior_weight, out) */
MM_INLINE PyObject *squareness_costs_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "squareness_costs"};
    PyObject *ret = NULL;
    Py_buffer *corr, *out;
    rays_t rays;
    double tilt0 = 0, roll0 = 0, height = 0, robust = 0, prior_weight = 0;
    double *work = NULL;
    if (check_nargs(&A, nargs, 8))
        goto done;
    if (!(corr = get_array(&A, args[0], "corrections", DT_F64, 2, A_RO)) || get_rays(&A, args[1], "rays", &rays) ||
        arg_double(&A, args[2], "tilt0", &tilt0) || arg_double(&A, args[3], "roll0", &roll0) ||
        arg_double(&A, args[4], "height", &height) || arg_double(&A, args[5], "robust", &robust) ||
        arg_double(&A, args[6], "prior_weight", &prior_weight) ||
        !(out = get_array(&A, args[7], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = corr->shape[0], k = rays.m / 2;
    if (need_dim(&A, corr, "corrections", 1, 2, "(dtilt, droll) rows") ||
        need_dim(&A, out, "out", 0, n, "a cost per correction"))
        goto done;
    work = (double *)malloc((size_t)(2 * k + 1) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    const double *pc = (const double *)corr->buf;
    double *pout = (double *)out->buf;
    int err = 0;
    Py_BEGIN_ALLOW_THREADS
    double *L = work, *th = work + k;
    for (Py_ssize_t c = 0; c < n && !err; c++) {
        rotation_t rot;
        rotation(0.0, tilt0 + pc[2 * c], roll0 + pc[2 * c + 1], &rot);
        double re = 0.0, im = 0.0, total = 0.0;
        for (Py_ssize_t s = 0; s < k; s++) {
            L[s] = 0.0;
            double gx0 = 0.0, gy0 = 0.0;
            int good = 1;
            for (int e = 0; e < 2; e++) {
                double rx, ry, rz;
                turned(rot.R, &rays, 2 * s + e, &rx, &ry, &rz);
                double down = -rz;
                if (!(down > 1e-6)) {
                    good = 0;
                    break;
                }
                double t = height / down;
                double gx = rx * t, gy = ry * t;
                if (e == 0) {
                    gx0 = gx;
                    gy0 = gy;
                } else {
                    L[s] = hypot(gx - gx0, gy - gy0);
                    th[s] = atan2(gy - gy0, gx - gx0);
                }
            }
            if (!good) {
                L[s] = 0.0;
                continue;
            }
            re += L[s] * cos(4.0 * th[s]);
            im += L[s] * sin(4.0 * th[s]);
            total += L[s];
        }
        double ref = atan2(im, re) / 4.0; /* dominant direction mod 90 degrees */
        double loss = 0.0;
        for (Py_ssize_t s = 0; s < k; s++)
            if (L[s] > 0.0) {
                double r = sin(2.0 * (th[s] - ref));
                double den = r * r + robust * robust;
                if (den == 0.0) {
                    err = E_ZERO_DIV;
                    break;
                }
                loss += L[s] * r * r / den;
            }
        if (err)
            break;
        double a = pc[2 * c], b = pc[2 * c + 1];
        pout[c] = loss / py_max(total, 1e-9) + prior_weight * (a * a + b * b);
    }
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = Py_NewRef(Py_None);
done:
    free(work);
    args_release(&A);
    return ret;
}

MM_DISPATCH(squareness_costs)

static PyMethodDef methods[] = {
    {"segment_fit", (PyCFunction)(void (*)(void))py_segment_fit, METH_FASTCALL,
     "segment_fit(points, uv, seg, inlier_m, margin_m, max_points, out): a segment refined in the image, into out."},
    {"squareness_costs", (PyCFunction)(void (*)(void))py_squareness_costs, METH_FASTCALL,
     "squareness_costs(corrections, rays, tilt0, roll0, height, robust, prior_weight, out): into out."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "mapmatch.levelling._ckernels",
                                    "The levelling's line fit and squareness cost (see mapmatch/levelling/_kernels.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return module_with_isa(&module); }
