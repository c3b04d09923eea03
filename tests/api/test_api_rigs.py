"""REST of the rigs on real server processes: history that survives kill -9, one fleet on one
PostgreSQL, limits and their errors, health points as the store keeps them."""

from __future__ import annotations

import json
import math
from collections import Counter
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
from postgres_cluster import fresh_database
from server_process import SPEED, start_server, stop_server, write_short_scenario
from waiting import wait_until

from hydrofdi.rigs.health import HealthPoint
from hydrofdi.rigs.store import DATABASE_FILE, RigStore

QUIET = {"HYDROFDI_FOXGLOVE_PORT": "0", "HYDROFDI_MONITOR_PROCESSES": "0"}



def _history(url: str, rig: str, **params) -> dict:
    answer = httpx.get(f"{url}/api/rigs/{rig}/history", params={"per_page": 1000, **params}, timeout=30)
    assert answer.status_code == 200, answer.text
    return answer.json()


def _closed_episodes(url: str, rig: str) -> list[dict]:
    """The rig's closed episodes; none while the rig is not stored yet (its first write is
    at most half a second after its stream starts)."""
    if httpx.get(f"{url}/api/rigs/{rig}", timeout=30).status_code == 404:
        return []
    return [i for i in _history(url, rig)["items"] if i["kind"] == "episode" and i["end"] is not None]


def _body(event: dict) -> str:
    return json.dumps(event, sort_keys=True)


def test_a_server_killed_with_minus_9_keeps_the_history_it_had_a_second_before(tmp_path):
    write_short_scenario(tmp_path)
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": f"sim:short@{SPEED:g}", **QUIET})
    try:
        wait_until(lambda: len(_closed_episodes(server.url, "short")) >= 2, "two fault episodes stored",
                   timeout_s=90)
        shown = httpx.get(f"{server.url}/api/streams/short/events", timeout=10).json()
        seen_at = datetime.now(UTC)
        wait_until(lambda: datetime.now(UTC) - seen_at > timedelta(seconds=1.1), "a second to pass")
        server.process.kill()
        server.process.wait()
    finally:
        stop_server(server)
    assert len(shown) >= 4
    again = start_server(tmp_path, {"HYDROFDI_STREAMS": "", **QUIET})
    try:
        items = _history(again.url, "short")["items"]
        rigs = httpx.get(f"{again.url}/api/rigs", timeout=10).json()
    finally:
        stop_server(again)
    stored = Counter(_body(i["event"]) for i in items if i["kind"] == "event")
    missing = Counter(_body(e) for e in shown) - stored
    assert not missing, f"events the stream had shown 1 s before the kill, not in the store: {missing}"
    episodes = [i for i in items if i["kind"] == "episode" and i["end"] is not None]
    assert len(episodes) >= 2
    for episode in episodes:
        assert episode["start"] < episode["end"]
        assert episode["diagnosis"]["fault"] == "supply-pressure"
    assert [(r["id"], r["preset"]) for r in rigs] == [("short", "thesis-sim")]


def test_two_servers_on_one_postgresql_show_one_fleet(tmp_path, postgres):
    url = fresh_database(postgres)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    write_short_scenario(tmp_path / "a")
    scenario = json.loads((tmp_path / "a" / "short.json").read_text())
    (tmp_path / "b" / "other.json").write_text(json.dumps({**scenario, "name": "other"}))
    env = {"HYDROFDI_DATABASE_URL": url, **QUIET}
    a = start_server(tmp_path / "a", {"HYDROFDI_STREAMS": f"sim:short@{SPEED:g}", **env})
    try:
        b = start_server(tmp_path / "b", {"HYDROFDI_STREAMS": f"sim:other@{SPEED:g}", **env})
        try:
            for server, theirs in ((a, "other"), (b, "short")):
                ids = wait_until(lambda s=server: {r["id"] for r in httpx.get(f"{s.url}/api/rigs").json()}
                                 >= {"short", "other"}, "both servers' rigs listed")
                assert ids
                episodes = wait_until(lambda s=server, t=theirs: _closed_episodes(s.url, t),
                                      f"{theirs}'s episodes seen from the other server", timeout_s=90)
                assert episodes[0]["diagnosis"]["fault"] == "supply-pressure"
        finally:
            stop_server(b)
    finally:
        stop_server(a)
    assert not (tmp_path / "a" / "data" / DATABASE_FILE).exists()  # PostgreSQL only, no SQLite beside it


