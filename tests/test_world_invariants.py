"""The run invariants of ``synform explore`` (``sim_world.invariants``), pure: each one
catches a record made to break it, and lets a clean one pass."""

from __future__ import annotations

import dataclasses

import pytest

from synform.sim_world.invariants import (
    Bounds,
    InstantRecord,
    check_garbage,
    check_instants,
    check_resettle,
)

B = Bounds(
    period_s=0.1,
    v_max_mps=2.0,
    w_max_radps=1.0,
    a_v_max_mps2=5.0,
    a_w_max_radps2=5.0,
    inbox_max=1024,
    clock_faults_max=16,
    resettle_threshold_m=0.1,
    hold_s=1.0,
    resettle_bound_s=10.0,
)
OK = InstantRecord(
    t_s=3.0,
    robot="f1",
    epoch=0,
    follower=True,
    held=(1.0, 0.1),
    command=(1.4, 0.2),
    leader_data=True,
    blind=False,
    leader_epoch=7,
    newest_leader_epoch=7,
    seq_used=20,
    leader_seq_max=25,
    inbox=3,
    clock_faults=0,
    retired=1,
)


def test_a_clean_record_breaks_nothing() -> None:
    assert check_instants([OK], B) == []


@pytest.mark.parametrize(
    ("change", "invariant"),
    [
        ({"command": (2.1, 0.0)}, "command_bounds"),  # beyond v_max
        ({"command": (1.6, 0.1)}, "command_bounds"),  # +0.6 m/s in one period: a·δ = 0.5
        ({"leader_data": False}, "no_data_brakes"),  # speeding up without leader data
        ({"blind": True, "command": (0.7, 0.0)}, "no_data_brakes"),  # 1.0 -> 0.7: not a full step
        ({"leader_epoch": 6}, "retired_epoch"),  # epoch 7 came in, 6 is used
        ({"seq_used": 30}, "retired_epoch"),  # epoch 7 sent up to 25: an old epoch's seq
        ({"inbox": 1025}, "bounded_memory"),
        ({"clock_faults": 17}, "bounded_memory"),
        ({"retired": 9}, "bounded_memory"),
    ],
)
def test_each_invariant_catches_its_violation(change: dict, invariant: str) -> None:
    bad = dataclasses.replace(OK, **change)
    [v] = [v for v in check_instants([OK, bad], B) if v.invariant == invariant]
    assert (v.robot, v.t_s) == ("f1", 3.0)


def test_a_braking_step_without_data_is_fine_and_one_report_per_robot_suffices() -> None:
    brake = dataclasses.replace(OK, leader_data=False, command=(0.5, 0.0))
    assert check_instants([brake], B) == []
    bad = dataclasses.replace(OK, command=(3.0, 0.0))
    assert len(check_instants([bad, bad, dataclasses.replace(bad, robot="f2")], B)) == 2


def test_garbage_taken_by_a_decoder_is_a_violation() -> None:
    assert check_garbage(0) == []
    assert check_garbage(2)[0].invariant == "garbage_refused"


def test_resettling_later_than_the_bound_is_a_violation() -> None:
    t = [0.1 * k for k in range(301)]
    err = [0.5 if x < 14.0 else 0.05 for x in t]  # under the threshold from 14 s on
    took, found = check_resettle(t, {"f1": err}, 5.0, B)
    assert took == pytest.approx(9.0) and found == []
    took, found = check_resettle(t, {"f1": err}, 3.0, B)
    assert took == pytest.approx(11.0) and found[0].invariant == "resettle"
    _, found = check_resettle(t, {"f1": [0.5] * len(t)}, 3.0, B)
    assert "not re-settled" in found[0].detail
