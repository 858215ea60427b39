"""Property-based tests of the parsers that read users' files and names: UTM names, positions CSVs,
image listing under arbitrary Unicode names. Each either succeeds or raises one UserError."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vprbench.core.errors import UserError
from vprbench.data.traverse import list_images, natural_key
from vprbench.datasets._common import UTMGrid
from vprbench.datasets.folders import read_positions
from vprbench.datasets.utm_folders import parse_utm_name

NAME_CHARS = st.characters(blacklist_categories=("Cs",), blacklist_characters="/\0")


@pytest.mark.slow
@settings(max_examples=150)
@given(st.text(max_size=60))
def test_utm_names_parse_or_give_one_line(name):
    try:
        east, north = parse_utm_name(name)
    except UserError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.isfinite(east) and np.isfinite(north)


@settings(max_examples=100)
@given(
    st.floats(-1e7, 1e7, allow_nan=False),
    st.floats(-1e7, 1e7, allow_nan=False),
    st.text(NAME_CHARS, max_size=10),
)
def test_utm_names_round_trip(east, north, rest):
    name = f"@{east:.2f}@{north:.2f}@{rest.replace('@', '')}@.jpg"
    assert parse_utm_name(name) == (float(f"{east:.2f}"), float(f"{north:.2f}"))


@settings(max_examples=150)
@given(st.binary(max_size=300) | st.text(max_size=200).map(lambda t: ("name,x,y\n" + t).encode("utf-8")))
def test_positions_csv_reads_or_gives_one_line(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "positions.csv"
        path.write_bytes(data)
        try:
            table = read_positions(path, UTMGrid())
        except UserError as exc:
            assert "\n" not in str(exc).strip()
        else:
            assert all(np.isfinite(v).all() for v in table.values())


def test_latin1_positions_csv_is_one_line():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "positions.csv"
        path.write_bytes("name,x,y\nStra\xdfe.png,1,2\n".encode("latin-1"))
        try:
            read_positions(path, UTMGrid())
        except UserError as exc:
            assert "not UTF-8" in str(exc)
        else:
            raise AssertionError("a Latin-1 file must be refused")


@settings(max_examples=120)
@given(st.lists(st.text(NAME_CHARS, min_size=1, max_size=30), min_size=1, max_size=8, unique=True))
def test_image_listing_takes_any_unicode_name(stems):
    with tempfile.TemporaryDirectory() as tmp:
        written = []
        for stem in stems:
            name = stem[:40] + ".png"
            if name.startswith(".") or name in written:
                continue
            try:
                (Path(tmp) / name).write_bytes(b"")
            except (OSError, ValueError):
                continue  # a name this file system refuses
            written.append(name)
        if not written:
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            listed = [p.name for p in list_images(tmp)]
        assert sorted(listed) == sorted(written)
        again = [p.name for p in list_images(tmp)]
        assert listed == again  # deterministic order
        keys = [natural_key(n) for n in listed]
        assert keys == sorted(keys)


def test_natural_order_and_unicode_digits():
    names = ["10.png", "2.png", "Image1\u00b22.jpg", "Image1.jpg", "\u0661\u0662.png"]
    keys = sorted(names, key=natural_key)
    assert keys.index("2.png") < keys.index("10.png")
    assert os.path.splitext(keys[0])[0] == "2"
