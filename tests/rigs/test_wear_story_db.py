"""The short wear story (``test_wear_story.py``) on the real rigs' store: SQLite and a real
PostgreSQL (the ``database_url`` fixture of the rig tests), the same bound."""

from __future__ import annotations

import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from hydrofdi.rigs.store import RigStore  # noqa: E402

from wear_story import Story, run_story  # noqa: E402

LPM = 1 / 6e4 / 1e6


def test_the_wear_story_forecast_holds_on_the_database(database_url, tmp_path):
    store = RigStore.open(database_url, tmp_path)
    try:
        numbers = run_story(store, Story(days=10, minutes=1.0, final_lpm=0.6, forecast_day=5), tmp_path)
    finally:
        store.close()
    assert numbers["forecast"] is not None and numbers["trend"]["state"] == "rising"
    assert abs(numbers["error_days"]) <= 1.0, numbers
    assert numbers["contains_truth"], numbers
