"""Foxglove live read by Foxglove's own client library, ``FoxgloveClient`` of
``@foxglove/ws-protocol`` in node, against a real server: the classic subprotocol,
the Origin check, and log times at the wall clock for every stream, recordings too."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import orjson
import pytest
from mcap.reader import make_reader
from server_process import REPO, Server, free_port, start_server, stop_server, write_short_scenario

NODE_DIR = REPO / "tests" / "node"
CLIENT = NODE_DIR / "foxglove_client.mjs"
SAMPLE, STATE = "/rig/sample", "/fdi/state"
MESSAGES = 1500  # 1.5 s of samples at 1 kHz
TOLERANCE_NS = 50_000_000  # log time within 50 ms of the wall clock
CLOCK_SLACK_NS = 2_000_000  # node's and Python's reading of the same clock


def run_client(port: int, counts: dict[str, int], **env: str) -> dict:
    """What ``foxglove_client.mjs`` printed: channels, and per topic its count of messages, each
    with its log time and the wall clock it was received at (ns)."""
    if shutil.which("node") is None or not (NODE_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail("the node client is not installed: run `npm ci` in tests/node (scripts/test.sh does)")
    wanted = [f"{topic}@{count}" for topic, count in counts.items()]
    done = subprocess.run(["node", str(CLIENT), f"ws://127.0.0.1:{port}", *wanted],
                          capture_output=True, text=True, timeout=90, env={"PATH": "/usr/bin:/bin", **env})
    assert done.stdout, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[Server, int]]:
    """A recording server whose stream ``short`` starts with it (cold), and its Foxglove port."""
    write_short_scenario(tmp_path)
    port = free_port()
    srv = start_server(tmp_path, {"HYDROFDI_STREAMS": "sim:short", "HYDROFDI_FOXGLOVE_PORT": str(port),
                                  "HYDROFDI_RECORD": "1"})
    yield srv, port
    stop_server(srv)
    assert "Traceback" not in srv.log(), srv.log()


def lags_ns(messages: list[dict]) -> list[int]:
    """Wall clock at receipt minus log time, per message."""
    return [int(m["received_ns"]) - int(m["log_ns"]) for m in messages]


def assert_at_wall_clock(messages: list[dict], what: str) -> None:
    """Log times within 50 ms of when the samples came, once the stream caught up (the later
    half of ``messages``).

    A message's lag (received minus logged) is its delivery time minus its log time's error.
    None may be negative (logged in the future), and the least lag bounds a log time in the
    past: a fixed error shows in every message, and some are delivered within a few ms
    (the ones that came just before a tick), however loaded the machine."""
    lags = lags_ns(messages)
    assert min(lags) >= -CLOCK_SLACK_NS, f"{what}: a log time {-min(lags) / 1e6:.1f} ms in the future"
    later = lags[len(lags) // 2:]
    assert min(later) <= TOLERANCE_NS, (f"{what}: every log time at least {min(later) / 1e6:.1f} ms behind "
                                        f"the wall clock (median {statistics.median(later) / 1e6:.1f} ms)")


def recorded_log_ns(path: Path) -> dict[float, int]:
    """``t`` -> log time of the recording's ``/rig/sample`` messages."""
    with open(path, "rb") as handle:
        return {orjson.loads(m.data)["t"]: m.log_time
                for _, _, m in make_reader(handle).iter_messages(topics=[SAMPLE])}


def recording_of(server: Server, stream_id: str) -> Path:
    """The live recording of ``stream_id`` (``<id>-<YYYYmmddTHHMMSS>.mcap``)."""
    named = re.compile(rf"{re.escape(stream_id)}-\d{{8}}T\d{{6}}(-\d+)?\.mcap")
    (path,) = [p for p in (server.data_dir / "live").glob("*.mcap") if named.fullmatch(p.name)]
    return path


def test_the_classic_subprotocol_with_log_times_at_the_wall_clock(served: tuple[Server, int]) -> None:
    server, port = served
    cold = run_client(port, {f"/short{SAMPLE}": MESSAGES, f"/short{STATE}": 1})
    assert cold["subprotocol"] == "foxglove.websocket.v1"  # the library's own, no longer refused
    assert cold["serverInfo"]["name"] == "hydrofdi"
    channel = cold["channels"][f"/short{SAMPLE}"]
    assert (channel["encoding"], channel["schemaEncoding"], channel["schemaName"]) == (
        "json", "jsonschema", "hydrofdi.RigSample")
    samples = cold["messages"][f"/short{SAMPLE}"]
    assert set(samples[0]["message"]) == set(json.loads(channel["schema"])["properties"]) >= {"t", "u", "x"}
    ts = [m["message"]["t"] for m in samples]
    assert ts == sorted(ts) and len(set(ts)) == len(ts)  # decoded, in order, each once
    assert cold["messages"][f"/short{STATE}"][0]["message"]["state"] in ("calibrating", "normal", "fault")
    assert_at_wall_clock(samples, "the stream started with the server")

    with httpx.Client(base_url=server.url) as c:  # a stream started later
        late_id = c.post("/api/streams", json={"scenario": "short", "speed": 1}).json()["id"]
        late = run_client(port, {f"/{late_id}{SAMPLE}": MESSAGES})
        stopped_ns = time.time_ns()
        assert c.delete(f"/api/streams/{late_id}").status_code == 204
    late_samples = late["messages"][f"/{late_id}{SAMPLE}"]
    assert_at_wall_clock(late_samples, "a stream started later")

    # The recordings have the log times Foxglove live had, so both sit at the wall clock.
    stop_server(server)
    for stream_id, messages in (("short", samples), (late_id, late_samples)):
        recorded = recorded_log_ns(recording_of(server, stream_id))
        assert [recorded[m["message"]["t"]] for m in messages] == [int(m["log_ns"]) for m in messages]
    last_late_ns = max(recorded_log_ns(recording_of(server, late_id)).values())
    assert last_late_ns <= time.time_ns() and stopped_ns - TOLERANCE_NS <= last_late_ns


