"""Shared fixtures for the MCAP tests: sample arrays and foreign-file writers."""

from __future__ import annotations


import numpy as np
import pytest

META = {"preset": "thesis-sim", "sample_rate_hz": "1000"}


def make_samples(n: int = 5000, seed: int = 1, fields=("t", "u", "x", "v", "p_a", "p_b", "p_s")):
    """Realistic-looking parallel arrays at 1 kHz, SI units."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    cols = {
        "t": t,
        "u": np.sin(2 * np.pi * 0.5 * t) + 0.01 * rng.normal(size=n),
        "x": 0.05 * np.sin(2 * np.pi * 0.5 * t),
        "v": 0.05 * np.pi * np.cos(2 * np.pi * 0.5 * t),
        "p_a": 2e6 + 1e5 * rng.normal(size=n),
        "p_b": 1.5e6 + 1e5 * rng.normal(size=n),
        "p_s": 7e6 + 1e3 * rng.normal(size=n),
    }
    return {k: cols[k] for k in fields}


@pytest.fixture
def samples():
    return make_samples()


@pytest.fixture
def meta():
    return dict(META)


@pytest.fixture
def hand_made():
    """Write a file record by record: hand_made(path, content) gives header, schema 1 and
    channel 1 on /rig/sample, then one chunk of ``content`` (records), DataEnd and magic."""
    from hydrofdi.io import records as rec

    def write(path, content: bytes, compression: str = "zstd"):
        schema = rec.schema(1, "hydrofdi.RigSample", "jsonschema", b'{"type": "object"}')
        channel = rec.channel(1, 1, "/rig/sample", "json")
        chunk = rec.chunk(0, 10**9, content, rec.compress(content, compression), compression)
        path.write_bytes(rec.MAGIC + rec.header("", "test") + schema + channel + chunk
                         + rec.record(rec.DATA_END, bytes(4)) + rec.MAGIC)
        return path

    return write


def message_record(channel_id: int, i: int) -> bytes:
    """A Message record of sample ``i`` (t = i ms) on ``channel_id``."""
    import json

    from hydrofdi.io import records as rec

    payload = json.dumps({"t": i / 1e3, "u": 1.0, "x": 2.0}).encode()
    return rec.MESSAGE_HEAD.pack(rec.MESSAGE, 22 + len(payload), channel_id, i, i * 10**6,
                                 i * 10**6) + payload


@pytest.fixture
def message():
    """message(channel_id, i): a Message record of sample i (see ``message_record``)."""
    return message_record
