"""The server's local analysis worker process does not outlive the server (a real server)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from server_process import start_server, stop_server


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    return fields[0], int(fields[1])


def _workers_of(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (_stat(int(entry.name)) or ("", 0))[1] == pid:
            try:
                if b"multiprocessing.spawn" in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def _alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] != "Z"


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_the_analysis_worker_leaves_with_its_server(tmp_path: Path, how: signal.Signals) -> None:
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc")
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": ""})
    try:
        deadline, workers = time.monotonic() + 30, []
        while not workers and time.monotonic() < deadline:  # started at once, with the server
            workers = _workers_of(server.process.pid)
            time.sleep(0.2)
        assert workers, "the server started no analysis worker"
    finally:
        if how == signal.SIGKILL:
            server.process.kill()
            server.process.wait()
        else:
            stop_server(server)
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in workers), f"workers {workers} outlived the server ({how.name})"
