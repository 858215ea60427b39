"""Sweep specs of every shape and type: a hypothesis strategy over spec tables (wrong types, dates,
NaN, huge numbers, nested lists and tables, unicode) and hostile TOML text. A spec either parses into
cells or is refused in one line (a UserError); never another exception."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import one_line_error, run_cli, write_spec
from hypothesis import given, settings
from hypothesis import strategies as st

from vprbench.core.errors import UserError
from vprbench.sweep.spec_parse import load_spec, parse_spec

SCALARS = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
    st.dates(),
    st.datetimes(),
    st.times(),
    st.sampled_from(["sad", "flynet", "synthetic", "0-3", "reference", "query", "n", "epochs", "é☃😀"]),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=3)
    | st.dictionaries(
        st.text(max_size=6) | st.sampled_from(["n", "epochs", "speed", "seed"]), inner, max_size=3
    ),
    max_leaves=8,
)


def _table(keys: dict) -> st.SearchStrategy:
    return st.fixed_dictionaries({}, optional=keys)


METHOD = _table(
    {
        "name": st.sampled_from(["sad", "flynet", "seqslam"]) | VALUES,
        "options": VALUES | st.dictionaries(st.sampled_from(["epochs", "n_kc", "ds"]), VALUES, max_size=2),
        "grid": VALUES | st.dictionaries(st.sampled_from(["epochs", "ds"]), VALUES, max_size=2),
        "variants": VALUES,
    }
)
PAIR = _table(
    {
        "dataset": st.just("synthetic") | VALUES,
        "options": VALUES
        | st.dictionaries(st.sampled_from(["n", "speed", "seed", "offset"]), VALUES, max_size=2),
        "grid": VALUES | st.dictionaries(st.sampled_from(["n", "speed"]), VALUES, max_size=2),
        **{
            k: VALUES
            for k in ("name", "tolerance", "reference", "query", "clip_ground_truth", "ground_truth")
        },
    }
)
SWEEP = _table({k: VALUES for k in ("seeds", "seed", "repeats", "warmup", "cache", "name", "recall_at")})
SPEC = st.fixed_dictionaries(
    {"method": st.lists(METHOD, max_size=2) | VALUES, "pair": st.lists(PAIR, max_size=2) | VALUES},
    optional={"sweep": SWEEP | VALUES},
)


MINIMAL = '[[method]]\nname = "sad"\n[[pair]]\ndataset = "synthetic"\n'


@pytest.mark.slow
@settings(max_examples=150)
@given(SPEC)
def test_any_spec_table_parses_or_is_one_line(data):
    try:
        spec = parse_spec(data, Path("/nonexistent-base"), "spec.toml")
        cells = spec.cells()
    except UserError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 600
        return
    assert cells and all(c.key and "\n" not in c.describe() for c in cells)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[sweep]\nseeds = " + "[" * 3000 + "]" * 3000 + "\n", "nests arrays or tables too deeply"),
        ("[sweep]\nrepeats = 1979-05-27T07:32:00Z\n", "repeats must be an integer"),
        ("[sweep]\nseeds = [1979-05-27]\n", "each seed must be an integer"),
        ('[sweep]\nname = "bell\\u0007"\n' + MINIMAL, "name must be a short printable text"),
        ('[[method]]\nname = "sad"\noptions = 5\n[[pair]]\ndataset = "synthetic"\n', "expected a table"),
        (
            '[[method]]\nname = "flynet"\ngrid = { epochs = 5 }\n[[pair]]\ndataset = "synthetic"\n',
            "non-empty list",
        ),
        ('[[method]]\nname = "flynet"\ngrid = [1, 2]\n[[pair]]\ndataset = "synthetic"\n', "expected a table"),
        (
            '[[method]]\nname = "sad"\n[[pair]]\ndataset = "synthetic"\nname = "a\\u001b[31mred"\n',
            "printable",
        ),
        (None, "not valid TOML"),
    ],
    ids=[
        "deep",
        "datetime",
        "date",
        "control-name",
        "options-int",
        "grid-scalar",
        "grid-list",
        "escape",
        "bytes",
    ],
)
def test_hostile_toml_text_is_one_line(tmp_path: Path, capsys, text: str, needle: str):
    path = tmp_path / "spec.toml"
    path.write_bytes(b"\xff\xfe not text" if text is None else text.encode())
    with pytest.raises(UserError, match=needle.replace("[", r"\[")):
        load_spec(path).cells()
    code, _, err = run_cli(capsys, "sweep", str(path), "--dry-run")
    one_line_error(code, err, needle)


@pytest.mark.slow
def test_unicode_labels_are_kept_and_file_names_stay_safe(tmp_path: Path, capsys):
    spec = write_spec(
        tmp_path,
        """
        [sweep]
        name = "café ☃"
        [[method]]
        name = "sad"
        [[pair]]
        name = "Straße/../夜 😀"
        dataset = "synthetic"
        options = { n = 12 }
        """,
    )
    out = tmp_path / "sw"
    code, stdout, err = run_cli(capsys, "sweep", str(spec), "--output", str(out))
    assert code == 0, err
    assert "Straße/../夜 😀" in (out / "report.md").read_text()
    names = [p.name for p in (out / "cells").iterdir()] + [p.name for p in (out / "figures").iterdir()]
    assert all("/" not in n and n.isascii() for n in names)
    assert all(p.resolve().is_relative_to(out.resolve()) for p in out.rglob("*"))
