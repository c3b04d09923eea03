"""Foreign files: channel maps, alignment of several topics, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from hydrofdi.errors import MissingChannelError, RecordingError, SpecError
from hydrofdi.io import open_recording, parse_channel_map

MAP = {"u": "/valve/cmd.data", "x": "/encoder/state.pose.position", "v": "/encoder/state.twist.velocity"}


def _foreign(raw_writer, path, n=400, **kw):
    """Valve commands at 1 kHz; encoder states at 500 Hz starting 2.5 ms later, nested JSON."""
    t0 = 1_000_000_000_000
    msgs = []
    for i in range(n):
        msgs.append(("/valve/cmd", t0 + i * 10**6, {"data": 0.01 * i, "header": {"seq": i}}))
        if i % 2 == 0:
            j = i // 2
            msgs.append(("/encoder/state", t0 + 2_500_000 + j * 2 * 10**6,
                         {"pose": {"position": 1e-3 * j}, "twist": {"velocity": -1e-3 * j}}))
    return raw_writer(path, msgs, **kw)


def test_parse_channel_map():
    assert parse_channel_map(["v=/encoder/state.velocity", " u = /cmd.data "]) == {
        "v": "/encoder/state.velocity", "u": "/cmd.data"}
    for bad, why in [("v/encoder.velocity", "FIELD=TOPIC.PATH"), ("w=/a.b", "unknown field"),
                     ("v=encoder.velocity", "/TOPIC.PATH"), ("v=/encoder", "/TOPIC.PATH")]:
        with pytest.raises(SpecError, match=why) as info:
            parse_channel_map([bad])
        assert "\n" not in str(info.value)
    with pytest.raises(SpecError, match="mapped twice"):
        parse_channel_map(["v=/a.b", "v=/a.c"])


@pytest.mark.parametrize("chunk_size", [1 << 20, 2048])
def test_two_topics_nested_aligned(tmp_path, raw_writer, chunk_size):
    path = _foreign(raw_writer, tmp_path / "bag.mcap", chunk_size=chunk_size)
    rec = open_recording(path, channel_map=MAP)
    assert rec.channels == ["t", "u", "x", "v"] and rec.metadata == {}
    batches = list(rec.iter_batches(batch_size=64))
    data = {k: np.concatenate([b[k] for b in batches]) for k in rec.channels}
    # the first 3 commands (0, 1, 2 ms) precede the first encoder message (2.5 ms)
    assert rec.dropped["missing_field"] == 3
    i = np.arange(3, 400)
    np.testing.assert_allclose(data["t"], i / 1000, rtol=0, atol=1e-12)  # from log time
    np.testing.assert_array_equal(data["u"], 0.01 * i)
    j = (i - 3) // 2  # latest encoder message at or before each command
    np.testing.assert_array_equal(data["x"], 1e-3 * j)
    np.testing.assert_array_equal(data["v"], -1e-3 * j)
    general = open_recording(path, channel_map=MAP, fast=False).read_all()
    for key in data:
        np.testing.assert_array_equal(general[key], data[key])


def test_map_overrides_one_field_of_rig_sample(tmp_path, raw_writer):
    msgs = [("/rig/sample", i * 10**6, {"t": i / 1e3, "cmd": 2.0 * i, "x": 1.0}) for i in range(10)]
    path = raw_writer(tmp_path / "renamed.mcap", msgs)
    with pytest.raises(MissingChannelError, match=r"missing channel\(s\) u; found /rig/sample \(fields: t cmd x\)"):
        open_recording(path)
    data = open_recording(path, channel_map=parse_channel_map(["u=/rig/sample.cmd"])).read_all()
    np.testing.assert_array_equal(data["u"], 2.0 * np.arange(10))
    np.testing.assert_array_equal(data["t"], np.arange(10) / 1e3)  # t from the message


def test_missing_channels_lists_what_was_found(tmp_path, raw_writer):
    path = _foreign(raw_writer, tmp_path / "bag.mcap")
    with pytest.raises(MissingChannelError) as info:
        open_recording(path)
    text = str(info.value)
    assert info.value.missing == ["t", "u", "x or v"]
    assert "/valve/cmd (fields: data header.seq)" in text
    assert "/encoder/state (fields: pose.position twist.velocity)" in text and "--map" in text
    with pytest.raises(MissingChannelError, match="x or v"):
        open_recording(path, channel_map={"u": "/valve/cmd.data"})
    with pytest.raises(MissingChannelError, match=r"v=/encoder/state.speed \(no such field\)"):
        open_recording(path, channel_map={"u": "/valve/cmd.data", "v": "/encoder/state.speed"})
    with pytest.raises(MissingChannelError, match=r"no such topic"):
        open_recording(path, channel_map={"u": "/valve/command.data", "v": "/encoder/state.twist"})
    with pytest.raises(RecordingError, match=r"is a JSON dict, not a number.*twist.velocity"):
        open_recording(path, channel_map={"u": "/valve/cmd.data", "v": "/encoder/state.twist"})


def test_t_must_come_from_the_sample_topic(tmp_path, raw_writer):
    path = _foreign(raw_writer, tmp_path / "bag.mcap")
    with pytest.raises(SpecError, match="t must come from the topic of u"):
        open_recording(path, channel_map={**MAP, "t": "/encoder/state.pose.position"})


def test_cdr_profile_is_explained(tmp_path, raw_writer):
    msgs = [("/joint_states", i * 10**6, b"\x00\x01\x00\x00" + bytes(20)) for i in range(5)]
    path = raw_writer(tmp_path / "ros2.mcap", msgs, encoding="cdr", profile="ros2")
    with pytest.raises(RecordingError, match=r"cdr messages \(profile ros2\); hydrofdi reads JSON "
                                             r"messages only.*--map"):
        open_recording(path)
    with pytest.raises(RecordingError, match="/joint_states holds cdr messages"):
        open_recording(path, channel_map={"u": "/joint_states.effort", "x": "/joint_states.position"})
