/* Compiled inner loops of the slerp and of the curves, and the module itself
 * (gltf_framecull/kernels.py wraps them; read that module's docstrings first); the pose and
 * the bone error are in _posing.c, the key fit in _fitting.c. See _kernels.h for the
 * conventions.
 */
#include "_kernels.h"
#include <string.h>

int kernels_check(Py_buffer *buffer, Py_ssize_t items, Py_ssize_t item_size, const char *name)
{
    if (buffer->len != items * item_size) {
        PyErr_Format(PyExc_ValueError, "%s holds %zd bytes, not %zd", name, buffer->len,
                     items * item_size);
        return 0;
    }
    return 1;
}

#define check kernels_check

/* q / |q| into out, which may be q (a zero quaternion stays zero). */
static inline void unit_of(const double *q, double *out)
{
    double norm = sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]);
    for (int i = 0; i < 4; i++)
        out[i] = norm > 0.0 ? q[i] / norm : 0.0;
}

/* The arc between unit quaternions p0, p1 (glTF 2.0 Appendix C, the shorter way):
 * d = p0 · p1, cos θ = min(|d|, 1), sin θ = √(1 − cos² θ), θ = atan2(sin θ, cos θ), and
 * the sign of d, which takes p1 onto the shorter arc. arc = (θ, sin θ, sign). */
static inline void arc_of(const double *p0, const double *p1, double *arc)
{
    double d = ((p0[0] * p1[0] + p0[1] * p1[1]) + p0[2] * p1[2]) + p0[3] * p1[3];
    double cosine = fmin(fabs(d), 1.0), sine = sqrt(1.0 - cosine * cosine);
    arc[0] = atan2(sine, cosine), arc[1] = sine, arc[2] = d < 0.0 ? -1.0 : 1.0;
}

/* One slerp of unit quaternions p0, p1 at the fraction u along their arc (`arc_of`):
 * r = w0 p0 + w1 p1 with w0 = sin((1 − u) θ) / sin θ, w1 = sin(u θ) · (sign / sin θ); where
 * sin θ < 1e-6 the normalized lerp (w0 = 1 − u, w1 = u · sign; a zero result stays zero). */
static inline void slerp_one(const double *p0, const double *p1, double u, const double *arc,
                             double *r)
{
    double angle = arc[0], sine = arc[1], sign = arc[2], w0, w1;
    int lerp = sine < 1e-6;
    if (lerp) {
        w0 = 1.0 - u, w1 = u * sign;
    } else {
        w0 = sin((1.0 - u) * angle) / sine;
        w1 = sin(u * angle) * (sign / sine);
    }
    for (int i = 0; i < 4; i++)
        r[i] = w0 * p0[i] + w1 * p1[i];
    if (lerp)
        unit_of(r, r);
}

/* r = p, q [4] at u as three.js's slerpFlat plays quaternion keys: as stored, not
 * normalized; d = p · q and q flipped where d < 0; where |d| < 0.9995 the weights
 * sin((1 − u) θ) / sin θ and sin(u θ) / sin θ of θ = acos |d| (which keep the keys'
 * length), else 1 − u and u and the result normalized; equal keys give p as it is. */
static inline void threejs_one(const double *p, const double *q, double u, double *r)
{
    if (p[0] == q[0] && p[1] == q[1] && p[2] == q[2] && p[3] == q[3]) {
        for (int i = 0; i < 4; i++)
            r[i] = p[i];
        return;
    }
    double d = ((p[0] * q[0] + p[1] * q[1]) + p[2] * q[2]) + p[3] * q[3];
    double sign = d < 0.0 ? -1.0 : 1.0, w0, w1;
    d = fabs(d);
    int wide = d < 0.9995;
    if (wide) {
        double angle = acos(d), sine = sin(angle);
        w0 = sin((1.0 - u) * angle) / sine, w1 = sin(u * angle) / sine;
    } else {
        w0 = 1.0 - u, w1 = u;
    }
    for (int i = 0; i < 4; i++)
        r[i] = w0 * p[i] + w1 * (sign * q[i]);
    if (!wide) {
        double norm = sqrt(((r[0] * r[0] + r[1] * r[1]) + r[2] * r[2]) + r[3] * r[3]);
        for (int i = 0; i < 4; i++)
            r[i] /= norm;
    }
}

