"""An idle ingest socket holds nothing of the messages it has answered.

Eight sockets each send one 4 MB message the server refuses (arrays of unequal
length: a malformed batch) and then stay open, idle. Decoded, such a message is
about a million Python floats (~30 MB); a socket that kept its last message
would hold that for as long as it stays open. The server's resident memory may
grow by the allocator's slack, not by eight decoded messages.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from server_process import start_server, stop_server
from websockets.asyncio.client import connect

SOCKETS = 8
VALUES = 340_000  # ~4 MB of JSON: the server's 4 MiB frame limit


def resident_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS in /proc")


def malformed_batch(seed: int) -> str:
    """Parallel arrays of unequal length, every value a distinct float."""
    base = seed * VALUES
    message = json.dumps({"t": [(base + k) * 1e-3 for k in range(VALUES)], "u": [0.5]})
    assert len(message) < 4 * 1024 * 1024
    return message


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc for the resident size")
def test_idle_sockets_do_not_keep_their_last_message(tmp_path: Path) -> None:
    server = start_server(tmp_path, {"HYDROFDI_STREAMS": ""})
    try:
        messages = [malformed_batch(i) for i in range(SOCKETS)]

        async def send_and_idle() -> tuple[float, float, list[dict]]:
            sockets, acks = [], []
            # One first, so the server's own start-up allocations are behind the baseline.
            for i, message in enumerate(messages):
                ws = await connect(f"{server.ws_url}/ws/ingest/idle{i % 2}", max_size=None)
                await ws.send(message)
                acks.append(json.loads(await ws.recv()))
                sockets.append(ws)
                if i == 0:
                    await asyncio.sleep(0.5)
                    first = resident_mb(server.process.pid)
            await asyncio.sleep(1.0)  # every socket now idle, waiting for its next message
            last = resident_mb(server.process.pid)
            for ws in sockets:
                await ws.close()
            return first, last, acks

        first_mb, last_mb, acks = asyncio.run(send_and_idle())
        assert all(a["dropped"]["malformed_batch"] == 1 and a["accepted"] == 0 for a in acks), acks
        # Seven more decoded messages kept would be ~200 MB; freed, the growth is slack.
        assert last_mb - first_mb < 60, (first_mb, last_mb)
        assert server.process.poll() is None
    finally:
        stop_server(server)
