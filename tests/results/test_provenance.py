"""Provenance is true: vprbench's own commit, never a foreign repository's; the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import REPO, pip_install_target

from vprbench.results import provenance


def _git(cwd: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(cwd), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


@pytest.mark.subprocess
def test_checkout_commit_when_run_from_the_source_tree():
    if not (REPO / ".git").exists():
        pytest.skip("not running from a git checkout of vprbench")
    source = provenance.vprbench_source()
    assert source["commit"].split("-")[0] == _git(REPO, "rev-parse", "HEAD")
    assert source["commit_from"] == "checkout"


@pytest.mark.subprocess
def test_installed_inside_a_foreign_git_repository_reports_vprbench_not_the_host(tmp_path):
    pytest.importorskip("setuptools", reason="building the package needs setuptools")
    if not (REPO / ".git").exists():
        pytest.skip("needs a git checkout of vprbench to build from")
    host = tmp_path / "host"
    host.mkdir()
    _git(host, "init", "-q")
    (host / "a.txt").write_text("x")
    _git(host, "add", "a.txt")
    subprocess.run(
        ["git", "-C", str(host), "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "host"],
        check=True,
    )
    host_commit = _git(host, "rev-parse", "HEAD")
    site = host / "site"
    install = pip_install_target(REPO, site)
    assert install.returncode == 0, install.stderr[-2000:]
    code = "import json, vprbench.results.provenance as p; print(json.dumps(p.provenance()))"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=host,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(site)},
    )
    assert out.returncode == 0, out.stderr
    prov = json.loads(out.stdout)
    assert prov["git_commit"] != host_commit and not str(prov["git_commit"]).startswith(host_commit)
    assert prov["git_commit"].split("-")[0] == _git(REPO, "rev-parse", "HEAD")
    assert prov["commit_from"] == "installed package"


def test_command_line_is_recorded(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/x/.venv/bin/vprbench", "run", "--output", "a b"])
    assert provenance.command_line() == "vprbench run --output 'a b'"
    assert provenance.provenance()["command"] == "vprbench run --output 'a b'"
