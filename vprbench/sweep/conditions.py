"""The robustness conditions of a sweep's pairs.

A pair that asks for them (``robustness = true`` in ``[sweep]`` or in its ``[[pair]]``) becomes one
pair per condition of :func:`vprbench.run.plan.robustness_conditions`: the original (the pair
itself, with its own key) and one resampled pair each, labelled ``NAME [CONDITION]``, whose query
is resampled after the pair is built, as ``compare --robustness`` does.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from vprbench.core.errors import UserError
from vprbench.run.plan import ORIGINAL, robustness_conditions


def robustness_flag(table: dict, where: str) -> bool:
    """The ``robustness`` key of a spec table (absent: false)."""
    value = table.get("robustness", False)
    if not isinstance(value, bool):
        raise UserError(f"{where}: robustness must be true or false, got {value!r}")
    return value


def with_conditions(pairs: list[Any], n_query: int | None = None) -> list[Any]:
    """Each pair under every robustness condition (the offset is a quarter of its query, of
    ``n_query`` frames when the caller built it)."""
    from vprbench.sweep.worker import resolved_pair

    out = []
    for pair in pairs:
        if pair.condition != ORIGINAL:
            raise ValueError(f"pair {pair.name!r} already has the condition {pair.condition.name!r}")
        n = len(resolved_pair(pair.resolve_args()).query) if n_query is None else n_query
        for cond in robustness_conditions(n):
            if cond == ORIGINAL:
                out.append(pair)
                continue
            resolved = {**pair.resolved, "condition": cond.options}
            out.append(replace(pair, name=f"{pair.name} [{cond.name}]", resolved=resolved, condition=cond))
    return out
