"""The study's model of a real rig's instruments (``bench/instruments.py``) against theory,
and the twin's new conditions (``bench/plant_twin.py``) against their own definitions.

Each instrument effect is checked on its own against an independent derivation:
a first-order lag's step response 1 − e^(−t/τ), the converter's step, the mains
lines in the spectrum, the coloured noise's variance and lag-1 correlation
(AR(1) theory, Monte Carlo), the logger's jitter. The twin keeps its default
recordings sample for sample; its load steps, intermittent and double faults act
where they are defined to.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from instruments import RIG, Instruments, ar1, lag, quantise, record, scaled  # noqa: E402
from plant_twin import HARDER, run_twin  # noqa: E402

QUIET = Instruments(logger_hz=None, jitter_s=0.0, lag_s={}, bits={k: 53 for k in RIG.bits}, mains={},
                    white={}, coloured={})


def _sensed(n: int = 20000, rate_hz: float = 1000.0, value: float = 5e6) -> dict[str, np.ndarray]:
    t = np.arange(n) / rate_hz
    return {"t": t, "u": np.zeros(n), "p_a": np.full(n, value)}


def test_lag_step_response_is_first_order():
    dt, tau = 1e-4, 2e-3
    step = np.r_[np.zeros(10), np.ones(400)]
    out = lag(step, dt, tau)
    k = np.arange(1, 401)
    assert np.allclose(out[10:], 1 - np.exp(-k * dt / tau), atol=1e-12)


def test_quantisation_step_of_a_12_bit_converter_over_25_mpa():
    step = 25e6 / 4095
    values = np.linspace(1e6, 2e6, 1001)
    q = quantise(values, (0.0, 25e6), 12)
    assert np.all(np.abs(q - values) <= step / 2 + 1e-6)
    assert len(np.unique(np.round(np.diff(np.unique(q)), 3))) == 1
    assert np.unique(q).size == pytest.approx(1e6 / step, abs=2)


def test_mains_lines_at_50_150_250_hz():
    sensed = _sensed(n=10000)
    out = record(sensed, replace(QUIET, mains={"p_a": 5e3}), seed=3)
    spectrum = np.abs(np.fft.rfft(out["p_a"] - out["p_a"].mean())) * 2 / len(out["p_a"])
    freqs = np.fft.rfftfreq(len(out["p_a"]), 1e-3)
    for harmonic in (1, 3, 5):
        line = spectrum[np.argmin(np.abs(freqs - 50.0 * harmonic))]
        assert line == pytest.approx(5e3 / harmonic, rel=1e-6)
    others = spectrum[(np.abs(freqs[:, None] - 50.0 * np.array([1, 3, 5])) > 1.0).all(axis=1)]
    assert others.max() < 1e-6


def test_coloured_noise_has_the_ar1_variance_and_correlation():
    """Monte Carlo: 200 series of 2000 samples; the pooled variance and lag-1
    correlation against σ² and the pole (AR(1) theory)."""
    rng = np.random.default_rng(5)
    sigma, pole = 1e4, np.exp(-2 * np.pi * 1.0 / 100.0)
    series = np.array([ar1(2000, sigma, pole, rng) for _ in range(200)])
    assert series.var() == pytest.approx(sigma ** 2, rel=0.05)
    rho = np.mean(series[:, 1:] * series[:, :-1]) / np.mean(series ** 2)
    assert rho == pytest.approx(pole, abs=0.01)


def test_logger_samples_at_its_rate_with_the_stated_jitter():
    sensed = _sensed(n=60000)
    out = record(sensed, replace(QUIET, logger_hz=100.0, jitter_s=0.3e-3), seed=2)
    assert len(out["t"]) == pytest.approx(6000, abs=1)
    assert np.all(np.diff(out["t"]) >= 0)
    deviation = out["t"] - np.round(out["t"] * 100.0) / 100.0
    assert deviation.std() == pytest.approx(0.3e-3, rel=0.15)


def test_noise_scaled_twice_doubles_both_noises():
    twice = scaled(RIG, 2.0)
    assert twice.white["p_a"] == 2 * RIG.white["p_a"] and twice.coloured["x"] == 2 * RIG.coloured["x"]
    sensed = _sensed(n=50000)
    one = record(sensed, replace(QUIET, white=RIG.white), seed=4)["p_a"]
    two = record(sensed, replace(QUIET, white=scaled(RIG, 2.0).white), seed=4)["p_a"]
    assert (two - 5e6).std() == pytest.approx(2 * (one - 5e6).std(), rel=1e-9)


def test_twin_default_recording_is_unchanged_by_the_new_options():
    """The new options at their defaults leave the twin's recording as it was: sensed
    signals plus the twin's noise reproduce the measured pressures."""
    samples, truth = run_twin("thesis-rig", 3.0, seed=2)
    again, _ = run_twin("thesis-rig", 3.0, seed=2, load_steps=(), controller="p", dead_band_v=0.0)
    for k in samples:
        assert np.array_equal(samples[k], again[k])
    noise = samples["p_a"] - truth["sensed"]["p_a"]
    assert noise.std() == pytest.approx(2e4, rel=0.1)


