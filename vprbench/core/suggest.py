"""'Did you mean' for a name a user mistyped: the closest valid names, by difflib's ratio."""

from __future__ import annotations

import difflib
from typing import Iterable


def close_names(word: object, choices: Iterable[str], n: int = 2) -> list[str]:
    """Up to ``n`` of ``choices`` close to ``word`` (case and ``-``/``_`` ignored), best first."""
    if not isinstance(word, str) or not word:
        return []
    choices = list(dict.fromkeys(choices))
    norm = {c.lower().replace("_", "-"): c for c in choices}
    key = word.lower().replace("_", "-")
    if key in norm and norm[key] != word:
        return [norm[key]]
    found = difflib.get_close_matches(key, list(norm), n=n, cutoff=0.6)
    return [norm[f] for f in found if norm[f] != word]


def did_you_mean(word: object, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` or `` (did you mean 'x' or 'y'?)`` when a choice is close, else ``""``."""
    found = close_names(word, choices)
    return f" (did you mean {' or '.join(repr(f) for f in found)}?)" if found else ""
