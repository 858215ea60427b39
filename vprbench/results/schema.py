"""Versions of the files vprbench writes, and the one shape of its report JSONs.

``SCHEMA_VERSION`` is written into ``config.json``, ``metrics.json``, ``summary.csv`` (a column)
and every JSON under ``reports/``. It goes up when a field changes meaning or is removed; adding
a field keeps it. A report JSON is always ``{"schema_version", "report", "command", "machine",
"results", "notes"}``: ``report`` names what it is, ``results`` holds its rows or tables.
"""

from __future__ import annotations

from typing import Any

SCHEMA_VERSION = 1


def report_document(
    report: str,
    command: str,
    results: Any,
    machine: dict[str, Any] | None = None,
    notes: list[str] | None = None,
) -> dict[str, Any]:
    """A report JSON in the common shape."""
    return {
        "schema_version": SCHEMA_VERSION,
        "report": report,
        "command": command,
        "machine": machine or {},
        "results": results,
        "notes": list(notes or []),
    }
