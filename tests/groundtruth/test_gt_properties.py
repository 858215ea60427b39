"""Property-based tests (hypothesis, deterministic profile): ground-truth readers, CSV, evaluator invariants.

About 950 examples in all: round trips through VPR-Bench pickles, byte mutations of valid files (only
UserError, quickly), the CSV parser on valid and arbitrary input, and the metrics of spec v1.
"""

from __future__ import annotations

import pickle
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import SCORES

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from vprbench.api.method import MatchResult  # noqa: E402
from vprbench.core.errors import UserError  # noqa: E402
from vprbench.groundtruth.groundtruth import GroundTruth, load_ground_truth  # noqa: E402
from vprbench.results.evaluate import evaluate  # noqa: E402

INT_DTYPES = ["<i8", ">i8", "<i4", ">i4", "<u4", "<i2", ">u2", "u1", "i1", "<u8"]


@st.composite
def ground_truths(draw, max_n: int = 24):
    """(n_query, n_ref, sets) with at least one query that has a true reference."""
    n_query = draw(st.integers(1, max_n))
    n_ref = draw(st.integers(1, max_n))
    sets = [sorted(draw(st.sets(st.integers(0, n_ref - 1), max_size=6))) for _ in range(n_query)]
    if not any(sets):
        q = draw(st.integers(0, n_query - 1))
        sets[q] = [draw(st.integers(0, n_ref - 1))]
    return n_query, n_ref, sets


@st.composite
def vprbench_arrays(draw, sets: list[list[int]]):
    """An object array of VPR-Bench rows for ``sets``, in one of the layouts numpy users write."""
    queries = [q for q, refs in enumerate(sets) if refs or draw(st.booleans())]
    queries = draw(st.permutations(queries))
    rows = []
    for q in queries:
        refs = sets[q]
        form = draw(
            st.sampled_from(
                ["list", "tuple", "array", "int"] if len(refs) == 1 else ["list", "tuple", "array"]
            )
        )
        if form == "array":
            dtype = draw(st.sampled_from([d for d in INT_DTYPES if not refs or max(refs) < 100]))
            value = np.array(refs, dtype=dtype)
        elif form == "int":
            value = refs[0]
        else:
            value = list(refs) if form == "list" else tuple(refs)
        query = draw(st.sampled_from([int, np.int64, np.int32, np.uint16]))(q)
        rows.append((query, value))
    if draw(st.booleans()):
        arr = np.empty((len(rows), 2), dtype=object)
        for i, (q, refs) in enumerate(rows):
            arr[i, 0], arr[i, 1] = q, refs
        if draw(st.booleans()):
            arr = np.asfortranarray(arr)
    else:
        arr = np.empty(len(rows), dtype=object)
        for i, (q, refs) in enumerate(rows):
            arr[i] = [q, refs]
    return arr


def _write(path: Path, arr: np.ndarray, protocol: int | None) -> None:
    if protocol is None:
        np.save(path, arr, allow_pickle=True)
        return
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": arr.shape})
        pickle.dump(arr, fh, protocol=protocol)


@pytest.mark.slow
@settings(max_examples=200)
@given(data=st.data(), gt=ground_truths(), protocol=st.sampled_from([None, 0, 2, 3, 4, 5]))
def test_vprbench_pickle_round_trip(tmp_path, data, gt, protocol):
    n_query, n_ref, sets = gt
    arr = data.draw(vprbench_arrays(sets))
    path = tmp_path / "ground_truth_new.npy"
    _write(path, arr, protocol)
    loaded = load_ground_truth(path, n_query, n_ref)
    assert [loaded.refs(q).tolist() for q in range(n_query)] == sets
    assert loaded.description == "file ground_truth_new.npy"


def _valid_file(tmp_path: Path, sets: list[list[int]], protocol: int | None = None) -> bytes:
    arr = np.empty((len(sets), 2), dtype=object)
    for q, refs in enumerate(sets):
        arr[q, 0], arr[q, 1] = q, (np.array(refs, dtype=np.int64) if q % 2 else list(refs))
    _write(tmp_path / "seed.npy", arr, protocol)
    return (tmp_path / "seed.npy").read_bytes()


@st.composite
def mutations(draw, size: int):
    """A list of edits of a file of ``size`` bytes: flips, overwrites, inserts, deletions, truncation."""
    edits = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "byte", "insert", "delete", "truncate", "duplicate"]))
        pos = draw(st.integers(0, max(size - 1, 0)))
        edits.append((kind, pos, draw(st.binary(min_size=1, max_size=8)), draw(st.integers(1, 64))))
    return edits


