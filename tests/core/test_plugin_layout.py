"""Discovery as a newcomer meets it: a file dropped into methods/ is found and tested; a third-party
package runs vprbench.run.testing on itself; a broken built-in fails loudly."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import pip_install_target

import vprbench.methods

NEW_METHOD = '''
"""A method written by a newcomer: nearest neighbour on mean grey level (for the layout test)."""

import numpy as np

from vprbench.algorithms.resize import Preprocess
from vprbench.api.method import MatchResult, Method
from vprbench.core.options import Option
from vprbench.core.registry import register_method


@register_method
class MeanGrey(Method):
    """Nearest neighbour on 8x4 grey thumbnails, L1 distance."""

    name = "scratch-mean-grey"
    summary = "8x4 grey thumbnails, L1 nearest neighbour"
    seeded = False
    options = {"size": Option(8, "thumbnail width", low=2, high=64)}

    def preprocess(self):
        return Preprocess(width=self.opts.size, height=self.opts.size // 2, interpolation="area")

    def extract(self, images, traverse, role):
        return images.reshape(len(images), -1).astype(np.float32)

    def match(self, ref, query):
        scores = -np.abs(query[:, None, :] - ref[None, :, :]).sum(axis=2)
        return MatchResult.from_scores(scores)
'''

RUN_CHECKS = """
import json, sys
import vprbench.methods
vprbench.methods.__path__[:] = [sys.argv[1]]
from vprbench.core.registry import list_methods
from vprbench.run.testing import run_checks
names = list_methods()
results = run_checks([sys.argv[2]]) if sys.argv[2] in names else []
print(json.dumps({"names": names, "failed": [[r.check, r.error] for r in results if not r.passed],
                  "n": len(results)}))
"""


def _scratch_methods(tmp_path: Path) -> Path:
    scratch = tmp_path / "methods"
    shutil.copytree(Path(vprbench.methods.__path__[0]), scratch, ignore=shutil.ignore_patterns("__pycache__"))
    return scratch


def _python(code: str, *args: str, env: dict | None = None, cwd: Path | None = None):
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        cwd=cwd,
        timeout=600,
    )


@pytest.mark.subprocess
def test_a_file_dropped_into_methods_is_registered_and_passes_conformance(tmp_path):
    scratch = _scratch_methods(tmp_path)
    (scratch / "mean_grey.py").write_text(NEW_METHOD)
    proc = _python(RUN_CHECKS, str(scratch), "scratch-mean-grey")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "scratch-mean-grey" in out["names"] and "sad" in out["names"]
    assert out["n"] >= 5 and out["failed"] == []


@pytest.mark.subprocess
def test_a_broken_builtin_fails_loudly(tmp_path):
    scratch = _scratch_methods(tmp_path)
    (scratch / "broken_method.py").write_text("raise ImportError('a bug in a built-in method')\n")
    proc = _python(RUN_CHECKS, str(scratch), "sad")
    assert proc.returncode != 0
    assert "built-in method plugins failed to load" in proc.stderr and "a bug in a built-in" in proc.stderr


@pytest.mark.subprocess
def test_a_third_party_package_runs_the_conformance_suite_on_itself(tmp_path):
    pytest.importorskip("setuptools", reason="installing the plugin package needs setuptools")
    pkg = tmp_path / "toyplug"
    (pkg / "toyplug").mkdir(parents=True)
    (pkg / "tests").mkdir()
    (pkg / "pyproject.toml").write_text(
        textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=61"]
        build-backend = "setuptools.build_meta"

        [project]
        name = "toyplug"
        version = "0.0.1"

        [project.entry-points."vprbench.methods"]
        toy = "toyplug"

        [tool.setuptools]
        packages = ["toyplug"]
    """)
    )
    (pkg / "toyplug" / "__init__.py").write_text(NEW_METHOD.replace("scratch-mean-grey", "toy-mean-grey"))
    (pkg / "tests" / "test_toy.py").write_text(
        textwrap.dedent("""
        from vprbench.core.registry import list_methods
        from vprbench.run.testing import conformance_test

        def test_found_through_its_entry_point():
            assert "toy-mean-grey" in list_methods()

        test_conformance = conformance_test(methods=["toy-mean-grey"])
    """)
    )
    site = tmp_path / "site"
    install = pip_install_target(pkg, site)
    assert install.returncode == 0, install.stderr
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(pkg / "tests")],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "6 passed" in proc.stdout  # the entry-point test and the five method checks
