"""The scenario's ``network`` table (``docs/network.md``): delay distributions, loss,
duplication, corruption, bound violations, rate limits, partitions, per-link layers and
fault windows, and the declared delay bound every link must respect.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from statistics import NormalDist
from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    SerializerFunctionWrapHandler,
    ValidationInfo,
    model_serializer,
    model_validator,
)

from synform.messages import ID_PATTERN
from synform.scenario.delay_table import MAX_TABLE_SAMPLES, read_delay_table
from synform.scenario.fields import Finite, NonNeg, Positive, _Strict

Probability = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


MIN_NORMAL_MASS = 1e-3  # a truncated normal must keep this much of its probability


LINK_PATTERN = re.compile(rf"^(\*|(\*|{ID_PATTERN})->(\*|{ID_PATTERN}))$")


class ConstantDelayCfg(_Strict):
    dist: Literal["constant"]
    delay_s: NonNeg


class UniformDelayCfg(_Strict):
    """Continuous uniform in [min_s, max_s]."""

    dist: Literal["uniform"]
    min_s: NonNeg
    max_s: NonNeg

    @model_validator(mode="after")
    def _ordered(self) -> UniformDelayCfg:
        if self.min_s > self.max_s:
            raise ValueError(f"min_s {self.min_s} > max_s {self.max_s}")
        return self


class UniformStepsDelayCfg(_Strict):
    """Uniform over whole sampling periods, k·period_s with k in [min_steps, max_steps]."""

    dist: Literal["uniform_steps"]
    min_steps: Annotated[int, Field(ge=0, le=10_000)]
    max_steps: Annotated[int, Field(ge=0, le=10_000)]

    @model_validator(mode="after")
    def _ordered(self) -> UniformStepsDelayCfg:
        if self.min_steps > self.max_steps:
            raise ValueError(f"min_steps {self.min_steps} > max_steps {self.max_steps}")
        return self


class NormalDelayCfg(_Strict):
    """Normal(mean_s, std_s) truncated to [min_s, max_s]; without max_s unbounded above."""

    dist: Literal["normal"]
    mean_s: Finite
    std_s: Positive
    min_s: NonNeg = 0.0
    max_s: NonNeg | None = None

    @model_validator(mode="after")
    def _interval(self) -> NormalDelayCfg:
        if self.max_s is not None and self.min_s > self.max_s:
            raise ValueError(f"min_s {self.min_s} > max_s {self.max_s}")
        nd = NormalDist(self.mean_s, self.std_s)
        mass = (1.0 if self.max_s is None else nd.cdf(self.max_s)) - nd.cdf(self.min_s)
        if mass < MIN_NORMAL_MASS:
            raise ValueError(
                f"[min_s, max_s] holds only {mass:.2g} of the normal's probability "
                f"(needs {MIN_NORMAL_MASS:g}); move mean_s or widen the interval"
            )
        return self


class ParetoDelayCfg(_Strict):
    """Long tail: min_s + Lomax(alpha, scale_s), cut at max_s; without max_s unbounded."""

    dist: Literal["pareto"]
    min_s: NonNeg
    scale_s: Positive
    alpha: Annotated[float, Field(gt=0.0, le=1e3, allow_inf_nan=False)]
    max_s: NonNeg | None = None

    @model_validator(mode="after")
    def _ordered(self) -> ParetoDelayCfg:
        if self.max_s is not None and self.min_s >= self.max_s:
            raise ValueError(f"min_s {self.min_s} >= max_s {self.max_s}")
        return self


class EmpiricalDelayCfg(_Strict):
    """Measured delays: a CSV ``file`` (relative to the scenario file) or ``samples_s``.

    The file is read when the scenario is loaded; its rows travel on in ``samples_s``,
    so a scenario served to another machine needs no file there.
    """

    dist: Literal["empirical"]
    file: str | None = None
    samples_s: tuple[NonNeg, ...] = ()

    @model_validator(mode="before")
    @classmethod
    def _read_file(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, dict) or data.get("file") is None or "samples_s" in data:
            return data
        ctx = info.context or {}
        if ctx.get("no_files"):
            raise ValueError("file: no files here; give the delays inline as samples_s")
        path = Path(str(data["file"]))
        if not path.is_absolute():
            path = Path(ctx.get("base_dir") or ".") / path
        return {**data, "samples_s": read_delay_table(path)}

    @model_validator(mode="after")
    def _not_empty(self) -> EmpiricalDelayCfg:
        if not self.samples_s:
            raise ValueError("samples_s: no delays (give a file or samples_s)")
        if len(self.samples_s) > MAX_TABLE_SAMPLES:
            raise ValueError(f"samples_s: more than {MAX_TABLE_SAMPLES} delays")
        return self


DelayCfg = Annotated[
    ConstantDelayCfg
    | UniformDelayCfg
    | UniformStepsDelayCfg
    | NormalDelayCfg
    | ParetoDelayCfg
    | EmpiricalDelayCfg,
    Field(discriminator="dist"),
]


class BernoulliLossCfg(_Strict):
    """Every message is lost with probability p, independently."""

    model: Literal["bernoulli"]
    p: Probability


class GilbertElliottLossCfg(_Strict):
    """Bursty loss, netem's ``loss gemodel p [r [1-h [1-k]]]`` (one step per message).

    p = P(good -> bad), r = P(bad -> good) (netem's default 1 - p), loss_bad = 1-h (loss
    probability in the bad state, default 1), loss_good = 1-k (in the good state, default 0).
    """

    model: Literal["gilbert_elliott"]
    p: Probability
    r: Probability | None = None
    loss_bad: Probability = 1.0
    loss_good: Probability = 0.0

    @property
    def r_prob(self) -> float:
        return 1.0 - self.p if self.r is None else self.r


LossCfg = Annotated[BernoulliLossCfg | GilbertElliottLossCfg, Field(discriminator="model")]


class ViolationCfg(_Strict):
    """A fraction p of the messages arrives ``extra`` after network.dmax_s (beyond the bound)."""

    p: Probability
    extra: DelayCfg

    @model_validator(mode="after")
    def _beyond(self) -> ViolationCfg:
        if delay_bounds_s(self.extra, 1.0)[0] <= 0.0:
            raise ValueError("extra: must be > 0 s (a delay of exactly dmax_s is within the bound)")
        return self


class RateCfg(_Strict):
    """Token bucket: msgs_per_s sustained, burst at once; up to ``queue`` more messages wait
    for a token, the rest are dropped (queue = 0: police, drop every excess message)."""

    msgs_per_s: Annotated[float, Field(gt=0.0, le=1e7, allow_inf_nan=False)]
    burst: Annotated[int, Field(ge=1, le=1_000_000)] = 1
    queue: Annotated[int, Field(ge=0, le=1_000_000)] = 0

    @property
    def max_wait_s(self) -> float:
        return self.queue / self.msgs_per_s


class LinkFieldsCfg(_Strict):
    """What a link does to each message. Every field is optional: entries are layers, and
    a later layer overrides only the fields it sets (an explicit None switches one off)."""

    delay: DelayCfg | None = None
    loss: LossCfg | None = None
    duplicate: Probability | None = None  # P(a second copy, with its own delay)
    corrupt: Probability | None = None  # P(one random bit of a copy is flipped)
    violation: ViolationCfg | None = None
    rate: RateCfg | None = None
    fifo: bool | None = None  # deliver in send order (no reordering)
    partition: bool | None = None  # drop everything
    exceed_bound: bool | None = None  # delays may leave [dmin_s, dmax_s] on purpose

    def changes(self) -> dict[str, Any]:
        """The link fields this layer sets, field -> value."""
        return {n: getattr(self, n) for n in LINK_FIELDS if n in self.model_fields_set}

    @model_validator(mode="after")
    def _delay_kept(self) -> LinkFieldsCfg:
        if "delay" in self.model_fields_set and self.delay is None:
            raise ValueError("delay: a link always has a delay (constant 0 for none)")
        return self


class _PatternLayer(LinkFieldsCfg):
    match: str  # "sender->receiver", either side may be "*"; "*" alone is every link

    @model_validator(mode="after")
    def _pattern(self) -> _PatternLayer:
        problem = pattern_problem(self.match)
        if problem:
            raise ValueError(f"match: {problem}")
        if not self.changes():
            raise ValueError(f"{self.match!r} sets nothing (fields: {', '.join(LINK_FIELDS)})")
        return self

    @model_serializer(mode="wrap")
    def _set_fields_only(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        """Only the fields this layer sets: an unset field is "keep", an explicit None is
        "off", and a dumped scenario (served to other processes) must mean the same."""
        out = handler(self)
        return {k: v for k, v in out.items() if k not in LINK_FIELDS or k in self.model_fields_set}


class LinkCfg(_PatternLayer):
    """An override for the links ``match`` selects, for the whole run."""


class FaultCfg(_PatternLayer):
    """An override for the links ``match`` selects while at_s <= send time < at_s + for_s."""

    at_s: NonNeg
    for_s: Positive | None = None  # None: to the end of the run


class NetworkCfg(LinkFieldsCfg):
    """Every link's defaults, then ``links`` (last match wins), then active ``faults``."""

    dmin_s: NonNeg = 0.0  # the declared delay bound the algorithms rely on (eq. 20)
    dmax_s: NonNeg = 0.0
    delay: DelayCfg = ConstantDelayCfg(dist="constant", delay_s=0.0)
    links: tuple[LinkCfg, ...] = ()
    faults: tuple[FaultCfg, ...] = ()


