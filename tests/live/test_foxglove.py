"""Foxglove live against a real server, read by a real ``foxglove.sdk.v1`` WebSocket client."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from server_process import REPO, Server, free_port, start_server, stop_server, write_short_scenario
from websockets.asyncio.client import connect

from hydrofdi.io import sample_schema
from hydrofdi.monitor.topics import DETECTION_SCHEMA, FRAME_TOPICS, STATE_SCHEMA, topic_schema

SUFFIXES = ("/rig/sample", "/fdi/observer", "/fdi/residual", "/fdi/thesis_sprt", "/fdi/detector",
            "/fdi/detection", "/fdi/state")


SPEED = 4


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[Server, int, int]]:
    """The server, its Foxglove port, and the wall clock (ns) before it started."""
    write_short_scenario(tmp_path)
    port = free_port()
    before_ns = time.time_ns()
    srv = start_server(tmp_path, {"HYDROFDI_STREAMS": f"sim:short@{SPEED}", "HYDROFDI_FOXGLOVE_PORT": str(port)})
    yield srv, port, before_ns
    stop_server(srv)
    assert "Traceback" not in srv.log(), srv.log()


class FoxgloveClient:
    """The client side of the protocol, as far as the test needs it."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.removed: list[int] = []
        self.messages: dict[int, list[tuple[int, dict]]] = {}  # subscription id -> (log time, message)

    async def read(self, until, timeout_s: float = 60.0) -> None:
        """Read frames until ``until()`` holds."""
        async with asyncio.timeout(timeout_s):
            while not until():
                frame = await self.ws.recv()
                if isinstance(frame, bytes):
                    assert frame[0] == 0x01, f"opcode {frame[0]}: not a message data frame"
                    sub, log_ns = struct.unpack_from("<IQ", frame, 1)
                    self.messages.setdefault(sub, []).append((log_ns, json.loads(frame[13:])))
                    continue
                message = json.loads(frame)
                if message["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in message["channels"]})
                elif message["op"] == "unadvertise":
                    self.removed += message["channelIds"]

    async def subscribe(self, subscriptions: dict[int, str]) -> None:
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sub, "channelId": self.channels[topic]["id"]} for sub, topic in subscriptions.items()]}))


def test_channels_schemas_and_message_frames(served: tuple[Server, int, int]) -> None:
    server, port, started_ns = served

    async def scenario() -> FoxgloveClient:
        async with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            info = json.loads(await ws.recv())
            assert info["op"] == "serverInfo" and info["name"] == "hydrofdi"
            client = FoxgloveClient(ws)
            await client.read(lambda: all(f"/short{s}" in client.channels for s in SUFFIXES))
            await client.subscribe({1: "/short/fdi/thesis_sprt", 2: "/short/rig/sample", 3: "/short/fdi/state"})
            await client.read(lambda: all(len(client.messages.get(k, ())) >= 50 for k in (1, 2))
                              and client.messages.get(3))
            with httpx.Client(base_url=server.url) as c:  # a stream that starts is advertised ...
                new_id = c.post("/api/streams", json={"scenario": "short", "speed": 1}).json()["id"]
                await client.read(lambda: f"/{new_id}/fdi/state" in client.channels)
                assert c.delete(f"/api/streams/{new_id}").status_code == 204  # ... and removed when it stops
            ids = {client.channels[f"/{new_id}{s}"]["id"] for s in SUFFIXES}
            await client.read(lambda: ids <= set(client.removed))
            return client

    client = asyncio.run(scenario())
    now_ns = time.time_ns()
    channels = client.channels
    assert {c["encoding"] for c in channels.values()} == {"json"}
    assert {c["schemaEncoding"] for c in channels.values()} == {"jsonschema"}
    for topic, fields in FRAME_TOPICS.items():
        assert json.loads(channels[f"/short{topic}"]["schema"]) == topic_schema(topic, ["t", *fields])
        assert channels[f"/short{topic}"]["schemaName"] == f"hydrofdi.fdi.{topic.rsplit('/', 1)[-1]}"
    assert json.loads(channels["/short/fdi/detection"]["schema"]) == DETECTION_SCHEMA
    assert channels["/short/rig/sample"]["schemaName"] == "hydrofdi.RigSample"
    assert json.loads(channels["/short/fdi/state"]["schema"]) == STATE_SCHEMA
    fields = list(json.loads(channels["/short/rig/sample"]["schema"])["properties"])
    assert json.loads(channels["/short/rig/sample"]["schema"]) == sample_schema(fields) and "u" in fields

    # The layout's plots (written for the default stream, demo) read fields that the channels have.
    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    plots = [c for key, c in layout["configById"].items() if key.startswith("Plot!")]
    assert len(plots) == 4
    for plotted in (path["value"] for plot in plots for path in plot["paths"]):
        topic, _, name = plotted.replace("/demo/", "/short/", 1).partition(".")
        assert name in json.loads(channels[topic]["schema"])["properties"], plotted

    sums, samples, states = client.messages[1], client.messages[2], client.messages[3]
    assert set(sums[0][1]) == {"t", "sum", "lower", "upper"} and set(samples[0][1]) == set(fields)
    assert states[0][1]["state"] in ("calibrating", "normal", "fault") and "samples" in states[0][1]
    for messages in (sums, samples):
        (log0, m0), (log1, m1) = messages[0], messages[-1]
        # Wall clock, so Foxglove shows today, not 1970: the first frame's samples at the moment
        # it came (after the server started), later ones by t, which the stream plays at most
        # SPEED x as fast as the wall clock.
        assert started_ns <= log0 and log1 <= started_ns + SPEED * (now_ns - started_ns)
        assert log1 - log0 == pytest.approx((m1["t"] - m0["t"]) * 1e9, abs=2)  # spaced by t


def test_a_busy_port_is_a_warning_not_a_failure(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        srv = start_server(tmp_path, {"HYDROFDI_STREAMS": "", "HYDROFDI_FOXGLOVE_PORT": str(port)})
        try:
            with httpx.Client(base_url=srv.url) as c:
                assert c.get("/api/health").status_code == 200
        finally:
            stop_server(srv)
    assert f"Foxglove live is off: cannot listen on 127.0.0.1:{port}" in srv.log()
    assert "HYDROFDI_FOXGLOVE_PORT" in srv.log() and "Traceback" not in srv.log()
