"""Live recordings: accepted samples round-trip through MCAP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydrofdi.io import open_recording
from hydrofdi.live.recorder import Recorder
from hydrofdi.model.params import preset


def test_round_trip(tmp_path: Path) -> None:
    recorder = Recorder.in_folder(tmp_path / "live", "rig", preset("thesis-rig"), "ingest")
    assert Path(recorder.path).parent == tmp_path / "live" and Path(recorder.path).name.startswith("rig-")
    for k in range(3):
        t = k + 0.005 * np.arange(100)
        recorder.write({"t": t, "u": np.full(100, 0.1), "x": 0.3 + 1e-4 * np.arange(100)})
    recorder.close()
    recorder.close()  # twice is harmless
    recording = open_recording(recorder.path)
    samples = recording.read_all()
    assert recording.preset == "thesis-rig" and not recording.warnings
    assert samples["t"].tolist() == pytest.approx([k + 0.005 * i for k in range(3) for i in range(100)])
    assert recording.metadata["source"] == "ingest"