/* How slerp_pairs reads its pairs. */
enum { PAIRS_AS_GIVEN, PAIRS_NORMALIZED, PAIRS_AS_THREEJS };

/* slerp_pairs(q0 [M, 4], q1 [M, 4], u [M], out [M, 4], mode): each pair at the fraction u
 * along the shorter arc (`arc_of`, `slerp_one`), the quaternions as given or (mode
 * PAIRS_NORMALIZED) divided by their length first (`unit_of`); or (PAIRS_AS_THREEJS) as
 * three.js plays them (`threejs_one`). */
static PyObject *slerp_pairs(PyObject *self, PyObject *args)
{
    Py_buffer a, b, ub, o;
    int mode;
    if (!PyArg_ParseTuple(args, "y*y*y*w*i", &a, &b, &ub, &o, &mode))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t count = o.len / (4 * (Py_ssize_t)sizeof(double));
    if (mode < PAIRS_AS_GIVEN || mode > PAIRS_AS_THREEJS) {
        PyErr_Format(PyExc_ValueError, "slerp_pairs: no mode %d", mode);
        goto done;
    }
    if (!check(&o, count, 4 * sizeof(double), "out") ||
        !check(&a, count, 4 * sizeof(double), "q0") ||
        !check(&b, count, 4 * sizeof(double), "q1") || !check(&ub, count, sizeof(double), "u"))
        goto done;
    const double *q0 = a.buf, *q1 = b.buf, *u = ub.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t m = 0; m < count; m++) {
        if (mode == PAIRS_AS_THREEJS) {
            threejs_one(q0 + 4 * m, q1 + 4 * m, u[m], out + 4 * m);
            continue;
        }
        double p0[4], p1[4];
        if (mode == PAIRS_NORMALIZED) {
            unit_of(q0 + 4 * m, p0), unit_of(q1 + 4 * m, p1);
        } else {
            for (int i = 0; i < 4; i++)
                p0[i] = q0[4 * m + i], p1[i] = q1[4 * m + i];
        }
        double arc[3];
        arc_of(p0, p1, arc);
        slerp_one(p0, p1, u[m], arc, out + 4 * m);
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&a), PyBuffer_Release(&b), PyBuffer_Release(&ub), PyBuffer_Release(&o);
    return result;
}

/* The buffers of rebuild_rows, in its argument order. */
enum {
    BASE_ROTATION, BASE_OTHER, KEY_ROTATION, KEY_OTHER, SLOTS, COLUMNS, ROWS, BEFORE, AFTER,
    FRACTION, OUT_ROTATION, OUT_OTHER, REBUILD_BUFFERS
};

/* rebuild_rows(base_rotation [T, S, 4], base_other [T, W], key_rotation [F, D, 4],
 * key_other [F, V], slots [D], columns [V], rows [R], before [R], after [R], u [R],
 * out_rotation [R, S, 4], out_other [R, W], T, S, W, F, D, V): row r is base row rows[r]
 * with rotation slots[d] the slerp of unit keys key_rotation[before[r], d] and
 * [after[r], d] at u[r] (`arc_of`, `slerp_one`: the bits of slerp_pairs without
 * normalize; rows of the same span in a row take its arcs once) and column columns[v] the
 * lerp a + (b − a) u of key_other's. */
