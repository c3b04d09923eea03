"""The server's local analysis worker process does not outlive the server (a real server)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from server_process import alive, spawned_children, start_server, stop_server


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_the_analysis_worker_leaves_with_its_server(tmp_path: Path, how: signal.Signals) -> None:
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc")
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": ""})
    try:
        deadline, workers = time.monotonic() + 30, []
        while not workers and time.monotonic() < deadline:  # started at once, with the server
            workers = spawned_children(server.process.pid)
            time.sleep(0.2)
        assert workers, "the server started no analysis worker"
    finally:
        if how == signal.SIGKILL:
            server.process.kill()
            server.process.wait()
        else:
            stop_server(server)
    deadline = time.monotonic() + 10
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(pid) for pid in workers), f"workers {workers} outlived the server ({how.name})"


def test_a_stopped_server_leaves_no_semaphores_behind(tmp_path: Path) -> None:
    """uvicorn ends the process with the SIGTERM it caught, so no exit handler runs: the
    analysis worker's pool must give back its semaphores as the server shuts down, or
    multiprocessing's resource tracker warns of them on every stop."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc")
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": ""})
    try:
        deadline, workers = time.monotonic() + 30, []
        while not workers and time.monotonic() < deadline:
            workers = spawned_children(server.process.pid)
            time.sleep(0.2)
        trackers = spawned_children(server.process.pid, b"multiprocessing.resource_tracker")
        assert workers and trackers, "the server started no analysis worker"
    finally:
        stop_server(server)
    deadline = time.monotonic() + 10
    while any(alive(pid) for pid in workers + trackers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(pid) for pid in workers + trackers)
    assert "leaked semaphore" not in server.log(), server.log()[-2000:]
