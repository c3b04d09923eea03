"""Any batch a rig or a file can hand the monitor, and any detector options: no exception
but a ParameterError, and the monitor keeps working (hardening issue, "Keep it so")."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from hydrofdi.errors import ParameterError
from hydrofdi.model.params import preset
from hydrofdi.monitor.contract import FIELDS
from hydrofdi.monitor.detectors import DETECTOR_NAMES, OPTION_RANGES, detector_options
from hydrofdi.monitor.monitor import Monitor

SIM = preset("thesis-sim")
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30),
                    st.sampled_from([0.0, 1e308, -1e308, 1e-308, 5e-324, 1e12, -1.0]))
scalars = st.one_of(numbers, st.none(), st.booleans(), st.text(max_size=5))
values = st.one_of(scalars, st.lists(scalars, max_size=8), st.lists(st.lists(numbers, max_size=3), max_size=4),
                   st.dictionaries(st.text(max_size=3), scalars, max_size=2))
batches = st.dictionaries(st.sampled_from(FIELDS + ("type", "junk")), values, max_size=8)


@given(st.lists(batches, min_size=1, max_size=4))
def test_any_batch_is_counted_and_dropped_or_processed(sequence):
    monitor = Monitor(SIM, calibration_s=0.05, startup_s=0.01)
    for batch in sequence:
        frame = monitor.process(batch)
        assert len(frame) == len(frame.statistic) == len(frame.state)
        assert all(math.isfinite(x) for x in frame.t_s)
    state = monitor.state()
    assert state["samples"] == monitor.samples
    # after any of that, good samples (with every field, so whatever the stream fixed) still go through
    last = state["last_t_s"] if state["last_t_s"] is not None else 0.0
    good = {"t": last + 1.0 + np.arange(5) * 1e-3, "u": [0.1] * 5, "x": [0.3] * 5, "v": [0.0] * 5,
            "p_a": [2e6] * 5, "p_b": [2e6] * 5, "p_s": [1e7] * 5}
    assert len(monitor.process(good)) == 5


option_values = st.one_of(numbers, st.text(max_size=3), st.none(), st.booleans(), st.lists(numbers, max_size=2))
option_names = st.sampled_from(sorted(OPTION_RANGES) + ["junk"])


@given(st.sampled_from(DETECTOR_NAMES), st.one_of(st.dictionaries(option_names, option_values, max_size=4),
                                                   st.lists(numbers, max_size=2), numbers))
def test_any_options_are_accepted_or_refused_with_a_message(name, options):
    try:
        merged = detector_options(name, options, SIM)
    except ParameterError as error:
        assert str(error)
        return
    Monitor(SIM, name, merged)  # what validation accepted, a monitor can be built with