static PyObject *rebuild_rows(PyObject *self, PyObject *args)
{
    Py_buffer b[REBUILD_BUFFERS];
    Py_ssize_t times, slots, width, frames, dense, columns;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*y*y*y*y*w*w*nnnnnn", &b[BASE_ROTATION],
                          &b[BASE_OTHER], &b[KEY_ROTATION], &b[KEY_OTHER], &b[SLOTS],
                          &b[COLUMNS], &b[ROWS], &b[BEFORE], &b[AFTER], &b[FRACTION],
                          &b[OUT_ROTATION], &b[OUT_OTHER], &times, &slots, &width, &frames,
                          &dense, &columns))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t count = b[FRACTION].len / (Py_ssize_t)sizeof(double);
    double *arcs = NULL;
    if (times < 0 || slots < 0 || width < 0 || frames < 0 || dense < 0 || columns < 0 ||
        !check(&b[BASE_ROTATION], times * slots, 4 * sizeof(double), "base rotation") ||
        !check(&b[BASE_OTHER], times * width, sizeof(double), "base other") ||
        !check(&b[KEY_ROTATION], frames * dense, 4 * sizeof(double), "key rotation") ||
        !check(&b[KEY_OTHER], frames * columns, sizeof(double), "key other") ||
        !check(&b[SLOTS], dense, sizeof(int64_t), "slots") ||
        !check(&b[COLUMNS], columns, sizeof(int64_t), "columns") ||
        !check(&b[ROWS], count, sizeof(int64_t), "rows") ||
        !check(&b[BEFORE], count, sizeof(int64_t), "before") ||
        !check(&b[AFTER], count, sizeof(int64_t), "after") ||
        !check(&b[OUT_ROTATION], count * slots, 4 * sizeof(double), "out rotation") ||
        !check(&b[OUT_OTHER], count * width, sizeof(double), "out other"))
        goto done;
    const int64_t *slot = b[SLOTS].buf, *column = b[COLUMNS].buf, *rows = b[ROWS].buf;
    const int64_t *before = b[BEFORE].buf, *after = b[AFTER].buf;
    for (Py_ssize_t d = 0; d < dense; d++)
        if (slot[d] < 0 || slot[d] >= slots) {
            PyErr_Format(PyExc_ValueError, "slot %lld of %zd", (long long)slot[d], slots);
            goto done;
        }
    for (Py_ssize_t v = 0; v < columns; v++)
        if (column[v] < 0 || column[v] >= width) {
            PyErr_Format(PyExc_ValueError, "column %lld of %zd", (long long)column[v], width);
            goto done;
        }
    for (Py_ssize_t r = 0; r < count; r++)
        if (rows[r] < 0 || rows[r] >= times || before[r] < 0 || before[r] >= frames ||
            after[r] < 0 || after[r] >= frames) {
            PyErr_Format(PyExc_ValueError, "row %lld between frames %lld and %lld",
                         (long long)rows[r], (long long)before[r], (long long)after[r]);
            goto done;
        }
    if ((arcs = PyMem_Malloc((size_t)(3 * dense) * sizeof(double) + 1)) == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *base_rotation = b[BASE_ROTATION].buf, *base_other = b[BASE_OTHER].buf;
    const double *key_rotation = b[KEY_ROTATION].buf, *key_other = b[KEY_OTHER].buf;
    const double *u = b[FRACTION].buf;
    double *out_rotation = b[OUT_ROTATION].buf, *out_other = b[OUT_OTHER].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = 0; r < count; r++) {
        double *rotation = out_rotation + 4 * slots * r, *other = out_other + width * r;
        memcpy(rotation, base_rotation + 4 * slots * rows[r], (size_t)(4 * slots) * sizeof(double));
        memcpy(other, base_other + width * rows[r], (size_t)width * sizeof(double));
        int same_span = r > 0 && before[r] == before[r - 1] && after[r] == after[r - 1];
        for (Py_ssize_t d = 0; d < dense; d++) {
            const double *p0 = key_rotation + 4 * (dense * before[r] + d);
            const double *p1 = key_rotation + 4 * (dense * after[r] + d);
            if (!same_span) /* the rows of one span share their arcs */
                arc_of(p0, p1, arcs + 3 * d);
            slerp_one(p0, p1, u[r], arcs + 3 * d, rotation + 4 * slot[d]);
        }
        const double *a = key_other + columns * before[r], *z = key_other + columns * after[r];
        for (Py_ssize_t v = 0; v < columns; v++)
            other[column[v]] = a[v] + (z[v] - a[v]) * u[r];
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(arcs);
    for (int k = 0; k < REBUILD_BUFFERS; k++)
        PyBuffer_Release(&b[k]);
    return result;
}

