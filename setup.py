"""Build hook: stamp the commit of the source checkout into the built package.

An installed vprbench (``pip install .``) then records in every result the commit it was built
from (``vprbench/_build_commit.txt``, read by ``vprbench.results.provenance``). Editable installs run from
the checkout and read its commit directly, so they get no stamp.

It also builds the exact uint8 SAD kernel (``vprbench.algorithms._sad_simd``, AVX2 / AVX-512BW
chosen at run time) and SeqSLAM's contrast enhancement (``vprbench.algorithms._enhance``). The
extensions are optional: without a C compiler the install still succeeds, ``sad_matrix`` uses
OpenCV and the enhancement NumPy (``vprbench info sad`` says which kernel runs; the test suite
fails on an x86-64 CPU with AVX2 where they were not built).
"""

import subprocess
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


def source_commit() -> str:
    """HEAD of this checkout (with -dirty if changed), or '' when it is not a git checkout."""

    def git(*args: str) -> str:
        try:
            out = subprocess.run(["git", "-C", str(HERE), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return ""
        return out.stdout.strip() if out.returncode == 0 else ""

    if Path(git("rev-parse", "--show-toplevel") or "/nonexistent").resolve() != HERE:
        return ""
    commit = git("rev-parse", "HEAD")
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return commit + ("-dirty" if commit and dirty else "")


class BuildPyWithCommit(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        commit = source_commit()
        if commit:
            (Path(self.build_lib) / "vprbench" / "_build_commit.txt").write_text(commit + "\n")


SAD_KERNEL = Extension(
    "vprbench.algorithms._sad_simd",
    sources=["vprbench/algorithms/_sad_simd.c"],
    extra_compile_args=["-O3"],
    optional=True,
)
#: SeqSLAM's contrast enhancement in one pass per row (bit-identical to the NumPy code: no FMA)
ENHANCE_KERNEL = Extension(
    "vprbench.algorithms._enhance",
    sources=["vprbench/algorithms/_enhance.c"],
    extra_compile_args=["-O3", "-ffp-contract=off"],
    optional=True,
)

#: FlyNet+CANN's filter over a query sequence in one call (bit-identical to the NumPy code: no FMA)
CANN_KERNEL = Extension(
    "vprbench.algorithms._cann",
    sources=["vprbench/algorithms/_cann.c"],
    extra_compile_args=["-O3", "-ffp-contract=off"],
    optional=True,
)
#: the exact top-k per row of a float32 S in one pass (vprbench.api.method.top_k)
RANK_KERNEL = Extension(
    "vprbench.algorithms._rank",
    sources=["vprbench/algorithms/_rank.c"],
    extra_compile_args=["-O3"],
    optional=True,
)

setup(
    cmdclass={"build_py": BuildPyWithCommit},
    ext_modules=[SAD_KERNEL, ENHANCE_KERNEL, CANN_KERNEL, RANK_KERNEL],
)