def test_both_subprotocols_and_nothing_else(served: tuple[Server, int]) -> None:
    _, port = served
    for offered, chosen in (("foxglove.sdk.v1", "foxglove.sdk.v1"),
                            ("foxglove.websocket.v1,foxglove.sdk.v1", "foxglove.sdk.v1")):
        answer = run_client(port, {f"/short{SAMPLE}": 5}, FOXGLOVE_SUBPROTOCOL=offered)
        assert answer["subprotocol"] == chosen and len(answer["messages"][f"/short{SAMPLE}"]) == 5
    with pytest.raises(subprocess.CalledProcessError):
        subprocess.run(["node", str(CLIENT), f"ws://127.0.0.1:{port}", f"/short{SAMPLE}@1"],
                       capture_output=True, check=True, timeout=30,
                       env={"PATH": "/usr/bin:/bin", "FOXGLOVE_SUBPROTOCOL": "something.else"})


def test_a_foreign_page_is_refused_foxglove_and_own_pages_are_not(served: tuple[Server, int]) -> None:
    server, port = served
    refused = subprocess.run(["node", str(CLIENT), f"ws://127.0.0.1:{port}", f"/short{SAMPLE}@1"],
                             capture_output=True, text=True, timeout=30,
                             env={"PATH": "/usr/bin:/bin", "FOXGLOVE_ORIGIN": "http://evil.example"})
    answer = json.loads(refused.stdout.splitlines()[-1])
    assert refused.returncode == 1 and answer["status"] == 403
    assert "http://evil.example" in json.loads(answer["body"])["detail"]
    assert "HYDROFDI_ALLOWED_ORIGINS" in json.loads(answer["body"])["detail"]
    for origin in ("https://app.foxglove.dev", f"http://127.0.0.1:{port}"):
        allowed = run_client(port, {f"/short{SAMPLE}": 3}, FOXGLOVE_ORIGIN=origin)
        assert len(allowed["messages"][f"/short{SAMPLE}"]) == 3, origin
    assert "Foxglove live refused a connection: a page from http://evil.example" in server.log()


@pytest.mark.parametrize("env, refused", [
    ({"HYDROFDI_FOXGLOVE_HOST": "0.0.0.0"}, True),
    ({"HYDROFDI_FOXGLOVE_HOST": "0.0.0.0", "HYDROFDI_FOXGLOVE_PORT": "0"}, False),
    ({"HYDROFDI_FOXGLOVE_HOST": "0.0.0.0", "HYDROFDI_API_TOKEN": "a-token"}, False),
])
def test_foxglove_beyond_the_loopback_needs_a_token(tmp_path: Path, env: dict[str, str], refused: bool) -> None:
    """The start-up exposure check covers Foxglove live's address, as it does the server's."""
    full = {"HYDROFDI_STREAMS": "", "HYDROFDI_FOXGLOVE_PORT": str(free_port()), **env}
    if refused:
        code = f"from hydrofdi.api.serve import run; run(port={free_port()})"
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                              env={**os.environ, "HYDROFDI_DATA_DIR": str(tmp_path), **full})
        assert done.returncode == 2, done.stderr
        assert "refusing to serve Foxglove live on 0.0.0.0 without an API token" in done.stderr
        assert "HYDROFDI_FOXGLOVE_HOST=127.0.0.1" in done.stderr and "Traceback" not in done.stderr
        return
    srv = start_server(tmp_path, full)
    try:
        assert httpx.get(f"{srv.url}/api/health").status_code == 200
    finally:
        stop_server(srv)


def _handshake(port: int, head: bytes, timeout_s: float = 15.0) -> bytes:
    """What the Foxglove port answers to the raw bytes ``head`` (until it closes or answers)."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as conn:
        conn.sendall(head)
        answer = b""
        while b"\r\n\r\n" not in answer:
            data = conn.recv(65536)
            if not data:
                break
            answer += data
        return answer


def test_hostile_handshakes_are_closed_and_the_port_keeps_serving(served: tuple[Server, int]) -> None:
    _, port = served
    request = (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
               "Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n")
    assert _handshake(port, b"GET / HTTP/1.1\r\nX-Filler: " + b"a" * 64 * 1024) == b""  # too long: closed
    two_origins = _handshake(port, (request + f"Origin: http://127.0.0.1:{port}\r\n"
                                    "Origin: http://evil.example\r\n\r\n").encode())
    assert two_origins.startswith(b"HTTP/1.1 403") and b"more than one Origin" in two_origins
    answered = _handshake(port, (request + "\r\n").encode())
    assert answered.startswith(b"HTTP/1.1 101") and b"Sec-WebSocket-Protocol: foxglove.websocket.v1" in answered
    assert len(run_client(port, {f"/short{SAMPLE}": 3})["messages"][f"/short{SAMPLE}"]) == 3
