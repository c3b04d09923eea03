"""A scanned MCAP file, its blocks loaded on demand, and their messages routed by channel.

:func:`open_file` scans a file (``scan.py``) and returns a
:class:`RecordingFile`; planning (``plan.py``) and reading (``reader.py``)
both load its blocks through it, and both route the messages of a loaded
block with :func:`walk`: an indexed chunk's messages are sliced from the
offsets its Message Index gives, any other block is walked record by record.

Example::

    file = open_file("rig.mcap")
    with file.open() as f:
        for block in file.scan.blocks:
            buf, located = file.load(f, block)
"""

from __future__ import annotations

import os
import struct
from collections import Counter
from collections.abc import Callable, Container
from typing import BinaryIO

import numpy as np

from hydrofdi.errors import RecordingError
from hydrofdi.io import records as rec
from hydrofdi.io import unindexed
from hydrofdi.io.message_walk import locate_messages
from hydrofdi.io.scan import Block, Located, NotMcap, NotRegularFile, Scan, open_regular, prepare, scan

Sink = tuple[list, list]  # (payloads, log times ns) of one topic
#: Records of one chunk that are no Schema, Channel or Message (or a Message shorter than its
#: own fields) counted and passed over; one more and the chunk is refused as no chunk of a
#: recording (no writer puts any there; 256 MiB of zeros would be 30 million such records).
MAX_STRAY_RECORDS = 10_000


