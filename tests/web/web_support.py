"""Constants shared by the browser tests' fixtures and tests."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = ROOT / "artifacts" / "screenshots"
STREAM = "demo-short"  # the live stream the test server starts (a short copy of demo.json)
