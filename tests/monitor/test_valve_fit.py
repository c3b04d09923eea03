"""The valve calibration learns: the spool's time constant and a dead band (monitor/valve_fit.py).

The spool positions are checked against the closed form of eq. 6.9 for a held
command; the learned values against plants whose valve is known: the model's own
simulator with a slower spool, and the independent twin (``bench/plant_twin.py``)
with a dead band. What is learned is what the calibration summary reports, and a
monitor calibrated on a healthy recording uses the same valve.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from hydrofdi.model.commands import parse_command
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.monitor.valve_fit import CalibrationRecord, Valve, spool_positions_with

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from eval_variants import PRESETS, feed  # noqa: E402
from plant_twin import HARDER, run_twin  # noqa: E402

NOISY = dict(noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)


def _calibrated(params, samples: dict[str, np.ndarray]) -> Monitor:
    monitor = Monitor(params)
    feed(monitor, {k: v[samples["t"] < samples["t"][0] + 12.0] for k, v in samples.items()})
    assert monitor.diagnoser is not None and monitor.diagnoser.healthy is not None
    return monitor


def test_spool_positions_follow_the_closed_form_of_a_held_command():
    """τ ẋ_sp = k_sp·u_eff − x_sp from rest, u held at 2 V: x_sp(t) = k_sp·(2 − d)·(1 − e^(−t/τ));
    a command inside the dead band leaves the spool shut."""
    params = preset("thesis-sim")
    valve = Valve(spool_factor=1.5, dead_band_v=0.2)
    t = np.arange(400) * params.sample_period_s
    tau = 1.5 * params.spool_time_constant_s
    expected = params.spool_gain_m_v * 1.8 * (1 - np.exp(-t / tau))
    assert spool_positions_with(np.full(400, 2.0), params, valve, 0.0) == pytest.approx(expected, rel=1e-9)
    assert spool_positions_with(np.full(400, -0.15), params, valve, 0.0).tolist() == [0.0] * 400


@pytest.mark.parametrize("name", ["thesis-sim", "thesis-rig"])
@pytest.mark.parametrize("factor", [1.0, 1.5])
def test_spool_time_constant_learned_on_the_model_plant(name, factor):
    """The model's own simulator with its spool ``factor`` times slower than the monitor's model:
    calibration learns the factor within 10 %, and warns only where it is not the model's."""
    monitor_params = preset(name, **NOISY)
    plant = monitor_params.replace(spool_time_constant_s=monitor_params.spool_time_constant_s * factor)
    samples = simulate(plant, parse_command("sine:0.12:0.37"), [], 14.0, seed=3).samples()
    monitor = _calibrated(monitor_params, samples)
    valve = monitor.diagnoser.healthy.valve
    assert valve.spool_factor == pytest.approx(factor, rel=0.1)
    assert valve.dead_band_v == 0.0
    warned = [w for w in monitor.warnings if "the valve is not the model's" in w]
    assert len(warned) == (factor != 1.0)


def test_dead_band_learned_on_the_twin_and_reported():
    """The independent twin with a 0.2 V dead band: calibration learns 0.2 V (within one step of
    its grid) and the spool within 10 % of the twin's (1.05 times the model's); the calibration
    summary and the warnings say so."""
    name = "thesis-sim"
    samples, _ = run_twin(name, 12.0, seed=2, dead_band_v=0.2)
    params = preset(name).replace(channels=PRESETS[name])
    monitor = _calibrated(params, samples)
    valve = monitor.diagnoser.healthy.valve
    assert valve.dead_band_v == pytest.approx(0.2, abs=0.05)
    assert valve.spool_factor == pytest.approx(1.05, rel=0.1)
    assert valve.misfit_m3_s < 0.1 * valve.model_misfit_m3_s
    summary = monitor.calibration_summary()["valve"]
    assert summary["dead_band_v"] == valve.dead_band_v
    assert summary["spool_time_constant_s"] == pytest.approx(params.spool_time_constant_s * valve.spool_factor)
    assert any(f"dead band of {valve.dead_band_v:.2f} V" in w for w in monitor.warnings)


def test_a_healthy_recording_s_valve_is_the_one_used():
    """A monitor calibrated on a healthy recording of the harder plant (spool 1.5 times slower)
    learns its valve there and judges with it: a 0.15 L/min leak present from the first sample
    is found within 10 s."""
    name = "thesis-sim"
    params = preset(name).replace(channels=PRESETS[name])
    healthy, _ = run_twin(name, 12.0, seed=1001, **HARDER)
    fault = {"fault": "cross-port-leak", "value": 0.15 / 6e4 / 1e6, "onset_s": 0.0}
    samples, _ = run_twin(name, 15.0, seed=1, fault=fault, **HARDER)
    monitor = Monitor(params)
    monitor.calibrate_from(healthy)
    valve = monitor.diagnoser.healthy.valve
    assert valve.spool_factor == pytest.approx(HARDER["spool_factor"], rel=0.1)
    assert monitor.calibration_summary()["valve"]["spool_factor"] == valve.spool_factor
    alarms = [e for e in feed(monitor, samples) if e["type"] == "fault-detected"]
    assert alarms and alarms[0]["t_s"] <= 10.0
    monitor.diagnosis()
    d = monitor.diagnoses.get(alarms[0]["sample"]) or alarms[0].get("diagnosis")
    assert d["fault"] == "cross-port-leak"


def test_a_window_that_never_closes_keeps_one_cut_without_calibration_windows():
    """Cuts with no window inside the calibration window are not piled up."""
    params = preset("thesis-sim")
    record = CalibrationRecord(params, 100, ("A", "B"))
    s = {"t": np.linspace(0.0, 0.1, 101)}
    for _ in range(50):
        record.keep(s, np.zeros(101), np.zeros(101), np.zeros(1, bool), restarted=False)
    assert len(record.chunks) == 1 and record.chunks[0].restarted
    record.keep(s, np.zeros(101), np.zeros(101), np.ones(1, bool), restarted=False)
    assert len(record.chunks) == 2 and record.windows == 1
