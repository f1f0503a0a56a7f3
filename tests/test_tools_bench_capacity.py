"""`synform bench capacity`'s search (with a stand-in for the runs): bounded, and it finds
the largest N whose run was valid, confirmed by a longer run."""

from __future__ import annotations

import pytest

from synform.runtime.capacity import cores_needed, overload_warning
from synform.tools.bench import capacity


def _runner(limit: int, confirm_limit: int | None = None, calls: list | None = None):
    """Runs valid up to ``limit`` robots (a confirming run: up to ``confirm_limit``)."""

    def run(n: int, duration_s: float, progress=None, period_s: float = 0.1) -> dict:
        long = duration_s > 20.0
        ok = n <= (confirm_limit if long and confirm_limit is not None else limit)
        if calls is not None:
            calls.append((n, long))
        usage = {"agent_cpu_pct": {"median": 1.4}, "agent_tick_cpu_ms": {"median": 1.4},
                 "world_cpu_pct_per_robot": 0.2, "emulator_cpu_pct_per_robot": 0.25,
                 "machine_cpu_pct": 150.0}  # fmt: skip
        return {"agents": n, "duration_s": duration_s, "valid": ok, "usage": usage,
                "verdict": "held, valid" if ok else "not held, invalid because …"}  # fmt: skip

    return run


@pytest.mark.parametrize("limit", [1, 37, 60, 87, 150, 200])
def test_the_search_finds_the_largest_valid_fleet_within_its_budget(limit: int) -> None:
    calls: list = []
    got = capacity.search(2, 200, max_runs=8, runner=_runner(limit, calls=calls))
    assert got["max_robots"] == (None if limit < 2 else limit)
    assert sum(not long for _, long in calls) <= 8
    assert sum(long for _, long in calls) <= capacity.MAX_CONFIRMS
    if got["max_robots"] is not None:
        assert calls[-1] == (limit, True)  # confirmed by a longer run
        assert got["world_cpu_pct_per_robot"] == 0.2 and got["agent_tick_cpu_ms"] == 1.4


def test_a_confirmation_that_fails_confirms_lower() -> None:
    calls: list = []
    got = capacity.search(2, 200, max_runs=8, runner=_runner(60, confirm_limit=52, calls=calls))
    assert got["max_robots"] == 51  # 85 % of 60
    assert next(c for c in calls if c[1]) == (60, True)
    assert len(got["runs"]) == len(calls)


def test_a_small_budget_still_confirms_what_it_found() -> None:
    got = capacity.search(2, 4, max_runs=2, runner=_runner(3))  # 4: no; 2: yes; out of runs
    assert got["max_robots"] == 2 and len(got["runs"]) == 3
    assert got["bounds"] == [2, 4] and got["estimate"] >= 1


def test_bad_arguments_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match="template"):
        capacity.search(2, 4, template="ring")
    with pytest.raises(ValueError, match="bounds"):
        capacity.search(5, 4)


def test_a_fleet_bigger_than_the_machine_is_warned_of_before_it_starts() -> None:
    assert cores_needed(150, 0.1) == pytest.approx(2.73)
    assert cores_needed(150, 0.2) == pytest.approx(1.365)  # half the instants, half the CPU
    assert overload_warning(50, 0.1, cores=2) is None  # 0.91 of 2 cores
    assert overload_warning(150, 0.1, cores=2) == (
        "150 robots need ≈ 2.7 cores at 10 Hz; this machine has 2: expect an invalid run, "
        "or use --emulators/several hosts, or synform sim"
    )
    assert overload_warning(150, 0.1, cores=4) is None
