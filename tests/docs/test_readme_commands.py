"""Every README command, run in the order the README gives them, in a scratch copy of the repository.

The README's ``sh`` fences are read top to bottom; each command (backslash continuations joined, ``#``
comments dropped, ``NAME=value`` lines kept for the commands after them) runs with bash in a scratch
folder that holds copies of ``benchmarks/``, ``docs/`` and ``examples/`` and ``../shared/data``. A
fence is marked by an HTML comment on the line just above it (invisible on GitHub):

* ``<!-- docs-test: skip REASON -->`` -- not runnable commands (a synopsis with placeholders, ``make``
  targets that build the environment, datasets this repository does not ship, a Dask cluster);
* ``<!-- docs-test: slow REASON -->`` -- runs only with ``VPRBENCH_DOCS_SLOW=1`` (the full results
  and robustness tables: tens of minutes on two cores), so that CI stays bounded.

``VPRBENCH_DOCS_LINES=FIRST-LAST`` runs only the commands on those README lines.

Without the real data (``VPRBENCH_SHARED_DATA``), the commands that need it, and those that read what
they would have written, are skipped. The numbers the README prints beside its commands are checked
against what the commands print. The whole test is marked ``docs`` (``pytest -m "not docs"`` leaves it
out).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from helpers import REPO, SHARED_DATA

README = REPO / "README.md"
MARKER = re.compile(r"<!--\s*docs-test:\s*(skip|slow)\b\s*(.*?)\s*-->")
SLOW = os.environ.get("VPRBENCH_DOCS_SLOW") == "1"
#: ``FIRST-LAST``: run only the commands on these README lines (while working on one section)
LINES = os.environ.get("VPRBENCH_DOCS_LINES", "")


@dataclass
class Command:
    line: int  # README line of its first line
    text: str
    mark: str | None  # skip, slow or None


def readme_commands(text: str) -> list[Command]:
    """The commands of every ``sh`` fence in order, with the marker of their fence."""
    lines = text.splitlines()
    out: list[Command] = []
    i = 0
    while i < len(lines):
        if lines[i].strip() != "```sh":
            i += 1
            continue
        above = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        m = MARKER.search(above)
        mark = m[1] if m else None
        i += 1
        pending, start = "", 0
        while i < len(lines) and lines[i].strip() != "```":
            raw = lines[i]
            if not pending:
                start = i + 1
            body = re.sub(r"(^|\s)#\s.*$", "", raw).rstrip()
            body = body.lstrip() if pending else body
            if body.endswith("\\"):
                pending += body[:-1].rstrip() + " "
            else:
                full = (pending + body).strip()
                pending = ""
                if full:
                    out.append(Command(start, full, mark))
            i += 1
        i += 1
    return out


def test_readme_commands_parse_and_marks() -> None:
    text = "intro\n<!-- docs-test: skip synopsis -->\n```sh\nvprbench run \\\n  --x 1   # note\n```\n" + (
        "```sh\nA=1\nvprbench report $A   # 2 rows\n```\n"
    )
    got = readme_commands(text)
    assert [(c.text, c.mark, c.line) for c in got] == [
        ("vprbench run --x 1", "skip", 4),
        ("A=1", None, 8),
        ("vprbench report $A", None, 9),
    ]


def _needs_data(cmd: str) -> bool:
    return "shared/data" in cmd or "$GP" in cmd


def _outputs(cmd: str) -> list[str]:
    return re.findall(r"--output\s+(\S+)", cmd)


def _scratch(tmp: Path) -> Path:
    """A folder laid out like a checkout beside ``shared/data``: the README's relative paths work."""
    work = tmp / "repo"
    work.mkdir()
    for name in ("benchmarks", "docs", "examples"):
        shutil.copytree(REPO / name, work / name)
    (tmp / "shared").mkdir()
    if SHARED_DATA.is_dir():
        (tmp / "shared" / "data").symlink_to(SHARED_DATA.resolve())
    return work


def _run(cmd: str, env_lines: list[str], cwd: Path, env: dict) -> subprocess.CompletedProcess:
    script = "set -euo pipefail\n" + "\n".join(env_lines) + "\n" + cmd + "\n"
    return subprocess.run(
        ["bash", "-c", script], cwd=cwd, env=env, capture_output=True, text=True, timeout=1200
    )