def test_load_step_moves_the_chamber_pressures_by_its_force():
    """A 2000 N step on a still piston: the pressures' force A_a p_a − A_b p_b takes it up."""
    from hydrofdi.model.params import preset
    p = preset("thesis-sim")
    base, _ = run_twin("thesis-sim", 8.0, seed=1)
    stepped, _ = run_twin("thesis-sim", 8.0, seed=1, load_steps=((4.0, 2000.0),))
    force = lambda s: p.area_a_m2 * s["p_a"] - p.area_b_m2 * s["p_b"]  # noqa: E731
    late = slice(6000, 8000)
    assert np.mean(force(stepped)[late] - force(base)[late]) == pytest.approx(2000.0, rel=0.15)
    assert np.array_equal(base["p_a"][:4000], stepped["p_a"][:4000])


def test_intermittent_fault_acts_only_in_its_bursts():
    fault = {"fault": "pressure-sensor", "sensor": "p_a", "parameter": "bias", "value": 3e5, "onset_s": 2.0,
             "on_s": 1.0, "off_s": 2.0}
    _, truth = run_twin("thesis-sim", 9.0, seed=1, fault=fault)
    _, clean = run_twin("thesis-sim", 9.0, seed=1)
    shift = truth["sensed"]["p_a"] - clean["sensed"]["p_a"]
    t = truth["sensed"]["t"]
    on = (t >= 2.0) & (np.mod(t - 2.0, 3.0) < 1.0)
    assert np.allclose(shift[on], 3e5) and np.allclose(shift[~on], 0.0)


def test_two_faults_at_once_both_act_and_both_are_in_the_truth():
    faults = [{"fault": "cross-port-leak", "value": 2.5e-12, "onset_s": 1.0},
              {"fault": "pressure-sensor", "sensor": "p_b", "parameter": "bias", "value": 2e5, "onset_s": 1.0}]
    samples, truth = run_twin("thesis-sim", 3.0, seed=1, fault=faults)
    assert truth["fault"] == "cross-port-leak" and truth["value"] == 2.5e-12
    assert [o["sensor"] for o in truth["others"]] == ["p_b"]
    _, leak_only = run_twin("thesis-sim", 3.0, seed=1, fault=faults[:1])
    shift = truth["sensed"]["p_b"] - leak_only["sensed"]["p_b"]
    assert np.allclose(shift[1000:], 2e5) and np.allclose(shift[:1000], 0.0)  # the control loop reads x only
    assert np.array_equal(truth["sensed"]["p_a"], leak_only["sensed"]["p_a"])
    _, healthy = run_twin("thesis-sim", 3.0, seed=1)
    assert not np.allclose(leak_only["sensed"]["p_a"][1500:], healthy["sensed"]["p_a"][1500:])
    assert len(samples["t"]) == 3000


def test_harder_plant_runs_inside_the_stroke_under_pi_control():
    samples, _ = run_twin("thesis-sim", 20.0, seed=3, controller="pi-ff", dead_band_v=0.2, **HARDER)
    assert 0.05 < samples["x"].min() and samples["x"].max() < 0.95
    assert np.abs(samples["u"]).max() <= 10.0
