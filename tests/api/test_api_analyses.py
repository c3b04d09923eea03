"""Uploads and analyses: same detections as ``analyze_file``; bad uploads refused cleanly."""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from server_process import MAX_UPLOAD_MB, Server, start_server, stop_server
from waiting import wait_until
from hydrofdi.analysis import analyze_file
from hydrofdi.io import write_recording
from hydrofdi.live.sources.simulation import simulate_scenario
from hydrofdi.model.scenarios import load_scenario_file

MAGIC = b"\x89MCAP0\r\n"


@pytest.fixture(scope="module")
def recording(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short scenario (fault from 14 s to 20 s) as an MCAP recording."""
    scenario = load_scenario_file(server.data_dir.parent / "short.json")
    path = tmp_path_factory.mktemp("rec") / "short.mcap"
    write_recording(path, simulate_scenario(scenario), {"preset": "thesis-sim", "sample_rate_hz": "1000"})
    return path


def _upload(client: httpx.Client, name: str, content: bytes, **fields: str) -> httpx.Response:
    return client.post("/api/analyses", files={"file": (name, content, "application/octet-stream")},
                       data=fields)


def _wait(client: httpx.Client, job_id: str, timeout_s: float = 60) -> dict:
    def finished() -> dict | None:
        job = client.get(f"/api/analyses/{job_id}").json()
        assert 0.0 <= job["progress"] <= 1.0
        return job if job["status"] in ("done", "failed") else None

    return wait_until(finished, f"analysis {job_id} done or failed", timeout_s=timeout_s)


def _healthy(client: httpx.Client) -> None:
    assert client.get("/api/health").json() == {"status": "ok"}


def test_upload_matches_cli(client: httpx.Client, recording: Path) -> None:
    expected = analyze_file(str(recording), keep_traces=True)
    answer = _upload(client, "short.mcap", recording.read_bytes())
    assert answer.status_code == 202, answer.text
    job = _wait(client, answer.json()["id"])
    assert job["status"] == "done" and job["error"] is None and job["progress"] == 1.0
    result = job["result"]
    assert result["detections"] and result["detections"] == expected.result["detections"]
    assert result["file"] == "short.mcap"
    assert {k: v for k, v in result.items() if k != "file"} == {
        k: v for k, v in expected.result.items() if k != "file"}
    base = f"/api/analyses/{answer.json()['id']}"
    traces = client.get(f"{base}/traces", params={"max_points": 2000}).json()
    n = len(traces["t"])
    assert 1000 < n <= 2000 + len(result["detections"]) + len(result["cleared"]) + 2
    assert traces["samples"] == len(expected.traces["t"]) and traces["detections"] == result["detections"]
    for detection in result["detections"]:
        assert detection["t_s"] in traces["t"], "detection samples are kept"
    for key in ("residual", "statistic", "v_measured"):
        full = expected.traces[key]
        assert max(x for x in traces[key] if x is not None) == pytest.approx(np.nanmax(full))
        assert min(x for x in traces[key] if x is not None) == pytest.approx(np.nanmin(full))
    assert traces["p_a_measured"] is not None and len(traces["decision"]) == n
    csv = client.get(f"{base}/results.csv")
    mcap = client.get(f"{base}/results.mcap")
    assert csv.status_code == 200 and csv.text.count("\n") > 1000
    assert mcap.status_code == 200 and mcap.content.startswith(MAGIC)
    assert 'filename="short-results.mcap"' in mcap.headers["content-disposition"]  # named after the upload
    assert 'filename="short-results.csv"' in csv.headers["content-disposition"]
    assert client.get(f"{base}/other.txt").status_code == 404


def test_garbage_refused(client: httpx.Client, server: Server) -> None:
    before = set((server.data_dir / "analyses").iterdir())
    answer = _upload(client, "notes.txt", b"just some text, not a recording\n" * 100)
    assert answer.status_code == 400 and "not an MCAP file" in answer.json()["detail"]
    tiny = _upload(client, "tiny.mcap", b"\x89MC")
    assert tiny.status_code == 400 and "magic" in tiny.json()["detail"]
    raw = client.post("/api/analyses", content=MAGIC + b"x" * 100, headers={"content-type": "application/octet-stream"})
    assert raw.status_code == 400 and "multipart" in raw.json()["detail"]
    missing = client.post("/api/analyses", files={"other": ("a.mcap", MAGIC)})
    assert missing.status_code == 400 and "'file'" in missing.json()["detail"]
    preset = _upload(client, "a.mcap", MAGIC + b"\0" * 64, preset="nope")
    assert preset.status_code == 422 and "nope" in preset.json()["detail"]
    assert set((server.data_dir / "analyses").iterdir()) == before, "refused uploads leave nothing"
    _healthy(client)


def test_oversized_refused(client: httpx.Client, server: Server) -> None:
    before = set((server.data_dir / "analyses").iterdir())
    big = MAGIC + bytes(int((MAX_UPLOAD_MB + 1) * 1024 * 1024))

    def chunks():  # no Content-Length: the limit is enforced while streaming
        for i in range(0, len(big), 1 << 20):
            yield big[i:i + (1 << 20)]

    boundary = "hydrofdi-test-boundary"
    head = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"big.mcap\"\r\n"
            "Content-Type: application/octet-stream\r\n\r\n").encode()
    body = [head, *chunks(), f"\r\n--{boundary}--\r\n".encode()]
    streamed = client.post("/api/analyses", content=iter(body),
                           headers={"content-type": f"multipart/form-data; boundary={boundary}"})
    assert streamed.status_code == 413 and "limit" in streamed.json()["detail"]
    declared = _upload(client, "big.mcap", big)
    assert declared.status_code == 413
    assert set((server.data_dir / "analyses").iterdir()) == before, "the partial file is deleted"
    _healthy(client)


def test_truncated_and_corrupt(client: httpx.Client, recording: Path) -> None:
    data = recording.read_bytes()
    head_only = _wait(client, _upload(client, "cut.mcap", data[:300]).json()["id"])
    assert head_only["status"] == "failed" and head_only["error"].startswith("cut.mcap: "), head_only
    assert "missing channel" in head_only["error"] or "truncated" in head_only["error"]
    half = _wait(client, _upload(client, "half.mcap", data[: len(data) // 2]).json()["id"])
    if half["status"] == "done":
        assert any("truncated" in w for w in half["result"]["warnings"]), half["result"]["warnings"]
    else:
        assert "truncated" in half["error"]
    corrupt = bytearray(data)
    corrupt[len(data) // 3: len(data) // 3 + 64] = bytes(64)
    bad = _wait(client, _upload(client, "bad.mcap", bytes(corrupt)).json()["id"])
    assert bad["status"] == "failed" and bad["error"].startswith("bad.mcap: ") and "corrupt" in bad["error"], bad
    assert client.get("/api/analyses/nope").status_code == 404
    assert client.get(f"/api/analyses/{bad['id']}/traces").status_code == 409
    _healthy(client)


def test_replay_stream(recording: Path, tmp_path: Path) -> None:
    """``replay-once:FILE@SPEED`` plays the whole file once, paced, through a monitor."""
    srv = start_server(tmp_path, {"HYDROFDI_STREAMS": f"replay-once:{recording}@15"})
    try:
        with httpx.Client(base_url=srv.url) as c:
            listed = c.get("/api/streams").json()
            assert [(s["id"], s["source"]) for s in listed] == [("short", "replay:short.mcap")]
            start = time.monotonic()
            wait_until(lambda: c.get("/api/streams/short/state").json()["samples"] >= 30001,
                       "30 s at 15x take 2 s", timeout_s=10)
            assert time.monotonic() - start > 1.0, "paced, not as fast as possible"
            time.sleep(0.3)  # no sample more comes after the last one
            state = c.get("/api/streams/short/state").json()
            assert state["samples"] == 30001 and state["last_t_s"] == pytest.approx(30.0)
    finally:
        stop_server(srv)
