"""The rig store: rigs, baselines, history and health points in a database.

:meth:`RigStore.open` connects (``HYDROFDI_DATABASE_URL``, else SQLite
``hydrofdi.sqlite3`` in the data folder) and runs the schema's migrations
forward. Every time given or returned is a timezone-aware UTC datetime; the
REST and CLI layers write them ISO 8601. A write about a rig needs the rig to
exist (:meth:`RigStore.ensure_rig`) and moves its ``last_seen`` forward.

Example::

    store = RigStore.open("sqlite://", None)           # in memory
    store.ensure_rig("rig-3", "default")
    store.record_event("rig-3", {"type": "operating-change"}, datetime.now(UTC))
    store.history("rig-3")["items"][0]["kind"]          # 'event'
"""

from __future__ import annotations

import math
import sqlite3
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from alembic import command
from alembic.config import Config

from hydrofdi.errors import NotFoundError, ParameterError
from hydrofdi.rigs import schema
from hydrofdi.rigs.writes import Writes, aware
from hydrofdi.rigs.health import HealthPoint

DATABASE_FILE = "hydrofdi.sqlite3"
MIGRATIONS = Path(__file__).resolve().parent / "migrations"
MIGRATION_LOCK = 4_300_043  # PostgreSQL advisory lock: two servers starting at once migrate one after the other
MAX_PER_PAGE = 1000
HISTORY_KINDS = ("episode", "event", "analysis", "commissioning")


def database_url(url: str | None, data_dir: str | Path | None) -> str:
    """The SQLAlchemy URL of ``url`` (``HYDROFDI_DATABASE_URL`` when None, else SQLite in ``data_dir``).

    ``postgresql://`` is PostgreSQL through psycopg 3 (``postgresql+psycopg://``).
    """
    if not url or data_dir is None:
        from hydrofdi.config import Settings
        settings = Settings.from_env()
        url = url or settings.database_url
        data_dir = settings.data_dir if data_dir is None else data_dir
    if not url:
        folder = Path(data_dir)
        folder.mkdir(parents=True, exist_ok=True)
        return f"sqlite:///{folder / DATABASE_FILE}"
    for plain in ("postgresql://", "postgres://"):
        if url.startswith(plain):
            return "postgresql+psycopg://" + url[len(plain):]
    return url


def _engine(url: str) -> sa.Engine:
    """An engine for ``url``; SQLite in WAL mode (readers never wait for the writer, a killed
    process loses no committed write) with foreign keys on, and transactions begun by SQL
    (``BEGIN IMMEDIATE`` for a write: the lock is taken first, so concurrent writers queue)."""
    try:
        engine = sa.create_engine(url, pool_pre_ping=True)
    except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as error:
        raise ParameterError("database URL", url, "sqlite:///FILE or postgresql://USER@HOST[:PORT]/DB "
                             f"({error})") from None
    if engine.dialect.name == "sqlite":
        @sa.event.listens_for(engine, "connect")
        def _pragmas(connection: Any, _record: Any) -> None:
            cursor = connection.cursor()
            for pragma in ("busy_timeout=10000", "synchronous=NORMAL", "foreign_keys=ON"):
                cursor.execute(f"PRAGMA {pragma}")
            _wal(cursor)
            cursor.close()
            connection.isolation_level = None  # sqlite3's own implicit transactions off: ours below

        @sa.event.listens_for(engine, "begin")
        def _begin(connection: sa.Connection) -> None:
            connection.exec_driver_sql("BEGIN " + connection.get_execution_options().get("sqlite_begin", ""))
    return engine


def _wal(cursor: Any) -> None:
    """Put a SQLite file in WAL mode. Two processes creating the file at once may find it
    busy (SQLite does not wait for a journal-mode switch), so it is tried again for 10 s."""
    deadline = time.monotonic() + 10
    while cursor.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
        try:
            cursor.execute("PRAGMA journal_mode=WAL")
        except sqlite3.OperationalError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


@contextmanager
def _writing(engine: sa.Engine) -> Iterator[sa.Connection]:
    """A connection in a write transaction, committed at the end (rolled back on an error)."""
    with engine.connect().execution_options(sqlite_begin="IMMEDIATE") as connection, connection.begin():
        yield connection


