"""Schema checks of the files commands read back from result folders (``report``, ``inspect``, a
resumed sweep): the folder may come from someone else, so every field is checked for its type, range
and finiteness before it is used, and a damaged one is one line naming the file and the field.

- ``metrics.json``: ``method``/``dataset`` names; every metric a finite number in [0, 1] or null;
  counts whole numbers >= 0; ``timing``/``model`` objects whose read fields are finite numbers >= 0 (or null).
- a sweep cell's record (``cell`` in its ``.vprbench-result``; ``cell.json`` of an older cell):
  ``key`` text, ``status`` ok or failed, ``seed`` a whole number or null, ``method``/``pair``/
  ``parallel`` objects, ``not_counted``/``ignored`` lists of query indices.
- ``matches.csv``: the four columns, ``ref_index`` >= -1, ``correct`` 0 or 1, ``score`` a number.
- ``summary.csv``: its key columns, ``n`` >= 1, the statistics numbers (NaN only where undefined).
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

from vprbench.core.errors import UserError
from vprbench.core.metric_columns import keys_of

#: the shares in [0, 1] and the whole counts of metrics.json, from the declared metric columns
UNIT_METRICS = frozenset(keys_of("share"))
RECALL = re.compile(r"recall_at_\d+")
COUNTS = keys_of("count")
#: the fields of timing and model that are read back (other fields are kept, not read)
NUMBERS = {
    "timing": ("extract_s", "match_s", "per_query_s", "decode_s", "peak_rss_mb", "rss_start_mb", "repeats"),
    "model": ("params", "layers", "neurons"),
}


def damaged(path: str | os.PathLike, field: str, value: Any, expected: str) -> UserError:
    shown = repr(value)
    shown = shown if len(shown) <= 40 else shown[:37] + "..."
    return UserError(
        f"{os.fspath(path)!r}: field {field!r} is {shown}, expected {expected}; the file was damaged "
        "or not written by vprbench: re-run (or remove that folder) to rebuild it"
    )


def own_file(path: str | os.PathLike) -> str | os.PathLike:
    """``path`` when it is not a symbolic link: a result folder's files are read as they are, never
    through a link that may lead out of it."""
    if os.path.islink(path):
        raise UserError(
            f"{os.fspath(path)!r} is a symbolic link; vprbench reads only the files of a result folder "
            "itself, never through a link: replace it by the file or re-run"
        )
    return path


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(path, field: str, value: Any, low: float = 0.0, high: float = math.inf, whole: bool = False):
    ok = value is None or (
        _is_number(value)
        and math.isfinite(value)
        and low <= value <= high
        and (not whole or float(value).is_integer())
    )
    if not ok:
        kind = "a whole number" if whole else "a finite number"
        span = f"in [{low:g}, {high:g}]" if math.isfinite(high) else f">= {low:g}"
        raise damaged(path, field, value, f"{kind} {span} or null")


def check_metrics(data: dict, path: str | os.PathLike) -> dict:
    """``data`` (a metrics.json) when every field it has is of the kind vprbench writes."""
    for key in ("method", "dataset"):
        if key in data and not isinstance(data[key], str):
            raise damaged(path, key, data[key], "a name (text)")
    for key, value in data.items():
        if key in UNIT_METRICS or RECALL.fullmatch(key):
            _number(path, key, value, 0.0, 1.0)
        elif key in COUNTS:
            _number(path, key, value, whole=True)
    for group in ("timing", "model"):
        sub = data.get(group, {})
        if sub is None:
            continue
        if not isinstance(sub, dict):
            raise damaged(path, group, sub, "an object")
        for key in NUMBERS[group]:
            _number(path, f"{group}.{key}", sub.get(key), whole=group == "model")
    return data


def check_schema_version(data: dict, path: str | os.PathLike) -> dict:
    """``data`` (a JSON object vprbench wrote) unless a newer vprbench wrote it: its
    ``schema_version`` above :data:`~vprbench.results.schema.SCHEMA_VERSION` is one line saying to
    upgrade. Every older version reads: files written before the field existed have none."""
    from vprbench.core.result_marker import newer_vprbench
    from vprbench.results.schema import SCHEMA_VERSION

    version = data.get("schema_version")
    if version is None:
        return data
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise damaged(path, "schema_version", version, "a whole number >= 1")
    if version > SCHEMA_VERSION:
        raise newer_vprbench(path, "schema_version", version, SCHEMA_VERSION, data.get("vprbench"))
    return data


def check_cell_marker(data: Any, path: str | os.PathLike) -> dict:
    """``data`` (a sweep cell's record) when its fields are of the kinds vprbench writes."""
    if not isinstance(data, dict):
        raise damaged(path, "(the whole file)", type(data).__name__, "a JSON object")
    check_schema_version(data, path)
    if not isinstance(data.get("key"), str):
        raise damaged(path, "key", data.get("key"), "the cell's key (text)")
    if data.get("status") not in ("ok", "failed"):
        raise damaged(path, "status", data.get("status"), "'ok' or 'failed'")
    seed = data.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
        raise damaged(path, "seed", seed, "a whole number or null")
    for key in ("method", "pair", "parallel"):
        if key in data and data[key] is not None and not isinstance(data[key], dict):
            raise damaged(path, key, data[key], "an object")
    workers = (data.get("parallel") or {}).get("workers", 1)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise damaged(path, "parallel.workers", workers, "a whole number >= 1")
    for key in ("not_counted", "ignored"):
        items = data.get(key, [])
        if not isinstance(items, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in items
        ):
            raise damaged(path, key, items, "a list of query indices (whole numbers >= 0)")
    if "error" in data and data["error"] is not None and not isinstance(data["error"], str):
        raise damaged(path, "error", data["error"], "text")
    return data


def check_matches(table: Any, path: str | os.PathLike, n_ref: int | None = None) -> Any:
    """``table`` (matches.csv as a pandas frame) when its columns hold what vprbench writes."""
    import numpy as np
    import pandas as pd

    for column in ("query_index", "ref_index", "score", "correct"):
        if column not in table.columns:
            raise damaged(path, column, None, "a column of query_index,ref_index,score,correct")
    for column, low in (("query_index", 0), ("ref_index", -1), ("correct", 0)):
        values = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(values) | (values < low) | (values % 1 != 0)
        if column == "correct":
            bad |= values > 1
        if n_ref is not None and column == "ref_index":
            bad |= values >= n_ref
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            expected = "0 or 1" if column == "correct" else f"a whole number >= {low}"
            raise damaged(path, f"{column} (row {i + 1})", table[column].iloc[i], expected)
    score = pd.to_numeric(table["score"], errors="coerce").to_numpy(dtype=np.float64)
    if np.isnan(score).any():
        i = int(np.flatnonzero(np.isnan(score))[0])
        raise damaged(path, f"score (row {i + 1})", table["score"].iloc[i], "a number (or -inf: unmatched)")
    return table


SUMMARY_KEYS = ("method_label", "pair", "metric", "n", "mean")
SUMMARY_STATS = ("mean", "sd", "min", "max", "boot_low", "boot_high")


def check_summary(table: Any, path: str | os.PathLike) -> Any:
    """``table`` (a sweep's summary.csv) when it has its columns and numbers where numbers belong."""
    import numpy as np
    import pandas as pd

    for column in SUMMARY_KEYS:
        if column not in table.columns:
            raise damaged(path, column, None, f"a column of {', '.join(SUMMARY_KEYS)}")
    n = pd.to_numeric(table["n"], errors="coerce").to_numpy(dtype=np.float64)
    bad = ~np.isfinite(n) | (n < 1) | (n % 1 != 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise damaged(path, f"n (row {i + 1})", table["n"].iloc[i], "a whole number >= 1")
    for column in (c for c in SUMMARY_STATS if c in table.columns):
        raw = table[column]
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
        bad = (np.isnan(values) & raw.notna().to_numpy()) | np.isinf(values)
        if column == "mean":
            bad |= np.isnan(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise damaged(path, f"{column} (row {i + 1})", raw.iloc[i], "a finite number")
    for column in ("method_label", "pair", "metric"):
        if table[column].isna().any():
            i = int(np.flatnonzero(table[column].isna().to_numpy())[0])
            raise damaged(path, f"{column} (row {i + 1})", None, "a name")
    return table


#: a metrics.json or config.json larger than this is not one vprbench wrote
MAX_METRICS_BYTES = 16 << 20


def read_json_object(path: Path) -> dict:
    """A JSON object from a file vprbench wrote (config.json, metrics.json, sweep.json), of a
    ``schema_version`` this vprbench reads; anything else is a one-line :class:`UserError`."""
    own_file(path)
    try:
        if path.stat().st_size > MAX_METRICS_BYTES:
            raise UserError(
                f"{str(path)!r} is {path.stat().st_size} bytes, far more than a {path.name} "
                "holds; re-run to rebuild it"
            )
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, RecursionError) as exc:
        why = "nested too deeply" if isinstance(exc, RecursionError) else " ".join(str(exc).split())[:120]
        raise UserError(f"{str(path)!r} is not valid JSON ({why}); re-run to rebuild it") from None
    except OSError as exc:
        raise UserError(f"cannot read {str(path)!r} ({exc.strerror or exc}); check its permissions") from None
    if not isinstance(data, dict):
        raise UserError(
            f"{str(path)!r} holds a JSON {type(data).__name__}, not the object "
            "vprbench writes; re-run to rebuild it"
        )
    return check_schema_version(data, path)
