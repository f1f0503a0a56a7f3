"""The invariants a run must keep whatever faults it meets (pure), for ``synform explore``.

The virtual-time shell records one :class:`InstantRecord` per sampling instant of every
robot (what the agent had, decided and sent, and what its actuators held before);
:func:`check_instants` and :func:`check_resettle` hold them to the rules below and return
every broken one as a :class:`Violation` (the first of each invariant and robot: one is
enough to replay). The invariants (docs/reliability.md, "Explore"):

* ``command_bounds``: every command sent is within ``|v| <= v_max``, ``|ω| <= ω_max`` and
  changes the command the robot's actuators held by at most ``a·δ`` (the robot's real
  acceleration, not the agent's belief of it);
* ``no_data_brakes``: an instant without leader data (a follower whose estimate has no
  leader state) or blind past its budget never speeds the robot up, and stops it within
  its bounds: each such command is at least one full braking step ``a·δ`` closer to rest;
* ``retired_epoch``: a follower's estimate comes from the newest leader epoch it has
  taken in, and from a seq that epoch really sent (a message of a retired epoch is never
  used);
* ``bounded_memory``: the inbox, the pending clock faults and the remembered retired
  epochs never exceed their caps;
* ``garbage_refused``: no flood payload was accepted by a decoder;
* ``resettle``: after the last fault every follower is back under the re-settle
  threshold (and stays there ``hold_s``) within the stated bound.

``no_exception`` is the explorer's own (a run that raised).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from synform.sim_world.recovery import recovery

EPS = 1e-9  # float slack on every bound
RETIRED_MAX = 8  # retired epochs a leader source remembers (agents/delay/source.py)
INVARIANTS = (
    "no_exception",
    "command_bounds",
    "no_data_brakes",
    "retired_epoch",
    "bounded_memory",
    "garbage_refused",
    "resettle",
)


@dataclass(frozen=True, slots=True)
class Bounds:
    """What the invariants hold a run to (from the scenario)."""

    period_s: float  # δ
    v_max_mps: float
    w_max_radps: float
    a_v_max_mps2: float
    a_w_max_radps2: float
    inbox_max: int
    clock_faults_max: int
    resettle_threshold_m: float  # what re-settled means for every follower
    hold_s: float
    resettle_bound_s: float  # the stated bound on re-settling after the last fault


@dataclass(frozen=True, slots=True)
class InstantRecord:
    """One sampling instant of one robot, as the invariants see it."""

    t_s: float  # true time
    robot: str
    epoch: int  # the robot's own epoch
    follower: bool
    held: tuple[float, float]  # the actuators' command just before the instant
    command: tuple[float, float] | None  # what the agent sent (None: nothing)
    leader_data: bool  # its estimate had a leader state (the root: always)
    blind: bool  # no pose for longer than the blind-tick budget
    leader_epoch: int | None  # the leader epoch its estimates come from
    newest_leader_epoch: int | None  # the newest leader epoch its inbox took in so far
    seq_used: int | None
    leader_seq_max: int | None  # the newest seq the leader sent in ``leader_epoch``
    inbox: int  # messages waiting at the instant
    clock_faults: int  # live clock faults pending at the instant
    retired: int  # retired leader epochs remembered


@dataclass(frozen=True, slots=True)
class Violation:
    invariant: str
    t_s: float | None
    robot: str | None
    detail: str


def _step_ok(new: float, old: float, bound: float) -> bool:
    return abs(new - old) <= bound + EPS


def _braking(new: float, old: float, step: float) -> bool:
    """``new`` is at least one braking step closer to rest than ``old``, same sign."""
    return abs(new) <= max(abs(old) - step, 0.0) + EPS and new * old >= -EPS


def _instant_problems(r: InstantRecord, b: Bounds) -> Iterable[tuple[str, str]]:
    dv, dw = b.a_v_max_mps2 * b.period_s, b.a_w_max_radps2 * b.period_s
    if r.command is not None:
        (v, w), (v0, w0) = r.command, r.held
        if abs(v) > b.v_max_mps + EPS or abs(w) > b.w_max_radps + EPS:
            yield "command_bounds", f"command ({v:.4f}, {w:.4f}) beyond the velocity bounds"
        elif not (_step_ok(v, v0, dv) and _step_ok(w, w0, dw)):
            yield (
                "command_bounds",
                (
                    f"command ({v:.4f}, {w:.4f}) after ({v0:.4f}, {w0:.4f}): beyond a·δ "
                    f"({dv:g}, {dw:g})"
                ),
            )
        no_data = r.blind or (r.follower and not r.leader_data)
        if no_data and not (_braking(v, v0, dv) and _braking(w, w0, dw)):
            yield (
                "no_data_brakes",
                (
                    f"without {'a pose' if r.blind else 'leader data'}: ({v:.4f}, {w:.4f}) "
                    f"after ({v0:.4f}, {w0:.4f}) is not a braking step"
                ),
            )
    if r.leader_epoch is not None and r.newest_leader_epoch is not None:
        if r.leader_epoch != r.newest_leader_epoch:
            yield (
                "retired_epoch",
                (
                    f"estimates from leader epoch {r.leader_epoch} after epoch "
                    f"{r.newest_leader_epoch} came in"
                ),
            )
        elif r.seq_used is not None and (r.leader_seq_max is None or r.seq_used > r.leader_seq_max):
            yield (
                "retired_epoch",
                (
                    f"seq {r.seq_used} used, but epoch {r.leader_epoch} sent seqs up to "
                    f"{r.leader_seq_max}"
                ),
            )
    if r.inbox > b.inbox_max or r.clock_faults > b.clock_faults_max or r.retired > RETIRED_MAX:
        yield (
            "bounded_memory",
            (
                f"inbox {r.inbox} (cap {b.inbox_max}), clock faults {r.clock_faults} "
                f"(cap {b.clock_faults_max}), retired epochs {r.retired} (cap {RETIRED_MAX})"
            ),
        )


def check_instants(records: Iterable[InstantRecord], b: Bounds) -> list[Violation]:
    """Every broken per-instant invariant, the first of each (invariant, robot)."""
    seen: set[tuple[str, str]] = set()
    out = []
    for r in records:
        for name, detail in _instant_problems(r, b):
            if (name, r.robot) not in seen:
                seen.add((name, r.robot))
                out.append(Violation(name, r.t_s, r.robot, detail))
    return out


def check_garbage(accepted: int) -> list[Violation]:
    if accepted == 0:
        return []
    return [Violation("garbage_refused", None, None, f"{accepted} flood payloads decoded")]


def check_resettle(
    t_s: Sequence[float],
    errors_m: Mapping[str, Sequence[float]],
    last_fault_end_s: float,
    b: Bounds,
) -> tuple[float | None, list[Violation]]:
    """How long the formation took to re-settle after the last fault (``recovery``'s rule
    from ``last_fault_end_s``), and a violation unless within ``resettle_bound_s``."""
    rec = recovery(
        t_s, errors_m, last_fault_end_s, last_fault_end_s, b.resettle_threshold_m, b.hold_s
    )
    took = rec["recovery_s"]
    if took is not None and took <= b.resettle_bound_s + EPS:
        return took, []
    how = "not re-settled" if took is None else f"re-settled after {took:.1f} s"
    detail = f"{how} (bound {b.resettle_bound_s:g} s after the last fault, {last_fault_end_s:g} s)"
    return took, [Violation("resettle", last_fault_end_s, None, detail)]
