"""Round trips through hydrofdi's writer and reader, and the fast path against the general one."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from hydrofdi.io import RecordingWriter, open_recording, read_faults, write_recording

FAULTS = [{"t": 1.0, "kind": "internal_leakage", "value": 1e-9},
          {"t": 3.5, "kind": "supply_pressure", "value": 5e6}]


def _equal(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        assert a[key].dtype == np.float64


@pytest.mark.parametrize("chunk_size", [1 << 20, 4096])
def test_round_trip_exact(tmp_path, samples, meta, chunk_size):
    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta, FAULTS, chunk_size=chunk_size)
    rec = open_recording(path)
    assert rec.metadata == meta and rec.preset == "thesis-sim"
    assert rec.channels == ["t", "u", "x", "v", "p_a", "p_b", "p_s"]
    assert rec.message_count == len(samples["t"])
    _equal(rec.read_all(), samples)  # float repr round trip: bit-exact
    assert rec.warnings == [] and not any(rec.dropped.values())
    assert rec.progress == 1.0
    assert read_faults(path) == FAULTS


def test_batches_cover_everything_in_order(tmp_path, samples, meta):
    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta, FAULTS, chunk_size=8192)
    rec = open_recording(path)
    seen, progress = [], []
    for batch in rec.iter_batches(batch_size=777):
        assert set(batch) == set(samples)  # faults never appear
        seen.append(batch)
        progress.append(rec.progress)
    assert all(len(b["t"]) == 777 for b in seen[:-1]) and 0 < len(seen[-1]["t"]) <= 777
    _equal({k: np.concatenate([b[k] for b in seen]) for k in samples}, samples)
    assert progress == sorted(progress) and 0 < progress[0] < 1


def test_fast_and_general_paths_agree(tmp_path, samples, meta):
    path = tmp_path / "run.mcap"
    samples["p_a"][10:20] = np.nan
    samples["t"][30] = samples["t"][29]
    write_recording(path, samples, meta, chunk_size=4096)
    fast, general = open_recording(path), open_recording(path, fast=False)
    _equal(fast.read_all(), general.read_all())
    assert fast.dropped == general.dropped == {"missing_field": 0, "nan": 10, "non_increasing_t": 1}


def test_fields_subset_and_metadata_fallback(tmp_path, raw_writer):
    msgs = [("/rig/sample", i * 10**6, {"t": i / 1000, "u": 0.5, "v": -0.1}) for i in range(50)]
    path = raw_writer(tmp_path / "plain.mcap", msgs)
    rec = open_recording(path, preset_fallback="thesis-rig")
    assert rec.channels == ["t", "u", "v"] and rec.metadata == {} and rec.preset == "thesis-rig"
    assert any("no preset" in w for w in rec.warnings)
    data = rec.read_all()
    np.testing.assert_array_equal(data["t"], np.arange(50) / 1000)


def test_crash_before_close_keeps_finished_chunks(tmp_path, samples, meta):
    path, copy = tmp_path / "live.mcap", tmp_path / "crashed.mcap"
    w = RecordingWriter(path, meta, chunk_size=64 * 1024)
    w.write_batch(samples)
    shutil.copy(path, copy)  # what is on disk when the process dies
    w.close()
    rec = open_recording(copy)
    data = rec.read_all()
    n = len(data["t"])
    assert 0.8 * len(samples["t"]) < n < len(samples["t"])
    _equal(data, {k: v[:n] for k, v in samples.items()})
    assert any("no summary or footer" in w for w in rec.warnings)
    assert rec.message_count is None


def test_many_reads_same_result(tmp_path, samples, meta):
    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta)
    rec = open_recording(path)
    _equal(rec.read_all(), rec.read_all())
