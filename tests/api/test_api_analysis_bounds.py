"""Analyses waiting take bounded disk, and a running analysis stops when deleted.

One real server with ``HYDROFDI_ANALYSES_MAX_GB`` just above two long uploads.
The first upload's analysis runs (one at a time, in the local worker), the
second waits; the third would pass the bound and is refused while it streams
(507), leaving nothing behind. Deleting the running analysis stops its worker;
the waiting one then runs in a new worker, to the end; and there is room again.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from server_process import start_server, stop_server
from waiting import wait_until

DURATION_S = 400  # ~29 MB and several seconds of analysis
MAX_GB = 0.07  # ~75 MB: two such uploads wait, a third does not fit


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("long") / "long.mcap"
    subprocess.run([sys.executable, "-m", "hydrofdi.cli", "simulate", "--scenario", "demo",
                    "--duration", str(DURATION_S), "--out", str(path)], check=True, capture_output=True)
    return path


def _upload(client: httpx.Client, path: Path) -> httpx.Response:
    with path.open("rb") as file:
        return client.post("/api/analyses", files={"file": (path.name, file, "application/octet-stream")})


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def test_waiting_uploads_are_bounded_and_deleting_stops_a_running_analysis(
        tmp_path: Path, long_recording: Path) -> None:
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": "", "HYDROFDI_ANALYSES_MAX_GB": str(MAX_GB)})
    analyses = server.data_dir / "analyses"
    limit_bytes = MAX_GB * 1024**3
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            running = _upload(client, long_recording).json()["id"]
            wait_until(lambda: client.get(f"/api/analyses/{running}").json()["status"] == "running",
                       "the first analysis running", timeout_s=60)
            waiting = _upload(client, long_recording)
            assert waiting.status_code == 202, waiting.text
            waiting_id = waiting.json()["id"]
            assert client.get(f"/api/analyses/{waiting_id}").json()["status"] == "queued"

            refused = _upload(client, long_recording)
            assert refused.status_code == 507, refused.text
            assert "HYDROFDI_ANALYSES_MAX_GB" in refused.json()["detail"]
            assert sorted(p.name for p in analyses.iterdir()) == sorted([running, waiting_id]), \
                "the refused upload's partial file is gone"
            assert _folder_bytes(analyses) <= limit_bytes

            stopped = client.delete(f"/api/analyses/{running}")
            assert stopped.status_code == 204, stopped.text
            assert client.get(f"/api/analyses/{running}").status_code == 404
            assert not (analyses / running).exists()

            def finished() -> dict | None:
                job = client.get(f"/api/analyses/{waiting_id}").json()
                return job if job["status"] in ("done", "failed") else None

            job = wait_until(finished, "the waiting analysis finished", timeout_s=120)
            assert job["status"] == "done", job["error"]
            assert job["result"]["samples"] == DURATION_S * 1000 + 1

            again = _upload(client, long_recording)
            assert again.status_code == 202, "room again: the bound counts only what waits or runs"
            assert client.delete(f"/api/analyses/{again.json()['id']}").status_code == 204
        assert server.process.poll() is None
        assert "Traceback" not in server.log(), server.log()
    finally:
        stop_server(server)
