"""Throughput of ``hydrofdi batch`` on a local Dask cluster: 2 workers against 1.

    python bench/bench_batch.py [--files 8] [--minutes 2] [--runs 2]

Simulates ``--files`` recordings, then runs the whole ``hydrofdi batch`` command
on them with ``--workers 1`` and ``--workers 2`` in turn, and prints recordings
per second and the ratio (goal, issue 13: 2 workers >= 1.7x one worker, on a
machine with 2 free cores).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", type=int, default=8)
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--runs", type=int, default=2)
    args = parser.parse_args()
    duration = 60.0 * args.minutes
    with tempfile.TemporaryDirectory() as folder:
        fleet = Path(folder) / "fleet"
        fleet.mkdir()
        for i in range(args.files):
            subprocess.run([sys.executable, "-m", "hydrofdi.cli", "simulate", "--duration", f"{duration:g}",
                            "--command", "square:0.3:2.1577:0.4635", "--seed", str(i),
                            "--fault", f"supply-pressure:0.7@{duration * (0.3 + 0.05 * i):g}",
                            "--out", str(fleet / f"rig{i}.mcap")], check=True, stdout=subprocess.DEVNULL)
        seconds: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(args.runs):
            for workers in (1, 2):
                started = time.perf_counter()
                subprocess.run([sys.executable, "-m", "hydrofdi.cli", "batch", str(fleet), "--out-dir",
                                f"{folder}/out{workers}", "--workers", str(workers), "--quiet"],
                               check=True, stdout=subprocess.DEVNULL)
                seconds[workers].append(time.perf_counter() - started)
        for workers, times in seconds.items():
            median = statistics.median(times)
            print(f"{workers} worker(s): {args.files} recordings of {args.minutes:g} min in {median:.1f} s "
                  f"({args.files / median:.2f} recordings/s, whole command)")
        ratios = [one / two for one, two in zip(seconds[1], seconds[2])]
        print(f"throughput 2 workers / 1 worker = {statistics.median(ratios):.2f} (goal >= 1.7)")


if __name__ == "__main__":
    main()