LINK_FIELDS = tuple(LinkFieldsCfg.model_fields)


_OFF: dict[str, Any] = {
    "loss": None,
    "duplicate": 0.0,
    "corrupt": 0.0,
    "violation": None,
    "rate": None,
    "fifo": False,
    "partition": False,
    "exceed_bound": False,
}


@dataclass(frozen=True)
class LinkSetup:
    """One link's configuration with every layer applied; ``origin`` names, per field, the
    entry that set it (``network.links.1``) for error messages."""

    delay: DelayCfg
    loss: LossCfg | None = None
    duplicate: float = 0.0
    corrupt: float = 0.0
    violation: ViolationCfg | None = None
    rate: RateCfg | None = None
    fifo: bool = False
    partition: bool = False
    exceed_bound: bool = False
    origin: Mapping[str, str] = field(default_factory=dict, compare=False)

    @classmethod
    def defaults(cls, net: NetworkCfg) -> LinkSetup:
        values = {n: _OFF[n] if getattr(net, n) is None else getattr(net, n) for n in _OFF}
        return cls(delay=net.delay, **values, origin={n: "network" for n in LINK_FIELDS})

    def layered(self, changes: Mapping[str, Any], where: str) -> LinkSetup:
        """This setup with the fields in ``changes`` replaced (None: switched off)."""
        values = {n: _OFF[n] if v is None else v for n, v in changes.items()}
        return replace(self, **values, origin={**self.origin, **dict.fromkeys(values, where)})