def test_limits_are_checked_and_kept(client):
    wait_until(lambda: client.get("/api/rigs/short").status_code == 200, "the stream's rig")
    bad = client.put("/api/rigs/short/limits", json={"C_x": 1.0})
    assert bad.status_code == 422 and "C_i, C_o, beta" in bad.json()["detail"]
    for body in ({"C_i": "much"}, {"C_i": None}, {}, [1, 2]):
        refused = client.put("/api/rigs/short/limits", json=body)
        assert refused.status_code == 422, (body, refused.text)
    assert client.put("/api/rigs/nope/limits", json={"C_i": 1e-12}).status_code == 404
    good = client.put("/api/rigs/short/limits", json={"C_i": 5e-12, "p_a.bias": 4e5})
    assert good.status_code == 200
    assert good.json()["limits_set"] == {"C_i": 5e-12, "p_a.bias": 4e5}
    rig = client.get("/api/rigs/short").json()
    assert rig["limits"]["C_i"] == 5e-12 and rig["limits_set"] == {"C_i": 5e-12, "p_a.bias": 4e5}


def test_history_queries_are_checked(client):
    wait_until(lambda: client.get("/api/rigs/short").status_code == 200, "the stream's rig")
    assert client.get("/api/rigs/short/history", params={"since": "yesterday"}).status_code == 422
    assert client.get("/api/rigs/short/history", params={"page": 0}).status_code == 422
    assert client.get("/api/rigs/short/history", params={"per_page": 100_000}).status_code == 422
    future = client.get("/api/rigs/short/history", params={"since": "2999-01-01T00:00:00Z"}).json()
    assert future["total"] == 0 and future["items"] == []
    assert client.get("/api/rigs/nope/history").status_code == 404


def test_health_answers_the_points_the_store_keeps(server, client):
    wait_until(lambda: client.get("/api/rigs/short").status_code == 200, "the stream's rig")
    store = RigStore.open(f"sqlite:///{Path(server.data_dir) / DATABASE_FILE}", None)
    t0 = datetime(2026, 1, 5, 12, 0, tzinfo=UTC)
    try:
        for day in range(3):
            store.record_health("short", t0 + timedelta(days=day),
                                [HealthPoint("C_i", "m^3/(s*Pa)", 1e-12 * (day + 1), 0.5e-12 * (day + 1), math.nan)])
    finally:
        store.close()
    health = client.get("/api/rigs/short/health", params={"parameter": "C_i"}).json()
    assert list(health) == ["C_i"]
    report = health["C_i"]
    assert report["unit"] == "m^3/(s*Pa)"

    def when(point: dict) -> datetime:
        return datetime.fromisoformat(point["t"].replace("Z", "+00:00"))

    # The live stream adds its own points once a minute, at today's times: those of January are ours.
    ours = [p for p in report["points"] if when(p) < t0 + timedelta(days=30)]
    assert [when(p) for p in ours] == [t0 + timedelta(days=d) for d in range(3)]
    assert all(p["t"].endswith("Z") for p in report["points"]), "ISO 8601 UTC"
    assert [p["estimate"] for p in ours] == [1e-12, 2e-12, 3e-12]
    assert ours[1]["interval"] == [1e-12, None]  # an end where no value fits is null
    later = client.get("/api/rigs/short/health", params={"since": (t0 + timedelta(days=1, hours=1)).isoformat()})
    assert [p["estimate"] for p in later.json()["C_i"]["points"] if when(p) < t0 + timedelta(days=30)] == [3e-12]
    assert client.get("/api/rigs/short/health", params={"parameter": "q.gain"}).status_code == 422


def test_the_rigs_answers_fit_the_schemas_openapi_publishes(server, client):
    """``/docs`` documents the rigs: each answer of the rig routes fits its published schema."""
    from test_api_schemas import _answer_schema, fits

    wait_until(lambda: client.get("/api/rigs/short").status_code == 200, "the stream's rig")
    doc = client.get("/openapi.json").json()
    for path, url in (("/api/rigs", "/api/rigs"), ("/api/rigs/{rig_id}", "/api/rigs/short"),
                      ("/api/rigs/{rig_id}/history", "/api/rigs/short/history"),
                      ("/api/rigs/{rig_id}/health", "/api/rigs/short/health")):
        schema = _answer_schema(doc, path)
        assert schema != {}, f"{path} has no schema"
        answer = client.get(url).json()
        assert fits(answer, schema, doc, path) == [], (path, answer)
    assert "RigDetail" in doc["components"]["schemas"] and "HealthReport" in doc["components"]["schemas"]
