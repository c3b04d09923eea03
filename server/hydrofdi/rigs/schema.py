"""The tables of the rig store, as SQLAlchemy Core: the schema is code.

One row a rig; its commissionings (the baseline as JSON), fault episodes, events,
analyses of recordings, health points (one parameter's estimate with its 95 %
interval at a wall-clock time) and limits refer to it. Every time is a
timezone-aware UTC datetime (:class:`UTCDateTime`); SQLite keeps it as text,
PostgreSQL as ``timestamptz``. A change here goes with a new revision in
``migrations/versions/``, which :meth:`hydrofdi.rigs.store.RigStore.open` runs forward.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (JSON, Column, DateTime, Float, ForeignKey, Index, Integer, MetaData, String, Table,
                        TypeDecorator)
from sqlalchemy.dialects.postgresql import JSONB

metadata = MetaData()


class UTCDateTime(TypeDecorator):
    """A datetime stored in UTC and read back timezone-aware; a naive one is refused."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"{value!r} has no time zone: give wall-clock times as timezone-aware UTC")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


Document = JSON().with_variant(JSONB(), "postgresql")  # a JSON object, indexed as JSONB on PostgreSQL


def _rig() -> Column:
    return Column("rig_id", String(200), ForeignKey("rigs.id", ondelete="CASCADE"), nullable=False)


rigs = Table(
    "rigs", metadata,
    Column("id", String(200), primary_key=True),
    Column("preset", String(100), nullable=False),
    Column("created_at", UTCDateTime(), nullable=False),
    Column("last_seen", UTCDateTime(), nullable=False),  # the last write about it: a stream beats once a minute
    Column("state", String(50), nullable=True),  # the live stream's last state (normal, fault, ...); None: no stream
)

commissionings = Table(
    "commissionings", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    _rig(),
    Column("preset", String(100), nullable=False),
    Column("recorded_at", UTCDateTime(), nullable=False),
    Column("source", String(1000), nullable=False),
    Column("baseline", Document, nullable=False),
    Index("ix_commissionings_rig", "rig_id", "recorded_at"),
)

episodes = Table(
    "episodes", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    _rig(),
    Column("start", UTCDateTime(), nullable=False),
    Column("end", UTCDateTime(), nullable=True),  # None while the episode is open
    Column("channel", String(100), nullable=True),
    Column("diagnosis", Document, nullable=True),  # the final one (with its ``others``) once closed
    Index("ix_episodes_rig_start", "rig_id", "start"),
)

events = Table(
    "events", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    _rig(),
    Column("at", UTCDateTime(), nullable=False),
    Column("kind", String(100), nullable=False),  # the event's ``type``: fault-detected, operating-change, ...
    Column("body", Document, nullable=False),
    Index("ix_events_rig_at", "rig_id", "at"),
)

analyses = Table(
    "analyses", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    _rig(),
    Column("recorded_at", UTCDateTime(), nullable=False),
    Column("source", String(1000), nullable=False),
    Column("summary", Document, nullable=False),
    Index("ix_analyses_rig_recorded", "rig_id", "recorded_at"),
)

health_points = Table(
    "health_points", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    _rig(),
    Column("parameter", String(100), nullable=False),
    Column("unit", String(50), nullable=False),
    Column("t", UTCDateTime(), nullable=False),
    Column("estimate", Float, nullable=False),
    Column("low", Float, nullable=True),  # the 95 % interval; None where no value fits
    Column("high", Float, nullable=True),
    Index("ix_health_rig_parameter_t", "rig_id", "parameter", "t"),
)

limits = Table(
    "limits", metadata,
    Column("rig_id", String(200), ForeignKey("rigs.id", ondelete="CASCADE"), primary_key=True),
    Column("parameter", String(100), primary_key=True),
    Column("value", Float, nullable=False),
)

__all__ = ["UTCDateTime", "analyses", "commissionings", "episodes", "events", "health_points", "limits",
           "metadata", "rigs"]
