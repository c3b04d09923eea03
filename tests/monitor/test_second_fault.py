"""More than one fault: the second is named once the first is accounted for, and none is invented.

``accounted`` (the evidence left beside a first hypothesis) is checked against
an independent least-squares fit of two signatures. On recordings of the
independent plant of ``bench/plant_twin.py`` (seed 1, faults at 15 s, 15 s
after), a cross-port leak of 0.15 L/min at 1 MPa together with a 0.2 MPa bias
of the p_b sensor is diagnosed as the bias, with the leak in ``others``
(within a factor 1.5 of its size), the summary names both and no load change
is reported while the fault is under way; the smallest
single faults of a few classes, and the healthy run, gain no ``others``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.findings import diagnose  # noqa: E402
from hydrofdi.monitor.hypotheses import accounted  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402
from plant_twin import run_twin  # noqa: E402

ONSET_S, DURATION_S, BATCH, SEED = 15.0, 30.0, 1000, 1
LPM = 1 / 6e4 / 1e6  # m³/(s·Pa) of 1 L/min at 1 MPa
CHANNELS = {"thesis-sim": ("u", "x", "v", "p_a", "p_b", "p_s"), "thesis-rig": ("u", "x", "p_a", "p_b", "p_s")}
KEYS = {"fault", "sensor", "parameter", "estimate", "unit", "interval", "summary"}


def test_accounted_is_the_second_signature_fitted_beside_the_first():
    rng = np.random.default_rng(3)
    j = rng.normal(size=(200, 3))  # three signatures over 200 residuals
    r = j @ np.array([2.0, -0.7, 0.0]) + rng.normal(size=200)
    a, gram = accounted(j.T @ r, j.T @ j, 0)
    both, *_ = np.linalg.lstsq(j[:, :2], r, rcond=None)  # the first two fitted together
    assert a[1] / gram[1, 1] == pytest.approx(both[1], rel=1e-9)
    assert a[0] == 0.0 and not gram[0].any() and not gram[:, 0].any()


def _diagnosis(name: str, fault, events_out: list | None = None) -> dict | None:
    samples, _ = run_twin(name, DURATION_S, seed=SEED, fault=fault)
    monitor = Monitor(preset(name).replace(channels=CHANNELS[name]))
    events = []
    for lo in range(0, len(samples["t"]), BATCH):
        events += monitor.process({k: v[lo:lo + BATCH] for k, v in samples.items()}).events
    if events_out is not None:
        events_out += events
    detected = [e for e in events if e["type"] == "fault-detected"]
    if not detected:
        return None
    monitor.diagnosis()
    return monitor.diagnoses[detected[0]["sample"]]


@pytest.mark.parametrize("name", list(CHANNELS))
def test_leak_beside_a_pressure_bias_names_both(name):
    faults = [{"fault": "cross-port-leak", "value": 0.15 * LPM, "onset_s": ONSET_S},
              {"fault": "pressure-sensor", "sensor": "p_b", "parameter": "bias", "value": 2e5, "onset_s": ONSET_S}]
    events: list = []
    d = _diagnosis(name, faults, events)
    assert d is not None
    assert not [e for e in events if e["type"] == "operating-change"]  # the fault explains the balances
    assert (d["fault"], d["sensor"], d["parameter"]) == ("pressure-sensor", "p_b", "bias")
    assert d["estimate"] == pytest.approx(2e5, rel=0.3)
    assert [o["fault"] for o in d["others"]] == ["cross-port-leak"]
    leak = d["others"][0]
    assert KEYS <= set(leak) and leak["unit"] == "m^3/(s*Pa)"
    assert 1 / 1.5 <= leak["estimate"] / (0.15 * LPM) <= 1.5
    assert "p_b" in d["summary"] and "cross-port leak" in d["summary"]


@pytest.mark.parametrize("name", list(CHANNELS))
@pytest.mark.parametrize("fault", [
    {"fault": "cross-port-leak", "value": 0.3 * LPM},
    {"fault": "supply-pressure", "value": 0.9},
    {"fault": "pressure-sensor", "sensor": "p_b", "parameter": "bias", "value": 2e5},
    {"fault": "pressure-sensor", "sensor": "p_a", "parameter": "gain", "value": 1.08},
], ids=lambda f: f["fault"] + f.get("sensor", ""))
def test_single_fault_has_no_others(name, fault):
    d = _diagnosis(name, {**fault, "onset_s": ONSET_S})
    assert d is not None and d["fault"] == fault["fault"]
    assert d["others"] == []


def test_undiagnosed_has_empty_others():
    from hydrofdi.monitor.diagnosis import Diagnoser
    params = preset("thesis-sim")
    assert diagnose(Diagnoser(params, ("u", "x")), None)["others"] == []
