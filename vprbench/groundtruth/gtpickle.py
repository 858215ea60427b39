"""A safe reader for VPR-Bench's pickled ground truth: an interpreter of the pickle opcode stream.

VPR-Bench's ``ground_truth_new.npy`` is a pickled object array of rows ``[query_index,
[reference indices]]``; the reference sets are lists or integer arrays. Nothing here calls
``pickle`` or numpy's reconstruct path: :func:`parse_object_array` walks the opcodes
(``pickletools.genops``) and builds only ints, strings, bytes, lists, tuples and stand-ins for the
few numpy names such files use. Dtypes are checked against a table of plain integer types (no
fields, offsets or subarrays) and array payloads are decoded with ``np.frombuffer`` after an exact
size check. Elements (counted with sharing: a list fetched twice from the memo counts twice),
memo fetches and nesting depth are capped, so a hostile file fails fast with :class:`Refused`.
"""

from __future__ import annotations

import pickletools
import sys
from typing import Any

import numpy as np

from vprbench.groundtruth.gtpickle_types import (  # noqa: F401 (Limits, Refused, ... are this module's interface)
    _DTYPES,
    _FLOAT_DTYPES,
    _GLOBALS,
    _REFUSED_OPS,
    DEFAULT_LIMITS,
    INT64_MAX,
    INT64_MIN,
    Array,
    Limits,
    Refused,
    _as_bytes,
    _depth,
    _Dtype,
    _Global,
    _plain,
    _safe_name,
    _Seq,
    _shape,
    _weight,
    describe,
)

_DTYPES.update({f"int{8 * n}": ("i", n) for n in (1, 2, 4, 8)})
_DTYPES.update({f"uint{8 * n}": ("u", n) for n in (1, 2, 4, 8)})
_DTYPES.update({"O": ("O", 8), "O8": ("O", 8), "O4": ("O", 4), "object": ("O", 8)})


