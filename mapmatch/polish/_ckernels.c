/* mapmatch.polish._ckernels: eq. (11) of full poses and the Levenberg-Marquardt polish.
 *
 * attitude_scores, distances_jacobian, levenberg_marquardt and _cost of
 * mapmatch/polish/_kernels.py (with _residuals, _normal and _solve), the same arithmetic in the
 * same order.
 */
#include "common.h"

#include <stdlib.h>

/* the camera (tilt, roll, height, max range) and grid (x0, y0, cell, pad) numbers */
typedef struct {
    double tilt0, roll0, height, max_range;
    double x0, y0, cell, pad;
} frame_t;

static int get_frame(args_t *A, PyObject *cam_obj, PyObject *geo_obj, frame_t *F)
{
    Py_buffer *cam = get_array(A, cam_obj, "cam", DT_F64, 1, A_RO);
    if (!cam || need_dim(A, cam, "cam", 0, 4, "tilt, roll, height, max range"))
        return -1;
    Py_buffer *geo = get_array(A, geo_obj, "geo", DT_F64, 1, A_RO);
    if (!geo || need_dim(A, geo, "geo", 0, 4, "x0, y0, cell, pad"))
        return -1;
    const double *c = (const double *)cam->buf, *g = (const double *)geo->buf;
    F->tilt0 = c[0];
    F->roll0 = c[1];
    F->height = c[2];
    F->max_range = c[3];
    F->x0 = g[0];
    F->y0 = g[1];
    F->cell = g[2];
    F->pad = g[3];
    return 0;
}

/* _residuals: distances r (m,) of one pose's ground points from the centre lines and,
 * when jacobian, their derivatives Jt (6, m). Returns an error code (0: none). Compiled
 * once per dtype of the distance field. */
MM_INLINE int residuals_t(const rays_t *rays, const double *pose, const frame_t *F, const raster_t *dist,
                          double off_map, double *r, double *Jt, int jacobian, const int f32)
{
    Py_ssize_t m = rays->m;
    rotation_t rot;
    rotation(pose[2], F->tilt0 + pose[3], F->roll0 + pose[4], &rot);
    double hs = F->height * pose[5];
    if (F->cell == 0.0)
        return E_ZERO_DIV;
    double inv = 1.0 / F->cell;
    double ch = rot.ch, sh = rot.sh;
    double cc = rot.ch * rot.ct, sc = rot.sh * rot.ct, sa = rot.st;
    double mr2 = F->max_range * F->max_range;
    for (Py_ssize_t j = 0; j < m; j++) {
        double rx, ry, rz;
        turned(rot.R, rays, j, &rx, &ry, &rz);
        double down = -rz;
        double t = down > 1e-6 ? hs / down : hs;
        double ox = rx * t, oy = ry * t;
        if (!(down > 1e-6 && ox * ox + oy * oy <= mr2)) {
            r[j] = off_map;
            if (jacobian)
                for (int q = 0; q < 6; q++)
                    Jt[q * m + j] = 0.0;
            continue;
        }
        double dc, dr;
        double d = bilinear(dist, (ox + pose[0] - F->x0) * inv - 0.5 + F->pad, (oy + pose[1] - F->y0) * inv - 0.5 + F->pad,
                            &dc, &dr, f32);
        r[j] = d;
        if (!jacobian)
            continue;
        double gx = dc * inv, gy = dr * inv; /* d/d(world x, y), per metre */
        double tx = gx * t * DEG, ty = gy * t * DEG;
        double tz = (tx * rx + ty * ry) / down;
        Jt[j] = gx;
        Jt[m + j] = gy;
        Jt[2 * m + j] = (gy * ox - gx * oy) * DEG;
        Jt[3 * m + j] = tx * (ch * rz) + ty * (sh * rz) - tz * (sh * ry + ch * rx);
        Jt[4 * m + j] = tx * (sc * rz + sa * ry) - ty * (sa * rx + cc * rz) + tz * (cc * ry - sc * rx);
        if (pose[5] == 0.0)
            return E_ZERO_DIV;
        Jt[5 * m + j] = (gx * ox + gy * oy) / pose[5];
    }
    return 0;
}

/* both dtypes, inlined into each caller (so into each build of the caller) */
MM_INLINE int residuals(const rays_t *rays, const double *pose, const frame_t *F, const raster_t *dist,
                        double off_map, double *r, double *Jt, int jacobian)
{
    return dist->f32 ? residuals_t(rays, pose, F, dist, off_map, r, Jt, jacobian, 1)
                     : residuals_t(rays, pose, F, dist, off_map, r, Jt, jacobian, 0);
}

