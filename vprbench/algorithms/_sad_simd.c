/* Exact sums of absolute differences between uint8 rows: vpsadbw with register blocking.
 *
 * sad_u8(query, reference, out, n_query, n_ref, n_pixels, kernel[, j0, j1, mean]) fills, for the
 * references j0 <= j < j1 (default: all), out[i * n_ref + j] with s = sum_k |query[i, k] -
 * reference[j, k]|: the int32 s when mean is 0 (the caller keeps n_pixels * 255 within int32), or
 * the float32 mean (float)s / (float)n_pixels when mean is 1 (one correctly rounded division of
 * the int32 sum converted to float32: what NumPy's float32 divide of the int32 sums gives).
 * query and reference are C-contiguous uint8 buffers, out a writable C-contiguous 4-byte buffer of
 * n_query x n_ref. kernel is "avx2" or "avx512bw"; features() lists those this CPU (and its OS) can
 * run. Callers split the work over threads by query rows or by reference ranges (j0, j1).
 *
 * Register blocking: four query rows against two reference rows with AVX2 (eight accumulators: six
 * loads serve eight vpsadbw), against four with AVX-512 (32 registers: sixteen accumulators, eight
 * loads for sixteen vpsadbw). References go in blocks of a quarter of the L2 cache (512 KiB, 256
 * rows of 2 048 bytes, on a 2 MiB L2; 128 KiB on a 512 KiB one) so a block stays in L2 while every
 * query quadruple passes over it, and the next block is prefetched into L2 meanwhile.
 * Loads are unaligned; rows on 64-byte boundaries (vprbench.algorithms.sad.aligned_rows) never
 * split a load over two cache lines. The GIL is released during the loop, so Python threads can
 * split the work. Functions carry their own target attribute: the module
 * builds with the compiler's default flags and loads on any x86-64 CPU; on other architectures it
 * builds with no kernel and vprbench uses OpenCV.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>
#include <unistd.h>

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#define VPR_X86 1
#include <immintrin.h>
#endif

/* bytes of references per block: a quarter of L2 (the block, the next one prefetched, and room
 * for query rows); set at import from the CPU's L2 size, 1 MiB assumed where it is unknown */
static Py_ssize_t ref_block_bytes = (1 << 20) / 4;
#define PREFETCH_L2(p) __builtin_prefetch((p), 0, 2)

static int64_t sad_tail(const uint8_t *a, const uint8_t *b, Py_ssize_t from, Py_ssize_t to)
{
    int64_t s = 0;
    for (Py_ssize_t k = from; k < to; k++)
        s += a[k] > b[k] ? a[k] - b[k] : b[k] - a[k];
    return s;
}

#ifdef VPR_X86

/* The four sums of the 64-bit lanes of v0..v3, in one vector: two rounds of shuffles and adds
 * instead of four separate reductions. */
__attribute__((target("avx2"))) static inline __m256i hsum4_256(__m256i v0, __m256i v1, __m256i v2, __m256i v3)
{
    const __m256i t0 = _mm256_add_epi64(_mm256_unpacklo_epi64(v0, v1), _mm256_unpackhi_epi64(v0, v1));
    const __m256i t1 = _mm256_add_epi64(_mm256_unpacklo_epi64(v2, v3), _mm256_unpackhi_epi64(v2, v3));
    return _mm256_add_epi64(_mm256_permute2x128_si256(t0, t1, 0x20), _mm256_permute2x128_si256(t0, t1, 0x31));
}

#define LOAD256(p) _mm256_loadu_si256((const __m256i *)(p))
#define LOAD512(p) _mm512_loadu_si512((const void *)(p))

/* AVX2: the sums of the four query rows qr[0..3] against the two reference rows rr[0], rr[1] (eight
 * accumulators, six loads for eight vpsadbw) over the first `vec` bytes (a multiple of 32) plus
 * the scalar tail, into s[a][0..1]. */
__attribute__((target("avx2"))) static void block_avx2(const uint8_t *const qr[4], const uint8_t *const rr[4],
                                                       Py_ssize_t vec, Py_ssize_t np_, int64_t s[4][4])
{
    __m256i acc[4][2];
    for (int a = 0; a < 4; a++)
        acc[a][0] = acc[a][1] = _mm256_setzero_si256();
    for (Py_ssize_t k = 0; k < vec; k += 32) {
        const __m256i x = LOAD256(rr[0] + k), y = LOAD256(rr[1] + k);
        for (int a = 0; a < 4; a++) {
            const __m256i v = LOAD256(qr[a] + k);
            acc[a][0] = _mm256_add_epi64(acc[a][0], _mm256_sad_epu8(v, x));
            acc[a][1] = _mm256_add_epi64(acc[a][1], _mm256_sad_epu8(v, y));
        }
    }
    for (int b = 0; b < 2; b++) {
        int64_t t[4];
        _mm256_storeu_si256((__m256i *)t, hsum4_256(acc[0][b], acc[1][b], acc[2][b], acc[3][b]));
        for (int a = 0; a < 4; a++)
            s[a][b] = t[a];
    }
    if (vec < np_)
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 2; b++)
                s[a][b] += sad_tail(qr[a], rr[b], vec, np_);
}