def _migrate(engine: sa.Engine) -> None:
    """Run the schema's migrations forward to the newest revision, in one transaction."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    with _writing(engine) as connection:
        if engine.dialect.name == "postgresql":
            connection.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATION_LOCK})
        config.attributes["connection"] = connection
        command.upgrade(config, "head")


def iso(at: datetime | None) -> str | None:
    """``at`` as ISO 8601 UTC text (``2026-12-21T21:00:00.123456+00:00``), None as None."""
    return None if at is None else at.astimezone(UTC).isoformat()


class RigStore:
    """The rigs and their memory in one database; thread-safe (a connection per call)."""

    def __init__(self, engine: sa.Engine) -> None:
        self.engine = engine
        self.url = engine.url.render_as_string(hide_password=True)

    @classmethod
    def open(cls, url: str | None, data_dir: str | Path | None) -> RigStore:
        """The store at ``url`` (None: ``HYDROFDI_DATABASE_URL``, else SQLite in ``data_dir``), migrated forward."""
        engine = _engine(database_url(url, data_dir))
        try:
            _migrate(engine)
        except sa.exc.OperationalError as error:
            engine.dispose()
            raise ParameterError("database URL", engine.url.render_as_string(hide_password=True),
                                 f"a database the server can reach and write ({error.orig})") from None
        return cls(engine)

    def close(self) -> None:
        self.engine.dispose()

    @contextmanager
    def transaction(self) -> Iterator[Writes]:
        """One transaction for many writes (the live writer's batch): ``with store.transaction() as w:``."""
        with _writing(self.engine) as connection:
            writes = Writes(connection)
            yield writes
            writes.flush()

    def _write(self, method: Callable[..., Any], *args: Any) -> Any:
        with self.transaction() as writes:
            return method(writes, *args)

    # ---------------------------------------------------------------- writing
    def ensure_rig(self, rig_id: str, preset: str, at: datetime | None = None) -> None:
        """Know rig ``rig_id`` (of ``preset``); an existing one gets the preset and is seen at ``at`` (now)."""
        self._write(Writes.ensure_rig, rig_id, preset, at)

    def set_state(self, rig_id: str, state: str | None, at: datetime) -> None:
        """The rig's live state (``normal``, ``fault``, ...; None when its stream ended)."""
        self._write(Writes.set_state, rig_id, state, at)

    def commission(self, rig_id: str, preset: str, baseline: dict, recorded_at: datetime, source: str) -> None:
        """Store ``baseline`` (JSON) learnt from ``source`` recorded at ``recorded_at`` as the rig's current one."""
        self._write(Writes.commission, rig_id, preset, baseline, recorded_at, source)

    def record_episode(self, rig_id: str, episode: dict, at: datetime) -> None:
        """A fault episode ``{start, end, channel, diagnosis}`` (datetimes; ``end`` None while open).

        The episode of the same ``start`` is updated (its end and final diagnosis), else one is added.
        """
        self._write(Writes.record_episode, rig_id, episode, at)

    def record_event(self, rig_id: str, event: dict, at: datetime) -> None:
        """An event (its ``type`` is the kind: ``fault-detected``, ``operating-change``, ...) at ``at``."""
        self._write(Writes.record_event, rig_id, event, at)

    def record_analysis(self, rig_id: str, summary: dict, recorded_at: datetime, source: str) -> None:
        """An analysis of recording ``source`` made at ``recorded_at``, its ``summary`` JSON."""
        self._write(Writes.record_analysis, rig_id, summary, recorded_at, source)

    def record_health(self, rig_id: str, at: datetime, points: Sequence[Any]) -> None:
        """Health points (``HealthPoint``: parameter, unit, estimate, low, high) at ``at``."""
        self._write(Writes.record_health, rig_id, at, points)

    def set_limits(self, rig_id: str, limits: dict[str, float]) -> None:
        """Set the rig's limit of each parameter named (finite numbers, in the parameter's SI unit)."""
        self._write(Writes.set_limits, rig_id, limits)

    # ---------------------------------------------------------------- reading
    def _rig_row(self, connection: sa.Connection, rig_id: str) -> sa.Row:
        row = connection.execute(sa.select(schema.rigs).where(schema.rigs.c.id == rig_id)).first()
        if row is None:
            raise NotFoundError("rig", rig_id, "GET /api/rigs (hydrofdi rigs) lists the rigs known")
        return row

    def rigs(self) -> list[dict]:
        """Every rig: ``{id, preset, commissioned_at, last_seen, state}``, by id (datetimes)."""
        commissioned = (sa.select(schema.commissionings.c.rig_id,
                                  sa.func.max(schema.commissionings.c.recorded_at).label("at"))
                        .group_by(schema.commissionings.c.rig_id).subquery())
        query = (sa.select(schema.rigs, commissioned.c.at)
                 .join(commissioned, commissioned.c.rig_id == schema.rigs.c.id, isouter=True)
                 .order_by(schema.rigs.c.id))
        with self.engine.connect() as connection:
            rows = connection.execute(query).all()
        return [{"id": r.id, "preset": r.preset, "commissioned_at": r.at, "last_seen": r.last_seen,
                 "state": r.state} for r in rows]

    def rig(self, rig_id: str) -> dict:
        """One rig: ``{id, preset, created_at, last_seen, state, commissioning}``; ``commissioning``
        is ``{recorded_at, source, preset, baseline}`` of the current baseline, or None."""
        table = schema.commissionings
        with self.engine.connect() as connection:
            row = self._rig_row(connection, rig_id)
            last = connection.execute(sa.select(table).where(table.c.rig_id == rig_id)
                                      .order_by(table.c.recorded_at.desc(), table.c.id.desc()).limit(1)).first()
        commissioning = None if last is None else {"recorded_at": last.recorded_at, "source": last.source,
                                                   "preset": last.preset, "baseline": last.baseline}
        return {"id": row.id, "preset": row.preset, "created_at": row.created_at, "last_seen": row.last_seen,
                "state": row.state, "commissioning": commissioning}

    def baseline(self, rig_id: str) -> dict | None:
        """The rig's current baseline (its latest commissioning's), None when never commissioned."""
        commissioning = self.rig(rig_id)["commissioning"]
        return None if commissioning is None else commissioning["baseline"]

    def limits(self, rig_id: str) -> dict[str, float]:
        """The limits set for the rig, by parameter (the defaults of those not set are not included)."""
        table = schema.limits
        with self.engine.connect() as connection:
            self._rig_row(connection, rig_id)
            rows = connection.execute(sa.select(table.c.parameter, table.c.value)
                                      .where(table.c.rig_id == rig_id)).all()
        return {r.parameter: r.value for r in rows}

    def health(self, rig_id: str, parameter: str | None = None,
               since: datetime | None = None) -> dict[str, list[tuple[datetime, Any]]]:
        """The rig's health points by parameter, oldest first: ``{parameter: [(t, HealthPoint), ...]}``."""
        table = schema.health_points
        query = sa.select(table).where(table.c.rig_id == rig_id).order_by(table.c.parameter, table.c.t)
        if parameter is not None:
            query = query.where(table.c.parameter == parameter)
        if since is not None:
            query = query.where(table.c.t >= aware(since, "since"))
        point = HealthPoint
        series: dict[str, list[tuple[datetime, Any]]] = {}
        with self.engine.connect() as connection:
            self._rig_row(connection, rig_id)
            for r in connection.execute(query).mappings():
                low = math.nan if r["low"] is None else r["low"]
                high = math.nan if r["high"] is None else r["high"]
                series.setdefault(r["parameter"], []).append(
                    (r["t"], point(r["parameter"], r["unit"], r["estimate"], low, high)))
        return series

    def history(self, rig_id: str, since: datetime | None = None, until: datetime | None = None,
                page: int = 1, per_page: int = 100) -> dict:
        """Episodes, events, analyses and commissionings of the rig, newest first, one page of them.

        ``{rig, page, per_page, total, items: [{kind, at, ...}]}``: an episode's ``at`` is its
        start, an analysis's and a commissioning's the recording's time.
        """
        if page < 1:
            raise ParameterError("page", page, "a whole number >= 1")
        if not 1 <= per_page <= MAX_PER_PAGE:
            raise ParameterError("per_page", per_page, f"a whole number from 1 to {MAX_PER_PAGE}")
        union = _history_union(rig_id, since and aware(since, "since"), until and aware(until, "until"))
        with self.engine.connect() as connection:
            self._rig_row(connection, rig_id)
            total = connection.execute(sa.select(sa.func.count()).select_from(union)).scalar_one()
            keys = connection.execute(sa.select(union).order_by(union.c.at.desc(), union.c.kind, union.c.id.desc())
                                      .limit(per_page).offset((page - 1) * per_page)).all()
            items = _history_items(connection, keys)
        return {"rig": rig_id, "page": page, "per_page": per_page, "total": total, "items": items}


def _history_union(rig_id: str, since: datetime | None, until: datetime | None) -> sa.Subquery:
    """(kind, at, id) of every history row of the rig between ``since`` and ``until``."""
    parts = []
    for kind, table, at in (("episode", schema.episodes, schema.episodes.c.start),
                            ("event", schema.events, schema.events.c.at),
                            ("analysis", schema.analyses, schema.analyses.c.recorded_at),
                            ("commissioning", schema.commissionings, schema.commissionings.c.recorded_at)):
        part = sa.select(sa.literal(kind, sa.String(20)).label("kind"), at.label("at"),
                         table.c.id.label("id")).where(table.c.rig_id == rig_id)
        if since is not None:
            part = part.where(at >= since)
        if until is not None:
            part = part.where(at <= until)
        parts.append(part)
    return sa.union_all(*parts).subquery("history")


def _history_items(connection: sa.Connection, keys: Sequence[sa.Row]) -> list[dict]:
    """The history rows named by ``keys`` (kind, at, id), in the order of ``keys``."""
    tables = {"episode": schema.episodes, "event": schema.events, "analysis": schema.analyses,
              "commissioning": schema.commissionings}
    found: dict[tuple[str, int], dict] = {}
    for kind, table in tables.items():
        ids = [k.id for k in keys if k.kind == kind]
        if ids:
            for row in connection.execute(sa.select(table).where(table.c.id.in_(ids))):
                found[kind, row.id] = _history_item(kind, row)
    return [found[k.kind, k.id] for k in keys]


def _history_item(kind: str, row: sa.Row) -> dict:
    if kind == "episode":
        return {"kind": kind, "at": row.start, "start": row.start, "end": row.end, "channel": row.channel,
                "diagnosis": row.diagnosis}
    if kind == "event":
        return {"kind": kind, "at": row.at, "type": row.kind, "event": row.body}
    if kind == "analysis":
        return {"kind": kind, "at": row.recorded_at, "source": row.source, "summary": row.summary}
    return {"kind": kind, "at": row.recorded_at, "source": row.source, "preset": row.preset}


__all__ = ["DATABASE_FILE", "RigStore", "Writes", "database_url", "iso"]  # Writes: rigs.writes
