"""Reading a recording back with the SDK's own reader (``rr.chunk.RrdReader``): for tests and tools.

``read_rrd(path)`` loads every chunk of the first recording store and returns, per entity, its static
components and its temporal rows (sorted by ``tick``, then ``sim_time``) as plain Python values: durations
(the ``sim_time`` timeline) in seconds, timestamps (``log_time``) in nanoseconds since the epoch.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

CONTROL_COLUMNS = ("rerun.controls.RowId",)


@dataclass
class EntityData:
    """One entity of a recording."""

    static: dict[str, Any] = field(default_factory=dict)  # component -> value (list of instances)
    rows: list[dict[str, Any]] = field(default_factory=list)  # one dict per row: timelines and components

    def column(self, component: str) -> list[Any]:
        """The component's value in each temporal row (None where the row lacks it)."""
        return [row.get(component) for row in self.rows]


@dataclass
class RrdContents:
    """What a recording holds."""

    application_id: str
    entities: dict[str, EntityData]
    blueprints: int

    def static_entities(self) -> set[str]:
        """Entities with static data."""
        return {path for path, e in self.entities.items() if e.static}

    def row_counts(self) -> dict[str, int]:
        """Temporal rows per entity."""
        return {path: len(e.rows) for path, e in self.entities.items() if e.rows}


def read_rrd(path: str) -> RrdContents:
    """Every chunk of the file's first recording, as :class:`RrdContents` (entity paths without the ``/``)."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    stores = reader.recordings()
    if not stores:
        raise ValueError(f"{path}: no recording store")
    entities: dict[str, EntityData] = defaultdict(EntityData)
    for chunk in reader.stream(store=stores[0]):
        entity = entities[chunk.entity_path.lstrip("/")]
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n not in CONTROL_COLUMNS]
        data = {n: _pylist(batch.column(n)) for n in names}
        if chunk.is_static:
            for n in names:
                entity.static[n] = data[n][-1]
        else:
            for i in range(chunk.num_rows):
                entity.rows.append({n: data[n][i] for n in names})
    for e in entities.values():
        e.rows.sort(key=lambda r: (r.get("tick") is None, r.get("tick") or 0, r.get("sim_time") or 0.0))
    return RrdContents(
        application_id=stores[0].application_id,
        entities=dict(entities),
        blueprints=len(reader.blueprints()),
    )


def _pylist(column: Any) -> list[Any]:
    """Python values of an Arrow column; durations in seconds (``sim_time``), timestamps in nanoseconds."""
    import pyarrow as pa

    if pa.types.is_duration(column.type):
        return [None if v is None else v * 1e-9 for v in column.cast(pa.int64()).to_pylist()]
    if pa.types.is_timestamp(column.type):
        return list(column.cast(pa.int64()).to_pylist())
    return list(column.to_pylist())
