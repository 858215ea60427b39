"""The preprocessed-image cache: checksummed entries, rebuilt when damaged, capped, cleared."""

from __future__ import annotations

import errno
import os
import time

import numpy as np
import pytest
from click.testing import CliRunner

from vprbench.cli.main import cli
from vprbench.data import cache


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
        "truncated": good[: len(good) // 2],
        "flipped digest": good[:10] + bytes([good[10] ^ 1]) + good[11:],
    }
    for what, data in damaged.items():
        path.write_bytes(data)
        with pytest.warns(UserWarning, match="damaged"):
            assert cache.read_entry(entry("a"), 5) is None, what
        assert not path.exists(), f"{what}: the damaged entry is removed"
    # files without the magic are not entries: never used, never removed, never replaced
    for what, data in {"empty": b"", "foreign file": b"\x93NUMPY" + good[6:]}.items():
        path.write_bytes(data)
        with pytest.warns(UserWarning, match="not a vprbench cache entry"):
            assert cache.read_entry(entry("a"), 5) is None, what
        cache.write_entry(entry("a"), array)
        assert path.read_bytes() == data, f"{what}: a foreign file is kept"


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
    from vprbench.api.command import save_entry

    command = cache_folder / "external-command" / entry("1")
    save_entry(command, np.zeros((3, 4), np.float32), {"seconds": 0.5})
    runner = CliRunner()
    info = runner.invoke(cli, ["cache", "info"])
    assert info.exit_code == 0 and "1 entries" in info.output and str(cache_folder) in info.output
    cleared = runner.invoke(cli, ["cache", "clear"])
    assert cleared.exit_code == 0 and "freed" in cleared.output
    assert cache.entries() == [] and not command.exists()
    assert (cache_folder / "notes.txt").read_text() == "mine"


@pytest.mark.slow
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


def test_only_the_caches_own_files_are_touched_whatever_their_names(cache_folder, monkeypatch):
    """Foreign files named like entries, temporary files or command entries, links and older
    plain-.npy entries survive ``cache clear`` and the size cap, which say how many they left."""
    from vprbench.api.command import save_entry

    cache.write_entry(entry("a"), np.ones((4, 8, 8), np.uint8))
    outside = cache_folder.parent / "outside.bin"
    outside.write_bytes(cache.MAGIC + b"\0" * 100)
    foreign = {
        f"{entry('b')}.vpc": b"my own notes",
        f"{entry('c')}.npy": b"\x93NUMPY\x01\x00v\x00{'descr': '|u1', 'fortran_order': False, "
        b"'shape': (1,), }",
        "tmp-mine.tmp": b"precious",
        "holiday.jpg": b"\xff\xd8 a picture",
    }
    for name, data in foreign.items():
        (cache_folder / name).write_bytes(data)
    os.utime(cache_folder / "tmp-mine.tmp", (time.time() - 7200, time.time() - 7200))
    os.symlink(outside, cache_folder / f"{entry('d')}.vpc")
    theirs = cache_folder / "external-command" / entry("2")
    theirs.mkdir(parents=True)
    (theirs / "descriptors.npy").write_bytes(b"x" * 10)
    save_entry(cache_folder / "external-command" / entry("3"), np.zeros((2, 2), np.float32), {"seconds": 1})
    assert len(cache.entries()) == 1 and len(cache.foreign_files()) == 6
    with pytest.warns(UserWarning, match="6 file"):
        cache.enforce_cap(limit=1)
    assert cache.entries() == []
    cache.write_entry(entry("a"), np.ones((4, 8, 8), np.uint8))
    result = CliRunner().invoke(cli, ["cache", "clear"])
    assert result.exit_code == 0 and "left 6 file(s) vprbench did not write" in result.output
    for name, data in foreign.items():
        assert (cache_folder / name).read_bytes() == data, name
    assert (
        outside.read_bytes() == cache.MAGIC + b"\0" * 100
        and (cache_folder / f"{entry('d')}.vpc").is_symlink()
    )
    assert (theirs / "descriptors.npy").exists() and not (
        cache_folder / "external-command" / entry("3")
    ).exists()
    info = CliRunner().invoke(cli, ["cache", "info"])
    assert "left alone: 6 file(s)" in info.output


@pytest.mark.parametrize("value", ["lots", "-1", "nan", "inf", "1e400", "4 GB"])
def test_cache_size_setting_that_is_not_a_size_is_one_line(cache_folder, monkeypatch, capsys, value):
    from helpers import assert_user_error, run_cli

    monkeypatch.setenv("VPRBENCH_CACHE_MAX_MB", value)
    code, _, err = run_cli(capsys, "cache", "info")
    assert_user_error(code, err, "VPRBENCH_CACHE_MAX_MB", repr(value), "fix or unset it")
    code, _, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "n=8", "--output", str(cache_folder.parent / "r")
    )
    assert_user_error(code, err, "VPRBENCH_CACHE_MAX_MB")
    assert not (cache_folder.parent / "r").exists()


@pytest.mark.parametrize(
    "name, value, needle",
    [
        ("VPRBENCH_CACHE", "", "is empty"),
        ("VPRBENCH_CACHE", __file__, "not a folder"),
        ("VPRBENCH_DATA", __file__, "not a folder"),
        ("VPRBENCH_DEBUG", "maybe", "not a switch"),
    ],
)
def test_other_settings_are_validated_and_typos_named(monkeypatch, capsys, name, value, needle):
    from helpers import assert_user_error, run_cli

    monkeypatch.setenv(name, value)
    code, _, err = run_cli(capsys, "list")
    assert_user_error(code, err, name, needle)
    monkeypatch.undo()
    monkeypatch.setenv("VPRBENCH_CACHE_MAXMB", "10")
    code, _, err = run_cli(capsys, "list")
    assert code == 0 and "did you mean VPRBENCH_CACHE_MAX_MB" in err
