"""The rig store on SQLite and on a real PostgreSQL: migrations, every record kind, history pages."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta, timezone

import pytest
import sqlalchemy as sa

from hydrofdi.errors import NotFoundError, ParameterError
from hydrofdi.rigs.store import DATABASE_FILE, RigStore, database_url

T0 = datetime(2026, 3, 1, 8, 30, 0, 123456, tzinfo=UTC)


@dataclass(frozen=True)
class HealthPoint:  # the shape of rigs.health.HealthPoint (rigshealth), for these tests only
    parameter: str
    unit: str
    estimate: float
    low: float
    high: float


@pytest.fixture
def store(database_url):
    store = RigStore.open(database_url, None)
    yield store
    store.close()


def test_open_migrates_to_the_newest_revision_and_again_is_a_no_op(database_url):
    first = RigStore.open(database_url, None)
    tables = set(sa.inspect(first.engine).get_table_names())
    assert {"rigs", "commissionings", "episodes", "events", "analyses", "health_points", "limits",
            "alembic_version"} <= tables
    first.ensure_rig("rig-1", "default", T0)
    first.close()
    again = RigStore.open(database_url, None)
    with again.engine.connect() as connection:
        assert connection.execute(sa.text("SELECT version_num FROM alembic_version")).scalars().all() == ["0001"]
    assert [r["id"] for r in again.rigs()] == ["rig-1"]
    again.close()


def test_two_stores_opening_one_new_database_at_once_both_work(database_url):
    stores, errors = [], []

    def open_one():
        try:
            stores.append(RigStore.open(database_url, None))
        except Exception as error:  # noqa: BLE001 - the assertion below shows it
            errors.append(error)

    threads = [threading.Thread(target=open_one) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    stores[0].ensure_rig("a", "default", T0)
    assert [r["id"] for r in stores[1].rigs()] == ["a"]
    for s in stores:
        s.close()


def test_a_rig_is_listed_with_its_commissioning_and_last_seen(store):
    store.ensure_rig("rig-2", "default", T0)
    store.ensure_rig("rig-1", "thesis-sim", T0)
    store.commission("rig-1", "thesis-sim", {"version": 1, "theta": [1.0, 2.0]}, T0 - timedelta(days=2), "h.mcap")
    store.record_event("rig-1", {"type": "operating-change"}, T0 + timedelta(minutes=5))
    store.set_state("rig-1", "fault", T0 + timedelta(minutes=6))
    rigs = store.rigs()
    assert [r["id"] for r in rigs] == ["rig-1", "rig-2"]
    assert rigs[0] == {"id": "rig-1", "preset": "thesis-sim", "commissioned_at": T0 - timedelta(days=2),
                       "last_seen": T0 + timedelta(minutes=6), "state": "fault"}
    assert rigs[1]["commissioned_at"] is None and rigs[1]["state"] is None
    assert store.baseline("rig-1") == {"version": 1, "theta": [1.0, 2.0]}
    assert store.baseline("rig-2") is None


def test_an_older_write_does_not_move_last_seen_back(store):
    store.ensure_rig("r", "default", T0)
    store.record_analysis("r", {"fault": None}, T0 - timedelta(days=30), "old.mcap")
    assert store.rigs()[0]["last_seen"] == T0


def test_the_newest_commissioning_is_the_baseline(store):
    store.commission("r", "default", {"n": 1}, T0, "first.mcap")
    store.commission("r", "default", {"n": 2}, T0 + timedelta(days=1), "second.mcap")
    rig = store.rig("r")
    assert rig["commissioning"]["source"] == "second.mcap"
    assert rig["commissioning"]["recorded_at"] == T0 + timedelta(days=1)
    assert store.baseline("r") == {"n": 2}


def test_an_episode_opened_then_closed_is_one_row_with_its_final_diagnosis(store):
    store.ensure_rig("r", "default", T0)
    start = T0 + timedelta(seconds=10)
    store.record_episode("r", {"start": start, "end": None, "channel": "p_a",
                               "diagnosis": {"fault": "cross-port-leak"}}, start)
    final = {"fault": "cross-port-leak", "estimate": 9.8e-12, "others": [{"fault": "external-leak"}]}
    store.record_episode("r", {"start": start, "end": start + timedelta(seconds=4), "channel": "p_a",
                               "diagnosis": final}, start + timedelta(seconds=4))
    items = store.history("r")["items"]
    assert len(items) == 1
    assert items[0] == {"kind": "episode", "at": start, "start": start, "end": start + timedelta(seconds=4),
                        "channel": "p_a", "diagnosis": final}


def test_history_is_newest_first_paged_and_cut_by_since_and_until(store):
    store.ensure_rig("r", "default", T0)
    for i in range(25):
        store.record_event("r", {"type": "operating-change", "i": i}, T0 + timedelta(minutes=i))
    store.record_analysis("r", {"fault": "friction"}, T0 + timedelta(minutes=7, seconds=30), "day7.mcap")
    first = store.history("r", page=1, per_page=10)
    assert first["total"] == 26
    ats = [item["at"] for item in first["items"]]
    assert ats == sorted(ats, reverse=True) and ats[0] == T0 + timedelta(minutes=24)
    third = store.history("r", page=3, per_page=10)
    assert [item["event"]["i"] for item in third["items"]] == [5, 4, 3, 2, 1, 0]
    cut = store.history("r", since=T0 + timedelta(minutes=7), until=T0 + timedelta(minutes=8))
    assert [(i["kind"], i["at"]) for i in cut["items"]] == [
        ("event", T0 + timedelta(minutes=8)), ("analysis", T0 + timedelta(minutes=7, seconds=30)),
        ("event", T0 + timedelta(minutes=7))]
    assert cut["items"][1]["source"] == "day7.mcap"


def test_history_refuses_a_bad_page(store):
    store.ensure_rig("r", "default", T0)
    with pytest.raises(ParameterError, match="page"):
        store.history("r", page=0)
    with pytest.raises(ParameterError, match="per_page"):
        store.history("r", per_page=5000)


def test_health_points_by_parameter_oldest_first_with_their_intervals(store):
    store.ensure_rig("r", "default", T0)
    for minute in (2, 0, 1):
        at = T0 + timedelta(minutes=minute)
        store.record_health("r", at, [HealthPoint("C_i", "m^3/(s*Pa)", 1e-12 * (1 + minute), 0.5e-12, 3e-12),
                                      HealthPoint("p_a.bias", "Pa", 100.0 * minute, math.nan, 4e3)])
    series = store.health("r")
    assert sorted(series) == ["C_i", "p_a.bias"]
    assert [t for t, _ in series["C_i"]] == [T0 + timedelta(minutes=m) for m in (0, 1, 2)]
    assert [p.estimate for _, p in series["C_i"]] == [1e-12, 2e-12, 3e-12]
    t, point = series["p_a.bias"][2]
    assert (point.parameter, point.unit, point.estimate, point.high) == ("p_a.bias", "Pa", 200.0, 4e3)
    assert math.isnan(point.low)  # an interval end where no value fits stays open
    later = store.health("r", parameter="C_i", since=T0 + timedelta(minutes=1))
    assert list(later) == ["C_i"] and len(later["C_i"]) == 2


def test_limits_are_set_per_rig_and_checked(store):
    store.ensure_rig("r", "default", T0)
    store.ensure_rig("other", "default", T0)
    assert store.limits("r") == {}
    store.set_limits("r", {"C_i": 8.33e-12, "p_s": 1.5e7})
    store.set_limits("r", {"C_i": 5e-12})
    assert store.limits("r") == {"C_i": 5e-12, "p_s": 1.5e7}
    assert store.limits("other") == {}
    with pytest.raises(ParameterError, match="limit of C_o"):
        store.set_limits("r", {"C_o": math.inf})
    assert store.limits("r") == {"C_i": 5e-12, "p_s": 1.5e7}  # the refused call changed nothing


def test_times_come_back_utc_whatever_zone_they_were_given_in(store):
    paris = timezone(timedelta(hours=1))
    store.ensure_rig("r", "default", T0)
    store.record_event("r", {"type": "x"}, T0.astimezone(paris))
    at = store.history("r")["items"][0]["at"]
    assert at == T0 and at.utcoffset() == timedelta(0)
    with pytest.raises(ParameterError, match="timezone-aware"):
        store.record_event("r", {"type": "x"}, datetime(2026, 3, 1, 8, 30))


def test_a_rig_not_known_is_named(store):
    with pytest.raises(NotFoundError, match="rig 'nope'"):
        store.record_event("nope", {"type": "x"}, T0)
    with pytest.raises(NotFoundError, match="rig 'nope'"):
        store.history("nope")
    with pytest.raises(NotFoundError, match="rig 'nope'"):
        store.health("nope")


def test_the_default_database_is_sqlite_in_the_data_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("HYDROFDI_DATABASE_URL", raising=False)
    assert database_url(None, tmp_path / "data") == f"sqlite:///{tmp_path / 'data' / DATABASE_FILE}"
    store = RigStore.open(None, tmp_path / "data")
    store.ensure_rig("r", "default", T0)
    store.close()
    assert (tmp_path / "data" / DATABASE_FILE).is_file()
    monkeypatch.setenv("HYDROFDI_DATABASE_URL", "postgresql://u@db:5432/hydrofdi")
    assert database_url(None, tmp_path) == "postgresql+psycopg://u@db:5432/hydrofdi"


def test_a_database_that_cannot_be_reached_is_a_clear_error(postgres):
    port_url = postgres.url.rsplit(":", 1)[0] + ":1/postgres"
    with pytest.raises(ParameterError, match="a database the server can reach"):
        RigStore.open(port_url, None)
    with pytest.raises(ParameterError, match="sqlite:///FILE or postgresql://"):
        RigStore.open("nosuchdb://x", None)
