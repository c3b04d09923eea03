"""Shared fixtures for the MCAP tests: sample arrays and foreign-file writers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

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
def raw_writer():
    """Write a file with the plain mcap Writer: raw(path, [(topic, log_ns, obj_or_bytes)], ...)."""

    def write(path, messages, *, chunk_size=1 << 20, encoding="json", profile="",
              compression=CompressionType.ZSTD, metadata=None, finish=True):
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=chunk_size, compression=compression)
            w.start(profile=profile)
            if metadata is not None:
                w.add_metadata("hydrofdi.rig", metadata)
            ids = {}
            for topic, log_ns, obj in messages:
                if topic not in ids:
                    sid = w.register_schema(topic.strip("/") + ".Schema",
                                            "jsonschema" if encoding == "json" else "ros2msg",
                                            b'{"type": "object"}')
                    ids[topic] = w.register_channel(topic, encoding, sid)
                data = obj if isinstance(obj, bytes) else json.dumps(obj).encode()
                w.add_message(ids[topic], log_time=log_ns, data=data, publish_time=log_ns)
            if finish:
                w.finish()
            else:
                w.flush()  # chunks written, but no DataEnd, summary or footer
        return path

    return write
