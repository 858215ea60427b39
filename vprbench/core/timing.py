"""The timing harness: named stages timed with ``perf_counter``, medians and spread over repeats."""

from __future__ import annotations

import resource
import sys
import time
from contextlib import contextmanager
from typing import Callable, Iterator

import numpy as np


class StageTimer:
    """Accumulates wall time per named stage; nested stages are named ``outer/inner``.

    Methods time their own sub-stages with ``with self.timer("difference"): ...``; the harness
    opens the top-level ``extract`` and ``match`` stages. A ``sync`` callable (e.g.
    ``torch.cuda.synchronize``) runs before every clock reading.
    """

    def __init__(self, sync: Callable[[], None] | None = None) -> None:
        self.times: dict[str, float] = {}
        self._stack: list[str] = []
        self.sync = sync

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        full = "/".join(self._stack + [name])
        self._stack.append(name)
        if self.sync:
            self.sync()
        start = time.perf_counter()
        try:
            yield
        finally:
            if self.sync:
                self.sync()
            self.times[full] = self.times.get(full, 0.0) + time.perf_counter() - start
            self._stack.pop()

    def credit(self, name: str, seconds: float) -> None:
        """Count ``seconds`` of work done earlier (e.g. a cached external run) in sub-stage ``name``
        and in every stage open now, as if it had run here."""
        for depth in range(1, len(self._stack) + 1):
            outer = "/".join(self._stack[:depth])
            self.times[outer] = self.times.get(outer, 0.0) + seconds
        full = "/".join(self._stack + [name])
        self.times[full] = self.times.get(full, 0.0) + seconds


def summarise(samples: list[float]) -> dict[str, float]:
    """Median and spread (min, quartiles, max) of repeated timings, in seconds."""
    arr = np.asarray(samples, dtype=np.float64)
    q25, med, q75 = np.percentile(arr, [25, 50, 75])
    return {
        "median": float(med),
        "min": float(arr.min()),
        "q25": float(q25),
        "q75": float(q75),
        "max": float(arr.max()),
        "n": int(arr.size),
    }


def reset_peak_rss() -> bool:
    """Start a new peak-memory window (Linux: VmHWM reset through /proc/self/clear_refs).

    Returns False where that is not possible; :func:`peak_rss_mb` is then the process's peak so far.
    """
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _proc_status_mb(field: str) -> float | None:
    """A memory line of /proc/self/status (e.g. VmRSS, VmHWM) in MiB; None where there is none."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def rss_mb() -> float | None:
    """Resident set size now, in MiB (None where /proc is not available)."""
    return _proc_status_mb("VmRSS")


def peak_rss_mb() -> float:
    """Peak resident set size since :func:`reset_peak_rss` (or since the process started), in MiB."""
    peak_now = _proc_status_mb("VmHWM")
    if peak_now is not None:
        return peak_now
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def load_average() -> list[float] | None:
    """The 1-, 5- and 15-minute load averages, or None where the system has none."""
    import os

    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def loaded_note(load_start: list[float] | None, cores: int | None = None) -> str | None:
    """One line when a run started on a loaded machine (1-minute load above the core count)."""
    import os

    cores = cores or os.cpu_count() or 1
    if not load_start or load_start[0] <= cores:
        return None
    load = load_start[0]
    return f"note: started on a loaded machine (load average {load:.1f} on {cores} cores): timings inflated"