/* slerp_keys(keys [K, S, 4], k [F], u [F], out [F, S, 4], K, S): S key sequences side by
 * side, each row f at the fraction u[f] of the interval k[f] (0 ≤ k < K − 1). The keys are
 * normalized (`unit_of`) and each interval's arc taken (`arc_of`) once, then every row is
 * `slerp_one`: the same bits as slerp_pairs of the interval's two keys with normalize. */
static PyObject *slerp_keys(PyObject *self, PyObject *args)
{
    Py_buffer qb, kb, ub, o;
    Py_ssize_t keys, width;
    if (!PyArg_ParseTuple(args, "y*y*y*w*nn", &qb, &kb, &ub, &o, &keys, &width))
        return NULL;
    PyObject *result = NULL;
    double *unit = NULL, *arcs = NULL;
    Py_ssize_t rows = ub.len / (Py_ssize_t)sizeof(double), pairs = (keys - 1) * width;
    if (keys < 2 || width < 0) {
        PyErr_SetString(PyExc_ValueError, "slerp_keys needs two keys or more");
        goto done;
    }
    if (!check(&qb, keys * width, 4 * sizeof(double), "keys") ||
        !check(&kb, rows, sizeof(int64_t), "k") || !check(&ub, rows, sizeof(double), "u") ||
        !check(&o, rows * width, 4 * sizeof(double), "out"))
        goto done;
    const int64_t *k = kb.buf;
    for (Py_ssize_t f = 0; f < rows; f++)
        if (k[f] < 0 || k[f] >= keys - 1) {
            PyErr_Format(PyExc_ValueError, "interval %lld is not one of %zd", (long long)k[f],
                         keys - 1);
            goto done;
        }
    unit = PyMem_Malloc((size_t)(keys * width * 4) * sizeof(double) + 1);
    arcs = PyMem_Malloc((size_t)(pairs * 3) * sizeof(double) + 1);
    if (unit == NULL || arcs == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *q = qb.buf, *u = ub.buf;
    double *out = o.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t e = 0; e < keys * width; e++)
        unit_of(q + 4 * e, unit + 4 * e);
    for (Py_ssize_t e = 0; e < pairs; e++)
        arc_of(unit + 4 * e, unit + 4 * (e + width), arcs + 3 * e);
    for (Py_ssize_t f = 0; f < rows; f++) {
        Py_ssize_t first = k[f] * width;
        for (Py_ssize_t c = 0; c < width; c++)
            slerp_one(unit + 4 * (first + c), unit + 4 * (first + width + c), u[f],
                      arcs + 3 * (first + c), out + 4 * (f * width + c));
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(unit), PyMem_Free(arcs);
    PyBuffer_Release(&qb), PyBuffer_Release(&kb), PyBuffer_Release(&ub), PyBuffer_Release(&o);
    return result;
}

/* The smaller and the larger of a and b, NaN when a or b is NaN (as NumPy's minimum and
 * maximum; C's fmin and fmax drop a NaN). */
static inline double least(double a, double b) { return isnan(a) || isnan(b) ? a + b : a < b ? a : b; }
static inline double most(double a, double b) { return isnan(a) || isnan(b) ? a + b : a > b ? a : b; }

/* curve_errors(kind, times [K], evaluation [E], values [K, C], original [E, C], rows [R],
 * a [R], b [R], out [R], K, E, C): the error at each evaluation row rows[r] of the curve
 * rebuilt between its keys a[r] and b[r] (at u = (evaluation[row] − times[a]) / (times[b] −
 * times[a])) against the original there, in channel units. kind 0: unit quaternions
 * (C = 4), slerped (`arc_of`, `slerp_one`), the angle 2 acos(min(|r · o|, 1)); 1: the
 * length of the difference of the lerped values; 2: the largest |r − o| / max(|o|, 1e-12);
 * 3: the sum of |r − o|. */
static PyObject *curve_errors(PyObject *self, PyObject *args)
{
    Py_buffer tb, eb, vb, ob, rb, ab, bb, out;
    int kind;
    Py_ssize_t keys, evaluations, width;
    if (!PyArg_ParseTuple(args, "iy*y*y*y*y*y*y*w*nnn", &kind, &tb, &eb, &vb, &ob, &rb, &ab,
                          &bb, &out, &keys, &evaluations, &width))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t count = out.len / (Py_ssize_t)sizeof(double);
    if (kind < 0 || kind > 3 || width < 1 || (kind == 0 && width != 4)) {
        PyErr_Format(PyExc_ValueError, "curve_errors: kind %d with %zd components", kind, width);
        goto done;
    }
    if (!check(&tb, keys, sizeof(double), "times") ||
        !check(&eb, evaluations, sizeof(double), "evaluation") ||
        !check(&vb, keys * width, sizeof(double), "values") ||
        !check(&ob, evaluations * width, sizeof(double), "original") ||
        !check(&rb, count, sizeof(int64_t), "rows") || !check(&ab, count, sizeof(int64_t), "a") ||
        !check(&bb, count, sizeof(int64_t), "b"))
        goto done;
    const int64_t *rows = rb.buf, *ka = ab.buf, *kb = bb.buf;
    for (Py_ssize_t r = 0; r < count; r++)
        if (rows[r] < 0 || rows[r] >= evaluations || ka[r] < 0 || ka[r] >= keys || kb[r] < 0 ||
            kb[r] >= keys) {
            PyErr_Format(PyExc_ValueError, "row %lld between keys %lld and %lld is out of range",
                         (long long)rows[r], (long long)ka[r], (long long)kb[r]);
            goto done;
        }
    const double *times = tb.buf, *evaluation = eb.buf, *values = vb.buf, *original = ob.buf;
    double *error = out.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = 0; r < count; r++) {
        const double *p0 = values + width * ka[r], *p1 = values + width * kb[r];
        const double *o = original + width * rows[r];
        double u = (evaluation[rows[r]] - times[ka[r]]) / (times[kb[r]] - times[ka[r]]);
        if (kind == 0) {
            double arc[3], q[4];
            arc_of(p0, p1, arc);
            slerp_one(p0, p1, u, arc, q);
            double d = fabs(((q[0] * o[0] + q[1] * o[1]) + q[2] * o[2]) + q[3] * o[3]);
            error[r] = 2.0 * acos(least(d, 1.0));
            continue;
        }
        double total = 0.0;
        for (Py_ssize_t c = 0; c < width; c++) {
            double v = p0[c] + (p1[c] - p0[c]) * u, diff = v - o[c];
            if (kind == 1)
                total += diff * diff;
            else if (kind == 2)
                total = most(total, fabs(diff) / most(fabs(o[c]), 1e-12));
            else
                total += fabs(diff);
        }
        error[r] = kind == 1 ? sqrt(total) : total;
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&tb), PyBuffer_Release(&eb), PyBuffer_Release(&vb), PyBuffer_Release(&ob);
    PyBuffer_Release(&rb), PyBuffer_Release(&ab), PyBuffer_Release(&bb), PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"trs", kernels_trs, METH_VARARGS, "Local matrices T·R·S of rows of T/R/S (see kernels.py)."},
    {"compose", kernels_compose, METH_VARARGS, "Parent · child products in place (see kernels.py)."},
    {"pose_rows", kernels_pose_rows, METH_VARARGS, "Posed rows from sampler values (see kernels.py)."},
    {"slerp_pairs", slerp_pairs, METH_VARARGS, "Slerp of quaternion pairs (see kernels.py)."},
    {"rebuild_rows", rebuild_rows, METH_VARARGS, "Rows rebuilt between kept frames (see kernels.py)."},
    {"slerp_keys", slerp_keys, METH_VARARGS, "Slerp of key sequences at rows (see kernels.py)."},
    {"squared_reach", kernels_squared_reach, METH_VARARGS, "Largest |D x|² per bone (see kernels.py)."},
    {"curve_errors", curve_errors, METH_VARARGS, "Errors of curves rebuilt between keys (see kernels.py)."},
    {"interpolation_sums", kernels_interpolation_sums, METH_VARARGS, "Fit sums (see kernels.py)."},
    {"tridiagonal", kernels_tridiagonal, METH_VARARGS, "Thomas solve, many columns (see kernels.py)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", NULL, -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
