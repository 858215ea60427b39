"""The ``VPRBENCH_*`` environment settings, each validated like a command-line option.

Every command checks them before it starts (:func:`check_environment`): a value that is not what the
setting takes is one line naming the variable, what came and what it takes; an unknown
``VPRBENCH_*`` name (a typo of a known one) is a warning that names the closest known one.
"""

from __future__ import annotations

import difflib
import math
import os
import warnings

from vprbench.core.errors import UserError

#: name -> what it takes (shown in messages and ``--help``-like listings)
SETTINGS = {
    "VPRBENCH_CACHE": "the cache folder (a folder path; default ~/.cache/vprbench)",
    "VPRBENCH_CACHE_MAX_MB": "the cache's size cap in MiB (a number >= 0; 0 = no cap; default 4096)",
    "VPRBENCH_DATA": "the folder that holds the datasets' root folders (a folder path)",
    "VPRBENCH_DEBUG": "show tracebacks of internal errors (1 or 0)",
    "VPRBENCH_SHARED_DATA": "the real data the test suite uses (a folder path)",
    "VPRBENCH_KEEP_CACHE": "the test suite keeps $VPRBENCH_CACHE (1 or 0)",
    "VPRBENCH_VERBOSE": "show the warnings of the libraries vprbench uses (1 or 0; --verbose sets it)",
    "VPRBENCH_SAD_KERNEL": "the exact SAD kernel (auto, avx2, avx512bw or opencv; default auto)",
    "VPRBENCH_DAMAGED_IMAGES": "damaged JPEG frames: refuse or warn (default refuse; --damaged-images)",
    "VPRBENCH_DOCS_SLOW": "the README test also runs fences marked slow (1 or 0)",
    "VPRBENCH_DOCS_LINES": "the README test runs only the fences in these lines (A-B)",
}
#: settings that take one of a few words (an empty value: the default)
CHOICES = {
    "VPRBENCH_SAD_KERNEL": ("auto", "avx2", "avx512bw", "opencv"),
    "VPRBENCH_DAMAGED_IMAGES": ("refuse", "warn"),
}


def _bad(name: str, value: str, why: str) -> UserError:
    return UserError(
        f"environment setting {name}={value!r} {why}; it takes {SETTINGS[name]}: fix or unset it"
    )


def size_mb(name: str = "VPRBENCH_CACHE_MAX_MB", default: float = 4096) -> float:
    """A size in MiB from the environment: a finite number >= 0 (``default`` when unset or empty)."""
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise _bad(name, text, "is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise _bad(name, text, "is not a finite size of 0 or more")
    if value * 2**20 > 2**62:
        raise _bad(name, text, "is larger than any disk")
    return value


def folder(name: str) -> str | None:
    """A folder path from the environment (None when unset); an empty value, a NUL byte or a path
    that exists but is not a folder is refused."""
    if name not in os.environ:
        return None
    text = os.environ[name]
    if not text.strip():
        raise _bad(name, text, "is empty")
    if "\0" in text:
        raise _bad(name, text, "holds a NUL byte")
    if os.path.lexists(text) and not os.path.isdir(text):
        raise _bad(name, text, "exists but is not a folder")
    return text


def flag(name: str) -> bool:
    """A 0/1 switch from the environment (also true, false, yes, no, on, off; unset: off)."""
    text = os.environ.get(name, "").strip().lower()
    if text in ("", "0", "false", "no", "off"):
        return False
    if text in ("1", "true", "yes", "on"):
        return True
    raise _bad(name, os.environ[name], "is not a switch")


def check_environment() -> None:
    """Validate every ``VPRBENCH_*`` setting (see the module docstring)."""
    size_mb()
    for name in ("VPRBENCH_CACHE", "VPRBENCH_DATA", "VPRBENCH_SHARED_DATA"):
        folder(name)
    for name in ("VPRBENCH_DEBUG", "VPRBENCH_KEEP_CACHE", "VPRBENCH_VERBOSE", "VPRBENCH_DOCS_SLOW"):
        flag(name)
    for name, words in CHOICES.items():
        text = os.environ.get(name, "").strip().lower()
        if text and text not in words:
            raise _bad(name, os.environ[name], f"is not one of {', '.join(words)}")
    for name in sorted(os.environ):
        if name.startswith("VPRBENCH_") and name not in SETTINGS:
            close = difflib.get_close_matches(name, list(SETTINGS), n=1)
            hint = f"; did you mean {close[0]}?" if close else f"; known: {', '.join(SETTINGS)}"
            warnings.warn(f"unknown environment setting {name} is ignored{hint}", stacklevel=2)
