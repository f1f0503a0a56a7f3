"""Offset envelope: clock-free sync, exact as soon as the delays' extremes have been seen.

Beyond the paper (docs/sync.md). A message with seq ``s`` received at ``t`` (on the receiver's
own time base) left between ``t − D̄·δ`` and ``t − D·δ`` (eq. 20). The sender samples on a
line ``L(s) = a + δ·(1 + β)·s`` (offset ``a``, relative drift ``β``), so each message is a
strip in the ``(a, β)`` plane, and the strips of a sliding window intersect in a convex
polygon -- an envelope fit, the linear-programming view of clock-skew estimation. Solving
``L(u) = now`` at its vertices bounds ``u``, the sender's (fractional) step at this instant:

* before the bounds pin ``u`` to less than one period, the smallest ``u`` is used: the
  *safe end*, an instant that has surely passed, read from a message that has surely
  arrived. With whole-period delays the bounds collapse when the observed spread of
  ``t − s·δ`` reaches ``(D̄ − D)·δ`` -- after ≈1.5·K messages, where Alg. 3 waits δ·K²;
* once locked, the middle of the bounds. Receive times are continuous, so the phase is
  finer than a period: the freshest message's prediction is evaluated at the fractional
  step (``state_ahead``);
* a message later than every feasible line allows is a *suspect*: a delay beyond D̄, or the
  sender's steps jumped later. Suspects that agree among themselves and explain the recent
  messages better than the envelope replace it (a re-alignment);
* a message earlier than every feasible line allows means an accepted "left after t − D̄"
  half was wrong: D is treated as a physical floor, D̄ as a bound that can be exceeded.
  The offending halves are dropped (this also absorbs the sender's steps jumping earlier);
* the receiver's time base is its oscillator, never its wall clock: receive times are
  stamped on it (``Received.recv_mono_s``) and instant ``step`` is at ``step·δ``, so a
  wall-clock step of any size changes nothing.

Sound under the declared bounds (delays in ``[D, D̄]``, relative rate within
``±max_drift_ppm``, a drift that may change at any time within them): every strip is
widened by how far such a timeline can bend away from a straight line over the window
(``Bounds.slack_s``), so the true line's chord is always feasible and the true step lies in
the claimed bounds. Outside the bounds the suspects and dropped halves above take over.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from synform.agents.delay.msg_ring import MsgRing
from synform.agents.delay.prediction import state_ahead
from synform.agents.delay.source import (
    DelayParams,
    LeaderEstimate,
    LeaderSource,
    Status,
    SyncState,
    reach_status,
)
from synform.messages import Received, StateMsg

WINDOW_S = 120.0  # messages older than this stop constraining the envelope
MAX_OBS = 4096  # hard bound on the messages kept (a flood cannot grow memory)
AGE_EVERY_S = 10.0  # how often old messages are aged out (and the polygon rebuilt)
RECENT_S = 1.0  # suspects live this long; re-alignment is judged on this recent window
SWITCH_MARGIN = 2  # suspects must explain this many more recent messages to take over

Vertex = tuple[float, float]  # (a_s: offset from the anchor line, p_ppm: drift)


@dataclass(slots=True)
class Obs:
    """One message's timing: the sender's step and its arrival on the receiver's base."""

    seq: int
    t_s: float
    lower_ok: bool = True  # its "left after t − D̄" half is still trusted


def _clip(verts: list[Vertex], sign: float, c: float, h: float) -> list[Vertex]:
    """The part of a convex polygon where ``sign·(a + c·p) ≤ h`` (Sutherland-Hodgman)."""
    out: list[Vertex] = []
    n = len(verts)
    f = [sign * (a + c * p) - h for a, p in verts]
    for i in range(n):
        j = (i + 1) % n
        if f[i] <= 0.0:
            out.append(verts[i])
        if (f[i] < 0.0 < f[j]) or (f[j] < 0.0 < f[i]):
            t = f[i] / (f[i] - f[j])
            (a1, p1), (a2, p2) = verts[i], verts[j]
            out.append((a1 + t * (a2 - a1), p1 + t * (p2 - p1)))
    dedup: list[Vertex] = []
    for v in out:  # clipping through a vertex repeats it; keep the polygon minimal
        if not dedup or not _same(v, dedup[-1]):
            dedup.append(v)
    if len(dedup) > 1 and _same(dedup[0], dedup[-1]):
        dedup.pop()
    return dedup


def _same(v: Vertex, w: Vertex) -> bool:
    return abs(v[0] - w[0]) <= 1e-12 and abs(v[1] - w[1]) <= 1e-9


