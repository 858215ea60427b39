"""The deterministic hypothesis profile of the suite: same examples on every run, no example database."""

from __future__ import annotations


def load_profile() -> None:
    """Register and load the ``vprbench`` profile (a no-op when hypothesis is not installed)."""
    try:
        from hypothesis import HealthCheck, settings
    except ImportError:
        return
    settings.register_profile(
        "vprbench",
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=False,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )
    settings.load_profile("vprbench")
