"""Reading a Rerun recording back, for the tests of what the monitor and sim log."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pyarrow as pa
import rerun as rr


def read_rrd(path: Path) -> dict[str, dict[str, list]]:
    """entity path -> {column name -> values} over all temporal chunks, sorted by true time."""
    cols: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in rr.chunk.RrdReader(path).stream().collect().stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        ent = cols[chunk.entity_path]
        for name in batch.schema.names:
            col = batch.column(name)
            if pa.types.is_duration(col.type):
                ent[name].extend(v / 1e9 for v in col.cast(pa.int64()).to_pylist())
            elif pa.types.is_timestamp(col.type) or name.startswith("rerun."):
                continue
            else:
                ent[name].extend(col.to_pylist())
    for ent in cols.values():
        n = len(ent["true_time"])
        order = sorted(range(n), key=lambda i: ent["true_time"][i])
        for name in ent:
            if len(ent[name]) == n:
                ent[name] = [ent[name][i] for i in order]
    return cols
