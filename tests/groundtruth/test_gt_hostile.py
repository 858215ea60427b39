"""Hostile ground-truth files: crafted pickles, bombs, deep nesting, huge indices, bad CSV and matrices.

Every case must end in one UserError line that names the file, quickly, echoing no memory.
"""

from __future__ import annotations

import re
import struct
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from vprbench.core.errors import UserError
from vprbench.groundtruth.groundtruth import GroundTruth, load_ground_truth
from vprbench.groundtruth.gtpickle import Limits, Refused, parse_object_array

# ---- a tiny pickle assembler (protocol 2-4 opcodes) ----------------------------------------------


def K(n: int) -> bytes:  # BININT1
    return b"K" + bytes([n])


def J(n: int) -> bytes:  # BININT
    return b"J" + struct.pack("<i", n)


def LONG1(n: int) -> bytes:
    raw = n.to_bytes((n.bit_length() + 8) // 8, "little", signed=True)
    return b"\x8a" + bytes([len(raw)]) + raw


def U(text: str) -> bytes:  # BINUNICODE
    raw = text.encode()
    return b"X" + struct.pack("<I", len(raw)) + raw


def B(raw: bytes) -> bytes:  # BINBYTES
    return b"B" + struct.pack("<I", len(raw)) + raw


def G(module: str, name: str) -> bytes:  # GLOBAL
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n"


MARK, TUPLE, T1, T2, T3, REDUCE, BUILD = b"(", b"t", b"\x85", b"\x86", b"\x87", b"R", b"b"
EMPTY_LIST, APPEND, APPENDS, NONE, FALSE, TRUE, STOP = b"]", b"a", b"e", b"N", b"\x89", b"\x88", b"."


def PUT(i: int) -> bytes:
    return b"r" + struct.pack("<I", i)


def GET(i: int) -> bytes:
    return b"j" + struct.pack("<I", i)


def dtype(name: str, state: bytes | None = None) -> bytes:
    order = "|" if name.startswith("O") or name[-1] == "1" else "<"
    state = (
        state
        if state is not None
        else MARK + K(3) + U(order) + NONE * 3 + J(-1) + J(-1) + K(63 if name.startswith("O") else 0) + TUPLE
    )
    return G("numpy", "dtype") + U(name) + FALSE + TRUE + T3 + REDUCE + state + BUILD


def reconstruct(shape: tuple[int, ...], dtype_ops: bytes, data: bytes) -> bytes:
    """Ops building ndarray(shape, dtype) from ``data`` (a list for object arrays, bytes otherwise)."""
    dims = b"".join(J(d) for d in shape)
    return (
        G("numpy.core.multiarray", "_reconstruct")
        + G("numpy", "ndarray")
        + K(0)
        + T1
        + B(b"b")
        + T3
        + REDUCE
        + MARK
        + K(1)
        + MARK
        + dims
        + TUPLE
        + dtype_ops
        + FALSE
        + data
        + TUPLE
        + BUILD
    )


def int_array(values: list[int], name: str = "i8") -> bytes:
    raw = np.asarray(values, dtype=np.dtype("<" + name)).tobytes()
    return reconstruct((len(values),), dtype(name), B(raw))


def int_list(values: list[int]) -> bytes:
    return EMPTY_LIST + (MARK + b"".join(J(v) for v in values) + APPENDS if values else b"")


def rows_pickle(row_ops: list[tuple[bytes, bytes]]) -> bytes:
    """An object array (n, 2) whose flat list holds each row's query and reference ops."""
    items = b"".join(q + r for q, r in row_ops)
    data = EMPTY_LIST + (MARK + items + APPENDS if row_ops else b"")
    return b"\x80\x02" + reconstruct((len(row_ops), 2), dtype("O8"), data) + STOP


def write_npy(path: Path, payload: bytes, shape: tuple[int, ...]) -> Path:
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": shape})
        fh.write(payload)
    return path


def refused(path: Path, n_query: int = 3, n_ref: int = 3, match: str = "", echo: bool = False) -> str:
    """Load ``path``, expect one UserError line naming it (echoing no long number unless ``echo``)."""
    with pytest.raises(UserError) as info:
        load_ground_truth(path, n_query, n_ref)
    msg = str(info.value)
    assert "\n" not in msg and path.name in msg, msg
    assert echo or not re.search(r"\d{12,}", msg), msg  # no addresses or memory contents
    assert re.search(match, msg), msg
    return msg


# ---- the assembler builds what numpy reads, and what the reader reads -----------------------------


def test_assembled_pickle_is_read_like_numpy_reads_it(tmp_path):
    payload = rows_pickle([(K(0), int_array([0, 1])), (K(1), int_list([1, 2])), (K(2), int_array([2], "u2"))])
    path = write_npy(tmp_path / "gt.npy", payload, (3, 2))
    trusted = np.load(path, allow_pickle=True)  # our own bytes: safe to compare against numpy here
    gt = load_ground_truth(path, 3, 3)
    expected = [sorted(set(np.ravel(r).tolist())) for r in trusted[:, 1]]
    assert [gt.refs(q).tolist() for q in range(3)] == expected


# ---- the attacks of issue 12 ---------------------------------------------------------------------


def _field_dtype_state(offset: int, with_dict: bool) -> bytes:
    names = MARK + U("a") + TUPLE
    field = MARK + dtype("i8") + J(offset) + TUPLE
    fields = (b"}" + U("a") + field + b"s") if with_dict else (MARK + U("a") + field + TUPLE)
    return MARK + K(3) + U("|") + NONE + names + fields + J(8) + K(1) + K(16) + TUPLE


@pytest.mark.parametrize("with_dict", [True, False])
def test_dtype_with_a_field_past_its_itemsize_is_refused_without_echoing_memory(tmp_path, with_dict):
    evil_dtype = dtype("V8", _field_dtype_state(1 << 20, with_dict))
    evil_array = reconstruct((1,), evil_dtype, B(b"\x00" * 8))
    path = write_npy(tmp_path / "gt.npy", rows_pickle([(K(0), evil_array)]), (1, 2))
    msg = refused(path, 1, 1, "refused ground-truth file")
    assert "dict" in msg or "dtype" in msg
    # the same field trick on an accepted integer name
    evil_dtype = dtype("i8", _field_dtype_state(1 << 20, with_dict))
    path = write_npy(
        tmp_path / "gt2.npy", rows_pickle([(K(0), reconstruct((1,), evil_dtype, B(b"\0" * 8)))]), (1, 2)
    )
    refused(path, 1, 1, "refused ground-truth file")


def test_dtype_with_its_own_itemsize_or_unknown_name_is_refused(tmp_path):
    state = MARK + K(3) + U("<") + NONE * 3 + J(4096) + J(-1) + K(0) + TUPLE
    path = write_npy(
        tmp_path / "gt.npy",
        rows_pickle([(K(0), reconstruct((1,), dtype("i8", state), B(b"\0" * 8)))]),
        (1, 2),
    )
    refused(path, 1, 1, "item size")
    for name in ("V8", "f8", "S8", "i8,i8", "b1", "M8[s]"):
        row = (K(0), reconstruct((1,), dtype(name), B(b"\0" * 8)))
        path = write_npy(tmp_path / "n.npy", rows_pickle([row]), (1, 2))
        refused(path, 1, 1, "dtype")


def test_payload_size_must_match_shape_exactly(tmp_path):
    for raw in (b"\0" * 7, b"\0" * 9, b""):
        path = write_npy(
            tmp_path / "gt.npy", rows_pickle([(K(0), reconstruct((1,), dtype("i8"), B(raw)))]), (1, 2)
        )
        refused(path, 1, 1, "needs 8 bytes")


@pytest.mark.slow
def test_memo_bomb_of_the_issue_is_capped_fast(tmp_path):
    """One memoised list of 10**6 ints referenced 200 times (4.9 MB): refused in seconds, not 152 s."""
    chunks = (MARK + b"".join(J(v) for v in range(s, s + 1000)) + APPENDS for s in range(0, 10**6, 1000))
    big = EMPTY_LIST + PUT(0) + b"".join(chunks)
    rows = [(K(0), big)] + [(K(q), GET(0)) for q in range(1, 200)]
    path = write_npy(tmp_path / "bomb.npy", rows_pickle(rows), (200, 2))
    start = time.perf_counter()
    refused(path, 200, 200, "more than 20000000 elements")
    assert time.perf_counter() - start < 20


def test_small_memo_bomb_with_low_cap_finishes_small(tmp_path):
    import tracemalloc

    inner = EMPTY_LIST + PUT(0) + MARK + b"".join(K(v) for v in range(100)) + APPENDS
    layer = EMPTY_LIST + PUT(1) + MARK + GET(0) * 100 + APPENDS  # 10**4, then 10**6, ... by reference
    outer = EMPTY_LIST + MARK + GET(1) * 100 + APPENDS
    payload = (
        b"\x80\x02"
        + reconstruct(
            (1, 2), dtype("O8"), EMPTY_LIST + MARK + K(0) + inner + b"0" + layer + b"0" + outer + APPENDS
        )
        + STOP
    )
    tracemalloc.start()
    try:
        with pytest.raises(Refused, match="more than 100000 elements"):
            parse_object_array(payload, Limits(max_elements=100_000))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20


def test_changing_a_list_after_sharing_it_is_refused():
    # rows share list 0, then it is filled: would multiply its size after the count was taken
    items = EMPTY_LIST + MARK + K(0) + EMPTY_LIST + PUT(0) + K(1) + GET(0) + APPENDS
    fill = GET(0) + MARK + K(1) + K(2) + APPENDS
    payload = b"\x80\x02" + reconstruct((2, 2), dtype("O8"), items + fill) + STOP
    with pytest.raises(Refused, match="after using it"):
        parse_object_array(payload)


@pytest.mark.parametrize("kind", ["lists", "tuples", "marks"])
def test_deep_nesting_is_refused(tmp_path, kind):
    n = 100_000
    if kind == "lists":
        deep = EMPTY_LIST * n + APPEND * (n - 1)
    elif kind == "tuples":
        deep = K(0) + T1 * n
    else:
        deep = MARK * n + TUPLE * n
    path = write_npy(tmp_path / "deep.npy", rows_pickle([(K(0), deep)]), (1, 2))
    start = time.perf_counter()
    refused(path, 1, 1, "deeper than|nested MARKs")
    assert time.perf_counter() - start < 10


@pytest.mark.parametrize(
    "module,name",
    [
        ("os", "system"),
        ("posix", "system"),
        ("builtins", "eval"),
        ("builtins", "exec"),
        ("subprocess", "Popen"),
        ("numpy", "load"),
        ("numpy.lib.npyio", "load"),
        ("pickle", "loads"),
        ("__builtin__", "getattr"),
        ("copy_reg", "_reconstructor"),
    ],
)
def test_globals_outside_the_allowed_names_are_refused(tmp_path, module, name):
    marker = tmp_path / "pwned"
    call = G(module, name) + MARK + U(f"touch {marker}") + TUPLE + REDUCE
    path = write_npy(tmp_path / "evil.npy", rows_pickle([(K(0), call)]), (1, 2))
    refused(path, 1, 1, f"refused global {re.escape(module)}.{re.escape(name)}")
    stack_global = b"\x80\x04" + U(module) + U(name) + b"\x93" + MARK + U(f"touch {marker}") + TUPLE + REDUCE
    path = write_npy(tmp_path / "evil4.npy", stack_global + STOP, (1, 2))
    refused(path, 1, 1, "refused global")
    assert not marker.exists()


def test_allowed_names_called_the_wrong_way_are_refused(tmp_path):
    cases = {
        "ndarray": G("numpy", "ndarray") + MARK + K(3) + TUPLE + REDUCE,
        "reconstruct of a global": G("numpy.core.multiarray", "_reconstruct")
        + G("numpy", "dtype")
        + K(0)
        + T1
        + B(b"b")
        + T3
        + REDUCE,
        "codecs": G("_codecs", "encode") + U("x") + U("rot13") + T2 + REDUCE,
        "build on int": K(1) + MARK + TUPLE + BUILD,
        "newobj": G("numpy", "dtype") + MARK + TUPLE + b"\x81",
        "inst": b"(ios\nsystem\n",
        "dict": b"}",
        "float": b"G" + struct.pack(">d", 1.5),
        "persid": b"Pabc\n",
        "ext": b"\x82\x01",
    }
    for what, ops in cases.items():
        path = write_npy(tmp_path / f"odd-{what.replace(' ', '-')}.npy", rows_pickle([(K(0), ops)]), (1, 2))
        refused(path, 1, 1, "refused ground-truth file")


@pytest.mark.parametrize(
    "ops", [LONG1(2**63), LONG1(2**64 + 5), LONG1(-(2**63) - 1), LONG1(2**900), b"L" + b"9" * 5000 + b"L\n"]
)
def test_indices_beyond_64_bits_in_the_pickle(tmp_path, ops):
    path = write_npy(tmp_path / "big.npy", rows_pickle([(K(0), EMPTY_LIST + ops + APPEND)]), (1, 2))
    refused(path, 1, 1, "64 bits|malformed")


def test_uint64_indices_from_two_to_the_63(tmp_path):
    raw = np.array([2**63], dtype="<u8").tobytes()
    row = (K(0), reconstruct((1,), dtype("u8"), B(raw)))
    path = write_npy(tmp_path / "u.npy", rows_pickle([row]), (1, 2))
    refused(path, 1, 1, "64 bits")
    scalar = G("numpy.core.multiarray", "scalar") + dtype("u8") + B(raw) + T2 + REDUCE
    path = write_npy(tmp_path / "s.npy", rows_pickle([(scalar, int_list([0]))]), (1, 2))
    refused(path, 1, 1, "64 bits")
    np.save(tmp_path / "v.npy", np.array([2**63], dtype=np.uint64))
    refused(tmp_path / "v.npy", 1, 1, "2\\*\\*63")


def test_numpy_scalars_as_query_indices_are_read(tmp_path):
    scalar = G("numpy.core.multiarray", "scalar") + dtype("i4") + B(struct.pack("<i", 2)) + T2 + REDUCE
    path = write_npy(tmp_path / "s.npy", rows_pickle([(scalar, int_list([1]))]), (1, 2))
    assert load_ground_truth(path, 3, 3).refs(2).tolist() == [1]
    bad = G("numpy.core.multiarray", "scalar") + dtype("i4") + B(b"\0" * 3) + T2 + REDUCE
    refused(write_npy(tmp_path / "b.npy", rows_pickle([(bad, int_list([1]))]), (1, 2)), 3, 3, "scalar")


@pytest.mark.parametrize(
    "query,refs,match",
    [
        (K(0), int_array([0, 1]), None),  # control: a valid row
        (K(0), reconstruct((2, 1), dtype("i8"), B(b"\0" * 16)), "shape \\(2, 1\\)"),
        (K(0), U("0 1"), "a string"),
        (K(0), NONE, "None"),
        (K(0), EMPTY_LIST + EMPTY_LIST + APPEND, "holds a list"),
        (TRUE, int_list([0]), "query index is a bool"),
        (EMPTY_LIST, int_list([0]), "query index is a list"),
        (U("0"), int_list([0]), "query index is a string"),
    ],
)
def test_rows_of_the_wrong_type(tmp_path, query, refs, match):
    path = write_npy(tmp_path / "rows.npy", rows_pickle([(query, refs)]), (1, 2))
    if match is None:
        assert load_ground_truth(path, 1, 3).refs(0).tolist() == [0, 1]
    else:
        refused(path, 1, 3, match)


def test_rows_of_the_wrong_shape(tmp_path):
    three = (
        b"\x80\x02"
        + reconstruct((1, 3), dtype("O8"), EMPTY_LIST + MARK + K(0) + int_list([0]) + K(5) + APPENDS)
        + STOP
    )
    refused(write_npy(tmp_path / "a.npy", three, (1, 3)), 1, 1, "shape \\(1, 3\\)")
    row = EMPTY_LIST + MARK + K(0) + int_list([0]) + K(1) + APPENDS  # a 1-D array of 3-item rows
    flat = b"\x80\x02" + reconstruct((1,), dtype("O8"), EMPTY_LIST + row + APPEND) + STOP
    refused(write_npy(tmp_path / "b.npy", flat, (1,)), 1, 1, "row 0 is a list of 3 items")
    three_d = b"\x80\x02" + reconstruct((1, 1, 2), dtype("O8"), int_list([0, 0])) + STOP
    refused(write_npy(tmp_path / "c.npy", three_d, (1, 1, 2)), 1, 1, "shape")
    refused(write_npy(tmp_path / "d.npy", rows_pickle([(K(0), int_list([0]))]), (2, 2)), 1, 1, "header says")
    short = b"\x80\x02" + reconstruct((2, 2), dtype("O8"), int_list([0, 0])) + STOP
    refused(write_npy(tmp_path / "e.npy", short, (2, 2)), 1, 1, "not a list of 4")


def test_truncated_trailing_and_empty_pickles(tmp_path):
    good = rows_pickle([(K(0), int_list([0]))])
    for name, payload in {
        "trunc": good[:-5],
        "trail": good + b"junk",
        "empty": b"",
        "nostop": good[:-1],
        "garbage": b"\xff\xfe\xfd",
    }.items():
        refused(write_npy(tmp_path / f"{name}.npy", payload, (1, 2)), 1, 1, "refused ground-truth file")


def test_a_top_level_value_other_than_an_object_array(tmp_path):
    for payload in (
        b"\x80\x02" + int_list([0, 1]) + STOP,
        b"\x80\x02K\x05.",
        b"\x80\x02" + int_array([1]) + STOP,
    ):
        refused(write_npy(tmp_path / "x.npy", payload, (1, 2)), 1, 1, "not an object array of rows")


def test_duplicate_query_rows_in_the_pickle(tmp_path):
    rows = [(K(0), int_list([0])), (K(0), int_list([1]))]
    path = write_npy(tmp_path / "dup.npy", rows_pickle(rows), (2, 2))
    refused(path, 1, 2, "rows 0 and 1 both name query 0")


def test_pickle_larger_than_the_byte_cap():
    with pytest.raises(Refused, match="more than the limit"):
        parse_object_array(b"\x80\x02" + b"N" * 2000 + b".", Limits(max_bytes=1000))


# ---- .npy headers and boolean matrices ------------------------------------------------------------


def _npy_with_header(path: Path, header: str, body: bytes = b"") -> Path:
    raw = header.encode("latin-1")
    path.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(raw)) + raw + body)
    return path


