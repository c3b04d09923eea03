"""The data contract's drop rules, including values the physics cannot take (hardening issue)."""

import numpy as np

from hydrofdi.model.params import preset
from hydrofdi.monitor.contract import PhysicalLimits, as_arrays, clean
from hydrofdi.monitor.monitor import Monitor


def test_values_beyond_the_physics_are_dropped_and_counted():
    limits = PhysicalLimits.for_params(preset("thesis-sim"))  # p_s = 10 MPa
    arrays, n = as_arrays({"t": [0.1, 0.2, 0.3, 0.4, 0.5], "u": [0.1, 1e308, 0.1, -16.0, 0.1],
                           "x": [0.3, 0.3, 0.3, 0.3, 0.3], "p_a": [1e6, 1e6, 1.01e8, 1e6, 9.9e7]})
    kept, counts = clean(arrays, n, -np.inf, None, limits)
    assert kept["t"].tolist() == [0.1, 0.5]
    assert counts == {"nan": 0, "non_increasing_t": 0, "missing_field": 0, "out_of_range": 3}


def test_ragged_arrays_are_missing_samples_not_an_exception():
    arrays, n = as_arrays({"t": [[0.1, 0.2], [0.3]], "u": [0.1, 0.1], "x": [0.3, 0.3]})
    kept, counts = clean(arrays, n, -np.inf)
    assert n == 2 and len(kept["t"]) == 0 and counts["nan"] == 2


def test_one_impossible_command_does_not_stop_a_stream():
    monitor = Monitor(preset("thesis-sim"))
    t = np.arange(2000) / 1000.0
    u = np.full(2000, 0.3)
    u[700] = 1e308
    frame = monitor.process({"t": t, "u": u, "x": np.full(2000, 0.3)})
    assert len(frame) == 1999 and monitor.state()["dropped"]["out_of_range"] == 1
    assert np.isfinite(frame.observed["v"]).all() and np.isfinite(frame.residual_sum).all()


def test_a_first_batch_without_required_fields_does_not_fix_the_streams_fields():
    """Found by the fuzz harness: {"t": 0} first locked the stream to (t,), dropping all after."""
    monitor = Monitor(preset("thesis-sim"))
    assert len(monitor.process({"t": 0.0})) == 0
    assert len(monitor.process({"t": 0.0, "x": 0.3})) == 0
    frame = monitor.process({"t": [0.001, 0.002], "u": [0.1, 0.1], "x": [0.3, 0.3]})
    assert len(frame) == 2 and monitor.channels == ("t", "u", "x")
