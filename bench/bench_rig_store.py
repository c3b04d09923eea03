"""What the rig store costs: a write per event and per health point, and what 100 live streams add.

Run: ``python bench/bench_rig_store.py [--postgres URL] [--streams 100] [--seconds 20]``.
On SQLite (a file in a temporary folder) and on PostgreSQL (``--postgres``, else a
cluster started as the tests start theirs), it measures:

* the store's writes, one transaction each and batched as the live writer does
  (``RigStore.transaction``): µs per event, per health point (15 a minute's points);
* the live memory (``live/rig_memory.py``) on ``--streams`` streams for
  ``--seconds``: the event loop's cost per published frame (its listener), at
  25 frames a second per stream with one fault event in every 250 frames, and the
  writer thread's CPU seconds per wall second, with health points every 1 s
  instead of every minute (60 times the real rate, so the writer's share is an
  upper bound).

Prints one table.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "server"), str(REPO / "tests")]

from hydrofdi.live.rig_memory import RigMemory  # noqa: E402
from hydrofdi.rigs.standins import StandInHealthPoint as HealthPoint  # noqa: E402  TODO(merge): rigs.health
from hydrofdi.rigs.store import RigStore  # noqa: E402

PARAMETERS = ["C_i", "C_o", "beta", "f_d", "p_s"] + [f"{s}.{k}" for s in ("x", "v", "p_a", "p_b", "p_s")
                                                    for k in ("gain", "bias")]
FRAMES_HZ = 25.0
EVENT_EVERY_FRAMES = 250


def _points(n: int) -> list:
    return [HealthPoint(p, "1", 1.0 + 1e-3 * n, 0.9, 1.1) for p in PARAMETERS]


def _store_costs(url: str, n: int = 2000) -> dict[str, float]:
    """µs per write of each kind, alone and batched."""
    store = RigStore.open(url, None)
    store.ensure_rig("bench", "thesis-sim")
    t0 = datetime.now(UTC)
    costs = {}
    start = time.perf_counter()
    for i in range(n // 10):
        store.record_event("bench", {"type": "fault-detected", "t_s": i}, t0 + timedelta(seconds=i))
    costs["event, a transaction each"] = (time.perf_counter() - start) / (n // 10) * 1e6
    start = time.perf_counter()
    for batch in range(n // 100):
        with store.transaction() as writes:
            for i in range(100):
                writes.record_event("bench", {"type": "operating-change", "i": i}, t0 + timedelta(seconds=batch))
    costs["event, batches of 100"] = (time.perf_counter() - start) / n * 1e6
    start = time.perf_counter()
    minutes = n // len(PARAMETERS)
    for batch in range(minutes // 20):
        with store.transaction() as writes:
            for m in range(20):
                k = batch * 20 + m
                writes.record_health("bench", t0 + timedelta(minutes=k), _points(k))
    costs["health point, 20 minutes of 15 a batch"] = (time.perf_counter() - start) / (minutes // 20 * 20
                                                                                        * len(PARAMETERS)) * 1e6
    start = time.perf_counter()
    series = store.health("bench", "C_i")
    costs[f"read one parameter's {len(series['C_i'])} points, per point"] = ((time.perf_counter() - start)
                                                                              / len(series["C_i"]) * 1e6)
    store.close()
    return costs


@dataclass
class _Params:
    name: str = "thesis-sim"


@dataclass
class _Frame:
    events: list = field(default_factory=list)


class _Stream:
    """What the memory reads of a live stream: id, params, state(), listeners."""

    def __init__(self, stream_id: str) -> None:
        self.id = stream_id
        self.params = _Params()
        self.listeners: list = []
        self.runner = None
        self.current = "normal"

    def state(self) -> dict:
        return {"state": self.current}


class _Registry:
    def __init__(self) -> None:
        self.streams: dict = {}
        self.on_new_stream: list = []


def _live_costs(url: str, streams: int, seconds: float) -> dict[str, float]:
    """The memory's cost on ``streams`` streams: µs per frame on the loop, writer CPU share."""
    store = RigStore.open(url, None)
    registry = _Registry()
    memory = RigMemory(store, registry, health_every_s=1.0, sample_health=lambda s: _points(0))
    fleet = [_Stream(f"bench-{k}") for k in range(streams)]
    for stream in fleet:
        memory.watch(stream)
    memory.flushed(60)
    tid = memory._thread.native_id  # noqa: SLF001 - a bench reads the writer thread's CPU
    cpu_before = _thread_cpu_s(tid)
    loop_s = 0.0
    frames = 0
    start = time.perf_counter()
    period = 1.0 / FRAMES_HZ
    tick = 0
    while time.perf_counter() - start < seconds:
        tick += 1
        t0 = time.perf_counter()
        for k, stream in enumerate(fleet):
            fault = (tick + k) % EVENT_EVERY_FRAMES == 0
            events = [{"type": "fault-detected" if stream.current == "normal" else "fault-cleared",
                       "channel": "p_a", "t_s": tick * period, "diagnosis": None}] if fault else []
            if fault:
                stream.current = "fault" if stream.current == "normal" else "normal"
            for listener in stream.listeners:
                listener(stream, _Frame(events), None)
        loop_s += time.perf_counter() - t0
        frames += len(fleet)
        time.sleep(max(0.0, period - (time.perf_counter() - t0)))
    wall = time.perf_counter() - start
    memory.flushed(120)
    writer_cpu = _thread_cpu_s(tid) - cpu_before
    memory.close()
    written = memory.written
    store.close()
    return {"loop µs a frame (listener)": loop_s / frames * 1e6,
            "loop share of one core": loop_s / wall,
            "writer CPU s per s": writer_cpu / wall,
            "writes committed": float(written)}


def _thread_cpu_s(tid: int) -> float:
    """CPU seconds (user + system) of thread ``tid`` of this process."""
    fields = Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--postgres", help="postgresql://... (default: a cluster started for the bench)")
    parser.add_argument("--streams", type=int, default=100)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    cluster = None
    if args.postgres is None:
        from postgres_cluster import fresh_database, start_cluster
        cluster = start_cluster()
        pg = [fresh_database(cluster), fresh_database(cluster)]
    else:
        pg = [args.postgres, args.postgres]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name, urls in (("SQLite", [f"sqlite:///{tmp}/a.sqlite3", f"sqlite:///{tmp}/b.sqlite3"]),
                               ("PostgreSQL", pg)):
                for what, value in _store_costs(urls[0]).items():
                    print(f"{name:10s}  {what:48s}  {value:9.1f} µs")
                for what, value in _live_costs(urls[1], args.streams, args.seconds).items():
                    print(f"{name:10s}  {args.streams} streams: {what:36s}  {value:9.4g}")
    finally:
        if cluster is not None:
            cluster.stop()


if __name__ == "__main__":
    main()
