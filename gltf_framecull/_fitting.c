/* Compiled inner loops of the key fit (anim/fit.py; gltf_framecull/kernels.py wraps them,
 * read that module's docstrings first): the right-hand side of its normal equations and
 * their tridiagonal solve. See _kernels.h for the conventions.
 */
#include "_kernels.h"

#define check kernels_check

/* tridiagonal(lower [K], diagonal [K], upper [K], rhs [K, C], out [K, C], K, C): the
 * Thomas algorithm (Gaussian elimination without pivoting, one forward sweep and one back
 * substitution) for every column of rhs at once; lower[0] and upper[K - 1] are not read.
 * A zero pivot gives inf or NaN, which the caller's residual check catches. */
PyObject *kernels_tridiagonal(PyObject *self, PyObject *args)
{
    Py_buffer lb, db, ub, rb, ob;
    Py_ssize_t count, width;
    if (!PyArg_ParseTuple(args, "y*y*y*y*w*nn", &lb, &db, &ub, &rb, &ob, &count, &width))
        return NULL;
    PyObject *result = NULL;
    double *scaled = NULL;
    if (count < 1 || width < 0 || !check(&lb, count, sizeof(double), "lower") ||
        !check(&db, count, sizeof(double), "diagonal") ||
        !check(&ub, count, sizeof(double), "upper") ||
        !check(&rb, count * width, sizeof(double), "rhs") ||
        !check(&ob, count * width, sizeof(double), "out"))
        goto done;
    scaled = PyMem_Malloc(count * sizeof(double)); /* the eliminated upper diagonal */
    if (scaled == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *lower = lb.buf, *diagonal = db.buf, *upper = ub.buf, *rhs = rb.buf;
    double *x = ob.buf;
    Py_BEGIN_ALLOW_THREADS
    double pivot = diagonal[0];
    scaled[0] = count > 1 ? upper[0] / pivot : 0.0;
    for (Py_ssize_t c = 0; c < width; c++)
        x[c] = rhs[c] / pivot;
    for (Py_ssize_t k = 1; k < count; k++) {
        pivot = diagonal[k] - lower[k] * scaled[k - 1];
        scaled[k] = k + 1 < count ? upper[k] / pivot : 0.0;
        const double *above = x + (k - 1) * width, *row = rhs + k * width;
        double *into = x + k * width;
        for (Py_ssize_t c = 0; c < width; c++)
            into[c] = (row[c] - lower[k] * above[c]) / pivot;
    }
    for (Py_ssize_t k = count - 2; k >= 0; k--) {
        const double *below = x + (k + 1) * width;
        double *into = x + k * width;
        for (Py_ssize_t c = 0; c < width; c++)
            into[c] -= scaled[k] * below[c];
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(scaled);
    PyBuffer_Release(&lb), PyBuffer_Release(&db), PyBuffer_Release(&ub);
    PyBuffer_Release(&rb), PyBuffer_Release(&ob);
    return result;
}

/* interpolation_sums(values [F, C], segment [F], u [F], out [K, C], F, C, K): the right-hand
 * side of the fit's normal equations, out[k] = A[k] + B[k - 1] with A[k] the sum of
 * (1 - u_f) v_f and B[k] the sum of u_f v_f over the frames f of segment k (each summed in
 * frame order from zero; B[-1] = 0). Every segment[f] is in [0, K - 2]. */
PyObject *kernels_interpolation_sums(PyObject *self, PyObject *args)
{
    Py_buffer vb, sb, ub, ob;
    Py_ssize_t frames, width, count;
    if (!PyArg_ParseTuple(args, "y*y*y*w*nnn", &vb, &sb, &ub, &ob, &frames, &width, &count))
        return NULL;
    PyObject *result = NULL;
    double *after = NULL;
    if (frames < 0 || width < 0 || count < 2 ||
        !check(&vb, frames * width, sizeof(double), "values") ||
        !check(&sb, frames, sizeof(int64_t), "segment") ||
        !check(&ub, frames, sizeof(double), "u") ||
        !check(&ob, count * width, sizeof(double), "out"))
        goto done;
    const int64_t *segment = sb.buf;
    for (Py_ssize_t f = 0; f < frames; f++) {
        if (segment[f] < 0 || segment[f] > count - 2) {
            PyErr_Format(PyExc_ValueError, "segment %lld out of range", (long long)segment[f]);
            goto done;
        }
    }
    after = PyMem_Calloc(count * width, sizeof(double)); /* B, shifted: after[k + 1] = B[k] */
    if (after == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *values = vb.buf, *u = ub.buf;
    double *out = ob.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < count * width; i++)
        out[i] = 0.0;
    for (Py_ssize_t f = 0; f < frames; f++) {
        const double *v = values + f * width, stay = 1.0 - u[f], go = u[f];
        double *a = out + segment[f] * width, *b = after + (segment[f] + 1) * width;
        for (Py_ssize_t c = 0; c < width; c++) {
            a[c] += stay * v[c];
            b[c] += go * v[c];
        }
    }
    for (Py_ssize_t i = width; i < count * width; i++)
        out[i] += after[i];
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(after);
    PyBuffer_Release(&vb), PyBuffer_Release(&sb), PyBuffer_Release(&ub), PyBuffer_Release(&ob);
    return result;
}