def _table_rows(text: str, after: str) -> list[dict[str, str]]:
    """The markdown table that follows the line containing ``after`` in ``text``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if after in line)
    block: list[str] = []
    for line in lines[start + 1 :]:
        if line.startswith("|"):
            block.append(line)
        elif block:
            break
    head = [c.strip() for c in block[0].strip("|").split("|")]
    return [dict(zip(head, (c.strip() for c in row.strip("|").split("|")))) for row in block[2:]]


@pytest.mark.subprocess
@pytest.mark.docs
def test_every_readme_command_runs_in_order_and_prints_what_the_readme_says(tmp_path: Path) -> None:
    text = README.read_text()
    commands = readme_commands(text)
    work = _scratch(tmp_path)
    bindir = str(Path(sys.executable).parent)
    env = dict(os.environ, PATH=bindir + os.pathsep + os.environ.get("PATH", ""), COLUMNS="200")
    env.pop("VPRBENCH_SHARED_DATA", None)
    have_data = (SHARED_DATA / "gardens_point_walking" / "day_right").is_dir()
    env_lines: list[str] = []
    skipped_outputs: set[str] = set()
    ran: dict[str, subprocess.CompletedProcess] = {}
    first, _, last = LINES.partition("-")
    for cmd in commands:
        if cmd.mark == "skip" or (cmd.mark == "slow" and not SLOW):
            continue
        if LINES and not int(first) <= cmd.line <= int(last or first):
            continue
        if re.fullmatch(r"[A-Z_]+=\S.*", cmd.text):
            env_lines.append(cmd.text)
            continue
        if not have_data and (_needs_data(cmd.text) or any(o in cmd.text for o in skipped_outputs)):
            skipped_outputs.update(_outputs(cmd.text))
            continue
        done = _run(cmd.text, env_lines, work, env)
        assert done.returncode == 0, (
            f"README line {cmd.line}: {cmd.text}\n{done.stdout[-2000:]}{done.stderr[-3000:]}"
        )
        ran[cmd.text] = done
    assert ran, "no README command ran"

    # the numbers printed beside the commands
    mixed = next((k for k in ran if k.startswith("vprbench report out/gp out/gp-sad-gtfile ")), None)
    if mixed is not None:
        report = ran[mixed]
        claim = re.search(r"vprbench report out/gp out/gp-sad-gtfile .*#\s*(\d+) runs in (\d+) rows", text)
        assert claim, "the README says how many runs and rows the mixed report has"
        runs, rows = int(claim[1]), int(claim[2])
        shown = [line for line in report.stdout.splitlines() if line.startswith("| ") and "---" not in line]
        assert len(shown) - 1 == rows, report.stdout[-3000:]
        as_json = _run(f"{mixed} --format json", env_lines, work, env)
        assert len(json.loads(as_json.stdout)) == runs
    if have_data and (work / "out" / "gp").is_dir():
        readme_rows = _table_rows(text, "`vprbench report out/gp out/gp-sad-gtfile`")
        got = _run("vprbench report out/gp out/gp-sad-gtfile --format json", env_lines, work, env)
        actual = {(r["method"], r["kind"]): r for r in json.loads(got.stdout)}
        assert len(readme_rows) == len(actual)
        for row in readme_rows:
            real = actual[(row["method"], row["kind"])]
            for key, value in row.items():
                if re.fullmatch(r"-?[0-9]+\.[0-9]+", value):
                    assert f"{float(real[key]):.3f}" == value, (row["method"], row["kind"], key)
        # the Datasets section: the folder route scores as the README says
        said = re.search(r"auc_pr ([0-9.]+), recall@1 ([0-9.]+) with `sad`", text)
        gtfile = json.loads((work / "out" / "gp-sad-gtfile" / "metrics.json").read_text())
        assert said and f"{gtfile['auc_pr']:.4f}" == said[1] and f"{gtfile['recall_at_1']:.3f}" == said[2]
    if (work / "ref.npy").is_file():  # "writes ref.npy, query.npy (200 x 512)"
        import numpy as np

        shape = re.search(r"writes ref\.npy, query\.npy \((\d+) x (\d+)\)", text)
        assert shape and np.load(work / "ref.npy").shape == (int(shape[1]), int(shape[2]))
