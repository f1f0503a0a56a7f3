"""Hypothesis settings shared by the fuzz tests."""

from __future__ import annotations

from hypothesis import HealthCheck, settings


def fast(n: int) -> settings:
    """``n`` examples, no deadline (the machine is shared), no example database. Which
    examples is the profile's (tests/conftest.py): the same ones every run of the suite,
    new ones every run under ``--hypothesis-profile explore``."""
    return settings(
        max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None
    )
