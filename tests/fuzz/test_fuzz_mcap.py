"""Mutated MCAP bytes: every outcome is a read or a RecordingError with a message, never a
traceback, and the reader's promise holds (hardening issue, "Keep it so")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hydrofdi.errors import HydroFDIError
from hydrofdi.io import open_recording, write_recording


@pytest.fixture(scope="module")
def valid_bytes(tmp_path_factory) -> bytes:
    n = 300
    path = tmp_path_factory.mktemp("fuzz") / "valid.mcap"
    write_recording(path, {"t": np.arange(n) / 1000.0, "u": np.full(n, 0.1), "x": np.full(n, 0.3),
                           "p_a": np.full(n, 2e6)}, {"preset": "thesis-sim", "sample_rate_hz": "1000"},
                    chunk_size=2048)
    return path.read_bytes()


mutations = st.lists(st.tuples(st.sampled_from(["flip", "set", "cut", "insert", "delete"]),
                               st.integers(0, 1 << 20), st.integers(0, 255)), min_size=1, max_size=4)


def _mutate(data: bytes, steps) -> bytes:
    out = bytearray(data)
    for kind, where, value in steps:
        if not out:
            break
        i = where % len(out)
        if kind == "flip":
            out[i] ^= 1 << (value % 8)
        elif kind == "set":
            out[i] = value
        elif kind == "cut":
            del out[i:]
        elif kind == "insert":
            out[i:i] = bytes([value]) * (1 + value % 9)
        else:
            del out[i:i + 1 + value % 64]
    return bytes(out)


@given(mutations)
def test_mutated_files_read_or_fail_with_a_message(valid_bytes, tmp_path, steps):
    path = Path(tmp_path) / "mutant.mcap"
    path.write_bytes(_mutate(valid_bytes, steps))
    try:
        samples = open_recording(str(path)).read_all()
    except HydroFDIError as error:
        assert str(error)
        return
    t = samples.get("t", np.empty(0))
    assert np.all(np.diff(t) > 0) and np.isfinite(t).all()  # the contract holds for what was read