@dataclass(frozen=True, slots=True)
class Bounds:
    """Link knowledge in seconds on the receiver's time base."""

    period_s: float
    dmin_s: float
    dmax_s: float
    max_drift_ppm: float
    eps_s: float  # float rounding and delays read on a drifting clock
    slack_s: float  # eps_s + how far a timeline whose drift changes can leave a line

    @classmethod
    def of(cls, params: DelayParams) -> Bounds:
        """The bounds of ``params``. A timeline whose rate stays within ``±q`` leaves its chord
        over a span ``W`` by at most ``q·W/2``; the span from the oldest message that can
        constrain the polygon to now is at most the window, one aging period and D̄."""
        d, q = params.period_s, params.max_drift_ppm * 1e-6
        dmax_s = params.dmax_steps * d
        eps_s = 1e-6 + q * dmax_s
        span_s = WINDOW_S + AGE_EVERY_S + dmax_s + d
        return cls(d, params.dmin_steps * d, dmax_s, params.max_drift_ppm, eps_s,
                   eps_s + 0.5 * q * span_s)  # fmt: skip


class Polygon:
    """Feasible ``(a, p)`` of the line ``L(s) = t0 + a + δ·(1 + p·1e-6)·(s − s0)``.

    ``(s0, t0)`` is an anchor message, so the numbers stay small whatever the clocks read.
    """

    def __init__(self, anchor: Obs, b: Bounds) -> None:
        self.b = b
        self.s0, self.t0 = anchor.seq, anchor.t_s
        lo, hi = -b.dmax_s - b.slack_s, -b.dmin_s + b.slack_s
        q = b.max_drift_ppm
        self.verts: list[Vertex] = [(lo, -q), (hi, -q), (hi, q), (lo, q)]

    def copy(self) -> Polygon:
        out = Polygon.__new__(Polygon)
        out.b, out.s0, out.t0, out.verts = self.b, self.s0, self.t0, list(self.verts)
        return out

    def coef(self, o: Obs) -> tuple[float, float]:
        """(c, z): the strip of ``o`` is ``z − D̄ ≤ a + c·p ≤ z − D``."""
        x = self.b.period_s * (o.seq - self.s0)
        return x * 1e-6, o.t_s - self.t0 - x

    def range_at(self, o: Obs) -> tuple[float, float, float, float]:
        """(min, max) of ``a + c·p`` over the polygon, and the strip's (lo, hi)."""
        c, z = self.coef(o)
        vals = [a + c * p for a, p in self.verts]
        b = self.b
        return min(vals), max(vals), z - b.dmax_s - b.slack_s, z - b.dmin_s + b.slack_s

    def admit(self, o: Obs, upper: bool = True, lower: bool = True) -> bool:
        """Intersect with ``o``'s strip (or one half of it); False (unchanged) if empty."""
        c, z = self.coef(o)
        b = self.b
        v = self.verts
        if upper:
            v = _clip(v, 1.0, c, z - b.dmin_s + b.slack_s)
        if lower and v:
            v = _clip(v, -1.0, c, -(z - b.dmax_s - b.slack_s))
        if not v:
            return False
        self.verts = v
        return True

    def step_bounds(self, now_s: float) -> tuple[float, float]:
        """Range of the sender's step ``u`` with ``L(u) = now_s``."""
        d = self.b.period_s
        us = [self.s0 + (now_s - self.t0 - a) / (d * (1.0 + p * 1e-6)) for a, p in self.verts]
        return min(us), max(us)

    def drift_ppm(self) -> float:
        ps = [p for _, p in self.verts]
        return 0.5 * (min(ps) + max(ps))


def _hull(poly: Polygon, obs: Iterable[Obs], lower: bool) -> list[Obs]:
    """The messages on the lower (upper) convex hull of ``(x, z)``: the only binding ones."""
    pts = sorted(((o.seq - poly.s0, poly.coef(o)[1], o) for o in obs), key=lambda q: q[0])
    out: list[tuple[int, float, Obs]] = []
    for x, z, o in pts:
        while len(out) >= 2:
            (x1, z1, _), (x2, z2, _) = out[-2], out[-1]
            cross = (x2 - x1) * (z - z1) - (z2 - z1) * (x - x1)
            if (cross <= 0.0) if lower else (cross >= 0.0):
                out.pop()
            else:
                break
        out.append((x, z, o))
    return [o for _, _, o in out]


