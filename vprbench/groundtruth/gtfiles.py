"""Strict readers for ground-truth files: ``.npy`` headers, boolean matrices, ``.npz``, CSV, VPR-Bench rows.

Each reader checks what it reads before it allocates (dtype, shape, byte counts) and fails with one
:class:`~vprbench.core.errors.UserError` line that names the file. None of them executes anything from
the file: the VPR-Bench pickle goes through :mod:`vprbench.groundtruth.gtpickle`, never ``pickle``.
"""

from __future__ import annotations

import ast
import csv
import io
import re
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from vprbench.core.errors import UserError
from vprbench.groundtruth.gtpickle import DEFAULT_LIMITS, Array, Limits, Refused, describe, parse_object_array

MAX_TEXT_BYTES = 256 * 2**20
_MAX_HEADER = 10_000
_DESCR = re.compile(r"[<>|=]?(b1|[iu][1248]|f[48]|O[48]?)")
_INT_TOKEN = re.compile(r"[0-9]{1,19}")
_HEADER_QUERY = re.compile(r"q(uery)?([ _-]?(index|idx|id|ids|no|number))?", re.IGNORECASE)
_HEADER_REF = re.compile(
    r"(r|ref(erence)?s?|db|database|positives?|matche?s?|gt|ground[ _-]?truth)"
    r"([ _-]?(index|indices|idx|ids?|no|number))?([ _-]?[0-9]+)?",
    re.IGNORECASE,
)
_ZIP_ERRORS = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    OSError,
    EOFError,
    ValueError,
    NotImplementedError,
    RuntimeError,
    KeyError,
    struct.error,
)


def where(path: Path) -> str:
    """The file, quoted on one line whatever its name holds."""
    return repr(str(path))


def _read_exact(fh: BinaryIO, n: int, label: str, what: str) -> bytes:
    data = fh.read(n)
    if len(data) != n:
        raise UserError(
            f"{label} is truncated: its {what} needs {n} bytes, the file has {len(data)}; "
            "write the file again"
        )
    return data


