/* Compiled inner loops of the pose and of the bone error (gltf_framecull/kernels.py wraps
 * them; read that module's docstrings first). One local matrix (`trs_one`) and one
 * parent · child product (`product_one`) serve every entry point, so the pose made row by
 * row (`pose_rows`) has the same bits as the one made in passes (`trs`, then `compose`).
 * See _kernels.h for the conventions.
 */
#include "_kernels.h"

#define check kernels_check

/* m [16] (row-major) = T · R(q) · S, q divided by its length first when renormalize: the
 * rotation matrix of the quaternion, then its columns scaled. */
static inline void trs_one(const double *t, const double *q, const double *s, int renormalize,
                           double *m)
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    if (renormalize) {
        double norm = sqrt(((x * x + y * y) + z * z) + w * w);
        x /= norm, y /= norm, z /= norm, w /= norm;
    }
    double xx = x * x, yy = y * y, zz = z * z;
    double xy = x * y, xz = x * z, yz = y * z, xw = x * w, yw = y * w, zw = z * w;
    m[0] = (1 - 2 * (yy + zz)) * s[0], m[1] = (2 * (xy - zw)) * s[1];
    m[2] = (2 * (xz + yw)) * s[2], m[3] = t[0];
    m[4] = (2 * (xy + zw)) * s[0], m[5] = (1 - 2 * (xx + zz)) * s[1];
    m[6] = (2 * (yz - xw)) * s[2], m[7] = t[1];
    m[8] = (2 * (xz - yw)) * s[0], m[9] = (2 * (yz + xw)) * s[1];
    m[10] = (1 - 2 * (xx + yy)) * s[2], m[11] = t[2];
    m[12] = 0.0, m[13] = 0.0, m[14] = 0.0, m[15] = 1.0;
}

/* b = a · b in place (4 × 4, row-major), each entry summed over j = 0..3 in order. */
static inline void product_one(const double *a, double *b)
{
    double product[16];
    for (int i = 0; i < 4; i++)
        for (int c = 0; c < 4; c++)
            product[4 * i + c] = ((a[4 * i] * b[c] + a[4 * i + 1] * b[4 + c]) +
                                  a[4 * i + 2] * b[8 + c]) + a[4 * i + 3] * b[12 + c];
    for (int e = 0; e < 16; e++)
        b[e] = product[e];
}

/* Every listed node has a parent in range (not itself), or ValueError. */
static int check_order(const int64_t *nodes, Py_ssize_t listed, const int64_t *parents,
                       Py_ssize_t count)
{
    for (Py_ssize_t k = 0; k < listed; k++) {
        int64_t n = nodes[k];
        if (n < 0 || n >= count || parents[n] < 0 || parents[n] >= count || parents[n] == n) {
            PyErr_Format(PyExc_ValueError, "node %lld has no parent among %zd nodes",
                         (long long)n, count);
            return 0;
        }
    }
    return 1;
}

/* Every index lies in [low, high], or ValueError. */
static int check_range(const int64_t *values, Py_ssize_t size, int64_t low, int64_t high,
                       const char *name)
{
    for (Py_ssize_t k = 0; k < size; k++)
        if (values[k] < low || values[k] > high) {
            PyErr_Format(PyExc_ValueError, "%s %lld is not in [%lld, %lld]", name,
                         (long long)values[k], (long long)low, (long long)high);
            return 0;
        }
    return 1;
}

/* trs(translation [R, 3], rotation [R, 4], scale [R, 3], out [R, 4, 4], renormalize):
 * out = T · R(q) · S for each of the R rows (`trs_one`). */
PyObject *kernels_trs(PyObject *self, PyObject *args)
{
    Py_buffer t, r, s, o;
    int renormalize;
    if (!PyArg_ParseTuple(args, "y*y*y*w*p", &t, &r, &s, &o, &renormalize))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t rows = o.len / (16 * (Py_ssize_t)sizeof(double));
    if (!check(&o, rows, 16 * sizeof(double), "out") ||
        !check(&t, rows, 3 * sizeof(double), "translation") ||
        !check(&r, rows, 4 * sizeof(double), "rotation") ||
        !check(&s, rows, 3 * sizeof(double), "scale"))
        goto done;
    const double *tv = t.buf, *rv = r.buf, *sv = s.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < rows; k++)
        trs_one(tv + 3 * k, rv + 4 * k, sv + 3 * k, renormalize, out + 16 * k);
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&t), PyBuffer_Release(&r), PyBuffer_Release(&s), PyBuffer_Release(&o);
    return result;
}

