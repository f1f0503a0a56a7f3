"""Scenario -> the formation's links: one :class:`Link` per leader -> follower edge, its
schedule of configurations compiled from the scenario's link tables into the core's models."""

from __future__ import annotations

import math
from collections.abc import Sequence

from synform.network_emulator.delay_models import (
    ConstantDelay,
    DelayDist,
    EmpiricalDelay,
    ShiftedParetoDelay,
    TruncatedNormalDelay,
    UniformDelay,
    UniformStepsDelay,
)
from synform.network_emulator.link_models import Link, LinkParams
from synform.network_emulator.loss_models import BernoulliLoss, GilbertElliottLoss, LossModel
from synform.network_emulator.rate_limit import RateLimit
from synform.scenario.network import (
    BernoulliLossCfg,
    ConstantDelayCfg,
    DelayCfg,
    EmpiricalDelayCfg,
    GilbertElliottLossCfg,
    LinkSetup,
    LossCfg,
    NormalDelayCfg,
    ParetoDelayCfg,
    UniformDelayCfg,
    UniformStepsDelayCfg,
)
from synform.scenario.schema import Scenario


def build_links(scn: Scenario, seed: int) -> dict[tuple[str, str], Link]:
    """One seeded link per (leader, follower) pair of the formation tree, with its
    scenario schedule (``network`` defaults, ``links`` overrides, ``faults`` windows)."""
    return {
        (s, r): Link(
            s,
            r,
            compiled_schedule(scn.link_schedule(s, r), scn.period_s),
            period_s=scn.period_s,
            dmax_s=scn.network.dmax_s,
            seed=seed,
        )
        for s, r in scn.links
    }


def delay_model(cfg: DelayCfg, period_s: float) -> DelayDist:
    """The model for a scenario's delay entry."""
    if isinstance(cfg, ConstantDelayCfg):
        return ConstantDelay(cfg.delay_s)
    if isinstance(cfg, UniformDelayCfg):
        return UniformDelay(cfg.min_s, cfg.max_s)
    if isinstance(cfg, UniformStepsDelayCfg):
        return UniformStepsDelay(cfg.min_steps, cfg.max_steps, period_s)
    if isinstance(cfg, NormalDelayCfg):
        return TruncatedNormalDelay(cfg.mean_s, cfg.std_s, cfg.min_s, _or_inf(cfg.max_s))
    if isinstance(cfg, ParetoDelayCfg):
        return ShiftedParetoDelay(cfg.min_s, cfg.scale_s, cfg.alpha, _or_inf(cfg.max_s))
    if isinstance(cfg, EmpiricalDelayCfg):
        return EmpiricalDelay(tuple(sorted(cfg.samples_s)))
    raise ValueError(f"delay.dist: unknown distribution {getattr(cfg, 'dist', cfg)!r}")


def _or_inf(max_s: float | None) -> float:
    return math.inf if max_s is None else max_s


def loss_model(cfg: LossCfg) -> LossModel:
    """The model for a scenario's loss entry."""
    if isinstance(cfg, BernoulliLossCfg):
        return BernoulliLoss(cfg.p)
    if isinstance(cfg, GilbertElliottLossCfg):
        return GilbertElliottLoss(cfg.p, cfg.r_prob, cfg.loss_bad, cfg.loss_good)
    raise ValueError(f"loss.model: unknown model {getattr(cfg, 'model', cfg)!r}")


def link_params(setup: LinkSetup, period_s: float) -> LinkParams:
    """One link configuration compiled into models for the per-message path."""
    v, rate = setup.violation, setup.rate
    return LinkParams(
        delay=delay_model(setup.delay, period_s),
        loss=loss_model(setup.loss) if setup.loss is not None else None,
        duplicate=setup.duplicate,
        corrupt=setup.corrupt,
        violation_p=v.p if v is not None else 0.0,
        violation_extra=delay_model(v.extra, period_s) if v is not None else None,
        rate=RateLimit(rate.msgs_per_s, rate.burst, rate.queue) if rate is not None else None,
        fifo=setup.fifo,
        partition=setup.partition,
    )


def compiled_schedule(
    schedule: Sequence[tuple[float, LinkSetup]], period_s: float
) -> tuple[tuple[float, LinkParams], ...]:
    return tuple((start, link_params(setup, period_s)) for start, setup in schedule)
