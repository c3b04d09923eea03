"""Shared fixtures: simulated recordings written with the real writer."""

from __future__ import annotations

import json

import pytest
from mcap.writer import CompressionType, Writer
from postgres_cluster import fresh_database, start_cluster

from hydrofdi.io import recording_metadata as recording
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate


@pytest.fixture(scope="session")
def fault_recording(tmp_path_factory):
    """A noisy thesis-sim recording: 12 s healthy, then supply pressure -30 %."""
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    result = simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                      [parse_fault("supply-pressure:0.7@12")], 16.0, seed=4)
    path = tmp_path_factory.mktemp("rec") / "supply_fault.mcap"
    recording.save(result, path)
    return path


@pytest.fixture
def raw_writer():
    """Write a file with the plain mcap Writer: raw(path, [(topic, log_ns, obj_or_bytes)], ...)."""

    def write(path, messages, *, chunk_size=1 << 20, encoding="json", profile="",
              compression=CompressionType.ZSTD, metadata=None, finish=True):
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=chunk_size, compression=compression)
            w.start(profile=profile)
            if metadata is not None:
                w.add_metadata("hydrofdi.rig", metadata)
            ids = {}
            for topic, log_ns, obj in messages:
                if topic not in ids:
                    sid = w.register_schema(topic.strip("/") + ".Schema",
                                            "jsonschema" if encoding == "json" else "ros2msg",
                                            b'{"type": "object"}')
                    ids[topic] = w.register_channel(topic, encoding, sid)
                data = obj if isinstance(obj, bytes) else json.dumps(obj).encode()
                w.add_message(ids[topic], log_time=log_ns, data=data, publish_time=log_ns)
            if finish:
                w.finish()
            else:
                w.flush()  # chunks written, but no DataEnd, summary or footer
        return path

    return write


@pytest.fixture(scope="session")
def postgres():
    """A running PostgreSQL (scripts/test.sh's, or one started for this session)."""
    cluster = start_cluster()
    yield cluster
    cluster.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    """The URL of an empty database: a SQLite file, then a fresh PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'rigs.sqlite3'}"
    return fresh_database(request.getfixturevalue("postgres"))
