"""Operating changes are no faults: a load step and a duty change stay silent, a bias is still found.

Recordings from the independent plant of ``bench/plant_twin.py`` (not the
monitor's model), seed 1, its operating change at 30 s, after the monitor's
10.5 s calibration (a fault at 15 s, the diagnosis study's onset). A step of
the external load of +800 N or −300 N raises no ``fault-detected`` and comes as one ``operating-change`` event
within 2 s, its force within 5 % of the step; another duty cycle (the swing
×1.5, or twice as fast, blended in over 2 s) raises nothing; a 0.1 MPa bias of
a chamber-pressure sensor, which moves the force balance as a load does, is
still detected within 5 s and diagnosed as that bias, with no operating change.
Sensor noise twice the calibration's raises nothing: :class:`NoiseLevel`
follows the residuals' spread (checked on Gaussian residuals against the
ratio of variances, 4, and against a step, which is no spread).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402
from hydrofdi.monitor.noise_level import LEAST_RISE, REFERENCE_WINDOWS, NoiseLevel  # noqa: E402
from hydrofdi.monitor.operating import OPERATING_CHANGE  # noqa: E402
from plant_twin import run_twin  # noqa: E402

AT_S, FAULT_AT_S, DURATION_S, BATCH, SEED = 30.0, 15.0, 45.0, 1000, 1
CHANNELS = {"thesis-sim": ("u", "x", "v", "p_a", "p_b", "p_s"), "thesis-rig": ("u", "x", "p_a", "p_b", "p_s")}


def _events(name: str, change: dict | None = None, fault: dict | None = None) -> list[dict]:
    samples, _ = run_twin(name, DURATION_S, seed=SEED, change=change, fault=fault)
    monitor = Monitor(preset(name).replace(channels=CHANNELS[name]))
    events = []
    for lo in range(0, len(samples["t"]), BATCH):
        events += monitor.process({k: v[lo:lo + BATCH] for k, v in samples.items()}).events
    return events


@pytest.mark.parametrize("name", list(CHANNELS))
@pytest.mark.parametrize("step_n", [800.0, -300.0])
def test_load_step_is_an_operating_change_not_a_fault(name, step_n):
    events = _events(name, change={"onset_s": AT_S, "load_n": step_n})
    assert not [e for e in events if e["type"] == "fault-detected"]
    changes = [e for e in events if e["type"] == OPERATING_CHANGE]
    assert len(changes) == 1, changes
    change = changes[0]
    assert AT_S <= change["t_s"] <= AT_S + 2.0
    assert change["force_n"] == pytest.approx(step_n, rel=0.05)
    low, high = change["interval_n"]
    assert low < change["force_n"] < high
    assert isinstance(change["sample"], int) and change["summary"].startswith("the external load")


@pytest.mark.parametrize("name", list(CHANNELS))
@pytest.mark.parametrize("duty", [{"amplitude": 1.5}, {"frequency": 2.0}])
def test_duty_change_stays_silent(name, duty):
    events = _events(name, change={"onset_s": AT_S, **duty})
    assert not [e for e in events if e["type"] in ("fault-detected", OPERATING_CHANGE)]


@pytest.mark.parametrize("name", list(CHANNELS))
@pytest.mark.parametrize("sensor", ["p_a", "p_b"])
def test_pressure_bias_is_still_found(name, sensor):
    fault = {"fault": "pressure-sensor", "sensor": sensor, "parameter": "bias", "value": 1e5,
             "onset_s": FAULT_AT_S}
    events = _events(name, fault=fault)
    detected = [e for e in events if e["type"] == "fault-detected"]
    assert detected and FAULT_AT_S <= detected[0]["t_s"] <= FAULT_AT_S + 5.0
    d = detected[0]["diagnosis"]
    assert (d["fault"], d["sensor"], d["parameter"]) == ("pressure-sensor", sensor, "bias")
    assert np.isclose(d["estimate"], 1e5, rtol=0.3)
    assert not [e for e in events if e["type"] == OPERATING_CHANGE and e["t_s"] <= detected[0]["t_s"]]


@pytest.mark.parametrize("name", list(CHANNELS))
def test_twice_the_sensor_noise_stays_silent(name):
    events = _events(name, change={"onset_s": AT_S, "noise": 2.0})
    assert not [e for e in events if e["type"] == "fault-detected"]


def test_noise_level_follows_the_spread_not_a_step():
    rng = np.random.default_rng(7)
    calm = rng.normal(size=(REFERENCE_WINDOWS + 1, 3))
    level = NoiseLevel()
    assert level.factor(calm) == 1.0 and level.reference is not None
    step = rng.normal(size=(200, 3)) + np.where(np.arange(200) >= 20, 5.0, 0.0)[:, None]
    assert level.factor(step) == 1.0  # a bias appearing is one large difference, not spread
    # twice the spread: variance x4 in every balance; each factor a ratio of two medians of
    # 100 squared differences, so 40 runs are judged by their median factor (within 10 %)
    factors = []
    for _ in range(40):
        level = NoiseLevel()
        level.factor(rng.normal(size=(REFERENCE_WINDOWS + 1, 3)))
        factors.append(level.factor(2.0 * rng.normal(size=(200, 3))))
    assert min(factors) > LEAST_RISE
    assert np.median(factors) == pytest.approx(4.0, rel=0.1)
