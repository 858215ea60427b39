"""The timing harness: nested stages, credited time, statistics, per-run peak memory."""

import time

import numpy as np
import pytest

from vprbench.timing import StageTimer, peak_rss_mb, reset_peak_rss, rss_mb, summarise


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


def test_peak_memory_window_resets():
    if not reset_peak_rss():
        pytest.skip("this system cannot reset the peak RSS")
    block = np.ones(40_000_000 // 8)  # 40 MB touched
    high = peak_rss_mb()
    del block
    assert reset_peak_rss()
    assert peak_rss_mb() < high - 20
    assert rss_mb() is not None and rss_mb() <= peak_rss_mb() + 1
