"""The wear story: a rig commissioned healthy, then a cross-port leak that grows day by day,
and the forecast of the day it reaches its limit, made half-way.

A rig is commissioned on a healthy recording of the independent twin plant
(``plant_twin.py``, day 0). Then one recording a day, each ``--minutes`` long and
each a new run of the plant (its own reference, noise and seed), is analysed
against the rig's baseline (``analyze_for_rig``), which stores a set of health
points a minute. The leak follows :func:`leak_lpm`, which the script knows: it
grows at a constant rate from 0 on day 0 to ``--final`` L/min on the last day.
On ``--forecast-day`` the trend of ``C_i`` over all days so far is fitted and
the day it reaches the limit (0.5 L/min at 1 MPa, 8.33e-12 m³/(s·Pa)) forecast
(``rigs/trend.py``); the story passes when the forecast is within ``--bound``
days of the truth and its interval contains the truth.

    python bench/wear_story.py                      # 30 days, 3 minutes each, forecast on day 15
    python bench/wear_story.py --days 10 --minutes 1 --forecast-day 5 --bound 1 --db sqlite:////tmp/rigs.db

The database is the rigs' store (``--db URL``, else ``HYDROFDI_DATABASE_URL``, else
SQLite in a temporary folder).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plant_twin import run_twin  # noqa: E402

from hydrofdi.analysis.analyze import analyze_for_rig  # noqa: E402
from hydrofdi.io import write_recording  # noqa: E402
from hydrofdi.io.recording_metadata import metadata_for  # noqa: E402
from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.rigs.commissioning import commission  # noqa: E402
from hydrofdi.rigs.health import LEAK_LIMIT  # noqa: E402
from hydrofdi.rigs.trend import health_report  # noqa: E402

LPM = 1 / 6e4 / 1e6  # m³/(s·Pa) of 1 L/min at 1 MPa
DAY0 = datetime(2027, 1, 4, 8, 0, tzinfo=UTC)
RIG = "wear-rig"


@dataclass(frozen=True)
class Story:
    """The story's shape: ``days`` daily recordings of ``minutes`` each, the leak reaching
    ``final_lpm`` on the last day, the forecast made after day ``forecast_day``."""

    days: int = 30
    minutes: float = 3.0
    final_lpm: float = 0.6
    forecast_day: int = 15
    preset: str = "thesis-sim"

    def leak_lpm(self, day: float) -> float:
        """The leak on ``day`` (days since commissioning), L/min at 1 MPa."""
        return self.final_lpm * day / self.days

    def crossing_day(self, limit_lpm: float) -> float:
        """The day the leak reaches ``limit_lpm`` (bisection on :meth:`leak_lpm`)."""
        lo, hi = 0.0, float(self.days)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.leak_lpm(mid) < limit_lpm else (lo, mid)
        return 0.5 * (lo + hi)


def _record(folder: Path, story: Story, day: int, leak_lpm: float) -> Path:
    fault = {"fault": "cross-port-leak", "value": leak_lpm * LPM, "onset_s": 0.0} if leak_lpm > 0 else None
    samples, _ = run_twin(story.preset, story.minutes * 60.0, seed=1000 + day, fault=fault)
    path = folder / f"day-{day:02d}.mcap"
    at = DAY0 + timedelta(days=day)
    write_recording(path, samples, metadata_for(preset(story.preset)), start_time_ns=int(at.timestamp() * 1e9))
    return path


def run_story(store: Any, story: Story, folder: Path, progress: bool = False) -> dict[str, Any]:
    """Commission, analyse the days up to the forecast day, forecast; then the rest of the
    days (the forecast is judged against the truth). Returns the numbers."""
    started = time.perf_counter()
    healthy = _record(folder, Story(story.days, 0.5, story.final_lpm, story.forecast_day, story.preset), 0, 0.0)
    commission(store, RIG, healthy)
    forecast: dict[str, Any] | None = None
    estimates = []
    for day in range(1, story.days + 1):
        path = _record(folder, story, day, story.leak_lpm(day))
        result = analyze_for_rig(store, RIG, str(path)).result
        path.unlink()
        day_points = [p for h in result["health"] for p in h["points"] if p["parameter"] == "C_i"]
        estimates.append((day, story.leak_lpm(day), [p["estimate"] / LPM for p in day_points]))
        if progress:
            print(f"day {day:2d}: leak {story.leak_lpm(day):.3f} L/min, estimated "
                  + ", ".join(f"{e:.3f}" for e in estimates[-1][2]), file=sys.stderr)
        if day == story.forecast_day:
            now = DAY0 + timedelta(days=day, minutes=story.minutes)
            forecast = health_report(store.health(RIG, "C_i")["C_i"], LEAK_LIMIT, now, None)
    assert forecast is not None
    return _judged(story, forecast, estimates, time.perf_counter() - started)


def _judged(story: Story, report: dict[str, Any], estimates: list, elapsed_s: float) -> dict[str, Any]:
    truth_day = story.crossing_day(LEAK_LIMIT / LPM)
    out: dict[str, Any] = {"truth_day": truth_day, "trend": report["trend"], "forecast": report["forecast"],
                           "estimates": estimates, "elapsed_s": elapsed_s}
    if report["forecast"] is None:
        return {**out, "passed": False}

    def day_of(text: str) -> float:
        return (datetime.fromisoformat(text.replace("Z", "+00:00")) - DAY0) / timedelta(days=1)

    at = day_of(report["forecast"]["reaches_limit_at"])
    earliest, latest = (day_of(x) for x in report["forecast"]["interval"])
    return {**out, "forecast_day": at, "earliest_day": earliest, "latest_day": latest,
            "error_days": at - truth_day, "contains_truth": earliest <= truth_day <= latest}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--days", type=int, default=30)
    parser.add_argument("--minutes", type=float, default=3.0, help="length of each daily recording")
    parser.add_argument("--final", type=float, default=0.6, help="the leak on the last day, L/min at 1 MPa")
    parser.add_argument("--forecast-day", type=int, default=15)
    parser.add_argument("--bound", type=float, default=3.0, help="days the forecast may be off")
    parser.add_argument("--db", help="the rigs' database URL (default: SQLite in a temporary folder)")
    args = parser.parse_args(argv)
    from hydrofdi.rigs.store import RigStore

    story = Story(args.days, args.minutes, args.final, args.forecast_day)
    with tempfile.TemporaryDirectory() as folder:
        store = RigStore.open(args.db or f"sqlite:///{folder}/rigs.sqlite3", folder)
        try:
            numbers = run_story(store, story, Path(folder), progress=True)
        finally:
            store.close()
    passed = bool(numbers.get("contains_truth")) and abs(numbers.get("error_days", 1e9)) <= args.bound
    print(f"truth: the leak reaches 0.5 L/min on day {numbers['truth_day']:.2f}")
    print(f"trend on day {story.forecast_day}: {numbers['trend']['summary']}")
    if numbers["forecast"] is not None:
        print(f"forecast: day {numbers['forecast_day']:.2f} (between {numbers['earliest_day']:.2f} and "
              f"{numbers['latest_day']:.2f}), {numbers['error_days']:+.2f} days off; "
              f"{numbers['forecast']['summary']}")
    print(f"{'PASSED' if passed else 'FAILED'} (bound ±{args.bound:g} days, interval containing the truth); "
          f"{numbers['elapsed_s']:.0f} s")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