@pytest.mark.parametrize(
    "header,match",
    [
        ("{'descr': [('a', '<i8'), ('b', '|b1')], 'fortran_order': False, 'shape': (3, 3)}", "structured"),
        ("{'descr': '<f16', 'fortran_order': False, 'shape': (3, 3)}", "f16"),
        ("{'descr': '|V8', 'fortran_order': False, 'shape': (3, 3)}", "V8"),
        ("{'descr': '|b1', 'fortran_order': False, 'shape': (3, 3, 3)}", "shape \\(3, 3, 3\\)"),
        ("{'descr': '|b1', 'fortran_order': False, 'shape': (3000000000, 3000000000)}", "shape"),
        ("{'descr': '|b1', 'fortran_order': 'yes', 'shape': (3, 3)}", "fortran_order"),
        ("{'descr': '|b1', 'fortran_order': False, 'shape': (-3, 3)}", "shape"),
        ("{'descr': '|b1', 'fortran_order': False, 'shape': (3, 3), 'x': 1}", "exactly"),
        (
            "{'descr': '|b1', 'fortran_order': False, 'shape': " + "(" * 300 + ")" * 300 + "}",
            "unreadable|shape",
        ),
        ("__import__('os').system('true')", "unreadable"),
        ("{'descr': '|b1', 'fortran_order': False, 'shape': (3, 3)}", "truncated"),
    ],
)
def test_bad_npy_headers(tmp_path, header, match):
    refused(_npy_with_header(tmp_path / "m.npy", header), 3, 3, match)