class OffsetEnvelope:
    """The robust set of constraints: accepted messages, suspects, and their polygon."""

    def __init__(self, b: Bounds, counters: Counter[str] | None = None) -> None:
        self.b = b
        self.poly: Polygon | None = None
        self.accepted: dict[int, Obs] = {}
        self.suspects: list[Obs] = []
        self.counters: Counter[str] = Counter() if counters is None else counters
        self._age_at_s = -math.inf

    def _z(self, o: Obs) -> float:
        """Arrival minus nominal sending instant: ``offset + delay`` (sorting key)."""
        return o.t_s - self.b.period_s * o.seq

    def add(self, o: Obs) -> None:
        if self.poly is None:
            self._restart([o])
            return
        if o.seq in self.accepted or any(s.seq == o.seq for s in self.suspects):
            return  # a duplicate delivery adds nothing
        lo_l, hi_l, lo, hi = self.poly.range_at(o)
        if hi_l < lo:  # later than any feasible line allows
            self._suspect(o)
        elif lo_l > hi:  # earlier than any feasible line allows
            self._trust_upper(o)
        elif self.poly.admit(o):
            self.accepted[o.seq] = o
        else:  # only float rounding can get here
            self._suspect(o)

    def maintain(self, now_s: float) -> None:
        """Expire suspects; age out messages older than the window (bounded memory)."""
        self.suspects = [s for s in self.suspects if s.t_s >= now_s - RECENT_S]
        if now_s < self._age_at_s:
            return
        self._age_at_s = now_s + AGE_EVERY_S
        old = [q for q, o in self.accepted.items() if o.t_s < now_s - WINDOW_S]
        if len(self.accepted) - len(old) > MAX_OBS:
            by_age = sorted(self.accepted, key=lambda q: self.accepted[q].t_s)
            old = by_age[: len(self.accepted) - MAX_OBS]
        if old and len(old) == len(self.accepted):
            # Nothing recent is left: the polygon would rest on messages older than its
            # slack allows (a drift that changed since). Start over; no claim meanwhile.
            self.counters["window_expired"] += 1
            self.poly, self.accepted = None, {}
        elif old:
            for q in old:
                del self.accepted[q]
            self._rebuild()

    def step_bounds(self, now_s: float) -> tuple[float, float] | None:
        return None if self.poly is None else self.poly.step_bounds(now_s)

    def drift_ppm(self) -> float:
        return 0.0 if self.poly is None else self.poly.drift_ppm()

    # -- internals ----------------------------------------------------------------------

    def _restart(self, members: Sequence[Obs]) -> None:
        poly = Polygon(members[0], self.b)
        self.accepted = {}
        for o in members:
            if poly.admit(o, lower=o.lower_ok):
                self.accepted[o.seq] = o
        self.poly = poly

    def _rebuild(self) -> None:
        """The polygon of the (consistent) accepted set, from its convex hulls."""
        members = list(self.accepted.values())
        poly = Polygon(max(members, key=lambda o: o.t_s), self.b)
        ok = all(poly.admit(o, lower=False) for o in _hull(poly, members, lower=True))
        lowers = [o for o in members if o.lower_ok]
        ok = ok and all(poly.admit(o, upper=False) for o in _hull(poly, lowers, lower=False))
        if ok:
            self.poly = poly
        else:  # cannot happen in exact arithmetic: a subset of a feasible set is feasible
            self.counters["rebuild_restart"] += 1
            self._restart(sorted(members, key=lambda o: -o.t_s))

    def _trust_upper(self, o: Obs) -> None:
        """``o`` arrived earlier than allowed: drop the "after t − D̄" halves it refutes."""
        members = [*self.accepted.values(), o]
        poly = Polygon(o, self.b)
        if not all(poly.admit(m, lower=False) for m in _hull(poly, members, lower=True)):
            self._suspect(o)  # not even the upper halves agree: no lower half explains it
            return
        for m in sorted((m for m in members if m.lower_ok), key=self._z):
            if not poly.admit(m, upper=False):
                m.lower_ok = False
                self.counters["lower_dropped"] += 1
        self.poly = poly
        self.accepted[o.seq] = o

    def _suspect(self, o: Obs) -> None:
        self.counters["suspect"] += 1
        self.suspects.append(o)
        now_s = o.t_s
        core_poly: Polygon | None = None
        core: list[Obs] = []
        for s in sorted(self.suspects, key=self._z):
            if core_poly is None:
                core_poly = Polygon(s, self.b)
            if core_poly.admit(s):
                core.append(s)
        assert core_poly is not None
        recent = [m for m in self.accepted.values() if m.t_s >= now_s - RECENT_S]
        trial = core_poly.copy()
        explained = sum(1 for m in recent if trial.admit(m, lower=m.lower_ok))
        if len(core) + explained < len(recent) + SWITCH_MARGIN:
            return
        # The suspects explain the recent messages better: they are the new truth.
        self.counters["realign"] += 1
        kept = {m.seq: m for m in core}
        for m in sorted(self.accepted.values(), key=lambda m: -m.t_s):
            if core_poly.admit(m, lower=m.lower_ok):
                kept[m.seq] = m
        self.accepted, self.poly = kept, core_poly
        self.suspects = [s for s in self.suspects if s.seq not in kept]


