"""The smallest case of each new condition of the diagnosis study (``bench/eval_variants.py``), pinned.

The monitor runs as in the study: ``Monitor(preset(name).replace(channels=...))``
fed in 1000-sample batches, calibrating on the run's first 10.5 s unless a
healthy run is given. Recordings from the independent twin (``bench/plant_twin.py``),
through a real rig's instruments (``bench/instruments.py``) where named. Cases
that fail on today's monitor are marked ``xfail(strict=True)`` with the reason
measured, so that the mark must go when the monitor learns to pass them.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from eval_variants import CONDITIONS, PRESETS, feed, learned_spool, named, run_condition  # noqa: E402
from instruments import RIG, record  # noqa: E402
from plant_twin import HARDER, run_twin  # noqa: E402

from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402

LPM = 1 / 6e4 / 1e6  # m³/(s·Pa) of 1 L/min at 1 MPa
AT_TWIN_RATE = replace(RIG, logger_hz=None)


def _alarms(name: str, samples: dict, spool_factor: float = 1.0, calibration: dict | None = None):
    params = preset(name)
    params = params.replace(channels=PRESETS[name], spool_time_constant_s=params.spool_time_constant_s * spool_factor)
    monitor = Monitor(params)
    if calibration is not None:
        monitor.calibrate_from(calibration)
    events = [e for e in feed(monitor, samples) if e["type"] == "fault-detected"]
    monitor.diagnosis()
    return monitor, events


def _first_diagnosis(monitor: Monitor, events: list[dict], onset_s: float):
    after = [e for e in events if e["t_s"] >= onset_s]
    if not after:
        return None, None
    return after[0]["t_s"] - onset_s, monitor.diagnoses.get(after[0]["sample"]) or after[0].get("diagnosis")


def _instrumented(name: str, duration_s: float, seed: int, fault: dict | None = None) -> dict:
    samples, truth = run_twin(name, duration_s, seed=seed, fault=fault)
    return {k: v for k, v in record(truth["sensed"], AT_TWIN_RATE, seed).items() if k in samples}


@pytest.mark.parametrize("name", list(PRESETS))
def test_healthy_run_through_real_instruments_stays_silent(name):
    """Lag, 12-bit pressures, mains 50/150/250 Hz, coloured noise and sampling jitter: a
    healthy minute and a half raises no alarm."""
    _, events = _alarms(name, _instrumented(name, 90.0, seed=1))
    assert events == []


@pytest.mark.parametrize("name, size_lpm", [("thesis-sim", 0.3), ("thesis-rig", 0.5)])
def test_leak_through_real_instruments_is_found_and_named(name, size_lpm):
    fault = {"fault": "cross-port-leak", "value": size_lpm * LPM, "onset_s": 15.0}
    _, truth = run_twin(name, 30.0, seed=1, fault=fault)
    monitor, events = _alarms(name, _instrumented(name, 30.0, 1, fault))
    delay, d = _first_diagnosis(monitor, events, 15.0)
    assert [e for e in events if e["t_s"] < 15.0] == []
    assert delay is not None and delay <= 10.0
    assert named(d, truth)


def test_small_leak_on_the_harder_plant_within_10_s():
    """Calibration learns the spool's time constant (1.5 times the model's), so the chamber
    balances fit as on the twin and a 0.15 L/min leak shows."""
    fault = {"fault": "cross-port-leak", "value": 0.15 * LPM, "onset_s": 15.0}
    samples, truth = run_twin("thesis-sim", 30.0, seed=1, fault=fault, **HARDER)
    monitor, events = _alarms("thesis-sim", samples)
    delay, d = _first_diagnosis(monitor, events, 15.0)
    assert delay is not None and delay <= 10.0 and named(d, truth)


def test_small_leak_on_the_harder_plant_is_found_once_the_spool_is_known():
    """The cause of the miss above: given the spool's true time constant, the same run finds
    the leak within 10 s and names it."""
    fault = {"fault": "cross-port-leak", "value": 0.15 * LPM, "onset_s": 15.0}
    samples, truth = run_twin("thesis-sim", 30.0, seed=1, fault=fault, **HARDER)
    monitor, events = _alarms("thesis-sim", samples, spool_factor=HARDER["spool_factor"])
    delay, d = _first_diagnosis(monitor, events, 15.0)
    assert delay is not None and delay <= 10.0 and named(d, truth)


@pytest.mark.parametrize("name", list(PRESETS))
def test_spool_time_constant_is_learned_from_the_calibration_seconds(name):
    """On the harder plant (τ 1.5 times the model's) calibration learns 1.5 within 10 %; on the
    twin (1.05 times) 1.0 within 10 %."""
    params = preset(name).replace(channels=PRESETS[name])
    harder, _ = run_twin(name, 12.0, seed=2, **HARDER)
    twin, _ = run_twin(name, 12.0, seed=2)
    assert learned_spool(params, harder) == pytest.approx(HARDER["spool_factor"], rel=0.1)
    assert learned_spool(params, twin) == pytest.approx(1.0, rel=0.1)


@pytest.mark.parametrize("key", ["load-step-800", "spring-and-force", "duty-change"])
def test_operating_changes_on_a_healthy_run_raise_no_fault(key):
    row = run_condition((key, "thesis-sim", 1))
    assert CONDITIONS[key][2] is None and row["alarms"] == []


def test_intermittent_pressure_bias_is_found_and_named():
    row = run_condition(("intermittent-p_a-bias", "thesis-sim", 1))
    assert row["early"] == 0 and row["delay_s"] is not None and row["delay_s"] <= 5.0
    assert row["named"] == [True]


def test_two_faults_at_once_are_both_named():
    row = run_condition(("leak+p_b-bias", "thesis-sim", 1))
    assert row["named"] == [True, True]


def test_fault_present_from_the_first_sample_found_with_a_healthy_calibration():
    fault = {"fault": "cross-port-leak", "value": 1 * LPM, "onset_s": 0.0}
    samples, truth = run_twin("thesis-sim", 15.0, seed=1, fault=fault)
    healthy, _ = run_twin("thesis-sim", 12.0, seed=1001)
    monitor, events = _alarms("thesis-sim", samples, calibration=healthy)
    delay, d = _first_diagnosis(monitor, events, 0.0)
    assert delay is not None and delay <= 10.0 and named(d, truth)
