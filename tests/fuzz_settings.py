"""Hypothesis settings shared by the fuzz tests."""

from __future__ import annotations

from hypothesis import HealthCheck, settings


def fast(n: int) -> settings:
    """``n`` examples, no deadline (the machine is shared), no example database: every run
    draws new examples, so the runs together cover far more than one run's ``n``."""
    return settings(
        max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None
    )
