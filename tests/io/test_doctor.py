"""The files hydrofdi writes pass the checks of ``mcap doctor`` (``mcap_doctor.py``), with
``--strict-message-order``: results files (messages copied or encoded again), live
recordings and ``simulate``'s output. First, that the checks find what they look for."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_doctor import examine

from hydrofdi.analysis.analyze import analyze_file
from hydrofdi.analysis.results import write_results_mcap
from hydrofdi.io import write_recording
from hydrofdi.live.recorder import Recorder
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate
from hydrofdi.monitor.monitor import Monitor

META = {"preset": "thesis-sim", "sample_rate_hz": "1000"}
WALL_CLOCK_NS = 1_766_000_000 * 10**9  # December 2025


def _library_file(path: Path, log_times: list[int], chunk_size: int = 1024) -> None:
    """A file of the mcap library's own writer, its messages at ``log_times`` in that order."""
    with open(path, "wb") as handle:
        writer = Writer(handle, chunk_size=chunk_size)
        writer.start(library="test")
        schema = writer.register_schema("s", "jsonschema", b"{}")
        channel = writer.register_channel("/a", "json", schema)
        for i, log in enumerate(log_times):
            writer.add_message(channel, log, orjson.dumps({"i": i}), log)
        writer.finish()


def test_the_checks_find_messages_out_of_order(tmp_path: Path) -> None:
    in_order, back = tmp_path / "in_order.mcap", tmp_path / "back.mcap"
    _library_file(in_order, list(range(0, 10**9, 10**6)))
    assert not examine(in_order, strict_message_order=True)
    _library_file(back, [*range(0, 500), *range(100, 200)])  # 100 messages back in time
    lenient, strict = examine(back), examine(back, strict_message_order=True)
    assert lenient.out_of_order == strict.out_of_order == 100
    assert len(lenient.warnings) == 100 and not lenient.errors
    assert len(strict.errors) == 100 and "below the latest log time before it" in strict.errors[0]


def test_the_checks_find_a_damaged_chunk_and_a_wrong_summary(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _library_file(path, list(range(0, 10**8, 10**5)), chunk_size=1 << 20)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    (index,) = summary.chunk_indexes
    crc_at = index.chunk_start_offset + 9 + 8 + 8 + 8  # opcode, length, start, end, uncompressed size
    spoilt = tmp_path / "crc.mcap"
    spoilt.write_bytes(data[:crc_at] + bytes(4 * [0x55]) + data[crc_at + 4:])
    assert any("invalid CRC" in e for e in examine(spoilt).errors)
    counted = tmp_path / "count.mcap"
    count_at = _record_at(data, 0x0B) + 9  # the Statistics record's message count
    counted.write_bytes(data[:count_at] + (999).to_bytes(8, "little") + data[count_at + 8:])
    assert any("statistics count 999 messages" in e for e in examine(counted).errors)


def _record_at(data: bytes, opcode: int) -> int:
    """The offset of the first record of ``opcode`` in the summary section of ``data``."""
    footer = len(data) - 8 - 29  # opcode, length, summary start, summary offset start, CRC
    at = int.from_bytes(data[footer + 9:footer + 17], "little")
    while data[at] != opcode:
        at += 9 + int.from_bytes(data[at + 1:at + 9], "little")
        assert at < footer, f"no record {opcode:#x} in the summary"
    return at


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A noisy thesis-sim run with a supply drop at 12 s, at wall-clock log times."""
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"), [parse_fault("supply-pressure:0.7@12")],
                   16.0, seed=4)
    path = tmp_path_factory.mktemp("doctor") / "run.mcap"
    write_recording(path, run.samples(), META, [{"t": 12.0, "kind": "supply-pressure", "value": 0.7}],
                    start_time_ns=WALL_CLOCK_NS, chunk_size=64 * 1024)
    return path


@pytest.mark.parametrize("copied", [True, False])
def test_results_files_pass_with_strict_message_order(recording: Path, tmp_path: Path, copied: bool) -> None:
    analysis = analyze_file(str(recording), keep_traces=True)
    assert (analysis.source_chunks is not None) is True
    if not copied:
        analysis = dataclasses.replace(analysis, source_chunks=None)
    out = tmp_path / "results.mcap"
    write_results_mcap(analysis, out)
    found = examine(out, strict_message_order=True)
    assert not found, found
    with open(out, "rb") as handle:
        detections = [orjson.loads(m.data) for _, _, m in make_reader(handle).iter_messages(topics=["/fdi/detection"])]
    assert len(detections) == len(analysis.result["detections"]) >= 1
    for message, detected in zip(detections, analysis.result["detections"], strict=True):
        assert message["diagnosis"] == detected["diagnosis"] and message["diagnosis"] is not None


def test_results_without_the_sources_log_times_pass(tmp_path: Path) -> None:
    """A recording whose t starts at 0 s without wall-clock log times: the writer's own base."""
    params = preset("thesis-sim")
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"), [parse_fault("supply-pressure:0.7@6")],
                   9.0, seed=1)
    source = tmp_path / "run.mcap"
    write_recording(source, run.samples(), META, chunk_size=16 * 1024)
    analysis = analyze_file(str(source), keep_traces=True)
    out = tmp_path / "results.mcap"
    write_results_mcap(dataclasses.replace(analysis, source_chunks=None), out)
    assert not examine(out, strict_message_order=True)


def test_live_recordings_pass_with_strict_message_order(tmp_path: Path) -> None:
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"), [parse_fault("supply-pressure:0.7@12")],
                   14.0, seed=4).samples()
    monitor = Monitor(params)
    recorder = Recorder(str(tmp_path / "rig.mcap"), params, "ingest")
    events = 0
    for lo in range(0, len(run["t"]), 40):  # a tick's worth at 1 kHz, as a live stream records
        kept, counts = monitor.accept({k: v[lo:lo + 40] for k, v in run.items()})
        frame = monitor.process_accepted(kept, counts).to_json()
        events += sum(e["type"] == "fault-detected" for e in frame["events"])
        recorder.write(kept, frame, time.time_ns())
    recorder.close()
    assert events >= 1, "no detection: nothing on /fdi/detection to check the order of"
    found = examine(recorder.path, strict_message_order=True)
    assert not found, found


def test_simulate_output_passes_with_strict_message_order(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    subprocess.run([sys.executable, "-m", "hydrofdi.cli", "simulate", "--duration", "20",
                    "--fault", "cross-port-leak:1e-11@5", "--fault", "supply-pressure:0.7@12", "--out", str(out)],
                   check=True, capture_output=True, timeout=120)
    found = examine(out, strict_message_order=True)
    assert not found, found
    with open(out, "rb") as handle:
        faults = [m.log_time for _, _, m in make_reader(handle).iter_messages(topics=["/rig/fault"])]
    assert len(faults) == 2 and np.all(np.diff(faults) > 0)
