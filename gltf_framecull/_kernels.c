/* Compiled inner loops of the pose and of the bone error (gltf_framecull/kernels.py wraps
 * them; read that module's docstrings first). Plain C over contiguous float64 and int64
 * buffers, no NumPy headers: every buffer's size is checked against the shape given, every
 * index against its range, so a bad call raises ValueError instead of reading out of bounds.
 * Built with -ffp-contract=off: no fused multiply-add, the same bits on every machine.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

static int check(Py_buffer *buffer, Py_ssize_t items, Py_ssize_t item_size, const char *name)
{
    if (buffer->len != items * item_size) {
        PyErr_Format(PyExc_ValueError, "%s holds %zd bytes, not %zd", name, buffer->len,
                     items * item_size);
        return 0;
    }
    return 1;
}

/* trs(translation [R, 3], rotation [R, 4], scale [R, 3], out [R, 4, 4], renormalize):
 * out = T · R(q) · S for each of the R rows, q divided by its length first when
 * renormalize, the formulas and the order of operations of anim/quaternion.py's
 * quaternion_matrices then anim/pose.py's scaling (the same bits as NumPy's). */
static PyObject *trs(PyObject *self, PyObject *args)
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
    for (Py_ssize_t k = 0; k < rows; k++) {
        double x = rv[4 * k], y = rv[4 * k + 1], z = rv[4 * k + 2], w = rv[4 * k + 3];
        if (renormalize) {
            double norm = sqrt(((x * x + y * y) + z * z) + w * w);
            x /= norm, y /= norm, z /= norm, w /= norm;
        }
        double xx = x * x, yy = y * y, zz = z * z;
        double xy = x * y, xz = x * z, yz = y * z, xw = x * w, yw = y * w, zw = z * w;
        double sx = sv[3 * k], sy = sv[3 * k + 1], sz = sv[3 * k + 2];
        double *m = out + 16 * k;
        m[0] = (1 - 2 * (yy + zz)) * sx, m[1] = (2 * (xy - zw)) * sy;
        m[2] = (2 * (xz + yw)) * sz, m[3] = tv[3 * k];
        m[4] = (2 * (xy + zw)) * sx, m[5] = (1 - 2 * (xx + zz)) * sy;
        m[6] = (2 * (yz - xw)) * sz, m[7] = tv[3 * k + 1];
        m[8] = (2 * (xz - yw)) * sx, m[9] = (2 * (yz + xw)) * sy;
        m[10] = (1 - 2 * (xx + yy)) * sz, m[11] = tv[3 * k + 2];
        m[12] = 0.0, m[13] = 0.0, m[14] = 0.0, m[15] = 1.0;
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&t), PyBuffer_Release(&r), PyBuffer_Release(&s), PyBuffer_Release(&o);
    return result;
}

/* compose(matrices [F, N, 4, 4], nodes [K], parents [N]): in place, for every row and for
 * each node n of `nodes` in the order given (a parent before its children),
 * M[n] = M[parents[n]] · M[n], each entry summed over j = 0..3 in order. */
static PyObject *compose(PyObject *self, PyObject *args)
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
    for (Py_ssize_t k = 0; k < listed; k++) {
        int64_t n = nodes[k];
        if (n < 0 || n >= count || parents[n] < 0 || parents[n] >= count || parents[n] == n) {
            PyErr_Format(PyExc_ValueError, "node %lld has no parent among %zd nodes",
                         (long long)n, count);
            goto done;
        }
    }
    double *all = m.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t f = 0; f < frames; f++) {
        double *row = all + f * size;
        for (Py_ssize_t k = 0; k < listed; k++) {
            const double *a = row + 16 * parents[nodes[k]];
            double *b = row + 16 * nodes[k], product[16];
            for (int i = 0; i < 4; i++)
                for (int c = 0; c < 4; c++)
                    product[4 * i + c] = ((a[4 * i] * b[c] + a[4 * i + 1] * b[4 + c]) +
                                          a[4 * i + 2] * b[8 + c]) + a[4 * i + 3] * b[12 + c];
            for (int e = 0; e < 16; e++)
                b[e] = product[e];
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&m), PyBuffer_Release(&nb), PyBuffer_Release(&pb);
    return result;
}

