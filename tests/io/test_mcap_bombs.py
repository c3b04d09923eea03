"""Decode bombs and files of many channels: `analyze` and `recover` end within a memory
cap and a time bound, with one clear line or the right result, never a crash.

Each command runs as a user runs it, in its own process, its address space capped with
``RLIMIT_AS`` (:data:`CAP_BYTES`): beyond the cap an allocation fails, and (measured)
``orjson`` then crashes the process with a segfault rather than raising, so a cap kept is
what keeps these files from crashing it. The time bounds are loose (a shared machine);
they hold the cases that took minutes to an hour to seconds.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time

import hostile_mcap as hostile
import pytest

#: Address space a command may use: numba, numpy and the threads take about 600 MB of it
#: before a byte of the file is read, a chunk of 250 MiB about four times its size more.
CAP_BYTES = 2 << 30
TIME_BOUND_S = 90


def _capped() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CAP_BYTES, CAP_BYTES))


def run(*args: str) -> tuple[subprocess.CompletedProcess, float]:
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "hydrofdi.cli", *args], capture_output=True, text=True,
                          timeout=TIME_BOUND_S * 2, preexec_fn=_capped)
    return proc, time.perf_counter() - started


def assert_refused_in_one_line(proc: subprocess.CompletedProcess, seconds: float, *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    for word in words:
        assert word in lines[0], lines[0]
    assert seconds < TIME_BOUND_S


@pytest.mark.parametrize("make", [
    lambda p: hostile.zeros(p, chunks=10, mib=255),
    lambda p: hostile.plain(p, mib=250),
    lambda p: hostile.nested(p, mib=250, depth=900),
], ids=["zeros-x10", "plain-zstd", "nested-900"])
def test_a_decompression_bomb_is_named_before_it_is_decompressed(tmp_path, make):
    path = make(tmp_path / "bomb.mcap")
    assert path.stat().st_size < 2_000_000
    proc, seconds = run("analyze", str(path), "--json")
    assert_refused_in_one_line(proc, seconds, "chunk 0 at byte", "decompression bomb", "times as many")
    out = tmp_path / "recovered.mcap"
    proc, seconds = run("recover", str(path), str(out))
    assert proc.returncode in (0, 2) and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert "decompression bomb" in proc.stdout + proc.stderr and seconds < TIME_BOUND_S


def test_chunks_of_zeros_below_the_ratio_free_size_are_no_chunks_of_a_recording(tmp_path):
    path = hostile.zeros(tmp_path / "zeros.mcap", chunks=20, mib=16)
    proc, seconds = run("analyze", str(path), "--json")
    assert_refused_in_one_line(proc, seconds, "chunk 0 at byte", "more than 10000 records that are no "
                               "Schema, Channel or Message", "opcode 0x00")


def test_a_chunk_of_deeply_nested_samples_is_read_in_slices(tmp_path):
    path = hostile.nested(tmp_path / "nested.mcap", mib=16, depth=900)
    proc, seconds = run("analyze", str(path), "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    one = len(hostile.message(1, b'{"t":1.0,"u":0.1,"x":0.01,"d":' + b'{"a":' * 900 + b"1" + b"}" * 901))
    messages = (16 << 20) // one
    assert result["samples"] == 1  # every sample repeats t = 1.0: all but the first dropped
    assert any(w.startswith(f"dropped {messages - 1} of {messages} samples") for w in result["warnings"])
    assert seconds < TIME_BOUND_S


def test_an_lz4_chunk_of_250_mib_of_samples_without_an_index_is_read_within_the_cap(tmp_path):
    # lz4 compresses at most about 250 times: this chunk passes the ratio bound and is read
    path = hostile.plain(tmp_path / "plain.mcap", mib=250, compression="lz4")
    proc, seconds = run("analyze", str(path), "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    messages = (250 << 20) // len(hostile.message(1, b'{"t": 1.0, "u": 0.1, "x": 0.01, "v": 0.0}'))
    assert result["samples"] == 1 and f"dropped {messages - 1} of {messages} samples" in " ".join(result["warnings"])
    assert seconds < TIME_BOUND_S


def test_varied_samples_in_one_unindexed_chunk_read_within_the_cap(tmp_path):
    path = hostile.plain(tmp_path / "plain.mcap", mib=48, varied=True)
    proc, seconds = run("analyze", str(path), "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    assert result["samples"] % 4096 == 0 and result["samples"] > 400_000  # written 4096 at a time
    assert not any(w.startswith(("dropped", "skipped")) for w in result["warnings"])
    assert seconds < TIME_BOUND_S


def test_many_channels_and_empty_chunks_cost_seconds(tmp_path):
    path = hostile.many_channels(tmp_path / "many.mcap", 65_535, 20_000, sample_first=True)
    proc, seconds = run("analyze", str(path), "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["samples"] == 2000 and seconds < TIME_BOUND_S
    proc, seconds = run("recover", str(path), str(tmp_path / "recovered.mcap"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "20 001 chunk(s), 2 000 message(s) (/rig/sample 2 000)" in proc.stdout and seconds < TIME_BOUND_S


def test_many_channels_without_samples_are_named_in_one_line(tmp_path):
    path = hostile.many_channels(tmp_path / "none.mcap", 65_535, 100, with_samples=False)
    proc, seconds = run("analyze", str(path), "--json")
    assert_refused_in_one_line(proc, seconds, "and 65495 more topics")
