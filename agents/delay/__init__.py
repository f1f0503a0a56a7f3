"""How a follower turns delayed leader messages into "the leader's state now".

One file per strategy: ``delay_free`` (§3.2, no delay), ``naive`` (§4.2's F2),
``alg2_ordered_buffer`` (Alg. 2), ``alg3_syn_point`` (Alg. 3), ``envelope`` (beyond the
paper: offset bounds from every message). All share the
:class:`~agents.delay.source.LeaderSource` interface; :func:`make_leader_source` picks one.
"""

from synform.agents.delay.factory import DELAY_MODES, make_leader_source
from synform.agents.delay.source import DelayParams, LeaderEstimate, LeaderSource, Status, SyncState

__all__ = [
    "DELAY_MODES",
    "DelayParams",
    "LeaderEstimate",
    "LeaderSource",
    "Status",
    "SyncState",
    "make_leader_source",
]
