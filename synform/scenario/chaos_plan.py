"""Chaos plans (pure): which process faults ``synform up --chaos PLAN.toml`` injects, when,
and how long the formation took to recover from each (docs/reliability.md).

A plan is a TOML file of ``[[fault]]`` tables, each at a true time ``at_s`` of the run:

* ``kind = "kill"``: SIGKILL ``target`` (a robot, ``"emulator"`` or ``"world"``) and start
  it again with the same arguments ``down_s`` later;
* ``kind = "clock"``: step ``target``'s wall clock by ``step_s`` and/or set its drift to
  ``drift_ppm``, live (``wire.key_clock_control``);
* ``kind = "flood"``: ``for_s`` seconds of garbage on every key of the fleet at ``rate_hz``
  (payloads every decoder must refuse: :func:`garbage`);
* ``kind = "pose"`` (``synform sim`` only): ``target``'s poses do not reach it for
  ``for_s`` seconds (a robot, or ``"*"`` for every robot), its commands still do.

Link faults are not here: they are the scenario's ``network.faults`` (docs/network.md).
Errors are :class:`ChaosError`, one line naming the field (``fault.2.target: ...``).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from synform.scenario.fields import format_error
from synform.scenario.schema import Scenario

PROCESS_TARGETS = ("emulator", "world")
SIM_ONLY_KINDS = ("pose",)  # faults the virtual-time shell injects and ``up`` cannot


MAX_FAULTS = 10_000


class ChaosError(ValueError):
    """A plan that cannot run; the message is one line naming the field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


Time = Annotated[float, Field(ge=0.0, le=86_400.0)]


class KillFault(_Strict):
    kind: Literal["kill"]
    at_s: Time
    target: str
    down_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 2.0  # dead this long, then restarted

    @property
    def end_s(self) -> float:
        return self.at_s + self.down_s


class ClockFault(_Strict):
    kind: Literal["clock"]
    at_s: Time
    target: str
    step_s: Annotated[float, Field(ge=-1e6, le=1e6)] = 0.0
    drift_ppm: Annotated[float, Field(ge=-1e5, le=1e5)] | None = None

    @model_validator(mode="after")
    def _does_something(self) -> ClockFault:
        if self.step_s == 0.0 and self.drift_ppm is None:
            raise ValueError("step_s: a clock fault needs step_s != 0 or drift_ppm")
        return self

    @property
    def end_s(self) -> float:
        return self.at_s


class FloodFault(_Strict):
    kind: Literal["flood"]
    at_s: Time
    for_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 10.0
    rate_hz: Annotated[float, Field(gt=0.0, le=20_000.0)] = 500.0  # payloads/s over all keys

    @property
    def target(self) -> str:
        return "*"

    @property
    def end_s(self) -> float:
        return self.at_s + self.for_s


class PoseFault(_Strict):
    kind: Literal["pose"]
    at_s: Time
    target: str  # a robot, or "*": every robot
    for_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 1.0

    @property
    def end_s(self) -> float:
        return self.at_s + self.for_s


Fault = Annotated[KillFault | ClockFault | FloodFault | PoseFault, Field(discriminator="kind")]


class ChaosPlan(_Strict):
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0  # garbage generator
    hold_s: Annotated[float, Field(gt=0.0, le=600.0)] = 3.0  # recovered: stays under this long
    fault: Annotated[tuple[Fault, ...], Field(max_length=MAX_FAULTS)] = ()


def check_plan(
    plan: ChaosPlan,
    scn: Scenario,
    processes: tuple[str, ...] = PROCESS_TARGETS,
    shell: str = "up",
) -> ChaosPlan:
    """Targets exist in ``scn`` (or are one of ``processes``: with a mesh of emulators,
    its shards' names), faults lie within the run and ``shell`` (``"up"`` or ``"sim"``)
    can inject them; faults come back sorted by time."""
    for i, f in enumerate(plan.fault):
        where = f"fault.{i}"
        if shell != "sim" and f.kind in SIM_ONLY_KINDS:
            raise ChaosError(f"{where}.kind: {f.kind!r} faults run only in synform sim")
        if isinstance(f, PoseFault) and f.target not in (*scn.robots, "*"):
            raise ChaosError(f"{where}.target: {f.target!r} is not a robot of {scn.name!r} nor '*'")
        if isinstance(f, KillFault) and f.target not in (*scn.robots, *processes):
            raise ChaosError(
                f"{where}.target: {f.target!r} is not a robot of {scn.name!r} "
                f"({', '.join(scn.robots)}) nor one of {', '.join(processes)}"
            )
        if isinstance(f, ClockFault) and f.target not in scn.robots:
            raise ChaosError(f"{where}.target: {f.target!r} is not a robot of {scn.name!r}")
        if f.at_s >= scn.duration_s:
            raise ChaosError(
                f"{where}.at_s: {f.at_s:g} s is not within the run ({scn.duration_s:g} s)"
            )
    return plan.model_copy(update={"fault": tuple(sorted(plan.fault, key=lambda f: f.at_s))})


def plan_from_dict(raw: dict[str, Any]) -> ChaosPlan:
    try:
        return ChaosPlan.model_validate(raw)
    except ValidationError as exc:  # drop pydantic's union tag: fault.0.kill.x -> fault.0.x
        msg = re.sub(r"^(fault\.\d+)\.(kill|clock|flood|pose)\b", r"\1", format_error(exc))
        raise ChaosError(msg) from None


def load_plan(
    path: str | Path,
    scn: Scenario,
    processes: tuple[str, ...] = PROCESS_TARGETS,
    shell: str = "up",
) -> ChaosPlan:
    """Read and validate a plan file against the scenario (processes and shell) it will run
    with."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ChaosError(f"{path}: no such file") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ChaosError(f"{path}: not valid TOML ({exc})") from None
    return check_plan(plan_from_dict(raw), scn, processes, shell)
