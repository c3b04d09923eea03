"""``hydrofdi rigs|history|health --db URL``: ``--json`` prints exactly what REST answers, on SQLite
and PostgreSQL; the tables without it; a clear error for a rig not known."""

from __future__ import annotations

import json
import subprocess
import sys
from datetime import UTC, datetime, timedelta

import httpx
import pytest
from server_process import start_server, stop_server

from hydrofdi.rigs.health import HealthPoint
from hydrofdi.rigs.store import RigStore

T0 = datetime(2026, 2, 1, 6, 0, tzinfo=UTC)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hydrofdi.cli", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture
def filled(database_url):
    store = RigStore.open(database_url, None)
    store.commission("rig-7", "thesis-sim", {"version": 1}, T0, "healthy.mcap")
    start = T0 + timedelta(days=1)
    store.record_episode("rig-7", {"start": start, "end": start + timedelta(seconds=9), "channel": "p_a",
                                   "diagnosis": {"fault": "cross-port-leak", "summary": "cross-port leak, about "
                                                 "0.2 L/min at 1 MPa", "others": []}}, start)
    store.record_event("rig-7", {"type": "operating-change", "t_s": 3.5}, start + timedelta(hours=1))
    store.record_analysis("rig-7", {"fault": None}, start + timedelta(days=1), "day2.mcap")
    for day in range(3):
        store.record_health("rig-7", T0 + timedelta(days=day), [HealthPoint("C_i", "m^3/(s*Pa)", 1e-12 * day,
                                                                            -1e-12, 1e-12 * (day + 1))])
    store.close()
    return database_url


COMMANDS = [
    (["rigs"], "/api/rigs"),
    (["history", "rig-7"], "/api/rigs/rig-7/history"),
    (["history", "rig-7", "--per-page", "2", "--page", "2"], "/api/rigs/rig-7/history?per_page=2&page=2"),
    (["health", "rig-7"], "/api/rigs/rig-7/health"),
    (["health", "rig-7", "--parameter", "C_i", "--since", "2026-02-02T00:00:00Z"],
     "/api/rigs/rig-7/health?parameter=C_i&since=2026-02-02T00:00:00Z"),
]


def test_json_is_the_rest_object(filled, tmp_path):
    printed = {}
    for command, path in COMMANDS:
        done = _cli(*command, "--db", filled, "--json")
        assert done.returncode == 0, done.stderr
        printed[path] = json.loads(done.stdout)
    server = start_server(tmp_path, {"HYDROFDI_DATABASE_URL": filled, "HYDROFDI_STREAMS": "",
                                     "HYDROFDI_FOXGLOVE_PORT": "0"})
    try:
        for path, shown in printed.items():
            answer = httpx.get(server.url + path, timeout=30)
            assert answer.status_code == 200, answer.text
            assert shown == answer.json(), path
    finally:
        stop_server(server)


def test_the_tables_say_what_is_stored(filled):
    rigs = _cli("rigs", "--db", filled)
    assert rigs.returncode == 0, rigs.stderr
    assert rigs.stdout.split("\n")[1].split() == ["rig-7", "thesis-sim", "offline", "2026-02-01", "06:00:00Z",
                                                  "2026-02-03", "06:00:00Z"]
    history = _cli("history", "rig-7", "--db", filled).stdout.splitlines()
    assert history[0].endswith("analysis of day2.mcap")
    assert "fault episode on p_a (until 2026-02-02 06:00:09Z): cross-port leak, about 0.2 L/min" in history[2]
    assert history[-1] == "(4 of 4 from #1, newest first)"
    health = _cli("health", "rig-7", "--db", filled).stdout
    assert health.startswith("C_i: 2e-12 m^3/(s*Pa) at 2026-02-03 06:00:00Z")


def test_a_rig_not_known_is_a_clear_error(filled):
    done = _cli("history", "nope", "--db", filled)
    assert done.returncode == 2
    assert done.stderr.strip() == ("hydrofdi history: no rig 'nope'; GET /api/rigs (hydrofdi rigs) lists the "
                                   "rigs known")
    bad = _cli("health", "rig-7", "--db", filled, "--parameter", "C_z")
    assert bad.returncode == 2 and "C_i, C_o, beta, f_d, p_s" in bad.stderr
