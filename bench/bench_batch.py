"""Throughput of ``hydrofdi batch`` on a local Dask cluster: 2 workers against 1.

    python bench/bench_batch.py [--files 8] [--minutes 2 10] [--runs 2]

For each length in ``--minutes``, simulates a fleet of ``--files`` recordings of
that length, then runs the whole ``hydrofdi batch`` command on it with
``--workers 1`` and ``--workers 2`` in turn, and prints recordings per second and
the ratio (goal, issue 13: 2 workers >= 1.7x one worker, on a machine with 2
free cores). It first times a batch of one 1-second recording: the start-up and
shutdown that every batch pays once, however many workers it has, which is why
small fleets cannot reach the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def simulate_fleet(folder: Path, files: int, duration_s: float) -> None:
    folder.mkdir()
    for i in range(files):
        subprocess.run([sys.executable, "-m", "hydrofdi.cli", "simulate", "--duration", f"{duration_s:g}",
                        "--command", "square:0.3:2.1577:0.4635", "--seed", str(i),
                        "--fault", f"supply-pressure:0.7@{duration_s * (0.3 + 0.05 * i):g}",
                        "--out", str(folder / f"rig{i}.mcap")], check=True, stdout=subprocess.DEVNULL)


def time_batches(fleet: Path, out: Path, runs: int) -> dict[int, list[float]]:
    """Whole-command seconds of ``batch`` with 1 and 2 workers, alternated, ``runs`` each."""
    seconds: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(runs):
        for workers in (1, 2):
            started = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hydrofdi.cli", "batch", str(fleet), "--out-dir",
                            str(out / f"workers{workers}"), "--workers", str(workers), "--quiet"],
                           check=True, stdout=subprocess.DEVNULL)
            seconds[workers].append(time.perf_counter() - started)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", type=int, default=8)
    parser.add_argument("--minutes", type=float, nargs="+", default=[2.0, 10.0])
    parser.add_argument("--runs", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        simulate_fleet(root / "one-second", 1, 1.0)
        fixed = time_batches(root / "one-second", root / "out", max(args.runs, 3))
        fixed_s = {workers: statistics.median(times) for workers, times in fixed.items()}
        print(f"start-up and shutdown (a batch of one 1-s recording): {fixed_s[1]:.1f} s with 1 worker, "
              f"{fixed_s[2]:.1f} s with 2")
        for minutes in args.minutes:
            fleet = root / f"fleet-{minutes:g}min"
            simulate_fleet(fleet, args.files, 60.0 * minutes)
            seconds = time_batches(fleet, root / "out", args.runs)
            print(f"{args.files} recordings of {minutes:g} min:")
            for workers, times in seconds.items():
                median = statistics.median(times)
                print(f"  {workers} worker(s): {median:.1f} s ({args.files / median:.2f} recordings/s, "
                      f"whole command; runs {' '.join(f'{t:.1f}' for t in times)})")
            ratio = statistics.median(one / two for one, two in zip(seconds[1], seconds[2]))
            one, two = statistics.median(seconds[1]), statistics.median(seconds[2])
            print(f"  throughput 2 workers / 1 worker = {ratio:.2f} (goal >= 1.7); "
                  f"{(one - fixed_s[1]) / (two - fixed_s[2]):.2f} without the start-up and shutdown")


if __name__ == "__main__":
    main()