/* _cost: Cauchy cost of residuals r (m,) plus the Gaussian priors on dtilt, droll and the
 * height scale around mu. */
MM_INLINE double cost(const double *x, const double *r, Py_ssize_t m, double c2, const double *prior_w, const double *mu,
                   int *err)
{
    double c = 0.0;
    if (m > 0 && c2 == 0.0) { /* r * r / c2 */
        *err = E_ZERO_DIV;
        return 0.0;
    }
    for (Py_ssize_t j = 0; j < m; j++)
        c += 0.5 * log1p(r[j] * r[j] / c2);
    for (int q = 0; q < 3; q++) {
        double e = x[3 + q] - mu[q];
        c += 0.5 * prior_w[q] * e * e;
    }
    return c;
}

/* _normal: the IRLS normal matrix A (6 x 6) and gradient g (6,) of cost at one pose. */
MM_INLINE int normal(const double *x, const double *r, const double *Jt, Py_ssize_t m, double c2, const double *prior_w,
                  const double *mu, double A[6][6], double g[6])
{
    for (int a = 0; a < 6; a++) {
        g[a] = 0.0;
        for (int b = 0; b < 6; b++)
            A[a][b] = 0.0;
    }
    if (m > 0 && c2 == 0.0)
        return E_ZERO_DIV;
    for (Py_ssize_t j = 0; j < m; j++) {
        double den = 1.0 + r[j] * r[j] / c2;
        if (den == 0.0)
            return E_ZERO_DIV;
        double wj = 1.0 / den / c2;
        for (int a = 0; a < 6; a++) {
            double ja = Jt[a * m + j] * wj;
            if (ja == 0.0)
                continue;
            g[a] += ja * r[j];
            for (int b = a; b < 6; b++)
                A[a][b] += ja * Jt[b * m + j];
        }
    }
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < a; b++)
            A[a][b] = A[b][a];
    for (int q = 0; q < 3; q++) {
        A[3 + q][3 + q] += prior_w[q];
        g[3 + q] += prior_w[q] * (x[3 + q] - mu[q]);
    }
    return 0;
}

/* _solve: out = M^-1 b for a 6 x 6 system, Gaussian elimination with partial pivoting (M, b
 * overwritten); a singular system gives a zero step. */
MM_INLINE void solve(double M[6][6], double b[6], double out[6])
{
    const int n = 6;
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int i = c + 1; i < n; i++)
            if (fabs(M[i][c]) > fabs(M[p][c]))
                p = i;
        if (M[p][c] == 0.0 || !isfinite(M[p][c])) {
            for (int i = 0; i < n; i++)
                out[i] = 0.0;
            return;
        }
        if (p != c) {
            for (int k = 0; k < n; k++) {
                double t = M[c][k];
                M[c][k] = M[p][k];
                M[p][k] = t;
            }
            double t = b[c];
            b[c] = b[p];
            b[p] = t;
        }
        for (int i = c + 1; i < n; i++) {
            double f = M[i][c] / M[c][c];
            for (int k = c; k < n; k++)
                M[i][k] -= f * M[c][k];
            b[i] -= f * b[c];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int k = i + 1; k < n; k++)
            s -= M[i][k] * out[k];
        out[i] = s / M[i][i];
    }
}

/* the loop of attitude_scores, compiled once per dtype of w */
MM_INLINE int attitude_loop(const rays_t *rays, const double *px, Py_ssize_t n, Py_ssize_t d, const frame_t *F,
                            const raster_t *w, double outside, const double *pw, Py_ssize_t nw, double *pout,
                            const int f32)
{
    Py_ssize_t m = rays->m;
    double inv = 1.0 / F->cell;
    double mr2 = F->max_range * F->max_range;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *x = px + k * d;
        rotation_t rot;
        rotation(x[2], F->tilt0 + x[3], F->roll0 + x[4], &rot);
        double hs = F->height * x[5];
        double total = 0.0;
        for (Py_ssize_t j = 0; j < m; j++) {
            double rx, ry, rz;
            turned(rot.R, rays, j, &rx, &ry, &rz);
            double down = -rz;
            double val = outside;
            if (down > 1e-6) {
                double t = hs / down;
                double ox = rx * t, oy = ry * t;
                if (ox * ox + oy * oy <= mr2) {
                    double dc, dr;
                    val = bilinear(w, (ox + x[0] - F->x0) * inv - 0.5 + F->pad, (oy + x[1] - F->y0) * inv - 0.5 + F->pad,
                                   &dc, &dr, f32);
                }
            }
            total += nw == 0 ? val : val * pw[j];
        }
        if (nw == 0) {
            if (m == 0)
                return E_ZERO_DIV;
            pout[k] = total / (double)m;
        } else {
            pout[k] = total;
        }
    }
    return 0;
}

