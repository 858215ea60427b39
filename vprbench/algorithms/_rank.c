/* The k highest scores per row of a float32 matrix, highest first, ties to the lower index: the
 * first k columns of np.argsort(-scores, axis=1, kind="stable") (vprbench.api.method.top_k).
 *
 * top_k_f32(scores, out) fills out ((n_query, k) int64, contiguous) from scores ((n_query, n_ref)
 * float32, contiguous), -1 past n_ref. One pass per row keeps the k best in order; a score enters
 * only when it beats the k-th strictly, and is placed after every kept score it does not beat, so
 * an equal score never passes an earlier index. Returns False, leaving out unspecified, when a
 * row holds NaN (whose place in the NumPy order this does not model). The GIL is released.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

static int top_row(const float *row, Py_ssize_t n, Py_ssize_t k, float *val, int64_t *idx)
{
    Py_ssize_t held = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        const float v = row[i];
        if (v != v)
            return 0;
        if (held == k && !(v > val[k - 1]))
            continue;
        Py_ssize_t j = held < k ? held++ : k - 1;
        while (j > 0 && v > val[j - 1]) {
            val[j] = val[j - 1];
            idx[j] = idx[j - 1];
            j--;
        }
        val[j] = v;
        idx[j] = i;
    }
    for (Py_ssize_t j = held; j < k; j++)
        idx[j] = -1;
    return 1;
}

static PyObject *top_k_f32(PyObject *self, PyObject *args)
{
    PyObject *s_obj, *o_obj;
    if (!PyArg_ParseTuple(args, "OO", &s_obj, &o_obj))
        return NULL;
    Py_buffer sv, ov;
    if (PyObject_GetBuffer(s_obj, &sv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return NULL;
    if (PyObject_GetBuffer(o_obj, &ov, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0) {
        PyBuffer_Release(&sv);
        return NULL;
    }
    PyObject *result = NULL;
    if (sv.ndim != 2 || ov.ndim != 2 || sv.itemsize != 4 || sv.format == NULL || strcmp(sv.format, "f") != 0 ||
        ov.itemsize != 8 || ov.format == NULL || !(strcmp(ov.format, "l") == 0 || strcmp(ov.format, "q") == 0) ||
        ov.shape[0] != sv.shape[0] || ov.shape[1] < 1) {
        PyErr_SetString(PyExc_ValueError, "top_k_f32: expected 2-D float32 scores and int64 out with its rows");
        goto done;
    }
    const Py_ssize_t nq = sv.shape[0], n = sv.shape[1], k = ov.shape[1];
    float *val = PyMem_RawMalloc(sizeof(float) * (size_t)k);
    if (val == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    int ok = 1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t q = 0; q < nq && ok; q++)
        ok = top_row((const float *)sv.buf + q * n, n, k, val, (int64_t *)ov.buf + q * k);
    Py_END_ALLOW_THREADS
    PyMem_RawFree(val);
    result = PyBool_FromLong(ok);
done:
    PyBuffer_Release(&sv);
    PyBuffer_Release(&ov);
    return result;
}

static PyMethodDef methods[] = {
    {"top_k_f32", top_k_f32, METH_VARARGS, "The k highest float32 scores per row, ties to the lower index."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rank", "Exact top-k per row.", -1, methods};

PyMODINIT_FUNC PyInit__rank(void) { return PyModule_Create(&module); }
