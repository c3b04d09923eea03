"""The checks of ``mcap doctor`` (the MCAP CLI's), for tests: :func:`examine` a file.

Written from the command's documented behaviour (its Go CLI cannot be installed here):
the file is read record by record, in file order, as a streaming reader reads it, and
every finding is an error or a warning with the CLI's meaning:

- **order**: a message whose log time is below the latest log time before it in the
  file (a reader streaming in order would have to sort): a warning, an error with
  ``strict_message_order`` (``--strict-message-order``); outside chunks always an error.
- **chunks**: the compression is known and decompresses, ``uncompressed_size`` and the
  CRC-32 of the records match, a chunk holds only schemas, channels and messages, its
  ``message_start_time``/``message_end_time`` are its messages' least and greatest.
- **message indexes**: each channel of a chunk has one, every message has an entry at
  its offset (a warning when not) with its log time (an error when not).
- **records**: schema id 0, schemas and channels that change under one id, channels of
  unknown schemas, messages before their channel, duplicates in the data section
  (warnings); the summary's schemas and channels exist in the data section, and every
  channel and schema of an indexed chunk is in the summary.
- **chunk indexes**: one per chunk offset, each pointing at a Chunk record of its
  length, times, compression and sizes.
- **statistics**: one record, its message count, per-channel counts and time span
  those of the messages; a Data End and a Footer record.

Beyond the CLI, the Data End's data-section CRC is checked when it is not 0.

Example::

    diagnosis = examine("results.mcap", strict_message_order=True)
    assert not diagnosis.errors and not diagnosis.warnings, diagnosis
"""

from __future__ import annotations

import io
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import zstandard
from mcap import records as r
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
WELL_KNOWN_PROFILES = ("", "ros1", "ros2")


@dataclass
class Diagnosis:
    """What :func:`examine` found: ``errors`` and ``warnings``, one line each."""

    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    out_of_order: int = 0  # messages below the latest log time before them

    def __bool__(self) -> bool:  # true when something was found
        return bool(self.errors or self.warnings)


def _parse(record_type, content: bytes):
    return record_type.read(ReadDataStream(io.BytesIO(content)))


def _records(data: bytes, start: int):
    """(opcode, offset, content) of each record of ``data`` from ``start``."""
    at = start
    while at + 9 <= len(data):
        opcode, length = data[at], int.from_bytes(data[at + 1:at + 9], "little")
        if at + 9 + length > len(data):
            raise ValueError(f"record at {at} (opcode {opcode:#x}) runs past the end of the data")
        yield opcode, at, data[at + 9:at + 9 + length]
        at += 9 + length
    if at != len(data):
        raise ValueError(f"{len(data) - at} bytes left after the last record")


