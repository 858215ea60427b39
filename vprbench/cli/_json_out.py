"""``--json`` of run, compare, sweep and check: one schema-versioned JSON document on stdout.

The rows are those of ``vprbench report --format json`` on the folder just written (one object per
run, the same keys), so a script reads both the same way; ``written`` lists the paths.
"""

from __future__ import annotations

import json
import os
import sys
from contextlib import contextmanager, redirect_stdout
from pathlib import Path
from typing import Any, Iterable, Iterator

import click

#: the version of the documents below (a key removed or changed in meaning bumps it)
JSON_SCHEMA = 1


def document(command: str, **fields: Any) -> dict:
    """The envelope every ``--json`` document shares."""
    return {"schema": "vprbench-cli", "schema_version": JSON_SCHEMA, "command": command, **fields}


def folder_rows(folder: str | os.PathLike) -> list[dict]:
    """``report --format json`` of one result folder, as a list of row objects."""
    from vprbench.cli.report import collect
    from vprbench.reports.report import render_found

    return json.loads(render_found([collect(folder)], "json"))


def written(folder: str | os.PathLike) -> list[str]:
    """Every file under ``folder`` (its own paths, sorted), the marker included."""
    base = Path(folder)
    return sorted(str(p) for p in base.rglob("*") if p.is_file())


def emit(doc: dict) -> None:
    """Print ``doc`` on stdout as the only thing there."""
    from vprbench.core.output import _json_safe

    click.echo(json.dumps(_json_safe(doc), indent=2))


def result_document(command: str, folder: str | os.PathLike, extra: Iterable[tuple[str, Any]] = ()) -> dict:
    """The document of a command that wrote one result folder."""
    return document(
        command, output=str(folder), rows=folder_rows(folder), written=written(folder), **dict(extra)
    )


@contextmanager
def human_to_stderr(active: bool) -> Iterator[None]:
    """With ``--json``: everything printed for people inside the block goes to stderr."""
    if not active:
        yield
        return
    with redirect_stdout(sys.stderr):
        yield
