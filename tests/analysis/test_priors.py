"""Priors of short recordings: at least as noisy as the recording (hardening issue)."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_analyze import cli

from hydrofdi.analysis.priors import encoder_resolution, prior_params, sensor_noise
from hydrofdi.io import open_recording, write_recording
from hydrofdi.model.params import preset
from hydrofdi.model.scenarios import load_scenario
from hydrofdi.model.simulate import simulate

FIG_8_7 = str(Path(__file__).resolve().parents[2] / "recordings" / "examples" / "fig8.7.mcap")


def test_sensor_noise_is_measured_on_a_moving_signal():
    rng = np.random.default_rng(3)
    t = np.arange(20_000) / 1000.0
    samples = {"v": 0.2 * np.sin(2 * np.pi * 0.5 * t) + rng.normal(0, 0.002, len(t)),
               "p_a": 5e6 + 1e6 * np.sin(t) + rng.normal(0, 2e4, len(t)),
               "u": np.where(np.sin(t) > 0, 0.3, -0.3)}  # a square command: no noise
    noise = sensor_noise(samples)
    assert noise["v"] == pytest.approx(0.002, rel=0.05)
    assert noise["p_a"] == pytest.approx(2e4, rel=0.05)
    assert "u" not in noise
    raised = prior_params(preset("thesis-sim"), noise)
    assert raised.noise_v_m_s == noise["v"] and raised.noise_p_pa == noise["p_a"]


def test_an_encoder_grid_is_recognised():
    x = np.round(np.linspace(0.3, 0.32, 2000) / 6.6e-5) * 6.6e-5
    assert encoder_resolution(x) == pytest.approx(6.6e-5, rel=1e-6)
    assert encoder_resolution(np.linspace(0.3, 0.32, 2000) ** 2) == 0.0


def test_a_short_noisy_recording_without_noise_metadata_stays_normal(tmp_path):
    """The reproducer: 8 s of the demo, recorded with only preset and rate, was a FAULT at 0.7 s."""
    sc = load_scenario("demo")
    run = simulate(sc.params, sc.command, [], 8.0, seed=sc.seed).samples()
    path = tmp_path / "demo8.mcap"
    write_recording(path, run, {"preset": "thesis-sim", "sample_rate_hz": "1000"})
    result = json.loads(cli("analyze", str(path), "--json").stdout)
    assert result["detections"] == []
    prior = [w for w in result["warnings"] if "simulated healthy run" in w]
    assert len(prior) == 1 and "the recording's own" in prior[0]
    assert not any("noise-free" in w for w in result["warnings"])


def test_a_noise_free_recording_gets_a_noise_free_prior_and_says_so_once():
    from hydrofdi.analysis import analyze_file

    result = analyze_file(FIG_8_7).result
    prior = [w for w in result["warnings"] if "simulated healthy run" in w]
    assert len(prior) == 1 and "noise-free like the recording" in prior[0]
    assert open_recording(FIG_8_7).read_all()["t"].size == result["samples"]
