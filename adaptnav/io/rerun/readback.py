"""Read an adaptnav ``.rrd`` back, row by row (tests and tools that check what a dashboard holds).

Rerun's dataframe view keeps one row per time per entity (the latest), which hides estimates that
share a sample time; :func:`entity_rows` reads the chunks themselves instead and returns every row
of every entity in logging order, with its ``time`` in integer nanoseconds.
"""

from __future__ import annotations

import os
from collections import defaultdict
from typing import Any, NamedTuple

import pyarrow as pa

from adaptnav.io.rerun.entities import TIMELINE


class Row(NamedTuple):
    time_ns: int | None
    """The row's ``time`` (None for static rows)."""
    value: Any
    """The cell of the component asked for (a list: one entry per instance or series)."""


def entity_rows(path: str | os.PathLike[str], component: str = "Scalars:scalars") -> dict[str, list[Row]]:
    """Every row of ``component`` per entity path, in logging order (by row id)."""
    from rerun.chunk import RrdReader

    store = RrdReader(path).store()
    rows: dict[str, list[tuple[bytes, int | None, Any]]] = defaultdict(list)
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        ids = batch.column("rerun.controls.RowId").to_pylist()
        times = (batch.column(TIMELINE).cast(pa.int64()).to_pylist() if TIMELINE in batch.schema.names
                 else [None] * batch.num_rows)  # integer ns: to_pylist of a duration keeps only µs
        for i, cell in enumerate(batch.column(component).to_pylist()):
            if cell is not None:
                rows[chunk.entity_path].append((ids[i], times[i], cell))
    return {entity: [Row(t, cell) for _, t, cell in sorted(items, key=lambda r: r[0])]
            for entity, items in rows.items()}
