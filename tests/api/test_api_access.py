"""The API token, the Origin check and the refusal to start open."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
from collections.abc import Iterator

import httpx
import pytest
from server_process import Server, free_port, start_server, stop_server
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from hydrofdi.api.access import exposure_problem, is_loopback
from hydrofdi.config import Settings

TOKEN = "t0ken-for-tests"
ALLOWED = "https://dash.example.com"
MAGIC = b"\x89MCAP0\r\n"


@pytest.fixture(scope="module")
def guarded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    srv = start_server(tmp_path_factory.mktemp("guarded"), {
        "HYDROFDI_STREAMS": "", "HYDROFDI_API_TOKEN": TOKEN, "HYDROFDI_INGEST_TOKEN": "rig-token",
        "HYDROFDI_ALLOWED_ORIGINS": f"{ALLOWED}, http://other.example:8080"})
    yield srv
    stop_server(srv)
    assert "Traceback" not in srv.log(), srv.log()


def _bearer(token: str = TOKEN) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def _upload(c: httpx.Client, headers: dict[str, str]) -> httpx.Response:
    return c.post("/api/analyses", files={"file": ("x.mcap", MAGIC + b"rest", "application/octet-stream")},
                  headers=headers)


def test_every_write_needs_the_token(guarded: Server) -> None:
    with httpx.Client(base_url=guarded.url, timeout=30) as c:
        assert c.get("/api/streams").status_code == 200, "reads need nothing"
        refused = [c.post("/api/streams", json={"scenario": "demo"}),
                   c.post("/api/streams", json={"scenario": "demo"}, headers=_bearer("wrong")),
                   c.delete("/api/streams/nope"),
                   c.put("/api/streams/nope/detector", json={"detector": "cusum"}),
                   c.delete("/api/analyses/nope"),
                   _upload(c, {})]
        for answer in refused:
            assert answer.status_code == 401, answer.text
            assert "HYDROFDI_API_TOKEN" in answer.json()["detail"]
            assert answer.headers["www-authenticate"] == "Bearer"
        assert c.delete("/api/streams/nope", headers=_bearer()).status_code == 404, "past the guard"
        assert _upload(c, _bearer()).status_code == 202


def test_cross_origin_writes_are_refused_even_with_the_token(guarded: Server) -> None:
    host = guarded.url.removeprefix("http://")
    with httpx.Client(base_url=guarded.url, timeout=30) as c:
        foreign = _upload(c, {**_bearer(), "Origin": "https://evil.example"})
        assert foreign.status_code == 403 and "HYDROFDI_ALLOWED_ORIGINS" in foreign.json()["detail"]
        assert _upload(c, {**_bearer(), "Origin": "null"}).status_code == 403
        assert _upload(c, {**_bearer(), "Origin": f"http://{host}"}).status_code == 202, "its own page"
        assert _upload(c, {**_bearer(), "Origin": ALLOWED}).status_code == 202, "an allowed page"


def test_a_foreign_page_cannot_upload_to_an_open_local_server(server: Server, client: httpx.Client) -> None:
    """The default (no token): a CORS "simple" upload from another site's page is refused."""
    files = {"file": ("x.mcap", MAGIC + b"rest", "application/octet-stream")}
    foreign = client.post("/api/analyses", files=files, headers={"Origin": "http://evil.example"})
    assert foreign.status_code == 403, foreign.text
    own = client.post("/api/analyses", files=files, headers={"Origin": server.url})
    assert own.status_code == 202, "the server's own page needs nothing"
    assert client.post("/api/analyses", files=files).status_code == 202, "nor does a script"


def test_websockets_check_origin_and_ingest_needs_a_token(guarded: Server, server: Server) -> None:
    async def status(url: str, origin: str | None = None, headers: dict | None = None) -> int:
        try:
            async with connect(url, origin=origin, additional_headers=headers) as ws:
                await ws.send(json.dumps({"t": 0.0, "u": 0.0, "x": 0.3}))
                json.loads(await asyncio.wait_for(ws.recv(), 10))
                return 101
        except ConnectionClosed:  # accepted, then closed (no such stream)
            return 101
        except InvalidStatus as refused:
            return refused.response.status_code

    async def scenario() -> dict[str, int]:
        own = server.url
        return {
            "viewer, no origin": await status(f"{server.ws_url}/ws/streams/short"),
            "viewer, own origin": await status(f"{server.ws_url}/ws/streams/short", own),
            "viewer, foreign": await status(f"{server.ws_url}/ws/streams/short", "https://evil.example"),
            "ingest, foreign": await status(f"{server.ws_url}/ws/ingest/web", "https://evil.example"),
            "guarded viewer, allowed": await status(f"{guarded.ws_url}/ws/streams/x", ALLOWED),
            "guarded ingest, no token": await status(f"{guarded.ws_url}/ws/ingest/rig"),
            "guarded ingest, wrong": await status(f"{guarded.ws_url}/ws/ingest/rig?token=wrong"),
            "guarded ingest, api token": await status(f"{guarded.ws_url}/ws/ingest/rig?token={TOKEN}"),
            "guarded ingest, ingest token": await status(f"{guarded.ws_url}/ws/ingest/rig?token=rig-token"),
            "guarded ingest, bearer": await status(f"{guarded.ws_url}/ws/ingest/rig", None, _bearer()),
            "guarded ingest, token, foreign": await status(f"{guarded.ws_url}/ws/ingest/rig?token={TOKEN}",
                                                           "https://evil.example"),
        }

    got = asyncio.run(scenario())
    assert got == {"viewer, no origin": 101, "viewer, own origin": 101, "viewer, foreign": 403,
                   "ingest, foreign": 403, "guarded viewer, allowed": 101, "guarded ingest, no token": 401,
                   "guarded ingest, wrong": 401, "guarded ingest, api token": 101,
                   "guarded ingest, ingest token": 101, "guarded ingest, bearer": 101,
                   "guarded ingest, token, foreign": 403}, got


