"""Recording I/O: MCAP files of rig samples (see ``hydrofdi.io.mcap``)."""

from hydrofdi.io.mcap import (
    FAULT_SCHEMA,
    FAULT_TOPIC,
    FIELDS,
    METADATA_NAME,
    SAMPLE_SCHEMA,
    SAMPLE_TOPIC,
    Recording,
    RecordingWriter,
    open_recording,
    parse_channel_map,
    read_faults,
    sample_schema,
    write_recording,
)

__all__ = [
    "FAULT_SCHEMA", "FAULT_TOPIC", "FIELDS", "METADATA_NAME", "SAMPLE_SCHEMA", "SAMPLE_TOPIC",
    "Recording", "RecordingWriter", "open_recording", "parse_channel_map", "read_faults",
    "sample_schema", "write_recording",
]
