"""The diagnosis's 95 % intervals hold the truth, on a plant that is not the monitor's.

A seeded Monte Carlo over 56 recordings of the independent twin plant
(``bench/plant_twin.py``: closed loop, friction and bulk modulus off the model, Coulomb
friction, load, valve asymmetry, pump ripple, noise, encoder), the 200 Hz rig preset,
each with one fault of a random class and size (seeds 101-156, none of the study's),
12 s calibrated, the fault at 12 s, 6 s after it. Of the faults whose class, sensor and
parameter the diagnosis names, at least 90 % must have the faulty value inside the
interval (before the model's error was counted, about 60 % did on the study's runs).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402
from plant_twin import run_twin  # noqa: E402

ONSET_S, AFTER_S, BATCH, RUNS = 12.0, 6.0, 1000, 56
LPM = 1 / 6e4 / 1e6  # m³/(s·Pa) of 1 L/min at 1 MPa
CHANNELS = ("u", "x", "p_a", "p_b", "p_s")
# (fault, sensor, parameter, low, high): sizes drawn uniformly between, as plant_twin takes them
CLASSES = [
    ("supply-pressure", None, None, 0.8, 0.95),
    ("cross-port-leak", None, None, 0.5 * LPM, 2 * LPM),
    ("external-leak", None, None, 0.5 * LPM, 2 * LPM),
    ("bulk-modulus", None, None, 0.1, 0.5),
    ("position-sensor", "x", "gain", 1.03, 1.2),
    ("pressure-sensor", "p_a", "gain", 1.03, 1.2),
    ("pressure-sensor", "p_b", "bias", 1e5, 5e5),
]


def _one(seed: int) -> tuple[str, bool] | None:
    """(class, truth inside the interval) of one run; None where the diagnosis named another."""
    rng = np.random.default_rng(seed)
    fault, sensor, parameter, low, high = CLASSES[seed % len(CLASSES)]
    spec = {"fault": fault, "value": float(rng.uniform(low, high)), "onset_s": ONSET_S}
    if sensor:
        spec.update(sensor=sensor, parameter=parameter)
    samples, truth = run_twin("thesis-rig", ONSET_S + AFTER_S, seed=seed, fault=spec)
    monitor = Monitor(preset("thesis-rig").replace(channels=CHANNELS), calibration_s=11.0)
    events = []
    for lo in range(0, len(samples["t"]), BATCH):
        events += monitor.process({k: v[lo:lo + BATCH] for k, v in samples.items()}).events
    after = [e for e in events if e["type"] == "fault-detected" and e["t_s"] >= ONSET_S]
    if not after:
        return None
    monitor.diagnosis()
    d = monitor.diagnoses.get(after[0]["sample"]) or after[0]["diagnosis"]
    if (d["fault"], d["sensor"]) != (fault, sensor) or (parameter and d["parameter"] != parameter):
        return None
    low_s, high_s = sorted(d["interval"])
    return fault, bool(low_s <= truth["value"] <= high_s)


def test_the_95_percent_intervals_hold_the_truth_of_nine_in_ten_faults():
    results = [r for r in (_one(seed) for seed in range(101, 101 + RUNS)) if r is not None]
    assert len(results) >= 45, f"only {len(results)} of {RUNS} runs classed right"
    held = [ok for _, ok in results]
    missed = sorted({name for name, ok in results if not ok})
    assert np.mean(held) >= 0.9, f"{sum(held)} of {len(held)} intervals hold the truth; missed: {missed}"