def _mutate(raw: bytes, edits) -> bytes:
    buf = bytearray(raw)
    for kind, pos, blob, n in edits:
        pos = min(pos, max(len(buf) - 1, 0))
        if kind == "flip" and buf:
            buf[pos] ^= 1 << (blob[0] % 8)
        elif kind == "byte" and buf:
            buf[pos] = blob[0]
        elif kind == "insert":
            buf[pos:pos] = blob
        elif kind == "delete":
            del buf[pos : pos + n]
        elif kind == "truncate":
            del buf[pos:]
        elif kind == "duplicate":
            buf[pos:pos] = buf[pos : pos + n]
    return bytes(buf)


def _load_or_user_error(path: Path, n_query: int, n_ref: int) -> None:
    start = time.perf_counter()
    try:
        gt = load_ground_truth(path, n_query, n_ref, out_of_range="drop")
    except UserError as exc:
        assert "\n" not in str(exc) and path.name in str(exc)
    else:
        assert gt.n_query == n_query and gt.has_positive.any()
        assert ((gt.indices >= 0) & (gt.indices < n_ref)).all()
    assert time.perf_counter() - start < 5


@pytest.mark.slow
@settings(max_examples=250)
@given(gt=ground_truths(max_n=10), data=st.data(), protocol=st.sampled_from([None, 0, 2, 5]))
def test_mutated_vprbench_files_only_give_user_errors(tmp_path, gt, data, protocol):
    n_query, n_ref, sets = gt
    raw = _valid_file(tmp_path, sets, protocol)
    edits = data.draw(mutations(len(raw)))
    path = tmp_path / "ground_truth_new.npy"
    path.write_bytes(_mutate(raw, edits))
    _load_or_user_error(path, n_query, n_ref)


_OPCODES = [
    bytes([c])
    for c in b"IJKMLSTUBC\x8e\x96\x97\x98NV\x8cX\x8d\x88\x89FG]al)t\x85\x86\x87}ds"
    b"u\x8f\x90\x91012(ehgjpqr\x94c\x93Rbio\x81\x92\x82\x83\x84\x80\x95PQ."
]


@pytest.mark.slow
@settings(max_examples=150)
@given(gt=ground_truths(max_n=6), data=st.data(), protocol=st.sampled_from([None, 2]))
def test_opcode_substitutions_only_give_user_errors(tmp_path, gt, data, protocol):
    """Replace, insert or drop whole opcodes in the pickle part (past the .npy header)."""
    n_query, n_ref, sets = gt
    raw = bytearray(_valid_file(tmp_path, sets, protocol))
    start = 10 + int.from_bytes(raw[8:10], "little")
    for _ in range(data.draw(st.integers(1, 3))):
        pos = data.draw(st.integers(start, len(raw) - 1))
        op = data.draw(st.sampled_from(_OPCODES))
        action = data.draw(st.sampled_from(["replace", "insert", "drop"]))
        if action == "replace":
            raw[pos : pos + 1] = op
        elif action == "insert":
            raw[pos:pos] = op
        else:
            del raw[pos]
    path = tmp_path / "ground_truth_new.npy"
    path.write_bytes(bytes(raw))
    _load_or_user_error(path, n_query, n_ref)


# ---- CSV --------------------------------------------------------------------------------------------


@pytest.mark.slow
@settings(max_examples=120)
@given(gt=ground_truths(), data=st.data())
def test_csv_round_trip_in_any_accepted_layout(tmp_path, gt, data):
    n_query, n_ref, sets = gt
    sep = data.draw(st.sampled_from([",", ";", " ", "\t", ", ", " ; "]))
    newline = data.draw(st.sampled_from(["\n", "\r\n"]))
    header = data.draw(
        st.sampled_from(
            [
                None,
                "query_index,ref_index",
                "query,refs",
                "q ref",
                "query_id;db_index",
                "Query_Index,Ref_Index_1,Ref_Index_2",
            ]
        )
    )
    order = data.draw(st.permutations(range(n_query)))
    lines = [header] if header else []
    for q in order:
        if sets[q] or data.draw(st.booleans()):
            cells = [str(q)] + [data.draw(st.sampled_from(["", "0", "00"])) + str(r) for r in sets[q]]
            lines.append(sep.join(cells))
        if data.draw(st.integers(0, 9)) == 0:
            lines.append(data.draw(st.sampled_from(["", "# a comment", "   "])))
    path = tmp_path / "gt.csv"
    path.write_bytes((newline.join(lines) + newline).encode())
    loaded = load_ground_truth(path, n_query, n_ref)
    assert [loaded.refs(q).tolist() for q in range(n_query)] == sets


