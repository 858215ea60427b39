"""How every table, report and figure writes a number: one formatter, one notation for mean ± sd.

A metric shows with :data:`DIGITS` significant digits (``0.829``, ``0.0500``, ``12.3``), in
scientific notation below 0.001 and from 100 000 up (``6.13e-04``); never as ``-0``; ``-inf`` (the
confidence of a query the method left unmatched) as ``unmatched``; a missing value as ``–``. A spread
``mean ± sd`` writes the sd (and a ``[min, max]``) at the mean's decimals, so both are in one notation.
"""

from __future__ import annotations

import math
import re
from typing import Any

DIGITS = 3
MISSING = "–"
UNMATCHED = "unmatched"
#: plain decimals from this magnitude up to (not including) SCIENTIFIC_FROM
PLAIN_FROM = 1e-3
SCIENTIFIC_FROM = 1e5
_ZERO = re.compile(r"-(?=[0.]*(e[+-]?\d+)?$)")  # the sign of a text that reads as zero


def as_number(value: Any, finite: bool = False) -> float | None:
    """``value`` as a float, or None when it is missing (None, NaN, pandas' NA), not a number, or
    (with ``finite``) infinite."""
    if value is None or isinstance(value, (bool, str)):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(number) or (finite and math.isinf(number)) else number


def _unsigned_zero(text: str) -> str:
    return _ZERO.sub("", text, count=1) if text.startswith("-") else text


def no_minus_zero(text: str) -> str:
    """``text`` without the sign of each number in it that reads as zero (``-0.000`` -> ``0.000``)."""
    return re.sub(r"(?<![\w.])-(?=0(\.0+)?(?![\d.e]))", "", text)


def decimals(value: float, digits: int = DIGITS) -> int | None:
    """How many decimals ``value`` shows with ``digits`` significant digits (None: scientific)."""
    if value == 0:
        return digits - 1
    rounded = float(f"{abs(value):.{digits - 1}e}")
    if not PLAIN_FROM <= rounded < SCIENTIFIC_FROM:
        return None
    return max(0, digits - 1 - math.floor(math.log10(rounded)))


def fmt_metric(value: Any, digits: int = DIGITS, signed: bool = False) -> str:
    """One number as every vprbench table shows it (see the module's docstring); whole numbers of
    type int (counts, parameters) as they are, text as it is. ``signed``: ``+`` before a positive."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int) or (hasattr(value, "dtype") and getattr(value.dtype, "kind", "") in "iu"):
        return f"{int(value):+d}" if signed and int(value) > 0 else str(int(value))
    number = as_number(value)
    if number is None:
        return MISSING
    if math.isinf(number):
        return UNMATCHED if number < 0 else ("+inf" if signed else "inf")
    if number == 0:
        return "0"
    places = decimals(number, digits)
    sign = "+" if signed else ""
    text = f"{number:{sign}.{digits - 1}e}" if places is None else f"{number:{sign}.{places}f}"
    return _unsigned_zero(text)


def fmt_like(value: Any, template: str, signed: bool = False) -> str:
    """``value`` in the notation of ``template`` (a text :func:`fmt_metric` wrote): the same decimals,
    or scientific with the same digits."""
    number = as_number(value)
    if number is None or math.isinf(number):
        return fmt_metric(value, signed=signed)
    sign = "+" if signed else ""
    if "e" in template:
        mantissa = template.split("e")[0]
        places = len(mantissa.split(".")[1]) if "." in mantissa else 0
        return _unsigned_zero(f"{number:{sign}.{places}e}")
    if template in ("0", "+0"):
        return fmt_metric(value, signed=signed)
    places = len(template.split(".")[1]) if "." in template else 0
    return _unsigned_zero(f"{number:{sign}.{places}f}")


def fmt_spread(mean: Any, sd: Any = None, low: Any = None, high: Any = None, signed: bool = False) -> str:
    """``mean ± sd`` (+ `` [low, high]`` where given), all in the mean's notation; the mean alone
    where there is no sd."""
    head = fmt_metric(mean, signed=signed)
    number = as_number(mean)
    if as_number(sd) is None or number is None or math.isinf(number):
        return head
    text = f"{head} ± {fmt_like(sd, head.lstrip('+'))}"
    if as_number(low) is not None and as_number(high) is not None:
        text += f" [{fmt_like(low, head, signed)}, {fmt_like(high, head, signed)}]"
    return text