class _Machine:
    """The stack machine: one instance per file."""

    def __init__(self, limits: Limits, floats: bool = False) -> None:
        self.limits = limits
        self.floats = floats  # FLOAT/BINFLOAT and float dtypes (same caps); refused otherwise
        self.stack: list = []
        self.marks: list[list] = []
        self.memo: dict[int, Any] = {}
        self.fetches = 0
        self.pushed = 0

    # ---- helpers ---------------------------------------------------------------------------------
    def push(self, value: Any) -> None:
        self.pushed += 1
        cap = self.limits.max_elements + self.limits.max_memo_fetches
        if self.pushed > cap:
            raise Refused(f"it pushes more than {cap} values")
        self.stack.append(value)

    def pop(self) -> Any:
        if not self.stack:
            raise Refused("its opcodes pop from an empty stack")
        return self.stack.pop()

    def pop_mark(self) -> list:
        if not self.marks:
            raise Refused("its opcodes close a MARK that was never opened")
        items, self.stack = self.stack, self.marks.pop()
        return items

    def grow(self, container: _Seq | Array, item: Any) -> None:
        """Account for ``item`` placed inside ``container`` (which freezes it)."""
        if isinstance(item, _Seq):
            item.frozen = True
        elif isinstance(item, Array) and not item.built:
            raise Refused("an array is used before its contents are set")
        container.weight += _weight(item)
        container.depth = max(container.depth, _depth(item) + 1)
        if container.weight > self.limits.max_elements:
            raise Refused(
                f"it holds more than {self.limits.max_elements} elements "
                "(counting every reference to a shared list)"
            )
        if container.depth > self.limits.max_depth:
            raise Refused(f"it nests lists deeper than {self.limits.max_depth} levels")

    def sequence(self, items: list, is_tuple: bool) -> _Seq:
        seq = _Seq([], is_tuple)
        for item in items:
            self.grow(seq, item)
        seq.items = items
        return seq

    def extend(self, items: list) -> None:
        target = self.stack[-1] if self.stack else None
        if not isinstance(target, _Seq) or target.is_tuple:
            raise Refused(f"it appends to {describe(target)}, not a list")
        if target.frozen:
            raise Refused("it changes a list after using it (a shared or self-referencing list)")
        for item in items:
            self.grow(target, item)
        target.items.extend(items)

    # ---- the opcodes ---------------------------------------------------------------------------
    def run(self, data: bytes) -> Any:
        ops = pickletools.genops(data)
        pos = 0
        try:
            for op, arg, pos in ops:  # noqa: B007 - pos names the byte of an error
                if op.name == "STOP":
                    break
                self.step(op.name, arg)
            else:
                raise Refused("its pickle has no STOP opcode")
        except (ValueError, EOFError, UnicodeError, OverflowError, TypeError, IndexError, KeyError):
            raise Refused(f"its pickle is malformed near byte {pos}") from None
        if pos + 1 != len(data):
            raise Refused(f"{len(data) - pos - 1} byte(s) follow the end of its pickle")
        if len(self.stack) != 1 or self.marks:
            raise Refused("its pickle leaves more than one value")
        return self.stack[0]

    def step(self, name: str, arg: Any) -> None:  # noqa: C901 - one branch per opcode
        if name in ("INT", "BININT", "BININT1", "BININT2", "LONG", "LONG1", "LONG4"):
            if not isinstance(arg, bool) and not INT64_MIN <= arg <= INT64_MAX:
                raise Refused("it holds an integer that does not fit in 64 bits (>= 2**63)")
            self.push(arg)
        elif name in ("FLOAT", "BINFLOAT") and self.floats:
            self.push(float(arg))
        elif name in ("NONE", "NEWTRUE", "NEWFALSE"):
            self.push({"NONE": None, "NEWTRUE": True, "NEWFALSE": False}[name])
        elif name in (
            "STRING",
            "BINSTRING",
            "SHORT_BINSTRING",
            "UNICODE",
            "BINUNICODE",
            "SHORT_BINUNICODE",
            "BINUNICODE8",
        ):
            self.push(str(arg))
        elif name in ("BINBYTES", "SHORT_BINBYTES", "BINBYTES8", "BYTEARRAY8"):
            self.push(bytes(arg))
        elif name in ("PROTO", "FRAME"):
            pass
        elif name == "MARK":
            if len(self.marks) >= self.limits.max_marks:
                raise Refused(f"it opens more than {self.limits.max_marks} nested MARKs")
            self.marks.append(self.stack)
            self.stack = []
        elif name == "POP":
            self.pop()
        elif name == "POP_MARK":
            self.pop_mark()
        elif name == "EMPTY_LIST":
            self.push(_Seq([], False))
        elif name == "LIST":
            items = self.pop_mark()
            self.push(self.sequence([], False))
            self.extend(items)
        elif name == "APPEND":
            self.extend([self.pop()])
        elif name == "APPENDS":
            self.extend(self.pop_mark())
        elif name == "EMPTY_TUPLE":
            self.push(self.sequence([], True))
        elif name == "TUPLE":
            self.push(self.sequence(self.pop_mark(), True))
        elif name in ("TUPLE1", "TUPLE2", "TUPLE3"):
            n = int(name[-1])
            if len(self.stack) < n:
                raise Refused("its opcodes pop from an empty stack")
            items = self.stack[-n:]
            del self.stack[-n:]
            self.push(self.sequence(items, True))
        elif name in ("PUT", "BINPUT", "LONG_BINPUT", "MEMOIZE"):
            if not self.stack:
                raise Refused("it memoises from an empty stack")
            if len(self.memo) >= self.limits.max_memo_fetches:
                raise Refused(f"it memoises more than {self.limits.max_memo_fetches} values")
            self.memo[len(self.memo) if name == "MEMOIZE" else arg] = self.stack[-1]
        elif name in ("GET", "BINGET", "LONG_BINGET"):
            self.fetches += 1
            if self.fetches > self.limits.max_memo_fetches:
                raise Refused(f"it fetches from its memo more than {self.limits.max_memo_fetches} times")
            if arg not in self.memo:
                raise Refused("it fetches a memo entry that was never stored")
            value = self.memo[arg]
            if isinstance(value, _Seq):
                value.frozen = True
            self.push(value)
        elif name == "GLOBAL":
            module, _, attr = str(arg).partition(" ")
            self.push(self.lookup(module, attr))
        elif name == "STACK_GLOBAL":
            attr, module = self.pop(), self.pop()
            if not isinstance(module, str) or not isinstance(attr, str):
                raise Refused("its STACK_GLOBAL names are not strings")
            self.push(self.lookup(module, attr))
        elif name == "REDUCE":
            args, func = self.pop(), self.pop()
            self.push(self.reduce(func, args))
        elif name == "BUILD":
            state = self.pop()
            if not self.stack:
                raise Refused("its opcodes pop from an empty stack")
            self.build(self.stack[-1], state)
        elif name in _REFUSED_OPS:
            raise Refused(
                f"it holds {_REFUSED_OPS[name]} ({name}); only ints, lists and integer arrays are accepted"
            )
        else:
            raise Refused(f"it uses the unsupported opcode {name}")

    @staticmethod
    def lookup(module: str, attr: str) -> _Global:
        role = _GLOBALS.get((module, attr))
        if role is None:
            raise Refused(
                f"refused global {_safe_name(module)}.{_safe_name(attr)} (only numpy's array, "
                "dtype and scalar names are accepted)"
            )
        return _Global(role)

    # ---- the few calls such files make ---------------------------------------------------------
    def reduce(self, func: Any, args: Any) -> Any:
        if not isinstance(func, _Global) or not isinstance(args, _Seq) or not args.is_tuple:
            raise Refused(f"it calls {describe(func)} with {describe(args)}")
        a = args.items
        role = func.role
        if role == "reconstruct":
            if len(a) != 3 or not isinstance(a[0], _Global) or a[0].role != "ndarray":
                raise Refused("its _reconstruct call does not build a numpy ndarray")
            return Array()
        if role == "dtype":
            if (
                not 1 <= len(a) <= 3
                or not isinstance(a[0], str)
                or not all(isinstance(x, int) for x in a[1:])
                or (len(a) > 1 and a[1])
            ):
                raise Refused("its dtype call is not dtype(name, False, True)")
            name = a[0].lstrip("<>=|")
            spec = _DTYPES.get(name) or (_FLOAT_DTYPES.get(name) if self.floats else None)
            if spec is None:
                raise Refused(
                    f"it uses dtype {_safe_name(a[0])!r}; only plain integer and object dtypes are accepted"
                )
            return _Dtype(*spec)
        if role == "scalar":
            if len(a) != 2 or not isinstance(a[0], _Dtype) or a[0].kind == "O":
                raise Refused("its numpy scalar is not a number")
            return self.decode_scalar(a[0], _as_bytes(a[1]))
        if role == "encode":
            if len(a) != 2 or not isinstance(a[0], str) or a[1] not in ("latin1", "latin-1"):
                raise Refused("its _codecs.encode call is not encode(text, 'latin1')")
            return _as_bytes(a[0])
        if role == "bytes":
            if a:
                raise Refused("its bytes() call has arguments")
            return b""
        if role == "frombuffer":
            if len(a) != 4 or not isinstance(a[1], _Dtype) or a[3] not in ("C", "F"):
                raise Refused("its _frombuffer call is not _frombuffer(bytes, dtype, shape, order)")
            arr = Array()
            self.fill(arr, _shape(a[2], self.limits), a[1], a[3] == "F", a[0])
            return arr
        raise Refused(f"it calls numpy.{role}, which builds nothing this reader accepts")

    def build(self, obj: Any, state: Any) -> None:
        if not isinstance(state, _Seq) or not state.is_tuple:
            raise Refused(f"it sets the state of {describe(obj)} from {describe(state)}")
        s = state.items
        if isinstance(obj, _Dtype):
            if obj.stated or len(s) not in (8, 9) or s[0] not in (3, 4):
                raise Refused("its dtype state is not numpy's (version 3 or 4, 8 or 9 fields)")
            order, subarray, names, fields, elsize, alignment = s[1:7]
            if any(x is not None for x in (subarray, names, fields, *s[8:])):
                raise Refused(
                    "it holds a dtype with fields, offsets or a subarray; only plain integer "
                    "dtypes are accepted"
                )
            if elsize != -1 or alignment != -1:
                raise Refused(
                    "it holds a dtype with its own item size or alignment; only plain integer "
                    "dtypes are accepted"
                )
            single = obj.kind == "O" or obj.size == 1
            if order not in (("|", "<", ">", "=") if single else ("<", ">", "=")):
                raise Refused("its dtype has an invalid byte order")
            obj.order, obj.stated = ("=" if single else order), True
            return
        if isinstance(obj, Array):
            if obj.built or len(s) not in (4, 5) or (len(s) == 5 and s[0] != 1):
                raise Refused("its array state is not numpy's (version 1: shape, dtype, order, data)")
            shape, dtype, fortran, data = s[-4:]
            if not isinstance(dtype, _Dtype):
                raise Refused(f"its array dtype is {describe(dtype)}")
            if not isinstance(fortran, int):
                raise Refused("its array order flag is not a bool")
            self.fill(obj, _shape(shape, self.limits), dtype, bool(fortran), data)
            return
        raise Refused(f"it sets the state of {describe(obj)}")

    def fill(self, arr: Array, shape: tuple[int, ...], dtype: _Dtype, fortran: bool, data: Any) -> None:
        n = int(np.prod(shape, dtype=np.int64)) if shape else 1
        arr.shape = shape
        if dtype.kind == "O":
            if not isinstance(data, _Seq) or data.is_tuple or len(data.items) != n:
                count = len(data.items) if isinstance(data, _Seq) else 0
                raise Refused(
                    f"its object array of shape {shape} holds {describe(data)} of {count} items, "
                    f"not a list of {n}"
                )
            for item in data.items:
                self.grow(arr, item)
            arr.values, arr.is_object = list(data.items), True  # numpy lists objects in C order, always
        else:
            raw = _as_bytes(data)
            if len(raw) != n * dtype.size:
                raise Refused(
                    f"its {'float' if dtype.kind == 'f' else 'integer'} array of shape {shape} needs "
                    f"{n * dtype.size} bytes, its payload has {len(raw)}"
                )
            values = np.frombuffer(raw, dtype=dtype.numpy()).reshape(shape, order="F" if fortran else "C")
            if dtype.kind == "u" and dtype.size == 8 and values.size and values.max() > INT64_MAX:
                raise Refused("it holds an integer that does not fit in 64 bits (>= 2**63)")
            wide = np.float64 if dtype.kind == "f" else np.int64
            arr.values = np.ascontiguousarray(values.astype(wide))
            arr.weight += max(n, 1)
            if arr.weight > self.limits.max_elements:
                raise Refused(f"it holds more than {self.limits.max_elements} elements")
        arr.built = True

    @staticmethod
    def decode_scalar(dtype: _Dtype, raw: bytes) -> int | float:
        if len(raw) != dtype.size:
            what = "float" if dtype.kind == "f" else "integer"
            raise Refused(f"its {dtype.size}-byte {what} scalar has {len(raw)} bytes")
        order = dtype.order if dtype.order != "=" else ("<" if sys.byteorder == "little" else ">")
        if dtype.kind == "f":
            return float(np.frombuffer(raw, dtype=f"{order}f{dtype.size}")[0])
        value = int.from_bytes(raw, "little" if order == "<" else "big", signed=dtype.kind == "i")
        if value > INT64_MAX:
            raise Refused("it holds an integer that does not fit in 64 bits (>= 2**63)")
        return value


def parse_object_array(data: bytes, limits: Limits = DEFAULT_LIMITS, floats: bool = False) -> Array:
    """Interpret the pickle of a numpy object array (the payload of an object ``.npy``); ``floats``
    also accepts Python floats and float16/32/64 arrays and scalars (within the same caps)."""
    if len(data) > limits.max_bytes:
        raise Refused(f"its pickle is {len(data)} bytes, more than the limit of {limits.max_bytes}")
    try:
        value = _Machine(limits, floats).run(data)
    except RecursionError:  # not expected (nothing recurses), but never a traceback
        raise Refused("it nests too deeply") from None
    if not isinstance(value, Array) or not value.is_object:
        raise Refused(f"it holds {describe(value)}, not an object array of rows")
    return _plain(value, {})
