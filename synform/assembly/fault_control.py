"""Run-time fault commands applied to a set of links: what the emulator's ``emulator/faults``
queryable (and the sim shell) executes. Parsing lives in
:mod:`synform.scenario.fault_commands`; a command that fails any check changes nothing.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Collection, Mapping
from typing import Any

from synform.assembly.links import compiled_schedule
from synform.network_emulator.link_models import Link
from synform.scenario.fault_commands import (
    ClearFaults,
    FaultCommand,
    FaultCommandError,
    ShowFaults,
    compact,
    compact_changes,
    parse_fault_command,
    setup_dict,
)
from synform.scenario.network import LinkSetup, bound_problem, pattern_matches
from synform.scenario.schema import Scenario


class FaultControl:
    """The links of one emulator (or sim) and the commands that change them at run time.

    ``execute`` is what the ``emulator/faults`` queryable calls: it never raises on bad
    input and returns a JSON-ready reply with ``"ok"`` and a one-line ``"message"`` to log.
    Each link switches in one assignment, so a concurrent ``transmit`` sees either the
    old or the new configuration. The run-time overrides (link field -> value, per link)
    are kept here, over each link's scenario schedule.
    """

    def __init__(
        self,
        links: Mapping[tuple[str, str], Link],
        scn: Scenario,
        owned: Collection[tuple[str, str]] | None = None,
    ):
        """``owned``: the links this emulator shard carries (default: all). Commands are
        checked and applied on every link alike, so each shard of a mesh answers a command
        the same way; ``show`` and :meth:`stats` report the owned links only."""
        self.links = dict(links)
        self.owned = set(self.links if owned is None else owned)
        self.network = scn.network
        self.period_s = scn.period_s
        self._base = {lk.name: scn.link_schedule(s, r) for (s, r), lk in self.links.items()}
        self.overrides: dict[str, dict[str, Any]] = {lk.name: {} for lk in self.links.values()}

    def setups(
        self, link: Link, overrides: Mapping[str, Any] | None = None
    ) -> tuple[tuple[float, LinkSetup], ...]:
        """``link``'s scenario schedule with run-time ``overrides`` (default: its current
        ones) on top."""
        overrides = self.overrides[link.name] if overrides is None else overrides
        base = self._base[link.name]
        if not overrides:
            return base
        return tuple((start, setup.layered(overrides, "")) for start, setup in base)

    def setup_at(self, link: Link, t_s: float) -> LinkSetup:
        """The configuration a message sent on ``link`` at ``t_s`` meets."""
        setups = self.setups(link)
        return setups[max(bisect_right([s for s, _ in setups], t_s) - 1, 0)][1]

    def _set(self, link: Link, overrides: Mapping[str, Any]) -> None:
        link.set_schedule(compiled_schedule(self.setups(link, overrides), self.period_s))
        self.overrides[link.name] = dict(overrides)

    def execute(self, text: str, now_s: float | None = None) -> dict:
        try:
            return self.apply(parse_fault_command(text), now_s)
        except FaultCommandError as exc:
            return {"ok": False, "command": text, "message": f"refused: {exc}", "error": str(exc)}

    def apply(self, cmd: FaultCommand, now_s: float | None = None) -> dict:
        """Apply a parsed command to every link its pattern matches, or to none."""
        matched = [
            link for (s, r), link in self.links.items() if pattern_matches(cmd.pattern, s, r)
        ]
        if not matched:
            names = ", ".join(link.name for link in self.links.values())
            raise FaultCommandError(f"{cmd.pattern!r} matches no link ({names})")
        names = [link.name for link in matched]
        if isinstance(cmd, ShowFaults):
            return {
                "ok": True,
                "command": "show",
                "message": f"show {cmd.pattern}: {', '.join(names)}",
                "bound_s": [self.network.dmin_s, self.network.dmax_s],
                "links": {
                    link.name: self.describe(link, now_s)
                    for key, link in self.links.items()
                    if key in self.owned and link.name in names
                },
            }
        if isinstance(cmd, ClearFaults):
            for link in matched:
                self._set(link, {})
            return {
                "ok": True,
                "command": "clear",
                "links": names,
                "message": f"clear {cmd.pattern}: {', '.join(names)} back to the scenario",
            }
        planned = []
        for link in matched:
            merged = {**self.overrides[link.name], **cmd.changes}
            for _, setup in self.setups(link, merged):
                problem = bound_problem(setup, self.network, self.period_s, link.name)
                if problem:
                    raise FaultCommandError(problem)
            planned.append((link, merged))
        for link, merged in planned:
            self._set(link, merged)
        changed = compact_changes(cmd.changes)
        return {
            "ok": True,
            "command": "set",
            "links": names,
            "set": {n: compact(n, v) for n, v in cmd.changes.items()},
            "message": f"set {cmd.pattern} ({', '.join(names)}): {changed}",
        }

    def describe(self, link: Link, now_s: float | None = None) -> dict:
        """One link's configuration (command syntax), schedule and counters."""
        out: dict[str, Any] = {
            "overrides": {n: compact(n, v) for n, v in self.overrides[link.name].items()},
            "schedule": [
                {"from_s": start, **setup_dict(setup)} for start, setup in self.setups(link)
            ],
            "stats": link.stats.as_dict(),
        }
        if now_s is not None:
            out["now"] = {"t_s": now_s, **setup_dict(self.setup_at(link, now_s))}
        return out

    def stats(self) -> dict[str, dict]:
        """Per-link counters and delay histograms (what ``emulator/stats`` publishes)."""
        return {lk.name: lk.stats.as_dict() for k, lk in self.links.items() if k in self.owned}
