"""A commissioned rig's live stream starts from its baseline, in a real server.

The rig is commissioned with the real CLI on a healthy twin recording (SQLite in the
server's data folder). Its ingest stream then sends samples that leak from the first
one: the stream never learns the leak as healthy, it finds and names it. A rig that was
never commissioned, sent the same samples, learns them as healthy and stays silent.
"""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
from pathlib import Path

import httpx
from server_process import start_server, stop_server
from waiting import wait_until
from websockets.asyncio.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from hydrofdi.io import write_recording  # noqa: E402
from hydrofdi.io.recording_metadata import metadata_for  # noqa: E402
from hydrofdi.model.params import preset  # noqa: E402
from plant_twin import run_twin  # noqa: E402

LPM = 1 / 6e4 / 1e6
PRESET = "thesis-rig"  # 200 Hz: 20 s of samples is 4000


async def _send(ws_url: str, rig: str, samples: dict) -> None:
    async with connect(f"{ws_url}/ws/ingest/{rig}") as ws:
        await ws.send(json.dumps({"type": "hello", "preset": PRESET, "sample_rate_hz": 200}))
        await ws.recv()
        n, step = len(samples["t"]), 50
        for lo in range(0, n, step):
            await ws.send(json.dumps({k: v[lo:lo + step].tolist() for k, v in samples.items()}))
            ack = json.loads(await ws.recv())
            assert ack["accepted"] == min(step, n - lo), ack
            await asyncio.sleep(0.01)


def test_a_commissioned_rig_finds_a_fault_present_from_its_first_sample(tmp_path: Path) -> None:
    data = tmp_path / "data"
    healthy, _ = run_twin(PRESET, 30.0, seed=61)
    recording = tmp_path / "healthy.mcap"
    write_recording(recording, healthy, metadata_for(preset(PRESET)))
    # The default database, as the server will find it: SQLite in HYDROFDI_DATA_DIR.
    done = subprocess.run([sys.executable, "-m", "hydrofdi.cli", "commission", "rig-7", str(recording)],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "HYDROFDI_DATA_DIR": str(data)})
    assert done.returncode == 0, done.stderr
    leaking, _ = run_twin(PRESET, 20.0, seed=62, fault={"fault": "cross-port-leak", "value": 1.0 * LPM,
                                                        "onset_s": 0.0})
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": "", "HYDROFDI_DATA_DIR": str(data)})
    try:
        asyncio.run(_send(server.ws_url, "rig-7", leaking))
        asyncio.run(_send(server.ws_url, "rig-8", leaking))  # the same samples, never commissioned
        with httpx.Client(base_url=server.url, timeout=30) as client:
            def detections(rig: str) -> list[dict]:
                events = client.get(f"/api/streams/{rig}/events").json()
                return [e for e in events if e["type"] == "fault-detected"]

            found = detections("rig-7")
            assert found, "the leak present from the first sample is found"
            assert found[0]["t_s"] < 10.0, found[0]
            state = client.get("/api/streams/rig-7/state").json()
            assert state["state"] != "calibrating", "it started from its baseline"
            diagnosis = found[-1].get("diagnosis") or state.get("diagnosis")
            assert diagnosis and diagnosis["fault"] == "cross-port-leak", diagnosis
            assert detections("rig-8") == [], "uncommissioned: the leak was learned as healthy"

            # The same samples uploaded as the rig's recording: from its baseline, into its history.
            upload = tmp_path / "leaking.mcap"
            write_recording(upload, leaking, metadata_for(preset(PRESET)))
            with upload.open("rb") as file:
                answer = client.post("/api/analyses", files={"file": ("leaking.mcap", file, "application/x")},
                                     data={"rig": "rig-7", "recorded_at": "2027-01-05T08:00:00Z"})
            assert answer.status_code == 202, answer.text
            job_id = answer.json()["id"]
            job = wait_until(lambda: (j := client.get(f"/api/analyses/{job_id}").json())["status"]
                             in ("done", "failed") and j, "the rig's upload analysed", timeout_s=120)
            assert job["status"] == "done", job["error"]
            assert job["result"]["commissioned"] and job["result"]["detections"][0]["t_s"] < 10.0
            history = client.get("/api/rigs/rig-7/history").json()["items"]
            analyses = [item for item in history if item["kind"] == "analysis"]
            assert analyses and analyses[0]["at"].startswith("2027-01-05T08:00:00"), analyses
            bad = client.post("/api/analyses", files={"file": ("x.mcap", b"\x89MCAP0\r\nrest", "application/x")},
                              data={"rig": "rig-7", "recorded_at": "yesterday"})
            assert bad.status_code == 422 and "ISO 8601" in bad.json()["detail"], bad.text
        assert "Traceback" not in server.log(), server.log()
    finally:
        stop_server(server)


def test_a_rig_is_commissioned_on_the_last_healthy_minutes_of_its_live_stream(tmp_path: Path) -> None:
    healthy, _ = run_twin(PRESET, 60.0, seed=63)
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": ""})
    try:
        asyncio.run(_send(server.ws_url, "rig-9", healthy))
        with httpx.Client(base_url=server.url, timeout=60) as client:
            too_long = client.post("/api/rigs/rig-9/commission", params={"minutes": 30})
            assert too_long.status_code == 422, too_long.text
            assert "HYDROFDI_COMMISSION_KEEP_S" in too_long.json()["detail"]
            done = client.post("/api/rigs/rig-9/commission", params={"minutes": 0.25})
            assert done.status_code == 200, done.text
            rig = client.get("/api/rigs/rig-9").json()
            assert rig["baseline"]["source"] == "live stream rig-9, its last 0.25 min", rig
            assert rig["commissioned_at"] is not None
            unknown = client.post("/api/rigs/nope/commission", params={"minutes": 1})
            assert unknown.status_code in (404, 422), unknown.text
        assert "Traceback" not in server.log(), server.log()
    finally:
        stop_server(server)
