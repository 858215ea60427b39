"""The values the safe ground-truth pickle reader builds, its limits, and what it refuses.

See :mod:`vprbench.groundtruth.gtpickle` for the reader itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


class Refused(Exception):
    """The pickle is not one this reader accepts; the message is one line and echoes no memory."""


@dataclass(frozen=True)
class Limits:
    """Caps on what one file may build."""

    max_bytes: int = 256 * 2**20  # size of the pickle stream
    max_elements: int = 20_000_000  # ints in the final structure, shared ones counted each time
    max_memo_fetches: int = 4_000_000
    max_depth: int = 8  # containers inside containers
    max_marks: int = 32  # open MARKs at once


DEFAULT_LIMITS = Limits()

_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"): "reconstruct",
    ("numpy._core.multiarray", "_reconstruct"): "reconstruct",
    ("numpy.core.multiarray", "scalar"): "scalar",
    ("numpy._core.multiarray", "scalar"): "scalar",
    ("numpy.core.numeric", "_frombuffer"): "frombuffer",
    ("numpy._core.numeric", "_frombuffer"): "frombuffer",
    ("numpy", "ndarray"): "ndarray",
    ("numpy", "dtype"): "dtype",
    ("_codecs", "encode"): "encode",  # how Python 3 writes bytes at protocols 0-2
    ("__builtin__", "bytes"): "bytes",  # ... and empty bytes: bytes()
    ("builtins", "bytes"): "bytes",
}

# dtype names accepted by numpy.dtype(...) in such files: (kind, item size); float ones only where the
# reader is asked for floats (VPR-Bench's precomputed matches)
_DTYPES = {f"{k}{n}": (k, n) for k in "iu" for n in (1, 2, 4, 8)}
_FLOAT_DTYPES = {f"f{n}": ("f", n) for n in (2, 4, 8)} | {f"float{8 * n}": ("f", n) for n in (2, 4, 8)}

_REFUSED_OPS = {
    "FLOAT": "a float",
    "BINFLOAT": "a float",
    "EMPTY_DICT": "a dict",
    "DICT": "a dict",
    "SETITEM": "a dict",
    "SETITEMS": "a dict",
    "EMPTY_SET": "a set",
    "ADDITEMS": "a set",
    "FROZENSET": "a set",
    "INST": "an object",
    "OBJ": "an object",
    "NEWOBJ": "an object",
    "NEWOBJ_EX": "an object",
    "EXT1": "an extension code",
    "EXT2": "an extension code",
    "EXT4": "an extension code",
    "PERSID": "a persistent id",
    "BINPERSID": "a persistent id",
    "NEXT_BUFFER": "an out-of-band buffer",
    "READONLY_BUFFER": "an out-of-band buffer",
    "DUP": "a DUP opcode",
}


class _Seq:
    """A list or tuple being built, with its element count (shared parts counted) and depth."""

    __slots__ = ("items", "is_tuple", "weight", "depth", "frozen")

    def __init__(self, items: list, is_tuple: bool) -> None:
        self.items, self.is_tuple, self.frozen = items, is_tuple, is_tuple
        self.weight, self.depth = 0, 1


class _Global:
    __slots__ = ("role",)

    def __init__(self, role: str) -> None:
        self.role = role


class _Dtype:
    __slots__ = ("kind", "size", "order", "stated")

    def __init__(self, kind: str, size: int) -> None:
        self.kind, self.size, self.order, self.stated = kind, size, "=", False

    def numpy(self) -> np.dtype:
        return np.dtype(f"{self.order}{self.kind}{self.size}")


class Array:
    """A parsed ndarray: ``values`` is an int64 array (float64 for a float dtype, where floats are
    accepted), or for object arrays a flat list in C order (of ints, strings, lists, tuples and arrays)."""

    __slots__ = ("shape", "values", "is_object", "built", "weight", "depth")

    def __init__(self) -> None:
        self.shape: tuple[int, ...] = ()
        self.values: Any = None
        self.is_object = self.built = False
        self.weight, self.depth = 0, 1


def describe(value: Any) -> str:
    """What a parsed value is, in words (never its contents)."""
    if isinstance(value, bool):
        return "a bool"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, Array):
        kind = getattr(getattr(value.values, "dtype", None), "kind", "i")
        what = "object" if value.is_object else ("float" if kind == "f" else "integer")
        return f"an {what} array of shape {value.shape}" if value.built else "an unfinished array"
    if isinstance(value, _Seq):
        return "a tuple" if value.is_tuple else "a list"
    names = {
        str: "a string",
        bytes: "bytes",
        type(None): "None",
        _Dtype: "a dtype",
        _Global: "a global",
        list: "a list",
        tuple: "a tuple",
    }
    return names.get(type(value), "an unsupported value")


def _weight(value: Any) -> int:
    return value.weight if isinstance(value, (_Seq, Array)) else 1


def _depth(value: Any) -> int:
    return value.depth if isinstance(value, (_Seq, Array)) else 0


def _safe_name(text: str) -> str:
    clean = "".join(c if c.isascii() and c.isprintable() else "?" for c in text)
    return clean[:80] + ("..." if len(clean) > 80 else "")


def _as_bytes(data: Any) -> bytes:
    if isinstance(data, bytes):
        return data
    if isinstance(data, str):  # Python 2 str payloads, and _codecs.encode(text, 'latin1')
        try:
            return data.encode("latin-1")
        except UnicodeEncodeError:
            raise Refused("its array payload is text that is not latin-1 bytes") from None
    raise Refused(f"its array payload is {describe(data)}, not bytes")


def _shape(value: Any, limits: Limits) -> tuple[int, ...]:
    if not isinstance(value, _Seq) or not all(
        isinstance(d, int) and not isinstance(d, bool) for d in value.items
    ):
        raise Refused(f"its array shape is {describe(value)}, not a tuple of integers")
    shape = tuple(value.items)
    if len(shape) > 2 or any(d < 0 for d in shape):
        raise Refused(f"it holds an array of shape {shape}; expected one or two dimensions")
    if any(d > limits.max_elements for d in shape) or (
        len(shape) == 2 and shape[0] * shape[1] > limits.max_elements
    ):
        raise Refused(f"it holds an array of shape {shape}, more than {limits.max_elements} elements")
    return shape


def _plain(value: Any, done: dict[int, Any]) -> Any:
    """Lists and tuples in place of the machine's sequences (depth and size are already capped)."""
    if isinstance(value, _Seq):
        if id(value) not in done:
            items = [_plain(v, done) for v in value.items]
            done[id(value)] = tuple(items) if value.is_tuple else items
        return done[id(value)]
    if isinstance(value, Array) and value.is_object and id(value) not in done:
        done[id(value)] = value
        value.values = [_plain(v, done) for v in value.values]
    return value
