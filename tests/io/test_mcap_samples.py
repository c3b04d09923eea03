"""Samples that break the contract are counted and dropped (rig-data.md)."""

from __future__ import annotations

import numpy as np
import pytest

from hydrofdi.io import open_recording, write_recording


def test_nan_null_inf_and_non_increasing_t(tmp_path, raw_writer):
    rows = [{"t": i / 1000, "u": 1.0, "x": 0.1 * i} for i in range(20)]
    rows[3]["u"] = None
    rows[5]["x"] = float("nan")  # json.dumps writes the NaN literal
    rows[7]["x"] = float("inf")
    rows[9]["t"] = rows[8]["t"]  # repeated
    rows[12]["t"] = 0.001  # late
    del rows[15]["u"]  # missing field
    msgs = [("/rig/sample", i * 10**6, r) for i, r in enumerate(rows)]
    path = raw_writer(tmp_path / "bad.mcap", msgs)
    for fast in (True, False):
        rec = open_recording(path, fast=fast)
        data = rec.read_all()
        assert rec.dropped == {"missing_field": 1, "nan": 3, "non_increasing_t": 2}
        kept = [i for i in range(20) if i not in (3, 5, 7, 9, 12, 15)]
        np.testing.assert_array_equal(data["x"], [0.1 * i for i in kept])
        assert np.all(np.diff(data["t"]) > 0)
        (warning,) = [w for w in rec.warnings if w.startswith("dropped")]
        assert "dropped 6 of 20 samples" in warning and "2 with a t not after" in warning


def test_nan_from_own_writer_is_null_and_dropped(tmp_path, samples, meta):
    samples["v"][100:105] = np.nan
    samples["p_s"][200] = np.inf
    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta)
    rec = open_recording(path)
    assert len(rec.read_all()["t"]) == len(samples["t"]) - 6
    assert rec.dropped["nan"] == 6


def test_non_increasing_across_batches(tmp_path, samples, meta):
    samples["t"][5000 - 10:] -= 1.0  # the last 10 go back in time, across chunks and batches
    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta, chunk_size=4096)
    rec = open_recording(path)
    total = sum(len(b["t"]) for b in rec.iter_batches(batch_size=100))
    assert total == 4990 and rec.dropped["non_increasing_t"] == 10


@pytest.mark.parametrize("bad", [0, -1])
def test_batch_size_checked(tmp_path, samples, meta, bad):
    from hydrofdi.errors import ParameterError

    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta)
    with pytest.raises(ParameterError, match="batch_size"):
        next(open_recording(path).iter_batches(batch_size=bad))
