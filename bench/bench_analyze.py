"""Analysis speed of a 10-minute 1 kHz recording, against merely reading it.

    python bench/bench_analyze.py [--minutes 10]

Prints samples/s of ``analyze_file`` (read + observer + detectors) and the
ratio to reading and JSON-decoding the same file with
``mcap.reader.make_reader(f).iter_messages()`` + ``json.loads``, in one run.
Goal (issue 3): the whole analysis in at most half the time of that plain read.
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader

from hydrofdi.io import recording_metadata as recording
from hydrofdi.analysis import analyze_file
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate


def plain_read(path: Path) -> int:
    count = 0
    with open(path, "rb") as handle:
        for _, _, message in make_reader(handle).iter_messages():
            json.loads(message.data)
            count += 1
    return count


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()
    duration = 60.0 * args.minutes
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "long.mcap"
        params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
        started = time.perf_counter()
        result = simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                          [parse_fault(f"supply-pressure:0.7@{duration - 30:g}")], duration, seed=1)
        recording.save(result, path)
        print(f"wrote {len(result.t_s)} samples ({path.stat().st_size / 1e6:.1f} MB) in "
              f"{time.perf_counter() - started:.1f} s")
        analyze_file(str(path))  # warm numba caches and the page cache
        timings = {"plain read": [], "analysis": []}
        for _ in range(3):
            started = time.perf_counter()
            messages = plain_read(path)
            timings["plain read"].append(time.perf_counter() - started)
            started = time.perf_counter()
            analysis = analyze_file(str(path))
            timings["analysis"].append(time.perf_counter() - started)
        read_s, analysis_s = min(timings["plain read"]), min(timings["analysis"])
        samples = analysis.result["samples"]
        print(f"plain make_reader + json.loads: {read_s:.2f} s ({messages / read_s / 1e3:.0f} k msg/s)")
        print(f"hydrofdi analyze:               {analysis_s:.2f} s ({samples / analysis_s / 1e3:.0f} k samples/s)")
        print(f"analysis / plain read = {analysis_s / read_s:.2f} (goal <= 0.5); "
              f"detections at {[round(d['t_s'], 2) for d in analysis.result['detections']]}")


if __name__ == "__main__":
    main()
