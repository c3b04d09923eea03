"""A run's arrays gathered while it runs are those gathered after it, array for array."""

from __future__ import annotations

import numpy as np
import pytest

from hydrofdi.analysis.collect import RunArrays
from hydrofdi.analysis.results import with_log_times
from hydrofdi.io import open_recording, write_recording
from hydrofdi.io import recording_metadata as recording
from hydrofdi.io.recording_metadata import params_for
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.reference import reference_samples
from hydrofdi.model.simulate import simulate
from hydrofdi.monitor.frame import concatenate
from hydrofdi.monitor.monitor import Monitor


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Frames and batches (as read, with log times) of 14 s with a supply drop at 12 s and two
    samples the reader drops, in batches of 2000 samples."""
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4)
    simulated = simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                         [parse_fault("supply-pressure:0.7@12")], 14.0, seed=3)
    folder = tmp_path_factory.mktemp("collect")
    plain = folder / "plain.mcap"
    recording.save(simulated, plain)
    samples = open_recording(plain).read_all()
    samples["v"][[1500, 7000]] = np.nan
    path = folder / "dropped.mcap"
    write_recording(path, samples, recording.metadata_for(params), start_time_ns=5 * 10**17)
    rec = open_recording(str(path))
    monitor = Monitor(params_for(rec.metadata, None, []), "thesis-sprt", None, calibration_s=4.0,
                      restart_thesis_chart=False, prior=reference_samples)
    batches = list(rec.iter_batches(2000, log_times=True))
    frames = [monitor.process({k: v for k, v in b.items() if k != "log_time_ns"}) for b in batches]
    assert rec.dropped["nan"] == 2
    return frames, batches


def _after(frames, batches):
    traces = concatenate(frames)
    return traces, with_log_times(traces, batches)


def _same(got: dict, expected: dict) -> None:
    assert list(got) == list(expected)
    for key in expected:
        assert got[key].dtype == expected[key].dtype, key
        assert np.array_equal(got[key], expected[key], equal_nan=got[key].dtype.kind == "f"), key


@pytest.mark.parametrize("expected_samples", [14_001, 13_999, 100, None])
def test_arrays_gathered_while_running_are_those_gathered_after(run, expected_samples):
    """Made the size the summary says, smaller (grown as they fill), or of no stated size."""
    frames, batches = run
    collected = RunArrays(expected_samples)
    for frame, batch in zip(frames, batches):
        collected.add(frame, batch)
    traces, inputs = collected.finish()
    expected_traces, expected_inputs = _after(frames, batches)
    assert "log_time_ns" in traces and len(traces["t"]) == 13_999
    _same(traces, expected_traces)
    _same(inputs, expected_inputs)


def test_a_frame_whose_samples_are_not_in_its_batch_is_gathered_after(run):
    """Frames paired with the wrong batches: the log times come from the whole input, as after."""
    frames, batches = run
    collected = RunArrays(14_001)
    shuffled = batches[1:] + batches[:1]
    for frame, batch in zip(frames, shuffled):
        collected.add(frame, batch)
    traces, inputs = collected.finish()
    expected_traces, expected_inputs = _after(frames, shuffled)
    _same(traces, expected_traces)
    _same(inputs, expected_inputs)


def test_a_run_with_no_samples_gathers_nothing(run):
    frames, batches = run
    empty = [{k: v[:0] for k, v in batches[0].items()}]
    collected = RunArrays(0)
    collected.add(type(frames[0]).empty({}), empty[0])
    assert collected.finish() == ({}, {})
