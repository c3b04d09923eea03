"""``hydrofdi commission`` and ``hydrofdi analyze --rig`` as a user runs them: real processes,
real MCAP files of the twin plant, the real rigs' store in a SQLite file (``--db``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from hydrofdi.io import write_recording  # noqa: E402
from hydrofdi.io.recording_metadata import metadata_for  # noqa: E402
from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.rigs.store import RigStore  # noqa: E402
from plant_twin import run_twin  # noqa: E402

LPM = 1 / 6e4 / 1e6


def _write(path: Path, duration_s: float, seed: int, leak_lpm: float = 0.0) -> Path:
    fault = {"fault": "cross-port-leak", "value": leak_lpm * LPM, "onset_s": 0.0} if leak_lpm else None
    samples, _ = run_twin("thesis-sim", duration_s, seed=seed, fault=fault)
    write_recording(path, samples, metadata_for(preset("thesis-sim")))
    return path


def _hydrofdi(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hydrofdi.cli", *args], capture_output=True, text=True,
                          env={**os.environ}, timeout=300)


def test_commission_then_analyze_against_the_rig(tmp_path):
    db = f"sqlite:///{tmp_path}/rigs.sqlite3"
    healthy, leaking = _write(tmp_path / "healthy.mcap", 20.0, 41), _write(tmp_path / "leak.mcap", 70.0, 42, 0.3)
    done = _hydrofdi("commission", "rig-3", str(healthy), "--recorded-at", "2027-01-04T08:00:00Z", "--db", db)
    assert done.returncode == 0, done.stderr
    assert "commissioned rig-3 (thesis-sim" in done.stdout
    ran = _hydrofdi("analyze", str(leaking), "--rig", "rig-3", "--recorded-at", "2027-01-05T08:00:00Z",
                    "--db", db, "--json", "--quiet")
    assert ran.returncode == 0, ran.stderr
    result = json.loads(ran.stdout)
    assert result["commissioned"] and result["detections"][0]["t_s"] < 5.0
    assert result["detections"][0]["diagnosis"]["fault"] == "cross-port-leak"
    store = RigStore.open(db, tmp_path)
    try:
        points = store.health("rig-3", "C_i")["C_i"]
        assert points and points[0][0] >= datetime(2027, 1, 5, 8, tzinfo=UTC)
        assert store.baseline("rig-3")["preset"] == "thesis-sim"
    finally:
        store.close()
    other = _write(tmp_path / "rig.mcap", 3.0, 43)
    refused = _hydrofdi("analyze", str(other), "--rig", "rig-3", "--preset", "thesis-rig", "--db", db, "--quiet")
    assert refused.returncode == 2 and "preset thesis-sim" in refused.stderr and "thesis-rig" in refused.stderr


def test_batch_analyses_each_recording_as_the_rig_its_name_says(tmp_path):
    db = f"sqlite:///{tmp_path}/rigs.sqlite3"
    healthy = _write(tmp_path / "healthy.mcap", 20.0, 44)
    assert _hydrofdi("commission", "rig-5", str(healthy), "--db", db).returncode == 0
    days = tmp_path / "days"
    days.mkdir()
    for day, leak in ((1, 0.0), (2, 0.3)):
        _write(days / f"rig-5_day{day}.mcap", 15.0, 44 + day, leak)
    ran = _hydrofdi("batch", str(days), "--out-dir", str(tmp_path / "out"), "--workers", "1", "--quiet",
                    "--rig-from", r"(?P<rig>rig-\d+)_day", "--db", db)
    assert ran.returncode == 0, ran.stderr
    store = RigStore.open(db, tmp_path)
    try:
        analyses = [item for item in store.history("rig-5", None, None, 1, 100)["items"] if item["kind"] == "analysis"]
    finally:
        store.close()
    assert len(analyses) == 2, analyses
    day2 = json.loads((tmp_path / "out" / "rig-5_day2.json").read_text())
    assert day2["commissioned"] and day2["detections"][0]["diagnosis"]["fault"] == "cross-port-leak"
    refused = _hydrofdi("batch", str(days), "--out-dir", str(tmp_path / "out2"), "--quiet",
                        "--rig-from", r"(?P<rig>pump-\d+)", "--db", db)
    assert refused.returncode == 2 and "does not match" in refused.stderr, refused.stderr