/* compose(matrices [F, N, 4, 4], nodes [K], parents [N]): in place, for every row and for
 * each node n of `nodes` in the order given (a parent before its children),
 * M[n] = M[parents[n]] · M[n] (`product_one`). */
PyObject *kernels_compose(PyObject *self, PyObject *args)
{
    Py_buffer m, nb, pb;
    Py_ssize_t count;
    if (!PyArg_ParseTuple(args, "w*y*y*n", &m, &nb, &pb, &count))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t size = 16 * count, frames = count ? m.len / (size * (Py_ssize_t)sizeof(double)) : 0;
    Py_ssize_t listed = nb.len / (Py_ssize_t)sizeof(int64_t);
    if (count < 0 || !check(&m, frames * count, 16 * sizeof(double), "matrices") ||
        !check(&nb, listed, sizeof(int64_t), "nodes") ||
        !check(&pb, count, sizeof(int64_t), "parents"))
        goto done;
    const int64_t *nodes = nb.buf, *parents = pb.buf;
    if (!check_order(nodes, listed, parents, count))
        goto done;
    double *all = m.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t f = 0; f < frames; f++) {
        double *row = all + f * size;
        for (Py_ssize_t k = 0; k < listed; k++)
            product_one(row + 16 * parents[nodes[k]], row + 16 * nodes[k]);
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&m), PyBuffer_Release(&nb), PyBuffer_Release(&pb);
    return result;
}

/* The buffers of pose_rows, in its argument order. */
enum {
    REST_T, REST_R, REST_S, ROTATION, OTHER, SOURCES, FIXED, IS_FIXED, ORDER, PARENTS,
    GATHER, GATHERED, POINTS, POSITIONS, WORLD, BUFFERS
};

/* pose_rows(rest_t [N, 3], rest_r [N, 4], rest_s [N, 3], rotation [R, S, 4], other [R, W],
 * sources [N, 3], fixed [N, 16], is_fixed [N], order [K], parents [N], renormalize,
 * gather [B], gathered [R, B, 12], points [J], positions [R, J, 3], world [R, N, 16] or
 * empty, N, R, S, W): row by row, the world matrices of every node as `trs` then `compose`
 * make them from the local T/R/S that the sampler values give (node n's translation from
 * columns sources[n, 0].. of `other`, its rotation from slot sources[n, 1], its scale from
 * columns sources[n, 2]..; −1: its rest value; a node with is_fixed takes its `fixed`
 * matrix instead), then the top 3 × 4 of the `gather` nodes' matrices, the translations of
 * the `points` nodes and, when `world` is not empty, every matrix. */