def test_open_non_loopback_start_is_refused(tmp_path) -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("") and not is_loopback("rig.local")
    assert exposure_problem("127.0.0.1", Settings()) is None
    assert "HYDROFDI_API_TOKEN" in exposure_problem("0.0.0.0", Settings())
    assert exposure_problem("0.0.0.0", Settings(api_token="x")) is None
    assert exposure_problem("0.0.0.0", Settings(allow_open=True)) is None
    env = {**os.environ, "HYDROFDI_DATA_DIR": str(tmp_path), "HYDROFDI_STREAMS": ""}
    env.pop("HYDROFDI_API_TOKEN", None)
    env.pop("HYDROFDI_ALLOW_OPEN", None)
    code = f"from hydrofdi.api.serve import run; run(host='0.0.0.0', port={free_port()})"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done
    assert "refusing to listen on 0.0.0.0" in done.stderr and "HYDROFDI_ALLOW_OPEN=1" in done.stderr
    assert "Traceback" not in done.stderr


def test_two_origin_headers_are_refused_whichever_comes_last(guarded: Server) -> None:
    host = guarded.url.removeprefix("http://")
    with httpx.Client(base_url=guarded.url, timeout=30) as c:
        for origins in (["https://evil.example", f"http://{host}"], [f"http://{host}", ALLOWED]):
            headers = [("Authorization", f"Bearer {TOKEN}"), *(("Origin", o) for o in origins)]
            answer = c.post("/api/analyses", headers=headers,
                            files={"file": ("x.mcap", MAGIC + b"rest", "application/octet-stream")})
            assert answer.status_code == 403 and "more than one Origin" in answer.json()["detail"], answer.text

    async def socket(origins: list[str]) -> int:
        with pytest.raises(InvalidStatus) as refused:
            async with connect(f"{guarded.ws_url}/ws/streams/x",
                               additional_headers=[("Origin", o) for o in origins]):
                pass
        return refused.value.response.status_code

    # uvicorn's WebSocket layer answers 400 to a repeated Origin before the guard's 403
    assert asyncio.run(socket(["https://evil.example", f"http://{host}"])) in (400, 403)


def test_dns_rebinding_gets_nothing(guarded: Server, server: Server) -> None:
    """A page of evil.example re-pointed at this server sends Host (and Origin) evil.example:
    every request is refused, reads and sockets too; names in HYDROFDI_ALLOWED_HOSTS pass."""
    port = server.url.rpartition(":")[2]
    rebound = {"Host": f"evil.example:{port}", "Origin": f"http://evil.example:{port}"}
    with httpx.Client(base_url=server.url, timeout=30) as c:
        start = c.post("/api/streams", json={"scenario": "demo"}, headers=rebound)
        assert start.status_code == 400, start.text
        assert "HYDROFDI_ALLOWED_HOSTS" in start.json()["detail"]
        assert c.get("/api/streams", headers=rebound).status_code == 400, "reads too"
        assert _upload(c, rebound).status_code == 400
        assert c.get("/api/streams", headers={"Host": f"localhost:{port}"}).status_code == 200
        assert c.get("/api/streams", headers={"Host": f"127.0.0.1:{port}"}).status_code == 200
        assert c.get("/api/streams", headers={"Host": f"[::1]:{port}"}).status_code == 200

    async def socket_status(url: str, headers: dict[str, str]) -> int:
        try:
            async with connect(url, origin=headers.get("Origin"), additional_headers={"Host": headers["Host"]}):
                return 101
        except InvalidStatus as refused:
            return refused.response.status_code

    async def sockets() -> list[int]:
        return [await socket_status(f"{server.ws_url}/ws/streams/short", rebound),
                await socket_status(f"{server.ws_url}/ws/ingest/rebound", rebound)]

    assert asyncio.run(sockets()) == [400, 400]


def test_an_allowed_host_name_is_served(tmp_path) -> None:
    srv = start_server(tmp_path, {"HYDROFDI_STREAMS": "", "HYDROFDI_ALLOWED_HOSTS": "rig-lab.example,*.lab.example"})
    try:
        port = srv.url.rpartition(":")[2]
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            for name, status in (("rig-lab.example", 200), ("a.lab.example", 200), ("lab.example.evil", 400)):
                got = c.get("/api/streams", headers={"Host": f"{name}:{port}"}).status_code
                assert got == status, (name, got)
    finally:
        stop_server(srv)


def test_the_token_is_never_written_to_the_log(guarded: Server) -> None:
    async def ingest() -> None:
        async with connect(f"{guarded.ws_url}/ws/ingest/logged?token={TOKEN}") as ws:
            await ws.send(json.dumps({"t": 0.0, "u": 0.0, "x": 0.3}))
            await asyncio.wait_for(ws.recv(), 10)

    asyncio.run(ingest())
    with httpx.Client(base_url=guarded.url, timeout=30) as c:
        c.get(f"/api/streams?token={TOKEN}")
        c.get("/api/streams?token=rig-token&x=1")
    log = guarded.log()
    assert "/ws/ingest/logged" in log and "token=" in log, "the lines are logged"
    assert TOKEN not in log and "rig-token" not in log, [line for line in log.splitlines() if "token" in line]
