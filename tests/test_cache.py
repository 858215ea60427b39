"""The preprocessed-image cache: checksummed entries, rebuilt when damaged, capped, cleared."""

from __future__ import annotations

import errno
import os
import time

import numpy as np
import pytest
from click.testing import CliRunner

from vprbench import cache
from vprbench.cli import cli


@pytest.fixture
def cache_folder(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("VPRBENCH_CACHE", str(folder))
    return folder


def entry(key_char: str) -> str:
    return key_char * 40


def test_round_trip_and_damage_of_every_kind_is_rebuilt(cache_folder):
    array = np.arange(5 * 8 * 16, dtype=np.uint8).reshape(5, 8, 16)
    cache.write_entry(entry("a"), array)
    path = cache_folder / f"{entry('a')}.vpc"
    np.testing.assert_array_equal(cache.read_entry(entry("a"), 5), array)
    assert cache.read_entry(entry("a"), 6) is None  # another frame count: not this traverse
    good = path.read_bytes()
    damaged = {
        "flipped byte": good[:-7] + bytes([good[-7] ^ 1]) + good[-6:],
        "empty": b"",
        "truncated": good[: len(good) // 2],
        "foreign file": b"\x93NUMPY" + good[6:],
        "flipped digest": good[:10] + bytes([good[10] ^ 1]) + good[11:],
    }
    for what, data in damaged.items():
        path.write_bytes(data)
        with pytest.warns(UserWarning, match="damaged"):
            assert cache.read_entry(entry("a"), 5) is None, what
        assert not path.exists(), f"{what}: the damaged entry is removed"


def test_a_full_disk_leaves_no_temporary_file(cache_folder, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cache.os, "fsync", full)
    cache.write_entry(entry("b"), np.zeros((3, 4, 4), np.uint8))  # no exception: the cache is optional
    assert list(cache_folder.iterdir()) == []


def test_size_cap_removes_the_least_recently_used(cache_folder, monkeypatch):
    block = np.zeros((64, 32, 32), np.uint8)  # 64 KiB each
    for i, ch in enumerate("cde"):
        cache.write_entry(entry(ch), block)
        os.utime(cache_folder / f"{entry(ch)}.vpc", (time.time() - 100 + i, time.time() - 100 + i))
    assert cache.read_entry(entry("c"), 64) is not None  # used now: newest
    freed = cache.enforce_cap(limit=150 * 1024)
    left = {p.name[0] for p in cache.entries()}
    assert left == {"c", "e"} and freed > 60_000


def test_clear_removes_only_the_cache_files_and_cli(cache_folder):
    cache.write_entry(entry("f"), np.ones((2, 2, 2), np.uint8))
    (cache_folder / "notes.txt").write_text("mine")
    command = cache_folder / "external-command" / entry("1")
    command.mkdir(parents=True)
    (command / "descriptors.npy").write_bytes(b"x" * 10)
    runner = CliRunner()
    info = runner.invoke(cli, ["cache", "info"])
    assert info.exit_code == 0 and "1 entries" in info.output and str(cache_folder) in info.output
    cleared = runner.invoke(cli, ["cache", "clear"])
    assert cleared.exit_code == 0 and "freed" in cleared.output
    assert cache.entries() == [] and not command.exists()
    assert (cache_folder / "notes.txt").read_text() == "mine"


def test_a_damaged_entry_does_not_change_a_result(cache_folder, tmp_path):
    runner = CliRunner()
    first = runner.invoke(cli, ["run", "--warmup", "0", "--output", str(tmp_path / "a")])
    assert first.exit_code == 0, first.output
    for path in cache.entries():
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    second = runner.invoke(cli, ["run", "--warmup", "0", "--output", str(tmp_path / "b")])
    assert second.exit_code == 0, second.output
    assert "damaged" in second.output
    assert (tmp_path / "a" / "matches.csv").read_text() == (tmp_path / "b" / "matches.csv").read_text()