PyObject *kernels_pose_rows(PyObject *self, PyObject *args)
{
    Py_buffer b[BUFFERS];
    int renormalize;
    Py_ssize_t nodes, rows, slots, width;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*y*y*y*y*py*w*y*w*w*nnnn", &b[REST_T], &b[REST_R],
                          &b[REST_S], &b[ROTATION], &b[OTHER], &b[SOURCES], &b[FIXED],
                          &b[IS_FIXED], &b[ORDER], &b[PARENTS], &renormalize, &b[GATHER],
                          &b[GATHERED], &b[POINTS], &b[POSITIONS], &b[WORLD], &nodes, &rows,
                          &slots, &width))
        return NULL;
    PyObject *result = NULL;
    double *scratch = NULL;
    Py_ssize_t listed = b[ORDER].len / (Py_ssize_t)sizeof(int64_t);
    Py_ssize_t bones = b[GATHER].len / (Py_ssize_t)sizeof(int64_t);
    Py_ssize_t joints = b[POINTS].len / (Py_ssize_t)sizeof(int64_t);
    int whole = b[WORLD].len > 0;
    if (nodes < 0 || rows < 0 || slots < 0 || width < 0 ||
        !check(&b[REST_T], nodes, 3 * sizeof(double), "rest translation") ||
        !check(&b[REST_R], nodes, 4 * sizeof(double), "rest rotation") ||
        !check(&b[REST_S], nodes, 3 * sizeof(double), "rest scale") ||
        !check(&b[ROTATION], rows * slots, 4 * sizeof(double), "rotation") ||
        !check(&b[OTHER], rows * width, sizeof(double), "other") ||
        !check(&b[SOURCES], nodes, 3 * sizeof(int64_t), "sources") ||
        !check(&b[FIXED], nodes, 16 * sizeof(double), "fixed") ||
        !check(&b[IS_FIXED], nodes, sizeof(int64_t), "is_fixed") ||
        !check(&b[ORDER], listed, sizeof(int64_t), "order") ||
        !check(&b[PARENTS], nodes, sizeof(int64_t), "parents") ||
        !check(&b[GATHERED], rows * bones, 12 * sizeof(double), "gathered") ||
        !check(&b[POSITIONS], rows * joints, 3 * sizeof(double), "positions") ||
        (whole && !check(&b[WORLD], rows * nodes, 16 * sizeof(double), "world")))
        goto done;
    const int64_t *sources = b[SOURCES].buf, *is_fixed = b[IS_FIXED].buf, *order = b[ORDER].buf;
    const int64_t *parents = b[PARENTS].buf, *gather = b[GATHER].buf, *points = b[POINTS].buf;
    const int64_t highest[3] = {width - 3, slots - 1, width - 3};
    const char *names[3] = {"translation column", "rotation slot", "scale column"};
    for (Py_ssize_t n = 0; n < nodes; n++)
        for (int k = 0; k < 3; k++)
            if (sources[3 * n + k] != -1 &&
                !check_range(sources + 3 * n + k, 1, 0, highest[k], names[k]))
                goto done;
    if (!check_order(order, listed, parents, nodes) ||
        !check_range(gather, bones, 0, nodes - 1, "gathered node") ||
        !check_range(points, joints, 0, nodes - 1, "point node"))
        goto done;
    if (!whole && (scratch = PyMem_Malloc((size_t)(16 * nodes) * sizeof(double) + 1)) == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *rest_t = b[REST_T].buf, *rest_r = b[REST_R].buf, *rest_s = b[REST_S].buf;
    const double *rotation = b[ROTATION].buf, *other = b[OTHER].buf, *fixed = b[FIXED].buf;
    double *gathered = b[GATHERED].buf, *positions = b[POSITIONS].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = 0; r < rows; r++) {
        double *world = whole ? (double *)b[WORLD].buf + 16 * nodes * r : scratch;
        const double *values = other + width * r, *turns = rotation + 4 * slots * r;
        for (Py_ssize_t n = 0; n < nodes; n++) {
            const int64_t *from = sources + 3 * n;
            if (is_fixed[n]) {
                for (int e = 0; e < 16; e++)
                    world[16 * n + e] = fixed[16 * n + e];
                continue;
            }
            trs_one(from[0] < 0 ? rest_t + 3 * n : values + from[0],
                    from[1] < 0 ? rest_r + 4 * n : turns + 4 * from[1],
                    from[2] < 0 ? rest_s + 3 * n : values + from[2], renormalize,
                    world + 16 * n);
        }
        for (Py_ssize_t k = 0; k < listed; k++)
            product_one(world + 16 * parents[order[k]], world + 16 * order[k]);
        for (Py_ssize_t k = 0; k < bones; k++)
            for (int e = 0; e < 12; e++)
                gathered[12 * (bones * r + k) + e] = world[16 * gather[k] + e];
        for (Py_ssize_t k = 0; k < joints; k++)
            for (int i = 0; i < 3; i++)
                positions[3 * (joints * r + k) + i] = world[16 * points[k] + 4 * i + 3];
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(scratch);
    for (int k = 0; k < BUFFERS; k++)
        PyBuffer_Release(&b[k]);
    return result;
}

#define REACH_BLOCK 8 /* columns of squared_reach computed together */
#define SPHERE_SLACK 1e-12 /* the sphere bound's margin over its rounding */