/* squared_reach(change [R, B, 3, 4], columns [B, 4, K], out [B, R]): out[b, r] = the
 * largest |D x|² over the K columns x of bone b, D = change[r, b]. */
static PyObject *squared_reach(PyObject *self, PyObject *args)
{
    Py_buffer d, cb, o;
    Py_ssize_t rows, bones, width;
    if (!PyArg_ParseTuple(args, "y*y*w*nnn", &d, &cb, &o, &rows, &bones, &width))
        return NULL;
    PyObject *result = NULL;
    if (rows < 0 || bones < 0 || width < 1 ||
        !check(&d, rows * bones, 12 * sizeof(double), "change") ||
        !check(&cb, bones * width, 4 * sizeof(double), "columns") ||
        !check(&o, bones * rows, sizeof(double), "out"))
        goto done;
    const double *change = d.buf, *columns = cb.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t b = 0; b < bones; b++) {
        const double *x = columns + 4 * width * b;
        for (Py_ssize_t r = 0; r < rows; r++) {
            const double *m = change + 12 * (r * bones + b);
            double largest = -INFINITY;
            for (Py_ssize_t c = 0; c < width; c++) {
                double total = 0.0;
                for (int i = 0; i < 3; i++) {
                    double v = ((m[4 * i] * x[c] + m[4 * i + 1] * x[width + c]) +
                                m[4 * i + 2] * x[2 * width + c]) + m[4 * i + 3] * x[3 * width + c];
                    total += v * v;
                }
                if (isnan(total)) { /* as NumPy's max: a NaN is the largest */
                    largest = total;
                    break;
                }
                if (total > largest)
                    largest = total;
            }
            out[b * rows + r] = largest;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&d), PyBuffer_Release(&cb), PyBuffer_Release(&o);
    return result;
}

/* One slerp of unit quaternions p0, p1 at the fraction u along their arc (angle θ in
 * radians, its sine, the sign that takes p1 onto the shorter arc): r = w0 p0 + w1 p1 with
 * w0 = sin((1 − u) θ) / sin θ, w1 = sin(u θ) · (sign / sin θ); where sin θ < 1e-6 the
 * normalized lerp (w0 = 1 − u, w1 = u · sign; a zero result stays zero). */
static inline void slerp_one(const double *p0, const double *p1, double u, double angle,
                             double sine, double sign, double *r)
{
    double w0, w1;
    if (sine < 1e-6) {
        w0 = 1.0 - u, w1 = u * sign;
    } else {
        w0 = sin((1.0 - u) * angle) / sine;
        w1 = sin(u * angle) * (sign / sine);
    }
    for (int i = 0; i < 4; i++)
        r[i] = w0 * p0[i] + w1 * p1[i];
    if (sine < 1e-6) {
        double norm = sqrt(((r[0] * r[0] + r[1] * r[1]) + r[2] * r[2]) + r[3] * r[3]);
        for (int i = 0; i < 4; i++)
            r[i] = norm > 0.0 ? r[i] / norm : 0.0;
    }
}

/* q / |q| into out (a zero quaternion stays zero). */
static inline void unit_of(const double *q, double *out)
{
    double norm = sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]);
    for (int i = 0; i < 4; i++)
        out[i] = norm > 0.0 ? q[i] / norm : 0.0;
}

/* slerp_pairs(q0 [M, 4], q1 [M, 4], u [M], out [M, 4], normalize): each pair at the fraction
 * u along the shorter arc (glTF 2.0 Appendix C); with normalize the quaternions are divided
 * by their length first. The arc as anim/quaternion.arcs takes it: d = q0 · q1,
 * cos θ = min(|d|, 1), sin θ = √(1 − cos² θ), θ = atan2(sin θ, cos θ), the sign of d. */
