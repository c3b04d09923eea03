"""results.mcap keeps the source recording's log times and carries its input; the CSV matches the traces."""

from __future__ import annotations

import csv
import json
from collections import defaultdict

import numpy as np
import pytest
from mcap.reader import make_reader

from hydrofdi.analysis import analyze_file, write_results_csv, write_results_mcap
from hydrofdi.io import open_recording, write_recording
from hydrofdi.io import recording_metadata as recording
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate

WALL_CLOCK_NS = 1_765_000_000_123_000_000  # 2025-12-06: a recording made at a real time


@pytest.fixture(scope="module")
def wall_clock_recording(tmp_path_factory):
    """16 s with a supply drop at 12 s, written with wall-clock log times and two bad samples."""
    folder = tmp_path_factory.mktemp("results")
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4)
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                   [parse_fault("supply-pressure:0.7@12")], 16.0, seed=4)
    plain = folder / "plain.mcap"
    recording.save(run, plain)
    samples = open_recording(plain).read_all()
    samples["v"][[2000, 9000]] = np.nan  # dropped by the reader: results must still line up
    path = folder / "wall.mcap"
    write_recording(path, samples, recording.metadata_for(params), start_time_ns=WALL_CLOCK_NS)
    return path


def _messages(path) -> dict[str, list[tuple[int, dict]]]:
    out = defaultdict(list)
    with open(path, "rb") as handle:
        for _, channel, message in make_reader(handle).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, json.loads(message.data)))
    return out


def test_results_keep_the_source_log_times_and_include_the_input(wall_clock_recording, tmp_path):
    analysis = analyze_file(str(wall_clock_recording), keep_traces=True)
    out = tmp_path / "results.mcap"
    write_results_mcap(analysis, out)
    topics = _messages(out)
    source = _messages(wall_clock_recording)["/rig/sample"]
    kept = [(log, m) for log, m in source if all(m.get(k) is not None for k in m)]
    assert len(kept) == len(source) - 2
    inputs = topics["/rig/sample"]
    assert [log for log, _ in inputs] == [log for log, _ in kept]
    assert [m for _, m in inputs] == [m for _, m in kept]
    log_of_t = {m["t"]: log for log, m in kept}
    for topic in ("/fdi/observer", "/fdi/residual", "/fdi/thesis_sprt", "/fdi/detector"):
        rows = topics[topic]
        assert len(rows) == analysis.result["samples"] == len(kept)
        assert all(log == log_of_t[m["t"]] for log, m in rows), topic
    detections = topics["/fdi/detection"]
    assert len(detections) == len(analysis.result["detections"]) >= 1
    assert all(log == log_of_t[m["t"]] for log, m in detections)
    assert detections[0][0] >= WALL_CLOCK_NS + 12 * 10**9  # in December 2025, not January 1970


def test_results_file_is_itself_a_recording_that_analyses_the_same(wall_clock_recording, tmp_path):
    analysis = analyze_file(str(wall_clock_recording), keep_traces=True)
    out = tmp_path / "results.mcap"
    write_results_mcap(analysis, out)
    again = analyze_file(str(out)).result
    assert [d["t_s"] for d in again["detections"]] == [d["t_s"] for d in analysis.result["detections"]]
    assert again["samples"] == analysis.result["samples"]


def test_csv_rows_are_the_traces(wall_clock_recording, tmp_path):
    analysis = analyze_file(str(wall_clock_recording), keep_traces=True)
    out = tmp_path / "results.csv"
    write_results_csv(analysis, out)
    with open(out, newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    assert header[0] == "t" and header[-1] == "state" and "residual_sum" in header
    assert len(body) == analysis.result["samples"]
    traces = analysis.traces
    for name in ("t", "residual_sum", "statistic", "r_v", "alarm"):
        column = np.array([float(r[header.index(name)]) for r in body])
        expected = np.asarray(traces[name], np.float64)
        assert np.array_equal(column, expected, equal_nan=True), name
    assert [r[-1] for r in body] == list(traces["state"])


def test_a_recording_whose_t_starts_below_0_keeps_its_log_times(tmp_path):
    """A recording whose t starts below 0 (the server job once failed on it) still writes."""
    t = -0.1 + np.arange(3000) / 1000.0
    path = tmp_path / "negative.mcap"
    write_recording(path, {"t": t, "u": np.full(3000, 0.1), "x": np.full(3000, 0.3)},
                    {"preset": "thesis-sim", "sample_rate_hz": "1000"}, start_time_ns=10**9)
    analysis = analyze_file(str(path), keep_traces=True)
    out = tmp_path / "results.mcap"
    write_results_mcap(analysis, out)
    logs = [log for log, _ in _messages(out)["/fdi/detector"]]
    assert logs[0] == 10**9 - 10**8 and logs == sorted(logs)
