"""The compiled SAD kernel: built where the CPU has AVX2, and bit-identical to OpenCV's sums."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vprbench.algorithms import sad
from vprbench.algorithms.mpf_processes import sad_process
from vprbench.algorithms.patchnorm import patch_normalise
from vprbench.core.errors import UserError

KERNELS = sad.compiled_kernels()
needs_kernel = pytest.mark.skipif(
    not KERNELS, reason="the compiled SAD kernel is not built or the CPU lacks AVX2"
)


def cpu_flags() -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def naive(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    return np.abs(q[:, None, :].astype(np.int64) - r[None, :, :].astype(np.int64)).sum(axis=2)


@pytest.mark.skipif("avx2" not in cpu_flags(), reason="the CPU has no AVX2 (OpenCV's kernel runs instead)")
def test_the_extension_is_built_on_an_avx2_cpu():
    """Fails where the build skipped the extension, so the fast kernel cannot vanish silently."""
    assert "avx2" in KERNELS, (
        "vprbench.algorithms._sad_simd is missing: rebuild with `pip install -e .` (gcc)"
    )
    if "avx512bw" in cpu_flags():
        assert "avx512bw" in KERNELS
    assert sad.sad_kernel() in ("avx2", "avx512bw") or "VPRBENCH_SAD_KERNEL" in __import__("os").environ


@needs_kernel
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize(
    "n_query, n_ref, n_pixels",
    [(1, 1, 1), (3, 2, 31), (4, 2, 32), (5, 3, 33), (9, 7, 63), (2, 5, 64), (7, 1, 65), (13, 300, 2048)]
    + [(6, 257, 2049), (1, 513, 96), (8, 4, 4095)],
)
def test_compiled_sums_equal_opencv_bit_for_bit(kernel, n_query, n_ref, n_pixels):
    rng = np.random.default_rng(n_query * 1000 + n_pixels)
    q = rng.integers(0, 256, (n_query, n_pixels), dtype=np.uint8)
    r = rng.integers(0, 256, (n_ref, n_pixels), dtype=np.uint8)
    q[0, :] = 255  # the extremes: |255 - 0| in every byte somewhere
    r[-1, :] = 0
    got = sad._sad_sums_u8(q, r, threads=3, kernel=kernel)
    assert got.dtype == np.int32
    np.testing.assert_array_equal(got, sad._sad_sums_u8(q, r, threads=1, kernel="opencv"))
    np.testing.assert_array_equal(got, naive(q, r))


@pytest.mark.slow
@needs_kernel
@pytest.mark.parametrize("kernel", KERNELS)
def test_threads_and_views_do_not_change_the_sums(kernel):
    rng = np.random.default_rng(7)
    q = rng.integers(0, 256, (301, 2 * 130), dtype=np.uint8)[:, ::2]  # a strided view
    r = rng.integers(0, 256, (700, 130), dtype=np.uint8)[::-1]  # negative strides
    one = sad._sad_sums_u8(q, r, threads=1, kernel=kernel)
    np.testing.assert_array_equal(one, sad._sad_sums_u8(q, r, threads=4, kernel=kernel))
    np.testing.assert_array_equal(one, naive(q, r))


@needs_kernel
@pytest.mark.parametrize("kernel", KERNELS)
def test_the_largest_int32_sum_is_exact(kernel):
    n = sad._INT32_PIXELS
    q = np.full((1, n), 255, dtype=np.uint8)
    r = np.zeros((2, n), dtype=np.uint8)
    r[1, -1] = 255
    got = sad._sad_sums_u8(q, r, kernel=kernel)
    assert got.tolist() == [[255 * n, 255 * (n - 1)]]


@needs_kernel
@pytest.mark.parametrize("kernel", KERNELS)
def test_sad_matrix_on_what_callers_pass_is_identical_to_opencv(kernel, monkeypatch):
    """Patch-normalised thumbnails (sad, seqslam, prior) and MPF's min-max thumbnails, as uint8."""
    rng = np.random.default_rng(3)
    grey = rng.integers(0, 256, (23, 48, 80), dtype=np.uint8)
    patchnorm = patch_normalise(grey[:, :32, :64], 8).reshape(23, -1)
    minmax = sad_process(grey, 64, 32, 8)
    assert patchnorm.dtype == minmax.dtype == np.uint8
    for x in (patchnorm, minmax):
        monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "opencv")
        want = sad.sad_matrix(x[:11], x, block=4)
        monkeypatch.setenv("VPRBENCH_SAD_KERNEL", kernel)
        got = sad.sad_matrix(x[:11], x, block=4)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got, sad.sad_matrix(x[:11].astype(np.float32), x.astype(np.float32)))


def test_the_kernel_variable_is_checked(monkeypatch):
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "sse9")
    with pytest.raises(UserError, match="expected auto or one of avx2, avx512bw, opencv"):
        sad.sad_kernel()
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "opencv")
    assert sad.sad_kernel() == "opencv"
    monkeypatch.setattr(sad, "_extension", lambda: None)
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "avx2")
    with pytest.raises(UserError, match="the extension is not built"):
        sad.sad_kernel()
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "auto")
    assert sad.sad_kernel() == "opencv"


