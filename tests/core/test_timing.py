"""The timing harness: nested stages, credited time, statistics, per-run peak memory."""

import time

import pytest

from vprbench.core.timing import StageTimer, peak_rss_mb, reset_peak_rss, rss_mb, summarise


def test_nested_stages_and_credit():
    timer = StageTimer()
    with timer("match"):
        with timer("difference"):
            time.sleep(0.01)
        with timer("search"):
            timer.credit("cached", 2.0)
    assert set(timer.times) == {"match", "match/difference", "match/search", "match/search/cached"}
    assert timer.times["match"] >= 2.0 + timer.times["match/difference"]
    assert timer.times["match/search/cached"] == 2.0


def test_sync_runs_around_every_stage():
    calls = []
    timer = StageTimer(sync=lambda: calls.append(1))
    with timer("extract"):
        pass
    assert len(calls) == 2


def test_summarise_median_and_spread():
    stats = summarise([3.0, 1.0, 2.0, 10.0])
    assert stats["median"] == 2.5 and stats["min"] == 1.0 and stats["max"] == 10.0 and stats["n"] == 4
    assert stats["q25"] <= stats["median"] <= stats["q75"]


def _touch_fresh_pages(megabytes: int):
    """Anonymous memory the allocator cannot serve from pages it already holds."""
    import mmap

    block = mmap.mmap(-1, megabytes << 20)
    for offset in range(0, len(block), 4096):
        block[offset] = 1
    return block


def test_peak_memory_window_resets():
    if not reset_peak_rss():
        pytest.skip("this system cannot reset the peak RSS")
    block = _touch_fresh_pages(100)
    high = peak_rss_mb()
    block.close()
    assert reset_peak_rss()
    # a new window starts at the memory resident now, not at the earlier high-water mark
    assert peak_rss_mb() <= rss_mb() + 8 < high - 60
    start = rss_mb()
    block = _touch_fresh_pages(100)
    assert peak_rss_mb() >= start + 90
    block.close()