class _Doctor:
    def __init__(self, strict: bool) -> None:
        self.strict = strict
        self.found = Diagnosis()
        self.schemas: dict[int, r.Schema] = {}
        self.channels: dict[int, r.Channel] = {}
        self.summary_schemas: set[int] = set()
        self.summary_channels: set[int] = set()
        self.in_summary = False
        self.latest = 0  # greatest log time so far, in file order
        self.first: int | None = None
        self.counts: Counter[int] = Counter()
        self.chunk_channels: dict[int, set[int]] = {}
        self.chunk_indexes: dict[int, r.ChunkIndex] = {}
        self.statistics: r.Statistics | None = None

    def error(self, text: str) -> None:
        self.found.errors.append(text)

    def warn(self, text: str) -> None:
        self.found.warnings.append(text)

    # ---------------------------------------------------------------- records
    def schema(self, schema: r.Schema) -> None:
        if not schema.encoding:
            (self.warn if not schema.data else self.error)(f"schema {schema.id} has no encoding")
        if schema.id == 0:
            self.error("schema id 0 is reserved")
        before = self.schemas.get(schema.id)
        if before is not None and (before.name, before.encoding, before.data) != (
                schema.name, schema.encoding, schema.data):
            self.error(f"two schema records with id {schema.id} differ")
        if self.in_summary:
            if before is None:
                self.error(f"schema {schema.id} of the summary is not in the data section")
            self.summary_schemas.add(schema.id)
            return
        if before is not None:
            self.warn(f"duplicate schema record {schema.id} in the data section")
        self.schemas[schema.id] = schema

    def channel(self, channel: r.Channel) -> None:
        before = self.channels.get(channel.id)
        if before is not None and (before.schema_id, before.topic, before.message_encoding, before.metadata) != (
                channel.schema_id, channel.topic, channel.message_encoding, channel.metadata):
            self.error(f"two channel records with id {channel.id} differ")
        if self.in_summary:
            if before is None:
                self.error(f"channel {channel.id} of the summary is not in the data section")
            self.summary_channels.add(channel.id)
        else:
            if before is not None:
                self.warn(f"duplicate channel record {channel.id} in the data section")
            self.channels[channel.id] = channel
        if channel.schema_id and channel.schema_id not in self.schemas:
            self.error(f"channel {channel.id} has an unknown schema {channel.schema_id}")

    def message(self, message: r.Message, in_chunk: bool) -> None:
        channel = self.channels.get(message.channel_id)
        if channel is None:
            self.error(f"a message on channel {message.channel_id} before its channel record")
        if message.log_time < self.latest:
            self.found.out_of_order += 1
            text = (f"message log time {message.log_time} on {channel.topic if channel else '?'} is below "
                    f"the latest log time before it, {self.latest}")
            (self.error if self.strict or not in_chunk else self.warn)(text)
        self.latest = max(self.latest, message.log_time)
        self.first = message.log_time if self.first is None else min(self.first, message.log_time)
        self.counts[message.channel_id] += 1

    def chunk(self, chunk: r.Chunk, offset: int, indexes: dict[int, r.MessageIndex]) -> None:
        try:
            if chunk.compression == "zstd":
                data = zstandard.ZstdDecompressor().decompressobj().decompress(chunk.data)
            elif chunk.compression == "lz4":
                data = lz4.frame.decompress(chunk.data)
            elif chunk.compression == "":
                data = chunk.data
            else:
                self.error(f"chunk at {offset}: unsupported compression {chunk.compression!r}")
                return
        except Exception as error:  # noqa: BLE001 - a finding, not a failure of the check
            self.error(f"chunk at {offset} does not decompress: {error}")
            return
        if len(data) != chunk.uncompressed_size:
            self.error(f"chunk at {offset}: {len(data)} bytes decompressed, "
                       f"uncompressed_size {chunk.uncompressed_size}")
            return
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            self.error(f"chunk at {offset}: invalid CRC {zlib.crc32(data):x} != {chunk.uncompressed_crc:x}")
            return
        entries = {cid: dict((o, ts) for ts, o in index.records) for cid, index in indexes.items()}
        logs, referenced = [], set()
        for opcode, at, content in _records(data, 0):
            if opcode == Opcode.SCHEMA:
                self.schema(_parse(r.Schema, content))
            elif opcode == Opcode.CHANNEL:
                self.channel(_parse(r.Channel, content))
            elif opcode == Opcode.MESSAGE:
                message = r.Message.read(ReadDataStream(io.BytesIO(content)), len(content))
                self.message(message, in_chunk=True)
                logs.append(message.log_time)
                referenced.add(message.channel_id)
                if message.channel_id not in entries:
                    self.warn(f"chunk at {offset}: no message index for channel {message.channel_id}")
                    entries[message.channel_id] = {}
                elif at not in entries[message.channel_id]:
                    self.warn(f"chunk at {offset}: no message index entry for the message at {at}")
                elif entries[message.channel_id][at] != message.log_time:
                    self.error(f"chunk at {offset}: the index entry at {at} has log time "
                               f"{entries[message.channel_id][at]}, the message {message.log_time}")
            else:
                self.error(f"chunk at {offset}: illegal record {opcode:#x} in a chunk")
        if logs and (min(logs), max(logs)) != (chunk.message_start_time, chunk.message_end_time):
            self.error(f"chunk at {offset}: message_start/end_time {chunk.message_start_time}.."
                       f"{chunk.message_end_time}, its messages {min(logs)}..{max(logs)}")
        self.chunk_channels[offset] = referenced

    def indexed_chunks(self, data: bytes) -> None:
        for offset, index in self.chunk_indexes.items():
            for cid in self.chunk_channels.get(offset, ()):
                if cid not in self.summary_channels:
                    self.error(f"indexed chunk at {offset} has channel {cid}, not in the summary")
                channel = self.channels.get(cid)
                if channel is not None and channel.schema_id and channel.schema_id not in self.summary_schemas:
                    self.error(f"indexed chunk at {offset} has schema {channel.schema_id}, not in the summary")
            try:
                opcode, _, content = next(_records(data[:offset + 9 + int.from_bytes(
                    data[offset + 1:offset + 9], "little")], offset))
            except (StopIteration, ValueError) as error:
                self.error(f"chunk index points at {offset}, where no record can be read ({error})")
                continue
            if opcode != Opcode.CHUNK:
                self.error(f"chunk index points at {offset}, a record of opcode {opcode:#x}")
                continue
            chunk = _parse(r.Chunk, content)
            wanted = (9 + len(content), chunk.message_start_time, chunk.message_end_time, chunk.compression,
                      len(chunk.data), chunk.uncompressed_size)
            got = (index.chunk_length, index.message_start_time, index.message_end_time, index.compression,
                   index.compressed_size, index.uncompressed_size)
            if wanted != got:
                self.error(f"the chunk index of {offset} says (length, start, end, compression, sizes) "
                           f"{got}, the chunk {wanted}")

    def check_statistics(self) -> None:
        stats = self.statistics
        if stats is None:
            return
        total = sum(self.counts.values())
        if total and (stats.message_start_time, stats.message_end_time) != (self.first, self.latest):
            self.error(f"statistics span {stats.message_start_time}..{stats.message_end_time}, the "
                       f"messages {self.first}..{self.latest}")
        if stats.message_count != total:
            self.error(f"statistics count {stats.message_count} messages, the file has {total}")
        for cid, n in self.counts.items():
            if stats.channel_message_counts.get(cid) != n:
                self.error(f"statistics count {stats.channel_message_counts.get(cid)} messages on channel "
                           f"{cid}, the file has {n}")


