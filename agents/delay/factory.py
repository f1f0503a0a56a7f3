"""Mode name (as in scenarios and metrics) -> strategy class."""

from __future__ import annotations

from synform.agents.delay.alg2_ordered_buffer import OrderedBuffer
from synform.agents.delay.alg3_syn_point import SynPointBuffer
from synform.agents.delay.delay_free import DelayFree
from synform.agents.delay.envelope import EnvelopeSync
from synform.agents.delay.naive import NaiveLatest
from synform.agents.delay.source import DelayParams, LeaderSource

_MODES: dict[str, type[LeaderSource]] = {
    "none": DelayFree,
    "naive": NaiveLatest,
    "buffer": OrderedBuffer,
    "syn_point": SynPointBuffer,
    "envelope": EnvelopeSync,
}
DELAY_MODES = tuple(_MODES)


def make_leader_source(mode: str, params: DelayParams) -> LeaderSource:
    try:
        cls = _MODES[mode]
    except KeyError:
        raise ValueError(f"delay_mode: unknown mode {mode!r} (one of {DELAY_MODES})") from None
    return cls(params)