/* attitude_scores(rays, X, cam, w, geo, outside, weights, out) */
MM_INLINE PyObject *attitude_scores_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "attitude_scores"};
    PyObject *ret = NULL;
    rays_t rays;
    Py_buffer *X, *weights, *out;
    raster_t w;
    frame_t F;
    double outside = 0;
    if (check_nargs(&A, nargs, 8))
        goto done;
    if (get_rays(&A, args[0], "rays", &rays) || !(X = get_array(&A, args[1], "X", DT_F64, 2, A_RO)) ||
        get_raster(&A, args[3], "w", 2, &w) || get_frame(&A, args[2], args[4], &F) ||
        arg_double(&A, args[5], "outside", &outside) ||
        !(weights = get_array(&A, args[6], "weights", DT_F64, 1, A_RO)) ||
        !(out = get_array(&A, args[7], "out", DT_F64, 1, A_WRITE)))
        goto done;
    Py_ssize_t n = X->shape[0], d = X->shape[1], m = rays.m, nw = weights->shape[0];
    if (need_dim_min(&A, X, "X", 1, 6, "poses (x, y, heading, dtilt, droll, height scale)") ||
        need_dim(&A, out, "out", 0, n, "a score per pose"))
        goto done;
    if (nw != 0 && nw != m) {
        PyErr_Format(PyExc_ValueError, "attitude_scores: weights must have shape (0,) or (%zd,) (a weight per ray), got "
                                       "(%zd,)", m, nw);
        goto done;
    }
    if (F.cell == 0.0) { /* inv = 1.0 / cell comes first */
        raise_loop_error(&A, E_ZERO_DIV);
        goto done;
    }
    const double *px = (const double *)X->buf, *pw = (const double *)weights->buf;
    double *pout = (double *)out->buf;
    int err = 0;
    Py_BEGIN_ALLOW_THREADS
    err = w.f32 ? attitude_loop(&rays, px, n, d, &F, &w, outside, pw, nw, pout, 1)
                : attitude_loop(&rays, px, n, d, &F, &w, outside, pw, nw, pout, 0);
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

MM_DISPATCH(attitude_scores)

/* distances_jacobian(rays, X, cam, dist, geo, off_map, d, Jt) */
MM_INLINE PyObject *distances_jacobian_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "distances_jacobian"};
    PyObject *ret = NULL;
    rays_t rays;
    Py_buffer *X, *dout, *Jout;
    raster_t dist;
    frame_t F;
    double off_map = 0;
    if (check_nargs(&A, nargs, 8))
        goto done;
    if (get_rays(&A, args[0], "rays", &rays) || !(X = get_array(&A, args[1], "X", DT_F64, 2, A_RO)) ||
        get_raster(&A, args[3], "dist", 2, &dist) || get_frame(&A, args[2], args[4], &F) ||
        arg_double(&A, args[5], "off_map", &off_map) || !(dout = get_array(&A, args[6], "d", DT_F64, 2, A_WRITE)) ||
        !(Jout = get_array(&A, args[7], "Jt", DT_F64, 3, A_WRITE)))
        goto done;
    Py_ssize_t n = X->shape[0], d = X->shape[1], m = rays.m;
    if (need_dim_min(&A, X, "X", 1, 6, "poses (x, y, heading, dtilt, droll, height scale)") ||
        need_dim(&A, dout, "d", 0, n, "a row per pose") || need_dim(&A, dout, "d", 1, m, "a distance per ray") ||
        need_dim(&A, Jout, "Jt", 0, n, "a block per pose") || need_dim(&A, Jout, "Jt", 1, 6, "six derivatives") ||
        need_dim(&A, Jout, "Jt", 2, m, "a column per ray"))
        goto done;
    const double *px = (const double *)X->buf;
    double *pd = (double *)dout->buf, *pJ = (double *)Jout->buf;
    int err = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < n; k++)
        if ((err = residuals(&rays, px + k * d, &F, &dist, off_map, pd + k * m, pJ + k * 6 * m, 1)))
            break;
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