@settings(max_examples=120)
@given(
    text=st.one_of(
        st.text(max_size=80),
        st.binary(max_size=80),
        st.lists(
            st.sampled_from(
                [
                    "0",
                    "1",
                    "2",
                    ",",
                    " ",
                    "\n",
                    "_",
                    "-",
                    ".",
                    "\u0663",
                    "#",
                    "query_index",
                    "ref",
                    "9" * 20,
                    '"',
                    "\x00",
                    "\r",
                ]
            ),
            max_size=30,
        ).map("".join),
    )
)
def test_arbitrary_csv_only_gives_user_errors(tmp_path, text):
    path = tmp_path / "gt.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text)
    _load_or_user_error(path, 3, 3)


@settings(max_examples=60)
@given(
    values=st.lists(
        st.text(alphabet=st.characters(categories=["Nd", "No", "Pc", "Pd", "Po"]), min_size=1, max_size=4),
        min_size=1,
        max_size=4,
    )
)
def test_csv_accepts_only_ascii_decimal_tokens(tmp_path, values):
    path = tmp_path / "gt.csv"
    path.write_text("0," + ",".join(values) + "\n", encoding="utf-8")
    ascii_ints = all(v.isascii() and v.isdigit() and int(v) < 3 for v in values)
    if ascii_ints:
        assert load_ground_truth(path, 1, 3).refs(0).tolist() == sorted({int(v) for v in values})
    else:
        with pytest.raises(UserError):
            load_ground_truth(path, 1, 3)


# ---- evaluator invariants ---------------------------------------------------------------------------


@st.composite
def scored_pairs(draw, distinct: bool):
    n_query, n_ref, sets = draw(ground_truths(max_n=16))
    n_ref = max(n_ref, max((max(s) for s in sets if s), default=0) + 1)
    if distinct:  # no ties anywhere: argmax and top-k agree on the order
        scores = np.asarray(draw(st.permutations(range(n_query * n_ref))), dtype=np.float64)
    else:
        scores = np.asarray(
            draw(
                st.lists(
                    st.sampled_from([0.0, 0.25, 0.5, 1.0]), min_size=n_query * n_ref, max_size=n_query * n_ref
                )
            ),
            dtype=np.float64,
        )
    unmatched = np.asarray(draw(st.lists(st.booleans(), min_size=n_query, max_size=n_query)))
    return sets, n_ref, scores.reshape(n_query, n_ref), unmatched


def _metrics(sets, n_ref, scores, unmatched):
    gt = GroundTruth.from_sets(sets, n_ref)
    return evaluate(MatchResult.from_scores(scores, valid=~unmatched), gt)[0]


@pytest.mark.slow
@settings(max_examples=120)
@given(case=scored_pairs(distinct=False))
def test_metrics_lie_in_unit_interval(case):
    m = _metrics(*case)
    for key in SCORES:
        assert m[key] is None or 0.0 <= m[key] <= 1.0 + 1e-12, (key, m[key])
    assert m["n_queries"] == sum(1 for s in case[0] if s)


@pytest.mark.slow
@settings(max_examples=100)
@given(case=scored_pairs(distinct=False), data=st.data())
def test_metrics_do_not_depend_on_query_order(case, data):
    sets, n_ref, scores, unmatched = case
    perm = np.asarray(data.draw(st.permutations(range(len(sets)))))
    a = _metrics(sets, n_ref, scores, unmatched)
    b = _metrics([sets[i] for i in perm], n_ref, scores[perm], unmatched[perm])
    for key in SCORES:
        assert (a[key] is None and b[key] is None) or a[key] == pytest.approx(b[key], abs=1e-12), key


@pytest.mark.slow
@settings(max_examples=100)
@given(case=scored_pairs(distinct=True))
def test_recall_at_k_grows_with_k(case):
    m = _metrics(*case)
    r1, r5, r10 = m["recall_at_1"], m["recall_at_5"], m["recall_at_10"]
    assert r5 is None or r1 <= r5 + 1e-12
    assert r10 is None or r5 <= r10 + 1e-12
