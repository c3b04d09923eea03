"""Structural mutations of MCAP files: decode bombs, many channels and empty chunks, log
times at 2^63 and above. Each file is read or refused with a message, within a time bound
and without the process's peak memory growing past a bound (``tests/io/hostile_mcap.py``
writes the files; ``tests/io/test_mcap_bombs.py`` runs the largest of them as commands)."""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hydrofdi.errors import HydroFDIError
from hydrofdi.io import open_recording
from hydrofdi.io import records as rec

sys.path.insert(0, str(Path(__file__).parents[1] / "io"))
import hostile_mcap as hostile  # noqa: E402

TIME_BOUND_S = 30
GROWTH_BOUND_MB = 600  # peak resident memory a case may add (the files decompress to at most 40 MiB)
CASES = max(8, settings().max_examples // 50)  # each case writes and reads a file of up to 40 MiB


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _read_or_refuse(path: Path) -> dict[str, np.ndarray] | None:
    before, started = _peak_mb(), time.perf_counter()
    try:
        samples: dict[str, np.ndarray] | None = open_recording(str(path)).read_all()
    except HydroFDIError as error:
        assert str(error) and "\n" not in str(error).strip()
        samples = None
    assert time.perf_counter() - started < TIME_BOUND_S
    assert _peak_mb() - before < GROWTH_BOUND_MB
    return samples


@settings(max_examples=CASES)
@given(kind=st.sampled_from(["zeros", "plain", "nested"]), chunks=st.integers(1, 3),
       mib=st.floats(0.001, 40), compression=st.sampled_from(["zstd", "lz4"]))
def test_decode_bombs_are_read_or_refused_within_bounds(tmp_path_factory, kind, chunks, mib, compression):
    path = tmp_path_factory.mktemp("bomb") / "bomb.mcap"
    if kind == "zeros":
        hostile.zeros(path, chunks=chunks, mib=mib)
    elif kind == "plain":
        hostile.plain(path, mib=mib / chunks, compression=compression)
    else:
        hostile.nested(path, mib=min(mib, 16), depth=900)
    samples = _read_or_refuse(path)
    if samples is not None:
        assert len(samples["t"]) == 1  # every sample repeats t = 1.0: the first is kept


@settings(max_examples=CASES)
@given(channels=st.integers(1, 8192), empty=st.integers(0, 3000), first=st.booleans(), samples=st.booleans())
def test_many_channels_and_empty_chunks_read_within_bounds(tmp_path_factory, channels, empty, first, samples):
    path = tmp_path_factory.mktemp("many") / "many.mcap"
    hostile.many_channels(path, channels, empty, samples=500, sample_first=first, with_samples=samples)
    read = _read_or_refuse(path)
    assert (read is not None) == samples
    if read is not None:
        assert np.array_equal(read["t"], np.arange(500) / 1e3)


@given(st.lists(st.integers(2**63 - 2, 2**64 - 1), min_size=1, max_size=5), st.booleans())
def test_log_times_at_2_63_and_above_are_named(tmp_path_factory, logs, indexed):
    path = tmp_path_factory.mktemp("late") / "late.mcap"
    body = b"".join(rec.MESSAGE_HEAD.pack(rec.MESSAGE, 22 + len(p), 1, i, log, log) + p
                    for i, log in enumerate(logs) for p in [b'{"t": %d, "u": 0.1, "x": 0.3}' % i])
    index = b""
    if indexed:
        offsets, at = [], 0
        for i, log in enumerate(logs):
            offsets += [log, at]
            at += 31 + len(b'{"t": %d, "u": 0.1, "x": 0.3}' % i)
        index = rec.record(rec.MESSAGE_INDEX, np.array([1], "<u2").tobytes()
                           + np.array([16 * len(logs)], "<u4").tobytes() + np.array(offsets, "<u8").tobytes())
    chunk = rec.chunk(0, 0, body, rec.compress(body, "zstd"), "zstd")
    path.write_bytes(hostile._frame([chunk + index]))
    try:
        samples = open_recording(str(path), channel_map={"u": "/rig/sample.u", "x": "/rig/sample.x"}).read_all()
    except HydroFDIError as error:
        assert "2^63" in str(error) or "no readable" in str(error), str(error)
        assert any(log > 2**63 - 1 for log in logs)
        return
    assert all(log <= 2**63 - 1 for log in logs) and len(samples["t"]) == len(logs)
