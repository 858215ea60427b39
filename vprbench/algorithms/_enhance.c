/* SeqSLAM's local contrast enhancement of float32 difference rows, one pass per row, and its
 * sequence search (search_f32, below).
 *
 * enhance_f32(rows, out, a, b) writes out[q, i] = (x_i - mean) / std over the window
 * i - a .. i + b (clipped) of x = rows[q, :] - rows[q, 0], as float32. It performs the float64
 * operations of vprbench.api.seqsearch.enhance's NumPy code in the same order (sequential
 * prefix sums of x and x*x, window sums as differences of prefix sums, the same zero-spread rule),
 * so the results are bit-identical; build without FMA contraction (-ffp-contract=off) to keep it
 * so. rows and out are 2-D float32 arrays of the same shape whose rows are contiguous (any row
 * stride). Returns False, leaving out unspecified, when rows hold NaN or inf. The GIL is released.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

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

/* ---- sequence search ------------------------------------------------------------------------ */

#define TILE 512

/* out[r, c] = min over trajectories t of sum_k buf[rows[k] + r, pad_lo + c + dr[t, k]], the terms
 * added in k order (as the NumPy prefix tree adds them, so the float32 sums are the same). */
#if defined(__GNUC__) && defined(__x86_64__)
__attribute__((target_clones("avx2", "default")))
#endif
static void search_rows(const float *buf, Py_ssize_t ld_buf, const long long *rows, const long long *dr,
                        Py_ssize_t n_traj, Py_ssize_t n_terms, float *out, Py_ssize_t ld_out, Py_ssize_t n_out,
                        Py_ssize_t n_ref, Py_ssize_t pad_lo)
{
    float acc[TILE], best[TILE];
    for (Py_ssize_t r = 0; r < n_out; r++) {
        for (Py_ssize_t c0 = 0; c0 < n_ref; c0 += TILE) {
            const Py_ssize_t len = n_ref - c0 < TILE ? n_ref - c0 : TILE;
            for (Py_ssize_t c = 0; c < len; c++)
                best[c] = INFINITY;
            for (Py_ssize_t t = 0; t < n_traj; t++) {
                const long long *d = dr + t * n_terms;
                const float *p = buf + (rows[0] + r) * ld_buf + pad_lo + c0 + d[0];
                for (Py_ssize_t c = 0; c < len; c++)
                    acc[c] = p[c];
                for (Py_ssize_t k = 1; k < n_terms; k++) {
                    p = buf + (rows[k] + r) * ld_buf + pad_lo + c0 + d[k];
                    for (Py_ssize_t c = 0; c < len; c++)
                        acc[c] += p[c];
                }
                for (Py_ssize_t c = 0; c < len; c++)
                    best[c] = acc[c] < best[c] ? acc[c] : best[c];
            }
            memcpy(out + r * ld_out + c0, best, sizeof(float) * (size_t)len);
        }
    }
}

static PyObject *search_f32(PyObject *self, PyObject *args)
{
    PyObject *buf_obj, *rows_obj, *dr_obj, *out_obj;
    Py_ssize_t pad_lo;
    if (!PyArg_ParseTuple(args, "OOOOn", &buf_obj, &rows_obj, &dr_obj, &out_obj, &pad_lo))
        return NULL;
    Py_buffer bv, rv, dv, ov;
    if (get_rows(buf_obj, &bv, 0) < 0)
        return NULL;
    if (get_rows(out_obj, &ov, 1) < 0) {
        PyBuffer_Release(&bv);
        return NULL;
    }
    if (PyObject_GetBuffer(rows_obj, &rv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyBuffer_Release(&bv);
        PyBuffer_Release(&ov);
        return NULL;
    }
    if (PyObject_GetBuffer(dr_obj, &dv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyBuffer_Release(&bv);
        PyBuffer_Release(&ov);
        PyBuffer_Release(&rv);
        return NULL;
    }
    PyObject *result = NULL;
    const Py_ssize_t n_terms = rv.ndim == 1 ? rv.shape[0] : -1;
    const Py_ssize_t n_traj = dv.ndim == 2 ? dv.shape[0] : -1;
    const Py_ssize_t n_out = ov.shape[0], n_ref = ov.shape[1], ld_buf = bv.strides[0] / 4;
    if (rv.itemsize != 8 || dv.itemsize != 8 || n_terms < 1 || n_traj < 1 || dv.shape[1] != n_terms) {
        PyErr_SetString(PyExc_ValueError, "search_f32: rows (n_terms,) and dr (n_traj, n_terms) must be int64");
        goto done;
    }
    const long long *rows = (const long long *)rv.buf, *dr = (const long long *)dv.buf;
    for (Py_ssize_t k = 0; k < n_terms; k++) {  /* every read stays inside buf */
        Py_ssize_t lo = PY_SSIZE_T_MAX, hi = PY_SSIZE_T_MIN;
        for (Py_ssize_t t = 0; t < n_traj; t++) {
            const Py_ssize_t d = (Py_ssize_t)dr[t * n_terms + k];
            lo = d < lo ? d : lo;
            hi = d > hi ? d : hi;
        }
        if (rows[k] < 0 || (n_out > 0 && rows[k] + n_out > bv.shape[0]) || pad_lo + lo < 0 ||
            pad_lo + hi + n_ref > bv.shape[1]) {
            PyErr_SetString(PyExc_ValueError, "search_f32: a trajectory reads outside the buffer");
            goto done;
        }
    }
    Py_BEGIN_ALLOW_THREADS
    search_rows((const float *)bv.buf, ld_buf, rows, dr, n_traj, n_terms, (float *)ov.buf, ov.strides[0] / 4,
                n_out, n_ref, pad_lo);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&bv);
    PyBuffer_Release(&ov);
    PyBuffer_Release(&rv);
    PyBuffer_Release(&dv);
    return result;
}

static PyMethodDef methods[] = {
    {"enhance_f32", enhance_f32, METH_VARARGS, "enhance_f32(rows, out, a, b) -> all finite"},
    {"search_f32", search_f32, METH_VARARGS, "search_f32(buf, rows, dr, out, pad_lo): sequence scores"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_enhance", "SeqSLAM contrast enhancement and sequence search.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__enhance(void) { return PyModule_Create(&module); }
