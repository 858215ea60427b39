/* SeqSLAM's local contrast enhancement of float32 difference rows, one pass per row.
 *
 * enhance_f32(rows, out, a, b) writes out[q, i] = (x_i - mean) / std over the window
 * i - a .. i + b (clipped) of x = rows[q, :] - rows[q, 0], as float32. It performs the float64
 * operations of vprbench.algorithms.seqsearch.enhance's NumPy code in the same order (sequential
 * prefix sums of x and x*x, window sums as differences of prefix sums, the same zero-spread rule),
 * so the results are bit-identical; build without FMA contraction (-ffp-contract=off) to keep it
 * so. rows and out are 2-D float32 arrays of the same shape whose rows are contiguous (any row
 * stride). Returns False, leaving out unspecified, when rows hold NaN or inf. The GIL is released.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>

static int get_rows(PyObject *obj, Py_buffer *view, int writable)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    if (view->ndim != 2 || view->itemsize != 4 || view->format == NULL || view->format[0] != 'f' ||
        view->format[1] != '\0' || view->strides[1] != 4 || view->strides[0] % 4 != 0) {
        PyErr_SetString(PyExc_ValueError, "enhance_f32: expected 2-D float32 arrays with contiguous rows");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* One row: c1/c2 hold n + w + 1 prefix sums (c[t] = sum of x[:clip(t - a, 0, n)]); inv_count and
 * inv_dof are 1 / count and 1 / max(count - 1, 1) of each window, as the NumPy code has them. */
static int enhance_row(const float *row, float *out, Py_ssize_t n, Py_ssize_t a, Py_ssize_t w, double *x,
                       double *c1, double *c2, const double *inv_count, const double *inv_dof)
{
    const double x0 = (double)row[0];
    for (Py_ssize_t i = 0; i < n; i++) {
        const double v = (double)row[i];
        if (!isfinite(v))
            return 0;
        x[i] = v - x0;
    }
    for (Py_ssize_t t = 0; t <= a; t++)
        c1[t] = c2[t] = 0.0;
    double s1 = 0.0, s2 = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        s1 += x[i];
        s2 += x[i] * x[i];
        c1[a + 1 + i] = s1;
        c2[a + 1 + i] = s2;
    }
    for (Py_ssize_t t = a + 1 + n; t < n + w; t++) {
        c1[t] = s1;
        c2[t] = s2;
    }
    const double spread = s2 / (double)n - (s1 / (double)n) * (s1 / (double)n);
    const double limit = 1e-12 * spread;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double sum = c1[i + w] - c1[i];
        const double mean = sum * inv_count[i];
        double var = c2[i + w] - c2[i];
        var -= sum * mean;
        var *= inv_dof[i];
        var = var > limit ? var : INFINITY;
        out[i] = (float)((x[i] - mean) / sqrt(var));
    }
    return 1;
}

static PyObject *enhance_f32(PyObject *self, PyObject *args)
{
    PyObject *rows_obj, *out_obj;
    Py_ssize_t a, b;
    if (!PyArg_ParseTuple(args, "OOnn", &rows_obj, &out_obj, &a, &b))
        return NULL;
    Py_buffer rv, ov;
    if (get_rows(rows_obj, &rv, 0) < 0)
        return NULL;
    if (get_rows(out_obj, &ov, 1) < 0) {
        PyBuffer_Release(&rv);
        return NULL;
    }
    PyObject *result = NULL;
    const Py_ssize_t nq = rv.shape[0], n = rv.shape[1], w = a + b + 1;
    if (ov.shape[0] != nq || ov.shape[1] != n || a < 0 || b < 0) {
        PyErr_SetString(PyExc_ValueError, "enhance_f32: rows and out differ in shape, or a window is negative");
        goto done;
    }
    int finite = 1;
    if (nq > 0 && n > 0) {
        double *work = malloc(sizeof(double) * (size_t)(3 * n + 2 * (n + w + 1)));
        if (work == NULL) {
            PyErr_NoMemory();
            goto done;
        }
        double *inv_count = work, *inv_dof = work + n, *x = work + 2 * n, *c1 = x + n, *c2 = c1 + (n + w + 1);
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t i = 0; i < n; i++) {
            const Py_ssize_t hi = i + b + 1 < n ? i + b + 1 : n, lo = i - a > 0 ? i - a : 0;
            const double count = (double)(hi - lo);
            inv_count[i] = 1.0 / count;
            inv_dof[i] = 1.0 / (count - 1 > 1 ? count - 1 : 1);
        }
        for (Py_ssize_t q = 0; q < nq && finite; q++)
            finite = enhance_row((const float *)((const char *)rv.buf + q * rv.strides[0]),
                                 (float *)((char *)ov.buf + q * ov.strides[0]), n, a, w, x, c1, c2, inv_count,
                                 inv_dof);
        Py_END_ALLOW_THREADS
        free(work);
    }
    result = PyBool_FromLong(finite);
done:
    PyBuffer_Release(&rv);
    PyBuffer_Release(&ov);
    return result;
}

static PyMethodDef methods[] = {
    {"enhance_f32", enhance_f32, METH_VARARGS, "enhance_f32(rows, out, a, b) -> all finite"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_enhance", "SeqSLAM contrast enhancement.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__enhance(void) { return PyModule_Create(&module); }
