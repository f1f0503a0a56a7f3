"""How the formation recovered from each injected fault (``chaos`` entries of the metrics)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def recovery(
    t_s: Sequence[float],
    errors_m: Mapping[str, Sequence[float]],
    start_s: float,
    end_s: float,
    threshold_m: float,
    hold_s: float,
) -> dict[str, Any]:
    """How the formation came back from a fault injected at ``start_s`` (over at ``end_s``).

    Recovered at the first sample ``t* >= start_s`` from which every follower's formation
    error stays under ``threshold_m`` until ``max(t*, end_s) + hold_s``, within the run.
    ``recovery_s = t* - start_s`` (0: the formation never left the threshold); None when
    it never recovered (or the run ended less than ``hold_s`` after it did).
    ``peak_error_m`` is the largest error from the fault to ``t*`` (or the end);
    ``settled_before`` says whether the formation was settled at it.
    """
    t = np.asarray(t_s, dtype=float)
    if not errors_m or t.size == 0:
        return {
            "recovery_s": None,
            "recovered_at_s": None,
            "peak_error_m": None,
            "settled_before": None,
        }
    err = np.max(np.vstack([np.asarray(e, dtype=float)[: t.size] for e in errors_m.values()]), 0)
    bad = np.flatnonzero(err >= threshold_m)
    first = int(np.searchsorted(t, start_s - 1e-9))
    before = first - 1 if first > 0 else None
    recovered_at = None
    for i in range(first, t.size):
        until = max(t[i], end_s) + hold_s
        if until > t[-1] + 1e-9:
            break  # the run ended before the formation could be seen to hold
        j = int(np.searchsorted(t, until + 1e-9))
        window = bad[(bad >= i) & (bad < j)]
        if window.size == 0:
            recovered_at = float(t[i])
            break
    stop = t.size if recovered_at is None else int(np.searchsorted(t, recovered_at)) + 1
    peak = float(np.max(err[first:stop])) if stop > first else None
    return {
        "recovery_s": None if recovered_at is None else recovered_at - start_s,
        "recovered_at_s": recovered_at,
        "peak_error_m": peak,
        "settled_before": None if before is None else bool(err[before] < threshold_m),
    }


def fault_report(
    events: Sequence[Mapping[str, Any]],
    t_s: Sequence[float],
    errors_m: Mapping[str, Sequence[float]],
    threshold_m: float,
) -> list[dict[str, Any]]:
    """One entry per injected fault (``chaos_event`` records, start and end phases
    paired by ``index``), with its :func:`recovery` over the event's ``hold_s``."""
    starts = {e["index"]: e for e in events if e["phase"] == "start"}
    ends = {e["index"]: e["t_s"] for e in events if e["phase"] == "end"}
    out = []
    for idx in sorted(starts, key=lambda i: starts[i]["t_s"]):
        e = starts[idx]
        end = ends.get(idx, e["t_s"])
        out.append(
            {
                "index": idx,
                "fault": e["fault"],
                "target": e["target"],
                "t_s": e["t_s"],
                "end_s": end,
                **recovery(t_s, errors_m, e["t_s"], end, threshold_m, e["hold_s"]),
            }
        )
    return out