MM_DISPATCH(distances_jacobian)

/* levenberg_marquardt(rays, X, lo, hi, cam, dist, geo, iterations, scale, prior_w, prior_mu,
 * ladder, converged) -> evaluations; X (k, 6) holds the start poses and is polished in place */
MM_INLINE PyObject *levenberg_marquardt_body(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "levenberg_marquardt"};
    PyObject *ret = NULL;
    rays_t rays;
    Py_buffer *X, *lo, *hi, *pw, *pmu, *ladder, *conv;
    raster_t dist;
    frame_t F;
    int64_t iterations = 0;
    double scale = 0;
    double *work = NULL;
    if (check_nargs(&A, nargs, 13))
        goto done;
    if (get_rays(&A, args[0], "rays", &rays) || !(X = get_array(&A, args[1], "X", DT_F64, 2, A_WRITE)) ||
        !(lo = get_array(&A, args[2], "lo", DT_F64, 2, A_RO)) || !(hi = get_array(&A, args[3], "hi", DT_F64, 2, A_RO)) ||
        get_raster(&A, args[5], "dist", 2, &dist) || get_frame(&A, args[4], args[6], &F) ||
        arg_int64(&A, args[7], "iterations", &iterations) || arg_double(&A, args[8], "scale", &scale) ||
        !(pw = get_array(&A, args[9], "prior_w", DT_F64, 1, A_RO)) ||
        !(pmu = get_array(&A, args[10], "prior_mu", DT_F64, 1, A_RO)) ||
        !(ladder = get_array(&A, args[11], "ladder", DT_F64, 1, A_RO)) ||
        !(conv = get_array(&A, args[12], "converged", DT_F64, 1, A_RO)))
        goto done;
    Py_ssize_t kn = X->shape[0], m = rays.m, L = ladder->shape[0];
    if (need_dim(&A, X, "X0", 1, 6, "poses (x, y, heading, dtilt, droll, height scale)") ||
        need_dim(&A, lo, "lo", 0, kn, "a box per pose") || need_dim(&A, lo, "lo", 1, 6, "as X0") ||
        need_dim(&A, hi, "hi", 0, kn, "a box per pose") || need_dim(&A, hi, "hi", 1, 6, "as X0") ||
        need_dim(&A, pw, "prior_w", 0, 3, "dtilt, droll, height scale") ||
        need_dim(&A, pmu, "prior_mu", 0, 3, "dtilt, droll, height scale") ||
        need_dim(&A, conv, "converged", 0, 6, "a step size per axis"))
        goto done;
    work = (double *)malloc((size_t)(8 * m + 1) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    double *px = (double *)X->buf;
    const double *plo = (const double *)lo->buf, *phi = (const double *)hi->buf, *prior_w = (const double *)pw->buf,
                 *mu = (const double *)pmu->buf, *lad = (const double *)ladder->buf, *cv = (const double *)conv->buf;
    int err = 0;
    int64_t evals = 0;
    Py_BEGIN_ALLOW_THREADS
    double c2 = scale * scale;
    double off_map = 10.0 * scale;
    double *r = work, *rn = work + m, *Jt = work + 2 * m;
    double Am[6][6], g[6], M[6][6], b[6], step[6] = {0}, xn[6], xb[6];
    for (Py_ssize_t k = 0; k < kn && !err; k++) {
        double *x = px + 6 * k;
        const double *lk = plo + 6 * k, *hk = phi + 6 * k;
        for (int a = 0; a < 6; a++)
            xb[a] = x[a]; /* numba leaves it unset; it is never used unset */
        if ((err = residuals(&rays, x, &F, &dist, off_map, r, Jt, 1)))
            break;
        double f = cost(x, r, m, c2, prior_w, mu, &err);
        if (err || (err = normal(x, r, Jt, m, c2, prior_w, mu, Am, g)))
            break;
        evals += 1;
        double lam = 1e-3;
        for (int64_t it = 0; it < iterations; it++) {
            double fb = INFINITY, lb = lam;
            for (Py_ssize_t i = 0; i < L; i++) {
                double li = lam * lad[i];
                for (int a = 0; a < 6; a++) {
                    for (int c = 0; c < 6; c++)
                        M[a][c] = Am[a][c];
                    M[a][a] += li * (Am[a][a] + 1e-12);
                    b[a] = -g[a];
                }
                solve(M, b, step);
                for (int a = 0; a < 6; a++)
                    xn[a] = py_min(py_max(x[a] + step[a], lk[a]), hk[a]);
                /* the cost decides; only the pose taken needs its Jacobian */
                if ((err = residuals(&rays, xn, &F, &dist, off_map, rn, Jt, 0)))
                    break;
                double fn = cost(xn, rn, m, c2, prior_w, mu, &err);
                if (err)
                    break;
                evals += 1;
                if (fn < fb) { /* the first of equal costs, as argmin */
                    fb = fn;
                    lb = li;
                    for (int a = 0; a < 6; a++)
                        xb[a] = xn[a];
                }
            }
            if (err)
                break;
            int small = 1;
            for (int a = 0; a < 6; a++)
                if (fabs(xb[a] - x[a]) >= cv[a])
                    small = 0;
            if (!(fb < f))
                break;
            for (int a = 0; a < 6; a++)
                x[a] = xb[a];
            f = fb;
            lam = py_min(py_max(lb, 1e-5), 1e3);
            if (small)
                break;
            if ((err = residuals(&rays, x, &F, &dist, off_map, r, Jt, 1)) ||
                (err = normal(x, r, Jt, m, c2, prior_w, mu, Am, g)))
                break;
        }
    }
    Py_END_ALLOW_THREADS
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = PyLong_FromLongLong(evals);
done:
    free(work);
    args_release(&A);
    return ret;
}