class RecordingFile:
    """A scanned file (``scan``) at ``path``; chunk CRCs checked if ``validate_crc``."""

    def __init__(self, path: str, found: Scan, validate_crc: bool = True) -> None:
        self.path, self.scan, self.validate_crc = path, found, validate_crc
        self._topics: dict[str, str] = {}
        self._topics_of = 0  # how many channels ``_topics`` was made from

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message encoding; ``json`` in any case is reported as ``json``. Made again
        only when a channel was learnt (channels are only ever added), so asking once a block
        costs nothing on a file of many channels."""
        channels = self.scan.channels
        if self._topics_of != len(channels):
            self._topics = {c.topic: "json" if c.encoding.lower() == "json" else c.encoding
                            for c in channels.values()}
            self._topics_of = len(channels)
        return self._topics

    def open(self) -> BinaryIO:
        """The file, open for reading; RecordingError if it went or is no longer a file."""
        try:
            return open_regular(self.path)
        except (OSError, NotRegularFile) as error:
            raise RecordingError(self.path, f"cannot be read any more ({os_text(error)})") from None

    def load(self, f: BinaryIO, block: Block):
        """(records, located) of a block, see ``scan.prepare``; a chunk without a usable index
        that holds only messages is located too (``message_walk.py``); corrupt -> RecordingError."""
        try:
            buf, located = prepare(f, block, self.validate_crc)
            if located is None and block.is_chunk:
                located = locate_messages(buf)
            return buf, located
        except ValueError as error:
            raise self.corrupt(block, error) from None
        except OSError as error:
            raise RecordingError(self.path, f"reading {describe(block)} at byte {block.offset} "
                                 f"failed ({os_text(error)})") from None

    def corrupt(self, block: Block, error: Exception) -> RecordingError:
        """The error for a block that cannot be read past ``error``."""
        return RecordingError(self.path, f"{describe(block)} at byte {block.offset} is corrupt: "
                              f"{error}. Data before it is intact, none after it can be trusted; "
                              "re-export or re-record the file")

    def route(self, block: Block, loaded, sinks: dict[int, Sink],
              on_channel: Callable[[rec.ChannelInfo], None], known: Container[int] = ()) -> Counter:
        """:func:`walk` a loaded block, noting its Schema and Channel records in ``scan``
        (``on_channel`` hears of each channel); corrupt -> RecordingError."""
        def on_record(info: rec.SchemaInfo | rec.ChannelInfo) -> None:
            channel = self.scan.register(info)
            if channel is not None:
                on_channel(channel)

        buf, located = loaded
        try:
            return walk(buf, sinks, on_record, located, known)
        except ValueError as error:
            raise self.corrupt(block, error) from None


def describe(block: Block) -> str:
    return f"chunk {block.number}" if block.is_chunk else f"record run {block.number}"


def open_file(path: str, validate_crc: bool = True) -> RecordingFile:
    """:func:`scan` a regular file; RecordingError saying what is wrong otherwise."""
    try:
        with open_regular(path) as f:
            return RecordingFile(path, scan(f, os.fstat(f.fileno()).st_size), validate_crc)
    except FileNotFoundError:
        raise RecordingError(path, "no such file; check the path") from None
    except NotRegularFile as error:
        raise RecordingError(path, error.args[0]) from None
    except NotMcap as error:
        raise RecordingError(path, f"{error.args[0]}. hydrofdi reads MCAP recordings "
                             "(.mcap files written by hydrofdi or converted with the mcap CLI)") from None
    except OSError as error:
        raise RecordingError(path, f"cannot be read ({os_text(error)})") from None


def os_text(error: Exception) -> str:
    return (error.strerror if isinstance(error, OSError) else None) or str(error)


def walk(buf: bytes, sinks: dict[int, Sink], on_record, located: Located | None = None,
         known: Container[int] = ()) -> Counter:
    """Route every Message of a channel in ``sinks`` to (payloads, log_times_ns).

    Schema and Channel records go to ``on_record(info)`` (a ``SchemaInfo`` or
    ``ChannelInfo``), which may add a sink for a channel it has just learnt.
    With ``located`` (from ``scan.prepare``: the chunk holds only messages, all
    in its Message Index, after its declarations) the payloads are sliced from
    vectorised offsets; otherwise the records are walked one by one.
    ``ValueError`` if a record is cut.

    Returns what was skipped that no reader could place: ``("channel", id)``
    for messages of a channel neither in ``sinks`` nor in ``known`` (no
    Channel record declared it), ``("opcode", n)`` for records other than
    Schema, Channel and Message, ``("short", 5)`` for messages too short to
    hold their own header; each with its count. ``ValueError`` too when those
    two kinds come to more than :data:`MAX_STRAY_RECORDS` in one block.
    """
    skipped: Counter = Counter()
    if located is not None:
        for info in located.declarations:
            on_record(info)
        if _slice_located(buf, sinks, located, known, skipped):
            return skipped
    _walk_records(buf, sinks, on_record, known, skipped)
    return skipped


def _walk_records(buf: bytes, sinks: dict[int, Sink], on_record, known: Container[int],
                  skipped: Counter) -> None:
    """Route the records of ``buf`` one by one, reading only each record's first 23 bytes.

    Not through the ``mcap`` library's ``StreamReader``: on a chunk without an index it
    was measured 5-6 times as slow (0.23-0.40 s against 1.5-2.0 s for 100 000 samples),
    as it builds an object for every record. ``test_mcap_differential.py`` holds the two
    to the same messages."""
    mv, n, pos, stray = memoryview(buf), len(buf), 0, 0
    walk23, head = rec.MESSAGE_WALK.unpack_from, rec.RECORD_HEAD.unpack_from
    try:
        while pos < n:
            if stray > MAX_STRAY_RECORDS:
                raise ValueError(f"it holds more than {MAX_STRAY_RECORDS} records that are no "
                                 "Schema, Channel or Message (the one at byte "
                                 f"{pos} of the chunk is opcode {buf[pos]:#04x}), which no writer "
                                 "puts in a chunk: it is no chunk of a recording")
            if pos + 31 <= n:
                opcode, length, channel_id, _, log_ns = walk23(buf, pos)
            else:
                (opcode, length), channel_id = head(buf, pos), -1
            end = pos + 9 + length
            if end > n:
                raise ValueError(f"a record at byte {pos} of the chunk runs past its end")
            if opcode == rec.MESSAGE and length < unindexed.MESSAGE_FIELDS_BYTES:
                skipped["short", rec.MESSAGE] += 1  # too short for a Message's own fields
                stray += 1
            elif opcode == rec.MESSAGE:
                sink = sinks.get(channel_id)
                if sink is not None:
                    sink[0].append(mv[pos + 31:end])
                    sink[1].append(log_ns)
                elif channel_id not in known:
                    skipped["channel", channel_id] += 1
            elif opcode == rec.SCHEMA:
                on_record(rec.parse_schema(mv[pos + 9:end]))
            elif opcode == rec.CHANNEL:
                on_record(rec.parse_channel(mv[pos + 9:end]))
            else:
                skipped["opcode", opcode] += 1
                stray += 1
            pos = end
    except struct.error as error:
        raise ValueError(f"a record head at byte {pos} of the chunk is cut ({error})") from None


def _slice_located(buf: bytes, sinks: dict[int, Sink], located: Located, known: Container[int],
                   skipped: Counter) -> bool:
    """Route the messages of an indexed chunk by their offsets; False (no message routed) if
    two channels share a sink, whose messages must then keep their file order."""
    chans, starts, ends, logs = located.chans, located.starts, located.ends, located.logs
    ids = [int(c) for c in np.unique(chans)]
    used = [sinks[c] for c in ids if c in sinks]
    if len({id(s) for s in used}) != len(used):
        return False
    mv = memoryview(buf)
    for cid in ids:
        sink = sinks.get(cid)
        if sink is None:
            if cid not in known:
                skipped["channel", cid] += int((chans == cid).sum())
            continue
        sel = slice(None) if len(ids) == 1 else chans == cid
        sink[0].extend([mv[s:e] for s, e in zip(starts[sel].tolist(), ends[sel].tolist())])
        sink[1].extend(logs[sel].tolist())
    return True
