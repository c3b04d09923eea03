"""The rig store's writes on one connection, in one transaction (:meth:`RigStore.transaction`).

:class:`Writes` has one method a record kind, as :class:`~hydrofdi.rigs.store.RigStore`
has; the store calls them in a transaction of its own, the live writer
(:mod:`hydrofdi.live.rig_memory`) many in one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa

from hydrofdi.errors import NotFoundError, ParameterError
from hydrofdi.rigs import schema


def aware(at: datetime, name: str = "at") -> datetime:
    """``at`` in UTC; a ParameterError naming ``name`` when it has no time zone."""
    if not isinstance(at, datetime) or at.tzinfo is None:
        raise ParameterError(name, at, "a timezone-aware datetime (UTC)")
    return at.astimezone(UTC)


class Writes:
    """The store's writes on one open connection (one transaction): :meth:`RigStore.transaction`.

    Events, analyses and health points wait in lists, and each rig's ``last_seen`` is moved
    once, when the transaction ends (:meth:`flush`): a batch of a thousand writes is a few
    statements, not two thousand.
    """

    def __init__(self, connection: sa.Connection) -> None:
        self.connection = connection
        self._rows: dict[sa.Table, list[dict]] = {}
        self._seen_at: dict[str, datetime] = {}

    def _touch(self, rig_id: str, at: datetime) -> None:
        """The rig was seen at ``at`` (written at :meth:`flush`)."""
        if rig_id not in self._seen_at or self._seen_at[rig_id] < at:
            self._seen_at[rig_id] = at

    def flush(self) -> None:
        """Move each rig's ``last_seen`` forward (a rig not known is a NotFoundError), then the rows waiting."""
        seen, self._seen_at = self._seen_at, {}
        for rig_id, at in seen.items():
            self._seen(rig_id, at)
        rows, self._rows = self._rows, {}
        for table, values in rows.items():
            if values:
                self.connection.execute(table.insert(), values)

    def _insert(self) -> Callable[[sa.Table], Any]:
        """The dialect's INSERT, which has ``on_conflict_do_update`` (both SQLite's and PostgreSQL's)."""
        from sqlalchemy.dialects import postgresql, sqlite
        return postgresql.insert if self.connection.dialect.name == "postgresql" else sqlite.insert

    def _seen(self, rig_id: str, at: datetime) -> None:
        """Move the rig's ``last_seen`` forward to ``at``; a rig not known is an error."""
        rigs = schema.rigs
        result = self.connection.execute(
            rigs.update().where(rigs.c.id == rig_id)
            .values(last_seen=sa.case((rigs.c.last_seen < at, at), else_=rigs.c.last_seen)))
        if result.rowcount == 0:
            raise NotFoundError("rig", rig_id, "the store knows a rig from ensure_rig (a stream or a "
                                "commissioning of it)")

    def ensure_rig(self, rig_id: str, preset: str, at: datetime | None = None) -> None:
        if not rig_id or len(rig_id) > 200:
            raise ParameterError("rig", rig_id, "a name of 1 to 200 characters")
        at = datetime.now(UTC) if at is None else aware(at)
        statement = self._insert()(schema.rigs).values(id=rig_id, preset=preset, created_at=at, last_seen=at)
        self.connection.execute(statement.on_conflict_do_update(index_elements=["id"], set_={"preset": preset}))
        self._seen(rig_id, at)

    def set_state(self, rig_id: str, state: str | None, at: datetime) -> None:
        self._touch(rig_id, aware(at))
        self.connection.execute(schema.rigs.update().where(schema.rigs.c.id == rig_id).values(state=state))

    def commission(self, rig_id: str, preset: str, baseline: dict, recorded_at: datetime, source: str) -> None:
        recorded_at = aware(recorded_at, "recorded_at")
        self.ensure_rig(rig_id, preset, recorded_at)
        self.connection.execute(schema.commissionings.insert().values(
            rig_id=rig_id, preset=preset, baseline=baseline, recorded_at=recorded_at,
            source=source))

    def record_episode(self, rig_id: str, episode: dict, at: datetime) -> None:
        self._seen(rig_id, aware(at))
        table = schema.episodes
        start = aware(episode["start"], "episode start")
        end = episode.get("end")
        values = {"end": None if end is None else aware(end, "episode end"), "channel": episode.get("channel"),
                  "diagnosis": episode.get("diagnosis")}
        updated = self.connection.execute(table.update().where(table.c.rig_id == rig_id, table.c.start == start)
                                          .values(**values))
        if updated.rowcount == 0:
            self.connection.execute(table.insert().values(rig_id=rig_id, start=start, **values))

    def record_event(self, rig_id: str, event: dict, at: datetime) -> None:
        at = aware(at)
        self._touch(rig_id, at)
        self._rows.setdefault(schema.events, []).append(
            {"rig_id": rig_id, "at": at, "kind": str(event.get("type", "event")), "body": event})

    def record_analysis(self, rig_id: str, summary: dict, recorded_at: datetime, source: str) -> None:
        recorded_at = aware(recorded_at, "recorded_at")
        self._touch(rig_id, recorded_at)
        self._rows.setdefault(schema.analyses, []).append(
            {"rig_id": rig_id, "recorded_at": recorded_at, "source": source, "summary": summary})

    def record_health(self, rig_id: str, at: datetime, points: Sequence[Any]) -> None:
        at = aware(at)
        self._touch(rig_id, at)
        rows = [{"rig_id": rig_id, "parameter": p.parameter, "unit": p.unit, "t": at, "estimate": float(p.estimate),
                 "low": _finite_or_none(p.low), "high": _finite_or_none(p.high)}
                for p in points if math.isfinite(p.estimate)]
        self._rows.setdefault(schema.health_points, []).extend(rows)

    def set_limits(self, rig_id: str, limits: dict[str, float]) -> None:
        self._seen(rig_id, datetime.now(UTC))
        for parameter, value in limits.items():
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ParameterError(f"limit of {parameter}", value, "a finite number in the parameter's SI unit")
            statement = self._insert()(schema.limits).values(rig_id=rig_id, parameter=parameter, value=float(value))
            self.connection.execute(statement.on_conflict_do_update(index_elements=["rig_id", "parameter"],
                                                                    set_={"value": float(value)}))


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)




__all__ = ["Writes", "aware"]