def pattern_matches(pattern: str, sender: str, receiver: str) -> bool:
    """``"leader->*"``-style link pattern (``*`` alone matches every link)."""
    if pattern == "*":
        return True
    left, sep, right = pattern.partition("->")
    if not sep:
        return False
    return left in ("*", sender) and right in ("*", receiver)


def pattern_problem(pattern: str) -> str | None:
    """Why ``pattern`` is not a link pattern, or None."""
    if LINK_PATTERN.match(pattern):
        return None
    return f"{pattern!r} is not a link pattern (sender->receiver, either side may be *; or *)"


def delay_bounds_s(delay: DelayCfg, period_s: float) -> tuple[float, float]:
    """The smallest and largest delay ``delay`` can draw (``math.inf``: unbounded)."""
    if isinstance(delay, ConstantDelayCfg):
        return delay.delay_s, delay.delay_s
    if isinstance(delay, UniformStepsDelayCfg):
        return delay.min_steps * period_s, delay.max_steps * period_s
    if isinstance(delay, EmpiricalDelayCfg):
        return min(delay.samples_s), max(delay.samples_s)
    return delay.min_s, math.inf if delay.max_s is None else delay.max_s


def bound_problem(setup: LinkSetup, net: NetworkCfg, period_s: float, link: str) -> str | None:
    """Why ``setup`` can deliver outside [dmin_s, dmax_s] without saying so, or None.

    Rate-limit queueing adds its longest wait; ``violation`` is explicit by itself, and
    ``exceed_bound`` accepts anything.
    """
    if setup.exceed_bound:
        return None
    lo, hi = delay_bounds_s(setup.delay, period_s)
    name, extra = "delay", ""
    if setup.rate is not None and setup.rate.queue > 0:
        if hi + setup.rate.max_wait_s > net.dmax_s + 1e-9 >= hi:
            name = "rate"
        hi += setup.rate.max_wait_s
        extra = f" (with up to {setup.rate.max_wait_s:g} s waiting in the rate queue)"
    if net.dmin_s - 1e-9 <= lo and hi <= net.dmax_s + 1e-9:
        return None
    where = setup.origin.get(name, "")
    return (
        f"{where + '.' if where else ''}{name}: link {link} delays [{lo:g}, {hi:g}] s{extra} "
        f"leave the declared bound [network.dmin_s, network.dmax_s] = "
        f"[{net.dmin_s:g}, {net.dmax_s:g}] s; narrow them or set exceed_bound = true"
    )
