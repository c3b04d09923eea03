"""A rig's stored baseline: a monitor started from it judges as one calibrated on the same
healthy data; a fault present from the first sample of an independent twin-plant recording
is found and sized against it; a baseline that does not fit says what differs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from eval_detection import within_tolerance  # noqa: E402  (the diagnosis study's size rule)
from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402
from hydrofdi.rigs.baseline import BaselineMismatch, check_fits, learn_baseline, start_monitor  # noqa: E402
from plant_twin import run_twin  # noqa: E402

LPM = 1 / 6e4 / 1e6  # m³/(s·Pa) of 1 L/min at 1 MPa
BATCH = 1000
NAME = "thesis-sim"


def _params():
    return preset(NAME)


@pytest.fixture(scope="module")
def healthy():
    samples, _ = run_twin(NAME, 20.0, seed=11)
    return samples


@pytest.fixture(scope="module")
def baseline(healthy):
    return json.loads(json.dumps(learn_baseline(healthy, _params())))  # as a database gives it back


def _events(monitor, samples):
    events = []
    for lo in range(0, len(samples["t"]), BATCH):
        events += monitor.process({k: v[lo:lo + BATCH] for k, v in samples.items()}).events
    monitor.diagnosis()
    return events


def _detections(monitor, events):
    return [(e["sample"], e["channel"], json.dumps(monitor.diagnoses.get(e["sample"]), sort_keys=True))
            for e in events if e["type"] == "fault-detected"]


def test_started_from_a_baseline_judges_as_calibrated_on_the_same_data(healthy, baseline):
    faulty, _ = run_twin(NAME, 30.0, seed=12, fault={"fault": "cross-port-leak", "value": 0.3 * LPM,
                                                     "onset_s": 10.0})
    calibrated = Monitor(_params())
    calibrated.calibrate_from(healthy)
    started = Monitor(_params())
    start_monitor(started, baseline)
    expected, got = _events(calibrated, faulty), _events(started, faulty)
    assert _detections(calibrated, expected), "the leak from 10 s is detected at all"
    assert _detections(started, got) == _detections(calibrated, expected)
    assert [e["type"] for e in got] == [e["type"] for e in expected]
    assert started.diagnoser.healthy.kappa == calibrated.diagnoser.healthy.kappa
    assert np.array_equal(started.diagnoser.healthy.whitening, calibrated.diagnoser.healthy.whitening)


def test_a_fault_from_the_first_sample_is_found_and_sized_against_the_baseline(baseline):
    size = 0.4 * LPM
    faulty, truth = run_twin(NAME, 20.0, seed=13, fault={"fault": "cross-port-leak", "value": size,
                                                         "onset_s": 0.0})
    started = Monitor(_params())
    start_monitor(started, baseline)
    detections = [e for e in _events(started, faulty) if e["type"] == "fault-detected"]
    assert detections, "a leak present from the first sample is detected"
    assert detections[0]["t_s"] < 5.0, "within seconds: no calibration window to wait for"
    diagnosis = started.diagnoses[detections[0]["sample"]]
    assert diagnosis["fault"] == "cross-port-leak"
    assert within_tolerance("cross-port-leak", "C_i", diagnosis["estimate"], truth["value"]), diagnosis
    low, high = diagnosis["interval"]
    assert low < diagnosis["estimate"] < high
    # The same recording with no baseline learns the leak as healthy: nothing to find.
    relearning = Monitor(_params())
    assert not [e for e in _events(relearning, faulty) if e["type"] == "fault-detected"]


def test_a_baseline_of_another_preset_or_sensor_set_is_a_clear_error(baseline, healthy):
    with pytest.raises(BaselineMismatch, match="preset thesis-sim.*thesis-rig"):
        start_monitor(Monitor(preset("thesis-rig")), baseline)
    with pytest.raises(BaselineMismatch, match="sample rate"):
        check_fits(baseline, _params().replace(sample_rate_hz=500.0))
    monitor = Monitor(_params())
    start_monitor(monitor, baseline)
    without_p_s = {k: v[:BATCH] for k, v in healthy.items() if k != "p_s"}
    stored, given = "t, u, x, v, p_a, p_b, p_s", "t, u, x, v, p_a, p_b"
    with pytest.raises(BaselineMismatch, match=f"channels {stored}, but .* has channels {given}:"):
        monitor.process(without_p_s)
    with pytest.raises(BaselineMismatch, match="channels"):
        check_fits(baseline, _params(), ("x", "p_a", "p_b"))


def test_an_uncommissioned_monitor_is_unchanged(healthy):
    # No baseline given: calibration on the stream's own first seconds, as before.
    monitor = Monitor(_params())
    _events(monitor, healthy)
    assert monitor.calibrations and next(iter(monitor.calibrations.values())).source == "data"


def test_the_valve_calibration_learned_is_kept_in_the_baseline():
    """A spool 1.5 times slower than the model's is learned on the healthy run; a monitor
    started from the stored baseline uses that valve, not the model's."""
    from plant_twin import HARDER

    params = preset("thesis-sim")
    healthy, _ = run_twin("thesis-sim", 20.0, seed=71, **HARDER)
    stored = json.loads(json.dumps(learn_baseline(healthy, params)))
    monitor = Monitor(params, "monitor", None)
    start_monitor(monitor, stored)
    learned = monitor.calibration.pending.balances.valve.spool_factor  # taken at the first batch
    assert learned == pytest.approx(1.5, rel=0.1), learned