static PyObject *slerp_pairs(PyObject *self, PyObject *args)
{
    Py_buffer a, b, ub, o;
    int normalize;
    if (!PyArg_ParseTuple(args, "y*y*y*w*p", &a, &b, &ub, &o, &normalize))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t count = o.len / (4 * (Py_ssize_t)sizeof(double));
    if (!check(&o, count, 4 * sizeof(double), "out") ||
        !check(&a, count, 4 * sizeof(double), "q0") ||
        !check(&b, count, 4 * sizeof(double), "q1") || !check(&ub, count, sizeof(double), "u"))
        goto done;
    const double *q0 = a.buf, *q1 = b.buf, *u = ub.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t m = 0; m < count; m++) {
        double p0[4], p1[4];
        if (normalize) {
            unit_of(q0 + 4 * m, p0), unit_of(q1 + 4 * m, p1);
        } else {
            for (int i = 0; i < 4; i++)
                p0[i] = q0[4 * m + i], p1[i] = q1[4 * m + i];
        }
        double d = ((p0[0] * p1[0] + p0[1] * p1[1]) + p0[2] * p1[2]) + p0[3] * p1[3];
        double cosine = fmin(fabs(d), 1.0), sine = sqrt(1.0 - cosine * cosine);
        slerp_one(p0, p1, u[m], atan2(sine, cosine), sine, d < 0.0 ? -1.0 : 1.0, out + 4 * m);
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&a), PyBuffer_Release(&b), PyBuffer_Release(&ub), PyBuffer_Release(&o);
    return result;
}

/* slerp_keys(q [K, S, 4], k [F], u [F], angle [K-1, S], sine [K-1, S], sign [K-1, S],
 * out [F, S, 4]): S key sequences of unit quaternions side by side, each row f at the
 * fraction u[f] of the interval k[f] (0 ≤ k < K − 1), along that interval's arc. */
static PyObject *slerp_keys(PyObject *self, PyObject *args)
{
    Py_buffer qb, kb, ub, an, sn, sg, o;
    Py_ssize_t keys, width;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*nn", &qb, &kb, &ub, &an, &sn, &sg, &o, &keys,
                          &width))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t rows = ub.len / (Py_ssize_t)sizeof(double), arcs = keys - 1;
    if (keys < 2 || width < 0 || !check(&qb, keys * width, 4 * sizeof(double), "q") ||
        !check(&kb, rows, sizeof(int64_t), "k") || !check(&ub, rows, sizeof(double), "u") ||
        !check(&an, arcs * width, sizeof(double), "angle") ||
        !check(&sn, arcs * width, sizeof(double), "sine") ||
        !check(&sg, arcs * width, sizeof(double), "sign") ||
        !check(&o, rows * width, 4 * sizeof(double), "out")) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "slerp_keys needs two keys or more");
        goto done;
    }
    const int64_t *k = kb.buf;
    for (Py_ssize_t f = 0; f < rows; f++)
        if (k[f] < 0 || k[f] >= arcs) {
            PyErr_Format(PyExc_ValueError, "interval %lld is not one of %zd", (long long)k[f],
                         arcs);
            goto done;
        }
    const double *q = qb.buf, *u = ub.buf, *angle = an.buf, *sine = sn.buf, *sign = sg.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t f = 0; f < rows; f++) {
        Py_ssize_t arc = k[f] * width;
        const double *first = q + 4 * arc, *second = q + 4 * (arc + width);
        for (Py_ssize_t c = 0; c < width; c++)
            slerp_one(first + 4 * c, second + 4 * c, u[f], angle[arc + c], sine[arc + c],
                      sign[arc + c], out + 4 * (f * width + c));
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&qb), PyBuffer_Release(&kb), PyBuffer_Release(&ub);
    PyBuffer_Release(&an), PyBuffer_Release(&sn), PyBuffer_Release(&sg), PyBuffer_Release(&o);
    return result;
}

static PyMethodDef methods[] = {
    {"trs", trs, METH_VARARGS, "Local matrices T·R·S of rows of T/R/S (see kernels.py)."},
    {"compose", compose, METH_VARARGS, "Parent · child products in place (see kernels.py)."},
    {"slerp_pairs", slerp_pairs, METH_VARARGS, "Slerp of quaternion pairs (see kernels.py)."},
    {"slerp_keys", slerp_keys, METH_VARARGS, "Slerp of key sequences at rows (see kernels.py)."},
    {"squared_reach", squared_reach, METH_VARARGS, "Largest |D x|² per bone (see kernels.py)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", NULL, -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