class EnvelopeSync(LeaderSource):
    """The ``envelope`` delay mode: :class:`OffsetEnvelope` plus the seq-tagged ring.

    ``step`` must count the receiver's sampling instants on its oscillator schedule
    (``step·δ`` is oscillator time since instant 0) and ``Received.recv_mono_s`` be on the
    same base, as the shells stamp it; the wall-clock reading is not used.
    Extra counters: ``suspect``, ``lower_dropped``, ``realign``, ``unplaced`` (a receive
    time off its tick window), ``locks`` (became locked), ``window_expired`` (every message
    older than the window: start over), ``horizon_clamp`` (evaluated at the end of a
    prediction that stops short of now).
    """

    mode = "envelope"

    def __init__(self, params: DelayParams) -> None:
        super().__init__(params)
        self.bounds = Bounds.of(params)
        self.ring = MsgRing(params.max_ahead_steps + 2 * params.dmax_steps + 2)
        self.reset()

    def reset(self) -> None:
        self.env = OffsetEnvelope(self.bounds, self.counters)
        self.ring.clear()
        self._prev_s: float | None = None  # the previous instant, on the oscillator base
        self._locked = False

    def _store(self, m: StateMsg) -> bool:
        """Newest seq wins its slot; False for a duplicate."""
        held = self.ring.at(m.seq)
        if held is not None and held.seq == m.seq:
            self.counters["duplicate"] += 1
            return False
        if held is not None and held.seq > m.seq:
            self.counters["late"] += 1
        else:
            self.ring.put(m.seq, m)
        return True

    def _tick(self, step: int, local_time_s: float, inbox: Sequence[Received]) -> LeaderEstimate:
        p, d = self.params, self.params.period_s
        now_s = step * d
        lo_s = -math.inf if self._prev_s is None else self._prev_s - d
        self._prev_s = now_s
        for rec in inbox:
            m = rec.msg
            if not self._store(m):
                continue
            t_s = rec.recv_mono_s
            if not (math.isfinite(t_s) and lo_s <= t_s <= now_s + d) or m.period_s != d:
                self.counters["unplaced"] += 1
                continue
            self.env.add(Obs(m.seq, t_s))
        self.env.maintain(now_s)
        bounds = self.env.step_bounds(now_s)
        if bounds is None:
            return LeaderEstimate(None, Status.WAITING)
        u_min, u_max = bounds
        width_s = (u_max - u_min) * d
        locked = width_s < d
        if locked and not self._locked:
            self.counters["locks"] += 1
        self._locked = locked
        sync = SyncState(locked, width_s, self.env.drift_ppm(), u_min, u_max)
        u = 0.5 * (u_min + u_max) if locked else u_min  # the safe end until locked
        now_seq = math.floor(u + self.bounds.eps_s / d)  # float rounding, not a step
        msg = self.ring.newest_not_after(now_seq)
        if msg is None:  # everything held is newer than this instant
            return LeaderEstimate(None, Status.WAITING, sync=sync)
        ahead = max(0.0, u - msg.seq)
        if p.max_ahead_steps < ahead < p.max_ahead_steps + 1:
            # Only the message sent D̄ + frac periods ago is in, and its prediction ends at
            # the horizon: use its end, a lag of under one period (Alg. 3's lag, always).
            ahead = float(p.max_ahead_steps)
            self.counters["horizon_clamp"] += 1
        state = state_ahead(msg.traj, ahead, d, p.max_ahead_steps, p.stop_steps)
        # FRESH: the message meant for now (sent D̄ periods ago) or a newer one was there.
        status = Status.FRESH if msg.seq >= now_seq - p.dmax_steps else Status.PREDICTED
        status = reach_status(status, state, ahead, p)
        return LeaderEstimate(state, status, msg.seq, ahead, sync=sync, traj=msg.traj)
