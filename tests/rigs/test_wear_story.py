"""The wear story (``bench/wear_story.py``) on a shorter scale: 10 daily one-minute twin-plant
recordings against a commissioned rig, the cross-port leak growing from 0 to 0.6 L/min;
the forecast made on day 5 of the day it reaches 0.5 L/min (8.33e-12 m³/(s·Pa)) is within
±1 day of the truth (the full story's ±3 days of 30, to scale) and its interval holds it."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from rigstore_stand_in import StandInRigStore  # noqa: E402
from wear_story import Story, run_story  # noqa: E402

LPM = 1 / 6e4 / 1e6


def test_the_forecast_made_half_way_finds_the_day_the_leak_reaches_its_limit(tmp_path):
    story = Story(days=10, minutes=1.0, final_lpm=0.6, forecast_day=5)
    numbers = run_story(StandInRigStore(), story, tmp_path)
    assert abs(numbers["truth_day"] - 25 / 3) < 1e-9  # 0.5 of 0.6 L/min over 10 days
    assert numbers["trend"]["state"] == "rising"
    low, high = numbers["trend"]["interval"]
    assert low < 0.06 * LPM < high  # the true rate, 0.06 L/min a day
    assert numbers["forecast"] is not None
    assert abs(numbers["error_days"]) <= 1.0, numbers
    assert numbers["contains_truth"], numbers
    assert numbers["earliest_day"] > story.forecast_day  # a date ahead, not the past
