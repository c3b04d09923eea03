"""Benchmark: reading a 10-minute 1 kHz recording (600 000 samples, all channels).

Builds the file in a temporary directory with hydrofdi's writer, then times

  (a) baseline: ``mcap.reader.make_reader(f).iter_messages()`` + ``json.loads``
  (b) ``NonSeekingReader`` in file order, no decoding
  (c) ``hydrofdi.io.open_recording(path).read_all()``
  (d) the same on one thread through orjson only (the general path the compiled
      decoder of ``io/fastjson.py`` falls back to)

and prints samples/s and the ratios. Run: ``python bench/bench_read.py [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np
from mcap.reader import NonSeekingReader, make_reader

from hydrofdi.io import open_recording, write_recording


def build(path: str, n: int) -> float:
    rng = np.random.default_rng(0)
    t = np.arange(n) / 1000.0
    samples = {
        "t": t, "u": np.sin(t) + 0.01 * rng.normal(size=n),
        "x": 0.05 * np.sin(t) + 1e-6 * rng.normal(size=n),
        "v": 0.05 * np.cos(t) + 1e-4 * rng.normal(size=n),
        "p_a": 2e6 + 1e4 * rng.normal(size=n), "p_b": 1.5e6 + 1e4 * rng.normal(size=n),
        "p_s": 7e6 + 1e3 * rng.normal(size=n),
    }
    start = time.perf_counter()
    write_recording(path, samples, {"preset": "thesis-sim", "sample_rate_hz": "1000"},
                    faults=[{"t": 300.0, "kind": "internal_leakage", "value": 1e-9}])
    return time.perf_counter() - start


def baseline(path: str) -> int:
    n = 0
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic == "/rig/sample":
                json.loads(message.data)
                n += 1
    return n


def nonseeking(path: str) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in NonSeekingReader(f).iter_messages(log_time_order=False))


def hydrofdi_read(path: str) -> int:
    return len(open_recording(path).read_all()["t"])


def general_read(path: str) -> int:
    from hydrofdi.io import reader

    flat, threads = reader._flat_fields, reader.READ_THREADS
    reader._flat_fields, reader.READ_THREADS = (lambda plan: None), 1
    try:
        return hydrofdi_read(path)
    finally:
        reader._flat_fields, reader.READ_THREADS = flat, threads


def best_of(fn, path: str, repeat: int) -> tuple[float, int]:
    times, count = [], 0
    for _ in range(repeat):
        start = time.perf_counter()
        count = fn(path)
        times.append(time.perf_counter() - start)
    return min(times), count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=600_000)
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")
        write_s = build(path, args.samples)
        size = os.path.getsize(path)
        print(f"file: {args.samples} samples, {size / 1e6:.1f} MB, written in {write_s:.2f} s")
        rows = [("(a) make_reader + json.loads", baseline, 1),
                ("(b) NonSeekingReader, no decoding", nonseeking, args.repeat),
                ("(c) hydrofdi open_recording().read_all()", hydrofdi_read, args.repeat),
                ("(d) hydrofdi, general path, one thread", general_read, args.repeat)]
        results = {}
        for name, fn, repeat in rows:
            seconds, count = best_of(fn, path, repeat)
            results[name] = seconds
            print(f"{name:44s} {seconds:7.3f} s  {count / seconds / 1e6:6.2f} M samples/s")
        base = results[rows[0][0]]
        for name, _, _ in rows[1:]:
            print(f"{name:44s} {results[name] / base:7.1%} of baseline, "
                  f"{base / results[name]:5.1f}x faster")


if __name__ == "__main__":
    main()
