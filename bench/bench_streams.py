"""How many simultaneous 1 kHz simulated streams one server keeps in real time.

Run: ``python bench/bench_streams.py [--steps 5,10,20,30,40] [--seconds 8]``.
Starts a server (subprocess, no default streams), then ramps the number of
``demo`` streams (1 kHz, real time) up step by step, each with one viewer.
Per step it prints, over the streams: the rate of stream time per wall
second (1.00 = real time), the lag of the frames' last sample behind the
wall clock growing during the step (ms), the frame gap p99, and the
``/api/health`` answer time (event-loop responsiveness). A stream that
keeps up has rate 1.00 and no growing lag. Goal: ≥ 20 streams.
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


class Watch:
    """One viewer: arrival times and last sample times of its frames."""

    def __init__(self) -> None:
        self.frames: list[tuple[float, float]] = []  # (wall clock, last t)

    async def run(self, url: str, stream_id: str, stop: asyncio.Event) -> None:
        async with connect(f"ws://{url}/ws/streams/{stream_id}", max_size=None) as ws:
            while not stop.is_set():
                try:
                    message = orjson.loads(await asyncio.wait_for(ws.recv(), 0.5))
                except TimeoutError:
                    continue
                if message["type"] == "frame":
                    self.frames.append((time.monotonic(), message["t"][-1]))

    def window(self, start: float) -> tuple[float, float, float]:
        """Rate of stream time, growth of lag (s) and p99 frame gap (s) since ``start``."""
        seen = [(w, t) for w, t in self.frames if w >= start]
        if len(seen) < 3:
            return 0.0, float("inf"), float("inf")
        (w0, t0), (w1, t1) = seen[0], seen[-1]
        lag = [(w - w0) - (t - t0) for w, t in seen]
        gaps = np.diff([w for w, _ in seen])
        return (t1 - t0) / (w1 - w0), max(lag) - min(lag[: max(1, len(lag) // 10)]), float(np.percentile(gaps, 99))


async def health_ms(client: httpx.AsyncClient, n: int = 20) -> float:
    times = []
    for _ in range(n):
        start = time.monotonic()
        await client.get("/api/health")
        times.append(time.monotonic() - start)
        await asyncio.sleep(0.05)
    return 1e3 * max(times)


async def ramp(url: str, steps: list[int], seconds: float) -> None:
    stop = asyncio.Event()
    watches: list[Watch] = []
    tasks = []
    async with httpx.AsyncClient(base_url=f"http://{url}", timeout=60) as client:
        print("streams  rate min/median  lag growth ms max  frame gap p99 ms  /api/health max ms")
        for count in steps:
            while len(watches) < count:
                info = (await client.post("/api/streams", json={"scenario": "demo", "speed": 1})).json()
                watch = Watch()
                watches.append(watch)
                tasks.append(asyncio.create_task(watch.run(url, info["id"], stop)))
            await asyncio.sleep(2.0)  # settle
            start = time.monotonic()
            health = await health_ms(client)
            await asyncio.sleep(max(0.0, seconds - (time.monotonic() - start)))
            stats = [w.window(start) for w in watches]
            rates = [s[0] for s in stats]
            print(f"{count:7d}  {min(rates):.3f} / {statistics.median(rates):.3f}  "
                  f"{1e3 * max(s[1] for s in stats):17.0f}  {1e3 * max(s[2] for s in stats):16.0f}  "
                  f"{health:18.1f}")
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", default="5,10,20,30,40", help="stream counts, ascending")
    parser.add_argument("--seconds", type=float, default=8.0, help="measured time per step")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        process, url = start_server(Path(tmp))
        try:
            asyncio.run(ramp(url, [int(s) for s in args.steps.split(",")], args.seconds))
        finally:
            stop_server(process)


if __name__ == "__main__":
    main()
