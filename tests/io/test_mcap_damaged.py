"""Files cut short, corrupt or not MCAP at all give data with a warning, or a clear error."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.writer import CompressionType

from hydrofdi.errors import RecordingError
from hydrofdi.io import open_recording, write_recording
from hydrofdi.io import records as rec


@pytest.fixture
def recording(tmp_path, samples, meta):
    path = tmp_path / "run.mcap"
    write_recording(path, samples, meta, chunk_size=16 * 1024)
    return path


def _chunk_offsets(path):
    data = path.read_bytes()
    pos, out = 8, []
    while pos < len(data) - 8:
        opcode, length = rec.RECORD_HEAD.unpack_from(data, pos)
        if opcode == rec.CHUNK:
            out.append((pos, length))
        pos += 9 + length
    return out


@pytest.mark.parametrize("fraction", [0.35, 0.5, 0.77, 0.93, 0.999])
def test_truncated_reads_complete_chunks(tmp_path, recording, samples, fraction):
    data = recording.read_bytes()
    last, length = _chunk_offsets(recording)[-1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int((last + length) * fraction)])  # inside the data section
    r = open_recording(cut)
    got = r.read_all()
    n = len(got["t"])
    assert 0 < n < len(samples["t"])
    for key in samples:
        np.testing.assert_array_equal(got[key], samples[key][:n])
    (warning,) = [w for w in r.warnings if w.startswith("file truncated")]
    assert f"read {n:,}".replace(",", " ") in warning and "% of the file" in warning


def test_truncated_mid_chunk_exactly(tmp_path, recording, samples):
    offset, length = _chunk_offsets(recording)[3]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[: offset + length // 2])
    r = open_recording(cut)
    assert len(r.read_all()["t"]) > 0 and "truncated" in r.warnings[-1]


def test_truncated_inside_first_chunk_is_an_error(tmp_path, recording):
    offset, length = _chunk_offsets(recording)[0]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[: offset + 100])
    with pytest.raises(RecordingError, match="truncated at byte"):
        open_recording(cut).read_all()


def test_missing_footer_streams_anyway(tmp_path, raw_writer, samples):
    msgs = [("/rig/sample", i * 10**6, {"t": i / 1e3, "u": 1.0, "x": 2.0}) for i in range(3000)]
    path = raw_writer(tmp_path / "nofooter.mcap", msgs, chunk_size=4096, finish=False)
    r = open_recording(path)
    assert len(r.read_all()["t"]) == 3000
    assert any("no summary or footer" in w for w in r.warnings)


def test_footer_cut_off(tmp_path, recording, samples):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[:-20])
    r = open_recording(cut)
    assert len(r.read_all()["t"]) == len(samples["t"])
    assert any("footer" in w for w in r.warnings)


@pytest.mark.parametrize("where", ["compressed", "crc"])
def test_corrupt_chunk_names_chunk_and_offset(tmp_path, recording, where):
    data = bytearray(recording.read_bytes())
    offset, length = _chunk_offsets(recording)[2]
    if where == "compressed":
        mid = offset + length // 2
        data[mid:mid + 40] = bytes(40)
    else:
        data[offset + 9 + 24] ^= 0xFF  # the uncompressed_crc field
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    r = open_recording(bad)
    with pytest.raises(RecordingError, match=f"chunk 2 at byte {offset} is corrupt"):
        r.read_all()


def test_corrupt_lz4_chunk(tmp_path, raw_writer):
    msgs = [("/rig/sample", i * 10**6, {"t": i / 1e3, "u": 1.0, "x": 2.0}) for i in range(3000)]
    path = raw_writer(tmp_path / "lz4.mcap", msgs, chunk_size=8192, compression=CompressionType.LZ4)
    assert len(open_recording(path).read_all()["t"]) == 3000
    data = bytearray(path.read_bytes())
    offset, length = _chunk_offsets(path)[1]
    data[offset + length - 30: offset + length] = b"\xff" * 30
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="chunk 1 .* is corrupt"):
        open_recording(path).read_all()


@pytest.mark.parametrize("content, problem", [
    (b"", "empty"),
    (b"\x89MCAP0\r\n", "no readable message|missing"),
    (b"\x89MCA", "not an MCAP file"),
    (b"PK\x03\x04 this is a zip file, not a recording", "not an MCAP file"),
    (b"t,u,x\n0,1,2\n", "not an MCAP file"),
])
def test_not_mcap(tmp_path, content, problem):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=problem):
        open_recording(path)


def test_no_such_file(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        open_recording(tmp_path / "nope.mcap")


def test_not_json_object(tmp_path, raw_writer):
    msgs = [("/rig/sample", 0, {"t": 0.0, "u": 1.0, "x": 0.0}), ("/rig/sample", 1000, b"[1, 2, 3]")]
    path = raw_writer(tmp_path / "list.mcap", msgs)
    with pytest.raises(RecordingError, match="message 1 of /rig/sample .* is a JSON list, not an object"):
        open_recording(path).read_all()
    path = raw_writer(tmp_path / "text.mcap", [("/rig/sample", 0, b"hello")])
    with pytest.raises(RecordingError, match="first message of /rig/sample is not valid JSON"):
        open_recording(path)