def read_npy_header(fh: BinaryIO, label: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """Shape, Fortran flag and dtype of a ``.npy`` stream; only bool, integer and object dtypes."""
    magic = fh.read(8)
    if len(magic) < 8 or magic[:6] != b"\x93NUMPY":
        raise UserError(f"{label} is not a .npy file (it does not start with numpy's magic bytes)")
    version = (magic[6], magic[7])
    if version not in ((1, 0), (2, 0), (3, 0)):
        raise UserError(f"{label} is .npy format version {version[0]}.{version[1]}; expected 1.0, 2.0 or 3.0")
    fmt = "<H" if version == (1, 0) else "<I"
    (length,) = struct.unpack(fmt, _read_exact(fh, struct.calcsize(fmt), label, "header length"))
    if length > _MAX_HEADER:
        raise UserError(f"{label} has a .npy header of {length} bytes; numpy writes < {_MAX_HEADER}")
    raw = _read_exact(fh, length, label, "header")
    try:
        text = raw.decode("utf-8" if version == (3, 0) else "latin-1")
        try:
            header = ast.literal_eval(text)
        except SyntaxError:  # Python 2 wrote shapes as (200L, 2L)
            header = ast.literal_eval(re.sub(r"(?<=[0-9])L\b", "", text))
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        raise UserError(f"{label} has an unreadable .npy header; write the file again with numpy") from None
    if not isinstance(header, dict) or set(header) != {"descr", "fortran_order", "shape"}:
        raise UserError(f"{label} has a .npy header without exactly descr, fortran_order and shape")
    shape, fortran, descr = header["shape"], header["fortran_order"], header["descr"]
    if (
        not isinstance(shape, tuple)
        or len(shape) > 8
        or not all(type(d) is int and 0 <= d < 2**63 for d in shape)
    ):
        raise UserError(f"{label} has an invalid shape in its .npy header")
    if not isinstance(fortran, bool):
        raise UserError(f"{label} has an invalid fortran_order in its .npy header")
    if not isinstance(descr, str) or not _DESCR.fullmatch(descr):
        shown = descr if isinstance(descr, str) and len(descr) < 20 else "a structured or other type"
        raise UserError(
            f"{label} holds {shown!s} data; expected a boolean matrix, integer indices or "
            "VPR-Bench's object array of rows"
        )
    return shape, fortran, np.dtype(descr)


def npy_dtype(path: Path) -> np.dtype:
    """The dtype in a ``.npy`` header (checked as :func:`read_npy_header` does)."""
    with open(path, "rb") as fh:
        return read_npy_header(fh, f"ground-truth file {where(path)}")[2]


def parse_object_npy(
    path: Path, label: str, expected: str, limits: Limits = DEFAULT_LIMITS, floats: bool = False
) -> Array:
    """The object array of a pickled ``.npy``, through the safe interpreter: a UserError when it is
    not an object array (``expected`` says what should be there), :class:`Refused` for its pickle."""
    with open(path, "rb") as fh:
        shape, _, dtype = read_npy_header(fh, label)
        if not dtype.hasobject:
            raise UserError(f"{label} holds {dtype} data of shape {tuple(shape)}, not {expected}")
        data = fh.read(limits.max_bytes + 1)
    arr = parse_object_array(data, limits, floats)
    if arr.shape != tuple(shape):
        raise Refused(f"its pickle holds shape {arr.shape}, its header says {tuple(shape)}")
    return arr


def read_vprbench_rows(path: Path, limits: Limits = DEFAULT_LIMITS) -> list[tuple[int, np.ndarray]]:
    """VPR-Bench rows ``(query_index, reference indices)`` from a pickled object ``.npy``, read safely."""
    label = f"ground-truth file {where(path)}"
    try:
        return vprbench_rows(parse_object_npy(path, label, "VPR-Bench's object array of rows", limits))
    except Refused as exc:
        raise UserError(
            f"refused ground-truth file {where(path)}: {exc}; give VPR-Bench rows "
            "[query_index, [reference indices]], a boolean matrix or a CSV"
        ) from None


# ---- VPR-Bench rows from the parsed object array -------------------------------------------------


def _index(value: Any) -> int | None:
    """An integer index from an int or a 0-d / 1-element integer array (None if it is neither)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if (
        isinstance(value, Array)
        and value.built
        and not value.is_object
        and value.values.size == 1
        and len(value.shape) == 0
    ):
        return int(value.values.reshape(-1)[0])
    return None


def _ref_array(value: Any, row: int) -> np.ndarray:
    single = _index(value)
    if single is not None:
        return np.array([single], dtype=np.int64)
    if isinstance(value, Array) and not value.is_object:
        if len(value.shape) != 1:
            raise Refused(f"row {row}: the reference array has shape {value.shape}; expected a flat list")
        return value.values
    if isinstance(value, Array) and len(value.shape) != 1:
        raise Refused(f"row {row}: the reference array has shape {value.shape}; expected a flat list")
    items = value.values if isinstance(value, Array) else value if isinstance(value, (list, tuple)) else None
    if items is None:
        raise Refused(f"row {row}: the reference set is {describe(value)}, expected a list of integers")
    out = np.empty(len(items), dtype=np.int64)
    for i, item in enumerate(items):
        v = _index(item)
        if v is None:
            raise Refused(f"row {row}: the reference set holds {describe(item)}, expected integers")
        out[i] = v
    return out


def vprbench_rows(arr: Array) -> list[tuple[int, np.ndarray]]:
    """Rows ``(query_index, reference indices)`` of a parsed object array of shape (n, 2) or (n,)."""
    if len(arr.shape) == 2 and arr.shape[1] == 2:
        pairs = [(arr.values[2 * i], arr.values[2 * i + 1]) for i in range(arr.shape[0])]
    elif len(arr.shape) == 1:
        pairs = []
        for i, row in enumerate(arr.values):
            items = (
                row.values
                if isinstance(row, Array) and row.is_object
                else list(row)
                if isinstance(row, (list, tuple))
                else None
            )
            if items is None or len(items) != 2:
                size = f" of {len(items)} items" if items is not None else ""
                raise Refused(f"row {i} is {describe(row)}{size}; expected [query_index, [references]]")
            pairs.append((items[0], items[1]))
    else:
        raise Refused(f"its object array has shape {arr.shape}; expected (n, 2) rows")
    rows = []
    for i, (query, refs) in enumerate(pairs):
        q = _index(query)
        if q is None:
            raise Refused(f"row {i}: the query index is {describe(query)}, expected an integer")
        rows.append((q, _ref_array(refs, i)))
    return rows


# ---- boolean matrices -----------------------------------------------------------------------------


def _read_plain(fh: BinaryIO, label: str, n_query: int, n_ref: int, allow_vector: bool) -> np.ndarray:
    """A boolean/0-1 matrix (n_ref, n_query) or (n_query, n_ref), or an index vector (n_query,)."""
    shape, fortran, dtype = read_npy_header(fh, label)
    if dtype.hasobject:
        raise UserError(f"{label} holds pickled objects; a ground-truth matrix must be boolean")
    matrix_ok = len(shape) == 2 and shape in ((n_ref, n_query), (n_query, n_ref))
    vector_ok = allow_vector and shape == (n_query,) and dtype.kind in "iu"
    if not (matrix_ok or vector_ok):
        raise UserError(
            f"{label} holds an array of shape {shape}; expected ({n_ref}, {n_query}) (references x queries) "
            f"or ({n_query}, {n_ref}), a boolean matrix for this pair"
            + (f", or one integer reference index per query ({n_query},)" if allow_vector else "")
        )
    count = int(np.prod(shape, dtype=np.int64))
    raw = _read_exact(fh, count * dtype.itemsize, label, f"{shape} array of {dtype}")
    arr = np.frombuffer(raw, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    if matrix_ok:
        other = (arr.view(np.uint8) > 1) if dtype.kind == "b" else (arr != 0) & (arr != 1)
        if other.any():
            raise UserError(
                f"{label}: a ground-truth matrix must hold only 0/1 (False/True), it holds other "
                "values; give a boolean matrix"
            )
        return arr.astype(bool)
    if dtype == np.uint64 and arr.size and arr.max() >= 2**63:
        raise UserError(f"{label} holds an index >= 2**63; give reference indices of this pair")
    return arr.astype(np.int64)


def read_plain_npy(path: Path, n_query: int, n_ref: int) -> np.ndarray:
    """A boolean matrix or an index vector from a non-object ``.npy`` (see :func:`_read_plain`)."""
    with open(path, "rb") as fh:
        return _read_plain(fh, f"ground-truth file {where(path)}", n_query, n_ref, allow_vector=True)


def read_npz_matrix(path: Path, n_query: int, n_ref: int, soft: bool) -> tuple[str, np.ndarray]:
    """The GThard (or GTsoft) matrix of a VPR_Tutorial ``.npz``: (key, boolean matrix)."""
    label = f"ground-truth file {where(path)}"
    try:
        with zipfile.ZipFile(path) as zf:
            members = {n[:-4]: n for n in zf.namelist() if n.endswith(".npy")}
            keys = list(members)
            wanted = ("GTsoft", "GThard") if soft else ("GThard", "gt", "ground_truth")
            key = next((k for k in wanted if k in members), keys[0] if len(keys) == 1 else None)
            if key is None:
                shown = ", ".join(repr(k[:40]) for k in keys[:10]) or "none"
                raise UserError(f"{label} holds arrays {shown}; expected GThard (and GTsoft)")
            limit = n_query * n_ref * 8 + 2 * _MAX_HEADER
            if zf.getinfo(members[key]).file_size > limit:
                raise UserError(
                    f"{label}: array {key!r} is larger than a matrix for this pair "
                    f"({n_query} queries x {n_ref} references)"
                )
            with zf.open(members[key]) as fh:
                return key, _read_plain(fh, f"{label} (array {key!r})", n_query, n_ref, allow_vector=False)
    except _ZIP_ERRORS:
        raise UserError(f"{label} is not a readable .npz archive; write it with numpy.savez") from None


# ---- CSV ------------------------------------------------------------------------------------------


def _decode_text(path: Path, label: str) -> str:
    with open(path, "rb") as fh:
        data = fh.read(MAX_TEXT_BYTES + 1)
    if len(data) > MAX_TEXT_BYTES:
        raise UserError(f"{label} is larger than {MAX_TEXT_BYTES >> 20} MiB; expected a CSV of indices")
    if b"\x00" in data:
        raise UserError(
            f"{label} is binary (it holds NUL bytes), not CSV text; give query_index,ref_index rows"
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(
            f"{label} is not UTF-8 text (undecodable byte at offset {exc.start}); "
            "give a CSV of query_index,ref_index rows"
        ) from None


def _is_header(cells: list[str]) -> bool:
    return (
        bool(cells)
        and _HEADER_QUERY.fullmatch(cells[0]) is not None
        and all(_HEADER_REF.fullmatch(c) for c in cells[1:])
    )


def _parse_index(token: str, label: str, line: int, first: bool = False) -> int:
    if _INT_TOKEN.fullmatch(token) and int(token) < 2**63:
        return int(token)
    shown = token if len(token) <= 24 else token[:24] + "..."
    if _INT_TOKEN.fullmatch(token) or (token.isascii() and token.isdigit()):
        why = "is larger than 2**63 - 1"
    elif token.startswith("-") or token.startswith("+"):
        why = "has a sign (indices are non-negative)"
    elif "_" in token:
        why = "has a digit separator"
    elif any(c.isdigit() and not c.isascii() for c in token):
        why = "has non-ASCII digits"
    else:
        why = "is not a decimal integer"
    header = " (or a header of names such as query_index,ref_index)" if first else ""
    raise UserError(
        f"{label}:{line}: {shown!r} {why}; expected ASCII decimal integers "
        f"query_index,ref_index[,ref_index...]{header}"
    )


def read_csv_sets(path: Path, n_query: int) -> list[np.ndarray]:
    """One reference array per query from ``query_index,ref_index[,ref_index...]`` rows.

    Cells are separated by commas, semicolons or spaces; ``#`` starts a comment line. A first row of
    names (``query_index,ref_index``) is a header; a query may appear on one row only.
    """
    label = f"ground-truth file {where(path)}"
    text = _decode_text(path, label)
    sets: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * n_query
    seen: dict[int, int] = {}
    first = True
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        for row in reader:
            line = reader.line_num
            cells = [c for cell in row for c in re.split(r"[\s;]+", cell.strip()) if c]
            if not cells or cells[0].startswith("#"):
                continue
            if first and _is_header(cells):
                first = False
                continue
            values = [_parse_index(c, label, line, first) for c in cells]
            first = False
            q = values[0]
            if q >= n_query:
                raise UserError(
                    f"{label}:{line}: query {q} out of range 0..{n_query - 1} "
                    f"(the query traverse has {n_query} images)"
                )
            if q in seen:
                raise UserError(
                    f"{label}:{line}: query {q} appears again (first on line {seen[q]}); "
                    "give one row per query with all its references: q,r1,r2,..."
                )
            seen[q] = line
            sets[q] = np.asarray(values[1:], dtype=np.int64)
    except csv.Error:
        raise UserError(
            f"{label}:{reader.line_num}: not valid CSV; give query_index,ref_index rows"
        ) from None
    return sets
