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