MM_DISPATCH(levenberg_marquardt)

/* _cost(x, r, c2, prior_w, mu) -> float */
static PyObject *py_cost(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    args_t A = {.kernel = "_cost"};
    PyObject *ret = NULL;
    Py_buffer *x, *r, *pw, *mu;
    double c2 = 0;
    if (check_nargs(&A, nargs, 5))
        goto done;
    if (!(x = get_array(&A, args[0], "x", DT_F64, 1, A_RO)) || !(r = get_array(&A, args[1], "r", DT_F64, 1, A_RO)) ||
        arg_double(&A, args[2], "c2", &c2) || !(pw = get_array(&A, args[3], "prior_w", DT_F64, 1, A_RO)) ||
        !(mu = get_array(&A, args[4], "mu", DT_F64, 1, A_RO)))
        goto done;
    if (need_dim_min(&A, x, "x", 0, 6, "a pose") || need_dim(&A, pw, "prior_w", 0, 3, "dtilt, droll, height scale") ||
        need_dim(&A, mu, "mu", 0, 3, "dtilt, droll, height scale"))
        goto done;
    int err = 0;
    double c = cost((const double *)x->buf, (const double *)r->buf, r->shape[0], c2, (const double *)pw->buf,
                    (const double *)mu->buf, &err);
    if (err) {
        raise_loop_error(&A, err);
        goto done;
    }
    ret = PyFloat_FromDouble(c);
done:
    args_release(&A);
    return ret;
}

static PyMethodDef methods[] = {
    {"attitude_scores", (PyCFunction)(void (*)(void))py_attitude_scores, METH_FASTCALL,
     "attitude_scores(rays, X, cam, w, geo, outside, weights, out): eq. (11) of full poses, into out."},
    {"distances_jacobian", (PyCFunction)(void (*)(void))py_distances_jacobian, METH_FASTCALL,
     "distances_jacobian(rays, X, cam, dist, geo, off_map, d, Jt): distances and derivatives, into d and Jt."},
    {"levenberg_marquardt", (PyCFunction)(void (*)(void))py_levenberg_marquardt, METH_FASTCALL,
     "levenberg_marquardt(rays, X, lo, hi, cam, dist, geo, iterations, scale, prior_w, prior_mu, ladder, "
     "converged) -> int: polishes X in place, returns the poses re-projected."},
    {"_cost", (PyCFunction)(void (*)(void))py_cost, METH_FASTCALL,
     "_cost(x, r, c2, prior_w, mu) -> float: the polish's Cauchy cost plus the attitude priors."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "mapmatch.polish._ckernels",
                                    "Eq. (11) of full poses and the Levenberg-Marquardt polish (see mapmatch/polish/_kernels.py).",
                                    -1, methods};

PyMODINIT_FUNC PyInit__ckernels(void) { return module_with_isa(&module); }