def test_boolean_matrix_values_dtype_and_order(tmp_path):
    m = np.zeros((4, 3), dtype=bool)
    m[[0, 1, 3], [0, 1, 2]] = True
    np.save(tmp_path / "f.npy", np.asfortranarray(m))
    assert [load_ground_truth(tmp_path / "f.npy", 3, 4).refs(q).tolist() for q in range(3)] == [[0], [1], [3]]
    np.save(tmp_path / "i.npy", m.astype(">i4"))
    assert load_ground_truth(tmp_path / "i.npy", 3, 4).refs(2).tolist() == [3]
    np.save(tmp_path / "two.npy", m.astype(np.uint8) * 2)
    refused(tmp_path / "two.npy", 3, 4, "only 0/1")
    raw = bytearray((tmp_path / "f.npy").read_bytes())
    raw[-1] = 7  # a bool byte that is neither 0 nor 1
    (tmp_path / "b.npy").write_bytes(bytes(raw))
    refused(tmp_path / "b.npy", 3, 4, "only 0/1")
    np.save(tmp_path / "nan.npy", np.full((4, 3), np.nan))
    refused(tmp_path / "nan.npy", 3, 4, "only 0/1")
    np.save(tmp_path / "s.npy", np.zeros((4, 3), dtype=[("a", "<i4"), ("b", "<i4")]))
    refused(tmp_path / "s.npy", 3, 4, "structured")
    np.save(tmp_path / "v.npy", np.zeros(3, dtype=bool))
    refused(tmp_path / "v.npy", 3, 4, "shape \\(3,\\)")


