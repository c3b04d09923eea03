"""Soak test: a server under mixed load for ten minutes, its memory and responsiveness reported.

    python bench/soak.py [--minutes 10] [--streams 4] [--viewers 3] [--report-s 30]

Starts a real server (subprocess) with ``--streams`` looped ``demo`` streams,
then, until the time is up: ``--viewers`` viewers per stream (one of them
never reads), an ingest writer at 1 kHz, an MCAP upload every 20 s (its
analysis deleted again). Every ``--report-s`` it prints
the server's RSS (from /proc) and the answer time of ``/api/health``
(median and max over the interval: the event loop's lag as a client sees it).
At the end: RSS growth from the first report to the last, which must stay
flat (a leak grows it every interval). Bounded: every loop stops with the
clock, and all traffic goes to the loopback address.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import orjson
from bench_latency import start_server, stop_server
from websockets.asyncio.client import connect

from hydrofdi.io import write_recording


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


async def viewer(url: str, stream_id: str, stop: float, reads: bool) -> None:
    while time.monotonic() < stop:
        try:
            async with connect(f"ws://{url}/ws/streams/{stream_id}", max_size=None) as ws:
                while time.monotonic() < stop:
                    if reads:
                        await asyncio.wait_for(ws.recv(), 5)
                    else:
                        await asyncio.sleep(1.0)  # a client that never reads
        except Exception:  # noqa: BLE001 - closed by the server (slow client), reconnect
            await asyncio.sleep(1.0)


async def writer(url: str, stop: float) -> None:
    t = 0.0
    while time.monotonic() < stop:
        try:
            async with connect(f"ws://{url}/ws/ingest/soak-rig") as ws:
                await ws.send(orjson.dumps({"type": "hello", "preset": "thesis-sim", "sample_rate_hz": 1000}))
                await ws.recv()
                while time.monotonic() < stop:
                    times = t + np.arange(40) / 1000.0
                    t += 0.04
                    await ws.send(orjson.dumps({"t": times.tolist(), "u": [0.1] * 40, "x": [0.3] * 40}))
                    await ws.recv()
                    await asyncio.sleep(0.04)
        except Exception:  # noqa: BLE001
            await asyncio.sleep(1.0)


async def uploader(url: str, path: Path, stop: float) -> None:
    async with httpx.AsyncClient(base_url=f"http://{url}", timeout=60) as client:
        while time.monotonic() < stop:
            with open(path, "rb") as handle:
                answer = await client.post("/api/analyses", files={"file": ("soak.mcap", handle)})
            job = answer.json().get("id")
            while job and time.monotonic() < stop:
                status = (await client.get(f"/api/analyses/{job}")).json()
                if status.get("status") in ("done", "failed"):
                    await client.delete(f"/api/analyses/{job}")  # 404 where the server keeps no delete
                    break
                await asyncio.sleep(1.0)
            await asyncio.sleep(20.0)


async def probe(url: str, pid: int, stop: float, every_s: float) -> list[float]:
    rss = []
    async with httpx.AsyncClient(base_url=f"http://{url}", timeout=30) as client:
        start = time.monotonic()
        while time.monotonic() < stop:
            answers = []
            until = min(stop, time.monotonic() + every_s)
            while time.monotonic() < until:
                t0 = time.perf_counter()
                await client.get("/api/health")
                answers.append((time.perf_counter() - t0) * 1e3)
                await asyncio.sleep(0.5)
            rss.append(rss_mb(pid))
            print(f"{time.monotonic() - start:6.0f} s  RSS {rss[-1]:7.1f} MB  /api/health "
                  f"median {statistics.median(answers):6.1f} ms  max {max(answers):7.1f} ms", flush=True)
    return rss


async def main(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        n = 20_000
        upload = folder / "upload.mcap"
        write_recording(upload, {"t": np.arange(n) / 1000.0, "u": np.full(n, 0.1), "x": np.full(n, 0.3)},
                        {"preset": "thesis-sim", "sample_rate_hz": "1000"})
        streams = ",".join(["sim:demo"] * args.streams)
        process, url = start_server(folder / "data", {"HYDROFDI_STREAMS": streams})
        try:
            stop = time.monotonic() + 60.0 * args.minutes
            ids = [s["id"] for s in httpx.get(f"http://{url}/api/streams").json()]
            work = [viewer(url, i, stop, reads=k > 0) for i in ids for k in range(args.viewers)]
            work += [writer(url, stop), uploader(url, upload, stop)]
            tasks = [asyncio.create_task(w) for w in work]
            rss = await probe(url, process.pid, stop, args.report_s)
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
        finally:
            stop_server(process)
    growth = rss[-1] - rss[0] if len(rss) > 1 else float("nan")
    print(f"RSS growth from the first report to the last: {growth:+.1f} MB over {args.minutes:g} min "
          f"({args.streams} streams, {args.viewers} viewers each, 1 writer, uploads every 20 s)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--streams", type=int, default=4)
    parser.add_argument("--viewers", type=int, default=3)
    parser.add_argument("--report-s", type=float, default=30.0)
    asyncio.run(main(parser.parse_args()))