/* AVX-512 has 32 registers: four query rows against four reference rows, sixteen accumulators,
 * eight loads for sixteen vpsadbw. */
__attribute__((target("avx512f,avx512bw"))) static void block_avx512(const uint8_t *const qr[4],
                                                                     const uint8_t *const rr[4],
                                                                     Py_ssize_t vec, Py_ssize_t np_,
                                                                     int64_t s[4][4])
{
    __m512i acc[4][4];
    for (int a = 0; a < 4; a++)
        for (int b = 0; b < 4; b++)
            acc[a][b] = _mm512_setzero_si512();
    for (Py_ssize_t k = 0; k < vec; k += 64) {
        __m512i x[4];
        for (int b = 0; b < 4; b++)
            x[b] = LOAD512(rr[b] + k);
        for (int a = 0; a < 4; a++) {
            const __m512i v = LOAD512(qr[a] + k);
            for (int b = 0; b < 4; b++)
                acc[a][b] = _mm512_add_epi64(acc[a][b], _mm512_sad_epu8(v, x[b]));
        }
    }
    for (int a = 0; a < 4; a++) {
        __m256i h[4];
        for (int b = 0; b < 4; b++)
            h[b] = _mm256_add_epi64(_mm512_castsi512_si256(acc[a][b]), _mm512_extracti64x4_epi64(acc[a][b], 1));
        _mm256_storeu_si256((__m256i *)s[a], hsum4_256(h[0], h[1], h[2], h[3]));
    }
    if (vec < np_)
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++)
                s[a][b] += sad_tail(qr[a], rr[b], vec, np_);
}

typedef void (*block_fn)(const uint8_t *const[4], const uint8_t *const[4], Py_ssize_t, Py_ssize_t,
                         int64_t[4][4]);

/* Query rows in fours, references in groups of nrb (2 or 4, what `block` takes) within blocks of
 * ref_block_bytes; a short last group repeats its first row and keeps only the sums of real rows. out
 * has rows of ld entries; r and out point at the first reference and column of the range. */
static void sad_blocked(block_fn block, Py_ssize_t width, Py_ssize_t nrb, const uint8_t *q, const uint8_t *r,
                        void *out, Py_ssize_t ld, int mean, Py_ssize_t nq, Py_ssize_t nr, Py_ssize_t np_)
{
    const Py_ssize_t vec = np_ / width * width;
    const float divisor = (float)np_;
    int32_t *sums = (int32_t *)out;
    float *means = (float *)out;
    int64_t s[4][4];
    Py_ssize_t rb = ref_block_bytes / (np_ > 0 ? np_ : 1) / 4 * 4; /* references per block */
    if (rb < 16)
        rb = 16;
    if (nq == 0)
        return;
    for (Py_ssize_t jb = 0; jb < nr; jb += rb) {
        const Py_ssize_t je = jb + rb < nr ? jb + rb : nr;
        /* the next block of references comes into L2 a few lines per block call while this one
         * is in use, instead of all at once from memory when the first quadruple reaches it */
        const char *pf = (const char *)(r + je * np_);
        const char *pf_end = (const char *)(r + (je + rb < nr ? je + rb : nr) * np_);
        const Py_ssize_t calls = ((nq + 3) / 4) * ((je - jb + nrb - 1) / nrb);
        const Py_ssize_t pf_step = ((pf_end - pf) / 64 + calls - 1) / calls * 64;
        for (Py_ssize_t i = 0; i < nq; i += 4) {
            const Py_ssize_t ni = nq - i < 4 ? nq - i : 4;
            const uint8_t *qr[4], *rr[4];
            for (Py_ssize_t a = 0; a < 4; a++)
                qr[a] = q + (i + (a < ni ? a : 0)) * np_;
            for (Py_ssize_t j = jb; j < je; j += nrb) {
                const Py_ssize_t nj = je - j < nrb ? je - j : nrb;
                for (Py_ssize_t b = 0; b < 4; b++)
                    rr[b] = r + (j + (b < nj ? b : 0)) * np_;
                block(qr, rr, vec, np_, s);
                for (const char *end = pf + pf_step; pf < end && pf < pf_end; pf += 64)
                    PREFETCH_L2(pf);
                for (Py_ssize_t a = 0; a < ni; a++)
                    for (Py_ssize_t b = 0; b < nj; b++) {
                        const int32_t v = (int32_t)s[a][b];
                        if (mean)
                            means[(i + a) * ld + j + b] = (float)v / divisor;
                        else
                            sums[(i + a) * ld + j + b] = v;
                    }
            }
        }
    }
}