def test_npz_that_is_not_a_zip_or_holds_the_wrong_thing(tmp_path):
    (tmp_path / "a.npz").write_bytes(b"PK\x03\x04 not really")
    refused(tmp_path / "a.npz", 3, 4, "not a readable .npz")
    np.savez(tmp_path / "b.npz", x=np.zeros((4, 3), bool), y=np.zeros((4, 3), bool))
    refused(tmp_path / "b.npz", 3, 4, "expected GThard")
    np.savez(tmp_path / "c.npz", GThard=np.array([[{"a": 1}]], dtype=object))
    refused(tmp_path / "c.npz", 3, 4, "pickled objects|shape")
    with zipfile.ZipFile(tmp_path / "d.npz", "w", zipfile.ZIP_DEFLATED) as zf:  # a small zip bomb
        zf.writestr("GThard.npy", b"\0" * (50 * 2**20))
    start = time.perf_counter()
    refused(tmp_path / "d.npz", 3, 4, "larger than a matrix")
    assert time.perf_counter() - start < 5
    np.savez(tmp_path / "e.npz", GThard=np.zeros((4, 3), dtype=bool))
    refused(tmp_path / "e.npz", 3, 4, "no query with a true reference")


# ---- CSV --------------------------------------------------------------------------------------------


def _csv(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / "gt.csv"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


@pytest.mark.parametrize(
    "text,match",
    [
        ("0,1_0\n", "digit separator"),
        ("0,\u0661\u0662\n", "non-ASCII digits"),
        ("0,\uff11\n", "non-ASCII digits"),
        ("0,1.0\n", "not a decimal integer"),
        ("0,1e3\n", "not a decimal integer"),
        ("0,-1\n", "sign"),
        ("+0,1\n", "sign"),
        ("0,99999999999999999999\n", "larger than 2\\*\\*63"),
        ("0,9223372036854775808\n", "larger than 2\\*\\*63"),
        ("0," + "9" * 5000 + "\n", "larger than|not a decimal"),
        ("0,0\n0,1\n", "query 0 appears again \\(first on line 1\\)"),
        ("foo,bar\n0,0\n", "gt.csv':1: 'foo'.*header of names"),
        ("x,y\n0,0\n", "gt.csv':1"),
        ("0,0\nquery_index,ref_index\n", "gt.csv':2"),
        ("0,0\n5,0\n", "query 5 out of range"),
        ("0,0\n1,7\n", "names reference 7"),
        ("0\n1\n", "no query with a true reference"),
        ("query_index,ref_index\n", "no query with a true reference"),
        ("", "no query with a true reference"),
        (b"0,0\n\x00\x01\x02", "binary"),
        (b"0,\xe9\n", "not UTF-8"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "binary"),
    ],
)
def test_csv_is_parsed_strictly(tmp_path, text, match):
    refused(_csv(tmp_path, text), 3, 4, match, echo=True)  # a CSV token may be shown


def test_csv_forms_that_are_accepted(tmp_path):
    for text in (
        "query_index,ref_index\n0,0 1\n1,2;3\n",
        "\ufeffquery,refs\r\n0,0,1\r\n1,3,2\r\n",
        "# made by hand\nq ref\n\n0 1 0\n1\t2\t3\n2\n",
        '"query_index","ref_index"\n"0","0 1"\n1,2,3\n',
        "1,3,2,2\n0,1,0,001\n0000002\n",
    ):
        gt = load_ground_truth(_csv(tmp_path, text), 3, 4)
        assert [gt.refs(q).tolist() for q in range(3)] == [[0, 1], [2, 3], []], text


# ---- no true reference ----------------------------------------------------------------------------


def test_no_true_reference_after_dropping_padding(tmp_path):
    rows = [(K(0), int_list([5, 6])), (K(1), int_list([7]))]
    path = write_npy(tmp_path / "pad.npy", rows_pickle(rows), (2, 2))
    with pytest.raises(UserError, match="no query with a true reference once indices outside"):
        load_ground_truth(path, 2, 3, out_of_range="drop")


def test_evaluate_refuses_ground_truth_without_positives():
    from vprbench.api.method import MatchResult
    from vprbench.results.evaluate import evaluate

    gt = GroundTruth.distance_tolerance(np.array([[0.0, 0.0]]), np.array([[100.0, 0.0]]), 10.0)
    res = MatchResult(best=np.array([0]), confidence=np.array([1.0]))
    with pytest.raises(UserError, match="distance tolerance 10 m.*no query with a true reference"):
        evaluate(res, gt)


def test_cli_exits_with_one_line_on_ground_truth_without_positives(tiny_folders, tmp_path, capsys):
    from helpers import run_cli

    ref, query = tiny_folders
    (tmp_path / "gt.csv").write_text("".join(f"{q}\n" for q in range(12)))
    code, out, err = run_cli(
        capsys,
        "run",
        "--method",
        "sad",
        "--reference",
        str(ref),
        "--query",
        str(query),
        "--ground-truth",
        str(tmp_path / "gt.csv"),
        "--warmup",
        "0",
        "--output",
        str(tmp_path / "out"),
    )
    assert code != 0 and "Traceback" not in err + out
    assert "no query with a true reference" in err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_from_sets_refuses_values_that_are_not_indices():
    for bad in ([True], [1.5], ["1"], [2**63]):
        with pytest.raises(UserError, match="query 0"):
            GroundTruth.from_sets([bad], 3)


def test_matrix_constructor_checks_ndim_and_dtype():
    with pytest.raises(UserError, match="2-D"):
        GroundTruth.from_matrix(np.zeros((2, 2, 2), bool), 2, 2)
    with pytest.raises(UserError, match="2-D"):
        GroundTruth.from_matrix(np.zeros((2, 2), dtype=[("a", "i4")]), 2, 2)
    with pytest.raises(UserError, match="2-D"):
        GroundTruth.from_matrix(np.array([["a", "b"], ["c", "d"]]), 2, 2)


def test_error_paths_never_name_the_file_on_two_lines(tmp_path):
    weird = tmp_path / "gt\nsecond line.csv"
    weird.write_text("x\n")
    with pytest.raises(UserError) as info:
        load_ground_truth(weird, 1, 1)
    assert "\n" not in str(info.value)