@pytest.mark.slow
def test_info_and_config_name_the_kernel_and_opencv_gives_the_same_result(tmp_path, monkeypatch):
    import json

    from click.testing import CliRunner

    from vprbench.cli.main import cli

    runner = CliRunner()
    info = runner.invoke(cli, ["info", "sad", "--json"])
    assert info.exit_code == 0, info.output
    assert json.loads(info.output)["sad_kernel"] == sad.sad_kernel()
    folders = {}
    for kernel in dict.fromkeys([sad.sad_kernel(), "opencv"]):
        monkeypatch.setenv("VPRBENCH_SAD_KERNEL", kernel)
        folders[kernel] = tmp_path / kernel
        run = runner.invoke(
            cli, ["run", "--method", "sad", "--warmup", "0", "--output", str(folders[kernel])]
        )
        assert run.exit_code == 0, run.output
        config = json.loads((folders[kernel] / "config.json").read_text())
        assert config["provenance"]["sad_kernel"] == kernel
    first, *rest = folders.values()
    for other in rest:
        assert (first / "matches.csv").read_text() == (other / "matches.csv").read_text()
        np.testing.assert_array_equal(np.load(first / "similarity.npy"), np.load(other / "similarity.npy"))


def test_provenance_records_a_bad_kernel_variable_without_failing(monkeypatch):
    from vprbench.results.provenance import provenance

    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "sse9")
    assert provenance()["sad_kernel"].startswith("none (VPRBENCH_SAD_KERNEL='sse9'")
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", "opencv")
    assert provenance()["sad_kernel"] == "opencv"


@needs_kernel
@pytest.mark.parametrize("kernel", KERNELS)
def test_few_query_rows_split_the_references_over_threads_with_the_same_sums(kernel, monkeypatch):
    """A block of fewer rows than threads x _MIN_ROWS_PER_THREAD (SeqSLAM's at large N) is split by
    references; every thread count gives the same sums and means."""
    assert sad._parts(40, 5001, 2) == [(0, 40, 0, 2500), (0, 40, 2500, 5001)]
    assert sad._parts(300, 1001, 2) == [(0, 148, 0, 1001), (148, 300, 0, 1001)]
    assert sad._parts(9, 300, 2) == [(0, 9, 0, 300)]  # too little work to share
    assert sad._parts(1000, 300, 2) == [(0, 500, 0, 300), (500, 1000, 0, 300)]
    assert sad._parts(100, 2000, 3) == [(0, 100, 0, 666), (0, 100, 666, 1332), (0, 100, 1332, 2000)]
    rng = np.random.default_rng(11)
    q = rng.integers(0, 256, (40, 100), dtype=np.uint8)
    r = rng.integers(0, 256, (5001, 100), dtype=np.uint8)
    want = np.stack([naive(row[None], r)[0] for row in q])
    for threads in (1, 2, 3, 8):
        np.testing.assert_array_equal(sad._sad_sums_u8(q, r, threads=threads, kernel=kernel), want)
    mean = np.divide(want.astype(np.int32), np.float32(100), dtype=np.float32)
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", kernel)
    for threads in (1, 2, 3):
        np.testing.assert_array_equal(sad.sad_matrix(q, r, threads=threads), mean)


@needs_kernel
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("n_pixels", [1, 3, 100, 2048, 4095, 70_001, 300_007])
def test_means_written_by_the_kernel_equal_numpys_float32_divide_bit_for_bit(kernel, n_pixels, monkeypatch):
    """The kernel's float32 means are NumPy's float32 divide of its int32 sums, also where the sums
    exceed 2**24 and their float32 conversion rounds (300 007 pixels)."""
    rng = np.random.default_rng(n_pixels)
    q = rng.integers(0, 256, (5, n_pixels), dtype=np.uint8)
    r = rng.integers(0, 256, (7, n_pixels), dtype=np.uint8)
    q[0], r[0] = 255, 0
    sums = sad._sad_sums_u8(q, r, kernel=kernel)
    want = np.divide(sums, np.float32(n_pixels), dtype=np.float32)
    monkeypatch.setenv("VPRBENCH_SAD_KERNEL", kernel)
    got = sad.sad_matrix(q, r, block=2)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32))
    if n_pixels == 300_007:
        assert sums.max() > 2**24  # the conversion to float32 rounds here


def test_aligned_rows_start_on_a_cache_line_and_keep_the_values():
    base = np.arange(3 * 130 + 16, dtype=np.uint8)
    x = base[16:].reshape(3, 130)[:, 1:]  # a view that is neither aligned nor contiguous
    got = sad.aligned_rows(x)
    assert got.ctypes.data % 64 == 0 and got.flags.c_contiguous
    np.testing.assert_array_equal(got, x)
    assert sad.aligned_rows(got) is got