static int has_avx2(void) { return __builtin_cpu_supports("avx2"); }
static int has_avx512bw(void) { return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw"); }

#else

static int has_avx2(void) { return 0; }
static int has_avx512bw(void) { return 0; }

#endif

static int append_name(PyObject *list, const char *name)
{
    PyObject *item = PyUnicode_FromString(name);
    if (item == NULL)
        return -1;
    int rc = PyList_Append(list, item);
    Py_DECREF(item);
    return rc;
}

static PyObject *features(PyObject *self, PyObject *noargs)
{
    PyObject *out = PyList_New(0);
    if (out == NULL)
        return NULL;
    if ((has_avx512bw() && append_name(out, "avx512bw") < 0) || (has_avx2() && append_name(out, "avx2") < 0)) {
        Py_DECREF(out);
        return NULL;
    }
    return out;
}

static PyObject *sad_u8(PyObject *self, PyObject *args)
{
    Py_buffer qb, rb, ob;
    Py_ssize_t nq, nr, np_, j0 = 0, j1 = -1;
    int mean = 0;
    const char *kernel;
    if (!PyArg_ParseTuple(args, "y*y*w*nnns|nnp", &qb, &rb, &ob, &nq, &nr, &np_, &kernel, &j0, &j1, &mean))
        return NULL;
    if (j1 < 0)
        j1 = nr;
    PyObject *result = NULL;
    int which = strcmp(kernel, "avx512bw") == 0 ? 2 : strcmp(kernel, "avx2") == 0 ? 1 : 0;
    if (nq < 0 || nr < 0 || np_ < 0 || qb.len != nq * np_ || rb.len != nr * np_ ||
        ob.len != nq * nr * (Py_ssize_t)sizeof(int32_t)) {
        PyErr_SetString(PyExc_ValueError, "sad_u8: buffer sizes do not match n_query, n_ref, n_pixels");
        goto done;
    }
    if (j0 < 0 || j0 > j1 || j1 > nr) {
        PyErr_SetString(PyExc_ValueError, "sad_u8: the reference range j0..j1 is not within 0..n_ref");
        goto done;
    }
    if (np_ > INT32_MAX / 255) {
        PyErr_SetString(PyExc_ValueError, "sad_u8: n_pixels too large for int32 sums");
        goto done;
    }
    if (which == 0 || (which == 2 && !has_avx512bw()) || (which == 1 && !has_avx2())) {
        PyErr_Format(PyExc_ValueError, "sad_u8: kernel %s is not available on this CPU", kernel);
        goto done;
    }
#ifdef VPR_X86
    Py_BEGIN_ALLOW_THREADS
    sad_blocked(which == 2 ? block_avx512 : block_avx2, which == 2 ? 64 : 32, which == 2 ? 4 : 2, (const uint8_t *)qb.buf,
                (const uint8_t *)rb.buf + j0 * np_, (int32_t *)ob.buf + j0, nr, mean, nq, j1 - j0, np_);
    Py_END_ALLOW_THREADS
#endif
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&qb);
    PyBuffer_Release(&rb);
    PyBuffer_Release(&ob);
    return result;
}

static PyMethodDef methods[] = {
    {"sad_u8", sad_u8, METH_VARARGS,
     "sad_u8(query, reference, out, n_query, n_ref, n_pixels, kernel[, j0, j1, mean])"},
    {"features", features, METH_NOARGS, "Kernels this CPU can run, fastest first."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sad_simd", "Exact uint8 SAD kernels.", -1, methods};

PyMODINIT_FUNC PyInit__sad_simd(void)
{
#ifdef VPR_X86
    __builtin_cpu_init();
#endif
#ifdef _SC_LEVEL2_CACHE_SIZE
    const long l2 = sysconf(_SC_LEVEL2_CACHE_SIZE);
    if (l2 >= 64 * 1024 && l2 <= 64L * 1024 * 1024)
        ref_block_bytes = l2 / 4;
#endif
    return PyModule_Create(&module);
}
