"""Where a result came from: vprbench's version and commit, the command line, versions, CPU, date.

vprbench's commit comes from the checkout it runs from when that checkout is vprbench itself (an
editable install or a run from the source tree); otherwise from the stamp that the build writes
into the installed package (``_build_commit.txt``, see ``setup.py``), or from pip's record of a
``git+`` install. A vprbench installed into a virtual environment that lies inside some other
git repository never reports that repository's commit.
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
import shlex
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, distribution, version
from pathlib import Path

from vprbench import __version__


def _pkg(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _git(folder: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _is_vprbench_checkout(top: Path, package: Path) -> bool:
    """True when ``top`` is a checkout of vprbench itself, holding this very package."""
    try:
        text = (top / "pyproject.toml").read_text()
    except OSError:
        return False
    return package.parent == top and 'name = "vprbench"' in text


def git_commit() -> str | None:
    """The commit of the vprbench checkout this code runs from (``-dirty`` if changed), if it is one."""
    package = Path(__file__).resolve().parents[1]  # vprbench/
    top = _git(package, "rev-parse", "--show-toplevel")
    if top is None or not _is_vprbench_checkout(Path(top).resolve(), package):
        return None
    commit = _git(package, "rev-parse", "HEAD")
    if commit is None:
        return None
    dirty = _git(package, "status", "--porcelain", "--untracked-files=no")
    return commit + ("-dirty" if dirty else "")


def installed_commit() -> str | None:
    """The commit an installed vprbench was built from: the build stamp, else pip's VCS record."""
    stamp = Path(__file__).resolve().parents[1] / "_build_commit.txt"
    try:
        text = stamp.read_text().strip()
        if text:
            return text
    except OSError:
        pass
    try:
        direct = distribution("vprbench").read_text("direct_url.json")
        return json.loads(direct).get("vcs_info", {}).get("commit_id") if direct else None
    except (PackageNotFoundError, ValueError, AttributeError):
        return None


def vprbench_source() -> dict:
    """``{"version", "commit", "commit_from"}``: vprbench's own version and where its commit came from."""
    commit, origin = git_commit(), "checkout"
    if commit is None:
        commit, origin = installed_commit(), "installed package"
    return {"version": __version__, "commit": commit, "commit_from": origin if commit else None}


def command_line() -> str:
    """The command that is running, as a shell line (``vprbench run ...``)."""
    argv = list(sys.argv)
    if argv and Path(argv[0]).name in ("vprbench", "__main__.py", "cli.py"):
        argv[0] = "vprbench"
    return shlex.join(argv)


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance() -> dict:
    """A dict for config.json and reports."""
    import os

    source = vprbench_source()
    return {
        "vprbench": source["version"],
        "git_commit": source["commit"],
        "commit_from": source["commit_from"],
        "command": command_line(),
        "working_directory": os.getcwd(),
        "python": platform.python_version(),
        "numpy": _pkg("numpy"),
        "torch": _pkg("torch"),
        "opencv": _pkg("opencv-python-headless") or _pkg("opencv-python"),
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "sad_kernel": _sad_kernel(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def _sad_kernel() -> str:
    """The exact uint8 SAD kernel runs use here (``avx2``, ``avx512bw`` or ``opencv``); a bad
    ``VPRBENCH_SAD_KERNEL`` is recorded as such (it stops only the methods that compute a SAD)."""
    from vprbench.algorithms.sad import sad_kernel
    from vprbench.core.errors import UserError

    try:
        return sad_kernel()
    except UserError as exc:
        return f"none ({exc})"
