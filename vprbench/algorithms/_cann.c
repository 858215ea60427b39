/* FlyNet+CANN's filter over a whole query sequence in one call (vprbench.algorithms.cann).
 *
 * run_f64(scores, out, kernel, edge, velocity, inject, global_inhibition) filters the (n_query, N)
 * scores (float32 or float64, contiguous) into out ((n_query, N) float32, contiguous), starting
 * from an empty network. It performs the float64 operations of CANN.step's NumPy code in the same
 * order: NumPy's pairwise summation for the two sums, the shift-and-copy with the same fractional
 * split, the local weights as a sequential tap sum (local_weights), the same rectification rule
 * (NaN kept), so the results are bit-identical; build without FMA contraction (-ffp-contract=off)
 * to keep it so. kernel holds the 2r+1 taps (at most N), edge the N per-place gains. The GIL is released.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* numpy's pairwise sum of doubles (8 accumulators in blocks of up to 128, halves above) */
static double pairwise_sum(const double *a, Py_ssize_t n)
{
    if (n < 8) {
        double res = 0.0;
        for (Py_ssize_t i = 0; i < n; i++)
            res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        Py_ssize_t i;
        for (int j = 0; j < 8; j++)
            r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++)
                r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++)
            res += a[i];
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

/* np.maximum(x, 0.0): x where x >= 0 or x is NaN, else 0 */
static inline double relu(double x) { return (x >= 0.0 || isnan(x)) ? x : 0.0; }

/* activity shifted by s places (zeros shifted in), as _shift_int */
static inline double shifted(const double *a, Py_ssize_t n, long long s, Py_ssize_t i)
{
    const long long j = (long long)i - s;
    return (j >= 0 && j < (long long)n) ? a[j] : 0.0;
}

typedef struct {
    Py_ssize_t nq, n, taps;
    const char *scores;
    int f32;
    float *out;
    const double *kernel, *edge;
    double velocity, inject, gi;
} job_t;

static void run_all(const job_t *job, double *act, double *moved, double *pad)
{
    const Py_ssize_t n = job->n, r = (job->taps - 1) / 2;
    const long long lo = (long long)floor(job->velocity);
    const double frac = job->velocity - (double)lo, keep = 1.0 - frac;
    double kr[job->taps];
    for (Py_ssize_t m = 0; m < job->taps; m++)
        kr[m] = job->kernel[job->taps - 1 - m];
    memset(act, 0, sizeof(double) * (size_t)n);
    memset(pad, 0, sizeof(double) * (size_t)(n + 2 * r));
    double total = 0.0;
    for (Py_ssize_t t = 0; t < job->nq; t++) {
        if (total > 0 && job->gi > 0) {
            const double g = job->gi * job->inject * total / (double)n;
            for (Py_ssize_t i = 0; i < n; i++)
                act[i] = relu(act[i] - g);
        }
        const double *src = act;
        if (job->velocity != 0) {
            for (Py_ssize_t i = 0; i < n; i++)
                moved[i] = shifted(act, n, lo, i);
            if (frac > 0)
                for (Py_ssize_t i = 0; i < n; i++)
                    moved[i] = keep * moved[i] + frac * shifted(act, n, lo + 1, i);
            src = moved;
        }
        double *p = pad + r;
        if (job->f32) {
            const float *row = (const float *)job->scores + t * n;
            for (Py_ssize_t i = 0; i < n; i++)
                p[i] = src[i] + job->inject * (double)row[i];
        } else {
            const double *row = (const double *)job->scores + t * n;
            for (Py_ssize_t i = 0; i < n; i++)
                p[i] = src[i] + job->inject * row[i];
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            double s = pad[i] * kr[0];
            for (Py_ssize_t m = 1; m < job->taps; m++)
                s += pad[i + m] * kr[m];
            act[i] = relu(s * job->edge[i]);
        }
        total = pairwise_sum(act, n);
        float *o = job->out + t * n;
        if (total > 0) {
            for (Py_ssize_t i = 0; i < n; i++) {
                act[i] /= total;
                o[i] = (float)act[i];
            }
            total = pairwise_sum(act, n);
        } else {
            for (Py_ssize_t i = 0; i < n; i++)
                o[i] = (float)act[i];
        }
    }
}

static int get_array(PyObject *obj, Py_buffer *view, int ndim, int writable, const char *what)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    if (view->ndim != ndim || view->format == NULL || view->format[1] != '\0' ||
        !(view->format[0] == 'd' || (view->format[0] == 'f' && !(writable && ndim == 1)))) {
        PyErr_Format(PyExc_ValueError, "run_f64: %s must be a contiguous %d-D float array", what, ndim);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *run_f64(PyObject *self, PyObject *args)
{
    PyObject *s_obj, *o_obj, *k_obj, *e_obj;
    job_t job;
    PyObject *result = NULL;
    if (!PyArg_ParseTuple(args, "OOOOddd", &s_obj, &o_obj, &k_obj, &e_obj, &job.velocity, &job.inject, &job.gi))
        return NULL;
    Py_buffer sv, ov, kv, ev;
    if (get_array(s_obj, &sv, 2, 0, "scores") < 0)
        return NULL;
    if (get_array(o_obj, &ov, 2, 1, "out") < 0)
        goto fail_s;
    if (get_array(k_obj, &kv, 1, 0, "kernel") < 0)
        goto fail_o;
    if (get_array(e_obj, &ev, 1, 0, "edge") < 0)
        goto fail_k;
    job.nq = sv.shape[0];
    job.n = sv.shape[1];
    job.taps = kv.shape[0];
    if (ov.format[0] != 'f' || ov.shape[0] != job.nq || ov.shape[1] != job.n || kv.format[0] != 'd' ||
        ev.format[0] != 'd' || ev.shape[0] != job.n || job.taps % 2 != 1 || job.taps > job.n) {
        PyErr_SetString(PyExc_ValueError, "run_f64: out must be float32 like scores, kernel float64 with an odd "
                                          "count of taps up to N, edge float64 of N");
        goto done;
    }
    job.f32 = sv.format[0] == 'f';
    job.scores = sv.buf;
    job.out = ov.buf;
    job.kernel = kv.buf;
    job.edge = ev.buf;
    if (job.nq > 0 && job.n > 0) {
        double *work = malloc(sizeof(double) * (size_t)(3 * job.n + job.taps));
        if (work == NULL) {
            PyErr_NoMemory();
            goto done;
        }
        Py_BEGIN_ALLOW_THREADS
        run_all(&job, work, work + job.n, work + 2 * job.n);
        Py_END_ALLOW_THREADS
        free(work);
    }
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&ev);
fail_k:
    PyBuffer_Release(&kv);
fail_o:
    PyBuffer_Release(&ov);
fail_s:
    PyBuffer_Release(&sv);
    return result;
}

static PyMethodDef methods[] = {
    {"run_f64", run_f64, METH_VARARGS, "Filter (n_query, N) scores through the CANN into float32 out."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cann", "FlyNet+CANN's compiled filter.", -1, methods};

PyMODINIT_FUNC PyInit__cann(void) { return PyModule_Create(&module); }
