"""The server's local analysis worker process does not outlive the server (a real server)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from server_process import alive, spawned_children, start_server, stop_server


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_the_analysis_worker_leaves_with_its_server(tmp_path: Path, how: signal.Signals) -> None:
    """Stopped (SIGTERM), the server also gives back its pool's semaphores: uvicorn ends the
    process with the signal it caught, so no exit handler runs after the shutdown, and a pool
    left to them had multiprocessing's resource tracker warn of 5 leaked ones on every stop."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc")
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": ""})
    try:
        deadline, workers = time.monotonic() + 30, []
        while not workers and time.monotonic() < deadline:  # started at once, with the server
            workers = spawned_children(server.process.pid)
            time.sleep(0.2)
        trackers = spawned_children(server.process.pid, b"multiprocessing.resource_tracker")
        assert workers and trackers, "the server started no analysis worker"
    finally:
        if how == signal.SIGKILL:
            server.process.kill()
            server.process.wait()
        else:
            stop_server(server)
    deadline = time.monotonic() + 10  # the tracker writes its warning as it ends, after the worker
    while any(alive(pid) for pid in workers + trackers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(pid) for pid in workers), f"workers {workers} outlived the server ({how.name})"
    if how == signal.SIGTERM:
        assert not any(alive(pid) for pid in trackers), "the resource tracker outlived the server"
        assert "leaked semaphore" not in server.log(), server.log()[-2000:]

