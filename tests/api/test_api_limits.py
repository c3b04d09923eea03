"""Streams, speed and simulated load, idle ingest streams and analyses are bounded."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from server_process import Server, start_server, stop_server, write_short_scenario
from waiting import async_wait_until, wait_until
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

MAGIC = b"\x89MCAP0\r\n"
IDLE_S = 1.0


# Room for one small upload while it waits (108 bytes), not for two finished analyses
# with their job.json: retention keeps only the newest.
ANALYSES_MAX_BYTES = 600


@pytest.fixture(scope="module")
def bounded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("bounded")
    write_short_scenario(tmp)
    srv = start_server(tmp, {"HYDROFDI_STREAMS": "", "HYDROFDI_MAX_STREAMS": "3", "HYDROFDI_MAX_SIM_LOAD": "20000",
                             "HYDROFDI_INGEST_IDLE_S": str(IDLE_S),
                             "HYDROFDI_ANALYSES_MAX_GB": str(ANALYSES_MAX_BYTES / 1024**3)})
    yield srv
    stop_server(srv)
    assert "Traceback" not in srv.log(), srv.log()


async def _exchange(ws, message: dict) -> dict:
    await ws.send(json.dumps(message))
    return json.loads(await asyncio.wait_for(ws.recv(), 10))


def _ids(c: httpx.Client) -> set[str]:
    return {s["id"] for s in c.get("/api/streams").json()}


def test_streams_speed_and_load_are_bounded(bounded: Server) -> None:
    with httpx.Client(base_url=bounded.url, timeout=60) as c:
        too_fast = c.post("/api/streams", json={"scenario": "short", "speed": 1000})
        assert too_fast.status_code == 422 and "100" in too_fast.json()["detail"]
        first = c.post("/api/streams", json={"scenario": "short", "speed": 8})
        assert first.status_code == 201, first.text
        over = c.post("/api/streams", json={"scenario": "short", "speed": 15})  # 8000 + 15000 > 20000
        assert over.status_code == 429 and "HYDROFDI_MAX_SIM_LOAD" in over.json()["detail"], over.text
        assert c.post("/api/streams", json={"scenario": "short", "speed": 10}).status_code == 201

        async def ingest() -> tuple[dict, int, str]:
            async with connect(f"{bounded.ws_url}/ws/ingest/third") as ws:
                ack = await _exchange(ws, {"t": 0.0, "u": 0.1, "x": 0.3})
                try:
                    async with connect(f"{bounded.ws_url}/ws/ingest/fourth"):
                        status, body = 101, ""
                except InvalidStatus as refused:
                    status, body = refused.response.status_code, refused.response.body.decode()
                return ack, status, body

        ack, status, body = asyncio.run(ingest())
        assert ack["accepted"] == 1
        assert status == 429 and "HYDROFDI_MAX_STREAMS" in json.loads(body)["detail"], body
        full = c.post("/api/streams", json={"scenario": "short", "speed": 1})
        assert full.status_code == 429 and "HYDROFDI_MAX_STREAMS" in full.json()["detail"]
        for stream_id in _ids(c):
            assert c.delete(f"/api/streams/{stream_id}").status_code == 204
        assert c.get("/api/health").json() == {"status": "ok"}


def test_idle_ingest_streams_go_away_and_come_back_as_they_were(bounded: Server) -> None:
    async def scenario() -> tuple[list[str], list[str], dict]:
        async with connect(f"{bounded.ws_url}/ws/ingest/idle-rig") as ws:
            hello = {"type": "hello", "preset": "thesis-rig", "sample_rate_hz": 200}
            assert (await _exchange(ws, hello))["accepted"] == 0
            assert (await _exchange(ws, {"t": 0.0, "u": 0.1, "x": 0.3}))["accepted"] == 1
            async with httpx.AsyncClient(base_url=bounded.url) as c:
                async def listed() -> list[str]:
                    return [s["id"] for s in (await c.get("/api/streams")).json()]

                present = await listed()

                async def idle_rig_gone() -> bool:
                    return "idle-rig" not in await listed()

                await async_wait_until(idle_rig_gone, "the idle ingest stream goes away", timeout_s=IDLE_S + 10)
                gone = await listed()
                ack = await _exchange(ws, {"t": 0.005, "u": 0.1, "x": 0.3})  # the rig goes on
                assert ack["accepted"] == 1, ack
                back = {s["id"]: s for s in (await c.get("/api/streams")).json()}["idle-rig"]
        return present, gone, back

    present, gone, back = asyncio.run(scenario())
    assert "idle-rig" in present and "idle-rig" not in gone
    assert back["preset"] == "thesis-rig" and back["sample_rate_hz"] == 200.0, "started again as its hello said"


def test_analyses_are_listed_deleted_and_kept_within_the_limit(bounded: Server) -> None:
    with httpx.Client(base_url=bounded.url, timeout=60) as c:
        ids = []
        for k in range(3):
            answer = c.post("/api/analyses", files={"file": (f"bad{k}.mcap", MAGIC + b"x" * 100, "application/x")})
            assert answer.status_code == 202
            ids.append(answer.json()["id"])
            wait_until(lambda: c.get(f"/api/analyses/{ids[-1]}").json()["status"] in ("done", "failed"),
                       f"analysis {ids[-1]} done or failed", timeout_s=30)
        listed = c.get("/api/analyses").json()
        assert [a["id"] for a in listed] == [ids[-1]], "over HYDROFDI_ANALYSES_MAX_GB: the oldest went"
        entry = listed[0]
        assert entry["status"] == "failed" and entry["filename"] == "bad2.mcap" and entry["size_bytes"] > 100
        assert time.strptime(entry["created"], "%Y-%m-%dT%H:%M:%SZ")
        assert c.get(f"/api/analyses/{ids[0]}").status_code == 404
        assert c.delete(f"/api/analyses/{ids[-1]}").status_code == 204
        assert c.get("/api/analyses").json() == []
        assert c.get(f"/api/analyses/{ids[-1]}").status_code == 404
        assert c.delete(f"/api/analyses/{ids[-1]}").status_code == 404
        assert not list((bounded.data_dir / "analyses").iterdir()), "the files went too"


def test_concurrent_new_ingest_ids_cannot_pass_the_stream_limit(tmp_path: Path) -> None:
    """40 rigs connecting at once to distinct new ids on a server allowing 5 streams: exactly
    5 streams start, every other rig hears the limit (429 at the handshake, or an error
    message naming it), none is acknowledged."""
    srv = start_server(tmp_path, {"HYDROFDI_STREAMS": "", "HYDROFDI_MAX_STREAMS": "5"})

    async def rig(k: int) -> str:
        try:
            async with connect(f"{srv.ws_url}/ws/ingest/race-{k}") as ws:
                reply = await _exchange(ws, {"t": 0.0, "u": 0.1, "x": 0.3})
        except InvalidStatus as refused:
            body = refused.response.body.decode()
            return "refused" if refused.response.status_code == 429 and "HYDROFDI_MAX_STREAMS" in body else body
        if reply.get("accepted") == 1:
            return "acknowledged"
        return "refused" if reply.get("type") == "error" and "HYDROFDI_MAX_STREAMS" in reply["detail"] else str(reply)

    async def all_rigs() -> list[str]:
        return list(await asyncio.gather(*(rig(k) for k in range(40))))

    try:
        outcomes = asyncio.run(all_rigs())
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            streams = _ids(c)
    finally:
        stop_server(srv)
    assert sorted(set(outcomes)) == ["acknowledged", "refused"], outcomes
    assert outcomes.count("acknowledged") == 5 and len(streams) == 5, (outcomes, streams)
    assert "Traceback" not in srv.log(), srv.log()
