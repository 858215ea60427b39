"""Flat configuration dicts: parsing ``--set key=value``, merging, and deterministic names."""

from __future__ import annotations

import json
from typing import Any, Mapping

from vprbench.core.errors import UserError


def safe_name(text: str) -> str:
    """``text`` as a plain file name: runs of other characters become ``_`` (at most 120 chars)."""
    import re

    return re.sub(r"[^A-Za-z0-9._+=,-]+", "_", text).strip("_")[:120] or "run"


def parse_value(text: str) -> Any:
    """Parse a ``--set`` value: JSON literals (numbers, true/false, null, lists), else a string."""
    lowered = text.strip()
    if lowered.lower() in ("true", "false"):
        return lowered.lower() == "true"
    if lowered.lower() in ("none", "null"):
        return None
    try:
        return json.loads(lowered)
    except ValueError:
        return text


def coerce(key: str, value: Any, default: Any) -> Any:
    """Bring ``value`` to the type of ``default`` where that is unambiguous."""
    if default is None or value is None:
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise UserError(f"option {key!r} expects true or false, got {value!r}")
    if isinstance(default, int):
        if isinstance(value, bool) or not (
            isinstance(value, int) or (isinstance(value, float) and value.is_integer())
        ):
            raise UserError(f"option {key!r} expects an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"option {key!r} expects a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        return value if isinstance(value, str) else json.dumps(value)
    return value


def merge_config(name: str, defaults: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """Defaults updated by overrides; unknown keys are a user error listing the valid ones."""
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        valid = ", ".join(sorted(defaults)) or "(none)"
        from vprbench.core.suggest import did_you_mean

        hint = did_you_mean(unknown[0], defaults)
        raise UserError(f"{name} has no option {unknown[0]!r}{hint}; valid options: {valid}")
    merged = dict(defaults)
    for key, value in overrides.items():
        merged[key] = coerce(key, value, defaults[key])
    return merged


def config_name(name: str, config: Mapping[str, Any], defaults: Mapping[str, Any] | None = None) -> str:
    """``name[key=value,...]`` over the keys that differ from the defaults (all keys if none given)."""
    items = sorted(config.items())
    if defaults is not None:
        items = [(k, v) for k, v in items if defaults.get(k, object()) != v]
    if not items:
        return name
    body = ",".join(f"{k}={_short(v)}" for k, v in items)
    return f"{name}[{body}]"


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def parse_set_options(pairs: tuple[str, ...] | list[str]) -> list[tuple[str | None, str, Any]]:
    """Split ``--set`` strings into (scope, key, value); scope is 'method', 'dataset' or None."""
    parsed = []
    for pair in pairs:
        if "=" not in pair:
            raise UserError(f"--set expects key=value (e.g. --set method.ds=20), got {pair!r}")
        key, value = pair.split("=", 1)
        key = key.strip()
        scope = None
        if "." in key:
            scope, key = key.split(".", 1)
            if scope not in ("method", "dataset"):
                raise UserError(
                    f"--set key {pair.split('=', 1)[0]!r}: the prefix must be 'method.' or 'dataset.'"
                )
        if not key:
            raise UserError(f"--set expects key=value with a non-empty key, got {pair!r}")
        parsed.append((scope, key, parse_value(value)))
    return parsed


def split_set_options(
    parsed: list[tuple[str | None, str, Any]],
    method_defaults: Mapping[str, Any],
    dataset_defaults: Mapping[str, Any],
    methods: str = "the method",
) -> tuple[dict, dict]:
    """Route ``--set`` options to the method or the dataset; a bare key must belong to exactly one,
    a ``method.`` key to the method (in a comparison: to at least one of the methods, whose
    options ``method_defaults`` then joins). ``methods`` names them in messages. ``dataset.`` keys
    are checked by the dataset."""
    from vprbench.core.suggest import did_you_mean

    method, dataset = {}, {}
    for scope, key, value in parsed:
        if scope == "method":
            if key not in method_defaults:
                valid = ", ".join(f"method.{k}" for k in sorted(method_defaults)) or "(none)"
                hint = did_you_mean(key, [f"{k}" for k in method_defaults])
                raise UserError(
                    f"--set method.{key}=...: no option {key!r} in {methods}{hint}; "
                    f"valid method options: {valid}"
                )
            method[key] = value
        elif scope == "dataset":
            dataset[key] = value
        else:
            in_method, in_dataset = key in method_defaults, key in dataset_defaults
            if in_method and in_dataset:
                raise UserError(
                    f"--set {key}=...: both the method and the dataset have {key!r}; "
                    f"write method.{key}= or dataset.{key}="
                )
            if not (in_method or in_dataset):
                valid = (
                    ", ".join(
                        [f"method.{k}" for k in sorted(method_defaults)]
                        + [f"dataset.{k}" for k in sorted(dataset_defaults)]
                    )
                    or "(none)"
                )
                hint = did_you_mean(key, [*method_defaults, *dataset_defaults])
                raise UserError(f"--set {key}=...: no such option{hint}; valid options: {valid}")
            (method if in_method else dataset)[key] = value
    return method, dataset
