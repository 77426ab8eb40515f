/* Shared by the compiled kernels' sources (_kernels.c: the module, slerp and the curves;
 * _posing.c: the pose and the bone error; _fitting.c: the key fit). Plain C over contiguous
 * float64 and int64 buffers, no NumPy headers: every buffer's size is checked against the
 * shape given, every index against its range, so a bad call raises ValueError instead of
 * reading out of bounds.
 * Built with -ffp-contract=off: no fused multiply-add, the same bits on every machine.
 */
#ifndef GLTF_FRAMECULL_KERNELS_H
#define GLTF_FRAMECULL_KERNELS_H
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

/* 1 when `buffer` holds items × item_size bytes; else 0 with ValueError set. */
int kernels_check(Py_buffer *buffer, Py_ssize_t items, Py_ssize_t item_size, const char *name);

PyObject *kernels_trs(PyObject *self, PyObject *args);
PyObject *kernels_compose(PyObject *self, PyObject *args);
PyObject *kernels_pose_rows(PyObject *self, PyObject *args);
PyObject *kernels_squared_reach(PyObject *self, PyObject *args);
PyObject *kernels_tridiagonal(PyObject *self, PyObject *args);
PyObject *kernels_interpolation_sums(PyObject *self, PyObject *args);
#endif
