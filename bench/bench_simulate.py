"""Simulator speed: simulated seconds per wall-clock second (thesis-sim, 1 kHz, square command).

    python bench/bench_simulate.py [--duration 60]

Goal (issue 2): at least 20x faster than real time on the 2-core dev machine.
"""

import argparse
import time

from hydrofdi.model.commands import parse_command
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    params = preset("thesis-sim", sample_rate_hz=1000.0)
    simulate(params, parse_command("square:0.3:2.0"), [], 0.5)  # compile / warm caches
    for label, command in (("square:0.3:2.0 (hits the end stop)", "square:0.3:2.0"),
                           ("square:0.3:2.1577:0.4635 (stays in stroke)", "square:0.3:2.1577:0.4635")):
        best = float("inf")
        for _ in range(3):
            started = time.perf_counter()
            simulate(params, parse_command(command), [], args.duration)
            best = min(best, time.perf_counter() - started)
        print(f"{label}: {args.duration:g} s simulated in {best:.3f} s wall = "
              f"{args.duration / best:.0f}x real time")


if __name__ == "__main__":
    main()
