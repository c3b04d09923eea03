"""The data contract's drop rules, including values the physics cannot take."""

import numpy as np
import pytest
from hydrofdi.model.params import preset
from hydrofdi.monitor.contract import (
    DROP_REASONS, Intake, MalformedBatch, PhysicalLimits, as_arrays, batch_problem, clean,
)
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.monitor.thesis_chart import THESIS_LEAD_S


def test_values_beyond_the_physics_are_dropped_and_counted():
    limits = PhysicalLimits.for_params(preset("thesis-sim"))  # p_s = 10 MPa
    arrays, n = as_arrays({"t": [0.1, 0.2, 0.3, 0.4, 0.5], "u": [0.1, 1e308, 0.1, -16.0, 0.1],
                           "x": [0.3, 0.3, 0.3, 0.3, 0.3], "p_a": [1e6, 1e6, 1.01e8, 1e6, 9.9e7]})
    kept, counts = clean(arrays, n, -np.inf, None, limits)
    assert kept["t"].tolist() == [0.1, 0.5]
    assert counts == {"nan": 0, "non_increasing_t": 0, "missing_field": 0, "out_of_range": 3, "malformed_batch": 0}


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
    settled = frame.t_s >= THESIS_LEAD_S  # the thesis chart draws no sum in its pass's lead-in
    assert np.isfinite(frame.observed["v"]).all() and np.isfinite(frame.residual_sum[settled]).all()


def test_a_first_batch_without_required_fields_does_not_fix_the_streams_fields():
    """Found by the fuzz harness: {"t": 0} first locked the stream to (t,), dropping all after."""
    monitor = Monitor(preset("thesis-sim"))
    assert len(monitor.process({"t": 0.0})) == 0
    assert len(monitor.process({"t": 0.0, "x": 0.3})) == 0
    frame = monitor.process({"t": [0.001, 0.002], "u": [0.1, 0.1], "x": [0.3, 0.3]})
    assert len(frame) == 2 and monitor.channels == ("t", "u", "x")


def _reference(arrays: dict, last_t_s: float, limits: PhysicalLimits | None) -> tuple[dict, dict]:
    """The contract's rules sample by sample in plain Python (``docs/rig-data.md``): NaN or
    infinity first, then a value beyond its bound, then ``t`` not above the last kept one."""
    names = list(arrays)
    kept = {name: [] for name in names}
    counts = {"nan": 0, "non_increasing_t": 0, "missing_field": 0, "out_of_range": 0, "malformed_batch": 0}
    last = last_t_s
    for j in range(len(arrays["t"])):
        values = {name: float(arrays[name][j]) for name in names}
        if not all(np.isfinite(v) for v in values.values()):
            counts["nan"] += 1
        elif limits and any(abs(v) > limits.bound.get(name, np.inf) for name, v in values.items()):
            counts["out_of_range"] += 1
        elif not values["t"] > last:
            counts["non_increasing_t"] += 1
        else:
            last = values["t"]
            for name, v in values.items():
                kept[name].append(v)
    return kept, counts


def test_the_compiled_checks_drop_what_the_rules_drop_sample_by_sample():
    rng = np.random.default_rng(7)
    limits = PhysicalLimits.for_params(preset("thesis-sim"))
    for case in range(300):
        n = int(rng.integers(1, 60))
        t = np.cumsum(rng.choice([1e-3, 0.0, -2e-3, 5e-4], size=n, p=[0.7, 0.1, 0.1, 0.1])) + 1.0
        arrays = {"t": t, "u": rng.normal(0, 5, n), "x": rng.normal(0, 0.3, n), "p_a": rng.normal(5e6, 4e7, n)}
        for name in arrays:  # NaN, infinities and huge values sprinkled in every field, t too
            hit = rng.random(n) < 0.05
            arrays[name] = np.where(hit, rng.choice([np.nan, np.inf, -np.inf, 1e300], size=n), arrays[name])
        last_t_s = float(rng.choice([-np.inf, 1.0, 1.01]))
        with_limits = limits if case % 3 else None
        kept, counts = clean(dict(arrays), n, last_t_s, None, with_limits)
        want_kept, want_counts = _reference(arrays, last_t_s, with_limits)
        assert counts == want_counts, case
        assert {k: v.tolist() for k, v in kept.items()} == want_kept, case
        assert sum(counts.values()) + len(kept["t"]) == n


def test_a_malformed_batch_is_refused_whole_and_counted_once():
    intake = Intake()
    batches = [{"t": list(np.arange(100_000) / 1e3), "u": [0.1], "x": [0.3]},  # unequal lengths
               {"t": [0.1, 0.2], "u": 0.1, "x": [0.3, 0.3]},  # a scalar beside lists
               {"t": ["0.1", "0.2"], "u": [0.1, 0.1], "x": [0.3, 0.3]},  # t as text
               {"t": "0.1", "u": 0.1, "x": 0.3},
               {"t": 0.1, "u": True, "x": 0.3},
               {"t": np.zeros((2, 2)), "u": [0.1, 0.1], "x": [0.3, 0.3]}]
    for batch in batches:
        with pytest.raises(MalformedBatch):
            intake.accept(batch)
    assert intake.dropped == dict.fromkeys(DROP_REASONS, 0) | {"malformed_batch": len(batches)}
    assert intake.accepted == 0 and intake.channels is None
    with pytest.raises(MalformedBatch, match=r"unequal length \(t: 100000, u: 1, x: 1\)"):
        intake.accept(batches[0])
    with pytest.raises(MalformedBatch, match="field 't' holds str '0.1'"):
        intake.accept(batches[2])


def test_null_is_a_missing_value_not_a_malformed_batch():
    assert batch_problem({"t": [0.1, 0.2], "u": [0.1, None], "x": [0.3, 0.3]}) is None
    assert batch_problem({"t": np.arange(3.0), "u": np.zeros(3), "x": np.zeros(3, np.int64)}) is None
    kept, counts = Intake().accept({"t": [0.1, 0.2], "u": [0.1, None], "x": [0.3, 0.3]})
    assert kept["t"].tolist() == [0.1] and counts["nan"] == 1 and counts["malformed_batch"] == 0


def test_a_monitor_counts_a_malformed_batch_once_and_goes_on():
    monitor = Monitor(preset("thesis-sim"))
    frame = monitor.process({"t": [0.0, 0.001, 0.002], "u": [0.1], "x": [0.3, 0.3, 0.3]})
    assert len(frame) == 0 and monitor.state()["dropped"]["malformed_batch"] == 1
    assert sum(monitor.state()["dropped"].values()) == 1
    assert len(monitor.process({"t": [0.0, 0.001], "u": [0.1, 0.1], "x": [0.3, 0.3]})) == 2