def examine(path: str | Path, strict_message_order: bool = False) -> Diagnosis:
    """Every finding of ``mcap doctor`` on the file at ``path`` (see the module docstring)."""
    data = Path(path).read_bytes()
    doctor = _Doctor(strict_message_order)
    if data[:8] != MAGIC or data[-8:] != MAGIC:
        doctor.error("the file does not start and end with the MCAP magic")
        return doctor.found
    data_end = footer = None
    chunk: tuple[r.Chunk, int] | None = None
    indexes: dict[int, r.MessageIndex] = {}
    outside_chunk = False
    body = data[:-8]
    try:
        for opcode, at, content in _records(body, 8):
            if opcode != Opcode.MESSAGE_INDEX and chunk is not None:
                doctor.chunk(*chunk, indexes)
                chunk, indexes = None, {}
            if opcode == Opcode.HEADER:
                header = _parse(r.Header, content)
                if not header.library:
                    doctor.warn("Header.library is empty: name the software that wrote the file")
                if header.profile not in WELL_KNOWN_PROFILES:
                    doctor.warn(f"Header.profile {header.profile!r} is not a well-known profile")
            elif opcode == Opcode.SCHEMA:
                doctor.schema(_parse(r.Schema, content))
            elif opcode == Opcode.CHANNEL:
                doctor.channel(_parse(r.Channel, content))
            elif opcode == Opcode.MESSAGE:
                outside_chunk = True
                doctor.message(r.Message.read(ReadDataStream(io.BytesIO(content)), len(content)), in_chunk=False)
            elif opcode == Opcode.CHUNK:
                chunk = (_parse(r.Chunk, content), at)
            elif opcode == Opcode.MESSAGE_INDEX:
                index = _parse(r.MessageIndex, content)
                if chunk is None:
                    doctor.error(f"a message index at {at} with no chunk before it")
                elif index.channel_id in indexes:
                    doctor.warn(f"duplicate message index for channel {index.channel_id} at {at}")
                else:
                    indexes[index.channel_id] = index
            elif opcode == Opcode.CHUNK_INDEX:
                index = _parse(r.ChunkIndex, content)
                if index.chunk_start_offset in doctor.chunk_indexes:
                    doctor.error(f"more than one chunk index for the chunk at {index.chunk_start_offset}")
                doctor.chunk_indexes[index.chunk_start_offset] = index
                if outside_chunk:
                    doctor.warn("messages outside chunks: indexed readers miss them")
            elif opcode == Opcode.STATISTICS:
                if doctor.statistics is not None:
                    doctor.error("more than one Statistics record")
                doctor.statistics = _parse(r.Statistics, content)
            elif opcode == Opcode.DATA_END:
                data_end = _parse(r.DataEnd, content)
                doctor.in_summary = True
                if data_end.data_section_crc and zlib.crc32(data[:at]) != data_end.data_section_crc:
                    doctor.error("the data section's CRC does not match Data End's")
            elif opcode == Opcode.FOOTER:
                footer = _parse(r.Footer, content)
    except ValueError as error:
        doctor.error(f"the records cannot be read: {error}")
    if chunk is not None:
        doctor.chunk(*chunk, indexes)
    if data_end is None:
        doctor.error("no Data End record")
    if footer is None:
        doctor.error("no Footer record")
    doctor.indexed_chunks(body)
    doctor.check_statistics()
    return doctor.found