/* squared_reach(posed [R, B, 3, 4], reference [T, B, 3, 4], rows [R], columns [B, 4, K],
 * spheres [B, 5] or empty, limit, out [B, R], R, B, K, T): out[b, r] = the largest |D x|²
 * over the K columns x of bone b, D = posed[r, b] − reference[rows[r], b] (the difference
 * rounded, then the product). With spheres (centre c, radius ρ, scale S of each bone's
 * points), a pair whose sphere bound S (|D c̃| + ‖D₃‖_F ρ) (1 + SPHERE_SLACK) is within
 * `limit` reports its square instead, the columns not evaluated. */
PyObject *kernels_squared_reach(PyObject *self, PyObject *args)
{
    Py_buffer pb, fb, rb, cb, sb, o;
    Py_ssize_t rows, bones, width, times;
    double limit;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*dw*nnnn", &pb, &fb, &rb, &cb, &sb, &limit, &o, &rows,
                          &bones, &width, &times))
        return NULL;
    int bounded = sb.len > 0;
    PyObject *result = NULL;
    if (rows < 0 || bones < 0 || width < 1 || times < 0 ||
        !check(&pb, rows * bones, 12 * sizeof(double), "posed") ||
        !check(&fb, times * bones, 12 * sizeof(double), "reference") ||
        !check(&rb, rows, sizeof(int64_t), "rows") ||
        !check(&cb, bones * width, 4 * sizeof(double), "columns") ||
        !check(&o, bones * rows, sizeof(double), "out") ||
        (bounded && !check(&sb, bones, 5 * sizeof(double), "spheres")) ||
        !check_range(rb.buf, rows, 0, times - 1, "reference row"))
        goto done;
    const double *posed = pb.buf, *reference = fb.buf, *columns = cb.buf, *spheres = sb.buf;
    const int64_t *at = rb.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = 0; r < rows; r++) { /* row by row: each row's matrices read in order */
        for (Py_ssize_t b = 0; b < bones; b++) {
            const double *x = columns + 4 * width * b;
            const double *p = posed + 12 * (r * bones + b), *f = reference + 12 * (at[r] * bones + b);
            double m[12], largest = -INFINITY;
            for (int e = 0; e < 12; e++)
                m[e] = p[e] - f[e];
            if (bounded) {
                const double *sphere = spheres + 5 * b;
                double shift = 0.0, stretch = 0.0;
                for (int i = 0; i < 3; i++) {
                    const double *row = m + 4 * i;
                    double v = ((row[0] * sphere[0] + row[1] * sphere[1]) + row[2] * sphere[2]);
                    v += row[3];
                    shift += v * v;
                    stretch += (row[0] * row[0] + row[1] * row[1]) + row[2] * row[2];
                }
                double bound = sphere[4] * (sqrt(shift) + sqrt(stretch) * sphere[3]);
                bound *= 1.0 + SPHERE_SLACK;
                if (bound <= limit) {
                    out[b * rows + r] = bound * bound;
                    continue;
                }
            }
            for (Py_ssize_t start = 0; start < width; start += REACH_BLOCK) {
                /* a block of columns at a time, in a loop the compiler vectorizes */
                Py_ssize_t size = width - start < REACH_BLOCK ? width - start : REACH_BLOCK;
                const double *x0 = x + start, *x1 = x0 + width, *x2 = x1 + width, *x3 = x2 + width;
                double total[REACH_BLOCK];
                for (Py_ssize_t c = 0; c < size; c++) {
                    double v0 = ((m[0] * x0[c] + m[1] * x1[c]) + m[2] * x2[c]) + m[3] * x3[c];
                    double v1 = ((m[4] * x0[c] + m[5] * x1[c]) + m[6] * x2[c]) + m[7] * x3[c];
                    double v2 = ((m[8] * x0[c] + m[9] * x1[c]) + m[10] * x2[c]) + m[11] * x3[c];
                    total[c] = ((0.0 + v0 * v0) + v1 * v1) + v2 * v2;
                }
                for (Py_ssize_t c = 0; c < size; c++) {
                    if (isnan(total[c]) || isnan(largest)) /* as NumPy's max: NaN is the largest */
                        largest = NAN;
                    else if (total[c] > largest)
                        largest = total[c];
                }
            }
            out[b * rows + r] = largest;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&pb), PyBuffer_Release(&fb), PyBuffer_Release(&rb);
    PyBuffer_Release(&cb), PyBuffer_Release(&sb), PyBuffer_Release(&o);
    return result;
}
