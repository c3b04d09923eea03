"""Recover a recording whose writer never finished (kill -9, power loss, full disk).

Such a file has no summary and no footer, and usually ends inside a chunk:
hydrofdi reads it (``reader.py``), but the ``mcap`` package's ``make_reader``
does not. :func:`recover` copies the intact part of its data section, in file
order, into a new file and then writes what the writer would have written
when closing: DataEnd, a summary (Schema, Channel, Statistics, Chunk Index,
Attachment Index, Metadata Index records) and the footer.

- Complete chunks are copied byte for byte, each followed by a fresh Message
  Index. A chunk that also holds messages of a channel no Channel record
  declares, or records that do not belong in a chunk, is rebuilt without them
  (the ``mcap`` reader fails on an undeclared channel); they are counted.
- Copying stops at the first record that is cut short or damaged (a chunk that
  does not decompress or fails its CRC), as the reader does: what follows it
  cannot be placed in time. Those bytes are lost, and counted.
- Old Message Index, Chunk Index, Statistics and summary records are dropped
  and rebuilt from what was kept.

:func:`recover_folder` does this in place for every ``*.mcap`` file of a folder
that has no footer (the live recorder's files left by a crash). The recovered
file takes the original name; the original is kept beside it as
``NAME.mcap.broken``, a name that ``*.mcap`` does not match, so it is never
recovered twice nor listed as a recording. Call it before recorders start.

Example::

    report = recover("live/rig-20240101T120000.mcap", "rig-recovered.mcap")
    print(report.text())
"""

from __future__ import annotations

import os
import shutil
import struct
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import BinaryIO

import numpy as np

from hydrofdi.errors import HydroFDIError, ParameterError, RecordingError
from hydrofdi.io import records as rec
from hydrofdi.io.scan import NotRegularFile, open_regular

BROKEN_SUFFIX = ".broken"
_NAMES = {rec.HEADER: "header", rec.SCHEMA: "schema", rec.CHANNEL: "channel", rec.MESSAGE: "message",
          rec.CHUNK: "chunk", rec.MESSAGE_INDEX: "message index", rec.CHUNK_INDEX: "chunk index",
          rec.ATTACHMENT: "attachment", rec.ATTACHMENT_INDEX: "attachment index",
          rec.STATISTICS: "statistics record", rec.METADATA: "metadata record",
          rec.METADATA_INDEX: "metadata index", rec.SUMMARY_OFFSET: "summary offset record"}
_COPIED = frozenset({rec.HEADER, rec.SCHEMA, rec.CHANNEL, rec.MESSAGE, rec.CHUNK, rec.METADATA,
                     rec.ATTACHMENT})


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` kept and lost.

    ``chunks`` and ``messages`` kept (``topics``: messages kept per topic);
    ``bytes_in`` the input's size and ``bytes_lost`` the bytes of its data
    section not kept (from the first unreadable record to the end of the
    file), in bytes; ``dropped_records`` left out of kept chunks; ``problem``
    why copying stopped early (``""`` if the data section was whole);
    ``had_footer`` whether the input was finished. :func:`recover_folder` sets
    ``original`` (where the input was kept) or ``error`` (nothing was changed).
    """

    in_path: str
    out_path: str
    chunks: int = 0
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    bytes_in: int = 0
    bytes_lost: int = 0
    dropped_records: int = 0
    problem: str = ""
    had_footer: bool = False
    original: str = ""
    error: str = ""

    def text(self) -> str:
        """A few lines for people: what was kept, what was lost and why."""
        if self.error:
            return f"{self.in_path}: not recovered, left as it was: {self.error}"
        count = _count_text
        per_topic = ", ".join(f"{t} {count(n)}" for t, n in self.topics.items())
        lines = [f"{self.in_path} -> {self.out_path}",
                 f"kept: {count(self.chunks)} chunk(s), {count(self.messages)} message(s)"
                 + (f" ({per_topic})" if per_topic else "")]
        if self.bytes_lost:
            share = 100 * self.bytes_lost / self.bytes_in if self.bytes_in else 0.0
            lines.append(f"lost: the last {count(self.bytes_lost)} bytes ({share:.1f} % of the "
                         f"file): {self.problem}")
        else:
            lines.append("lost: nothing" + ("" if self.had_footer else
                                            " (the input had no summary or footer: its writer "
                                            "never finished)"))
        if self.dropped_records:
            lines.append(f"left out: {count(self.dropped_records)} record(s) inside chunks "
                         "(messages of an undeclared channel, or records that are no Schema, "
                         "Channel or Message)")
        if self.original:
            lines.append(f"the original is kept as {self.original}")
        return "\n".join(lines)


def recover(in_path: str | os.PathLike[str], out_path: str | os.PathLike[str]) -> RecoveryReport:
    """Write the intact part of ``in_path`` to ``out_path`` as a finished MCAP file.

    See the module docstring for what is kept. ``out_path`` is written under a
    temporary name and renamed when complete, so it is never half written.
    Raises ``RecordingError`` if ``in_path`` is not an MCAP file or cannot be
    read, ``ParameterError`` if both paths name one file.
    """
    src_path, dst_path = os.fspath(in_path), os.fspath(out_path)
    if os.path.abspath(src_path) == os.path.abspath(dst_path) or (
            os.path.exists(dst_path) and os.path.exists(src_path)
            and os.path.samefile(src_path, dst_path)):
        raise ParameterError("out_path", dst_path, "a file other than the input (the input is "
                             "kept as it is; recover_folder recovers files in place)")
    try:
        src = open_regular(src_path)
    except FileNotFoundError:
        raise RecordingError(src_path, "no such file; check the path") from None
    except NotRegularFile as error:
        raise RecordingError(src_path, error.args[0]) from None
    except OSError as error:
        raise RecordingError(src_path, f"cannot be read ({_reason(error)})") from None
    part = f"{dst_path}.part"
    try:
        with src, _open_out(part) as dst:
            report = _Copy(src, dst, src_path, dst_path).run()
        os.replace(part, dst_path)
    except OSError as error:
        _remove(part)
        raise RecordingError(dst_path, f"cannot be written ({_reason(error)})") from None
    except BaseException:
        _remove(part)
        raise
    return report


def recover_folder(folder: str | os.PathLike[str], suffix: str = BROKEN_SUFFIX) -> list[RecoveryReport]:
    """Recover in place every ``*.mcap`` file of ``folder`` that has no footer.

    The original is kept as ``NAME.mcap`` + ``suffix``. A file that cannot be
    recovered is left untouched and reported with ``error`` set; this never
    raises for one file's problem. A missing folder gives ``[]``. Symbolic
    links are not followed.
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    reports = []
    for path in sorted(root.glob("*.mcap")):
        if path.is_symlink() or not path.is_file() or has_footer(path):
            continue
        reports.append(_recover_in_place(path, suffix))
    return reports


def has_footer(path: str | os.PathLike[str]) -> bool:
    """Whether the file ends with an MCAP footer record and magic (its writer finished)."""
    tail_size = rec.FOOTER_SIZE + len(rec.MAGIC)
    try:
        with open_regular(os.fspath(path)) as f:
            size = os.fstat(f.fileno()).st_size
            if size < len(rec.MAGIC) + tail_size:
                return False
            f.seek(size - tail_size)
            tail = f.read(tail_size)
    except (OSError, NotRegularFile):
        return False
    return tail.endswith(rec.MAGIC) and rec.RECORD_HEAD.unpack_from(tail) == (rec.FOOTER, 20)


def _recover_in_place(path: Path, suffix: str) -> RecoveryReport:
    kept, fresh = _free_name(path, suffix), path.with_name(path.name + ".recovered")
    try:
        report = recover(path, fresh)
        if not (kept.exists() and os.path.samefile(kept, path)):  # not kept by an earlier try
            _keep(path, kept)
        os.replace(fresh, path)
    except (HydroFDIError, OSError) as error:
        _remove(str(fresh))
        return RecoveryReport(str(path), str(path), error=str(error))
    return replace(report, out_path=str(path), original=str(kept))


def _free_name(path: Path, suffix: str) -> Path:
    """``NAME.mcap.broken``, or the same file if an interrupted recovery kept it there,
    else ``NAME.mcap.broken.2``, ``.3``, ..."""
    candidate, n = path.with_name(path.name + suffix), 1
    while candidate.exists() and not os.path.samefile(candidate, path):
        n += 1
        candidate = path.with_name(f"{path.name}{suffix}.{n}")
    return candidate


def _keep(path: Path, kept: Path) -> None:
    """A second name for the original (a hard link: the original name never disappears)."""
    try:
        os.link(path, kept)
    except OSError:  # no hard links on this file system
        shutil.copy2(path, kept)


class _Copy:
    """One pass over the input's top-level records, writing the output as it goes."""

    def __init__(self, src: BinaryIO, dst: BinaryIO, in_path: str, out_path: str) -> None:
        self.src, self.dst, self.in_path, self.out_path = src, dst, in_path, out_path
        self.size = os.fstat(src.fileno()).st_size
        self.offset = self.crc = 0
        self.schemas: dict[int, bytes] = {}
        self.channels: dict[int, tuple[bytes, str]] = {}  # id -> (record, topic)
        self.counts: dict[int, int] = {}
        self.span: list[int] = []
        self.indexes: dict[int, list[bytes]] = {rec.CHUNK_INDEX: [], rec.ATTACHMENT_INDEX: [],
                                                rec.METADATA_INDEX: []}
        self.chunks = self.dropped = 0
        self.header = False

    def run(self) -> RecoveryReport:
        magic = self.src.read(len(rec.MAGIC))
        if self.size == 0:
            raise RecordingError(self.in_path, "the file is empty (0 bytes); nothing to recover")
        if magic != rec.MAGIC:
            raise RecordingError(self.in_path, f"not an MCAP file: it starts with {magic!r}, an "
                                 f"MCAP file starts with {rec.MAGIC!r}")
        self._write(rec.MAGIC)
        pos, problem, footer = len(rec.MAGIC), "", False
        while pos < self.size:
            head = self.src.read(9)
            if len(head) < 9:
                problem = f"the file ends inside the head of a record at byte {pos}"
                break
            opcode, length = rec.RECORD_HEAD.unpack(head)
            name = _NAMES.get(opcode, f"record of opcode {opcode:#04x}")
            if opcode not in rec.KNOWN_OPCODES and opcode < 0x80:
                problem = f"an invalid record (opcode {opcode:#04x}) at byte {pos}"
                break
            if length > self.size - pos - 9:
                problem = (f"the {name} at byte {pos} is cut short (it needs {length} bytes, the "
                           f"file has {self.size - pos - 9} after its head)")
                break
            if opcode in (rec.DATA_END, rec.FOOTER):
                footer = True
                break
            body = self.src.read(length) if opcode in _COPIED or opcode >= 0x80 else self._skip(length)
            try:
                self._take(opcode, memoryview(body))
            except (ValueError, struct.error) as error:
                problem = f"the {name} at byte {pos} is damaged ({error})"
                break
            pos += 9 + length
        self._finish()
        topics: dict[str, int] = {}
        for cid, n in self.counts.items():
            topic = self.channels[cid][1]
            topics[topic] = topics.get(topic, 0) + n
        return RecoveryReport(self.in_path, self.out_path, self.chunks, sum(self.counts.values()),
                              {t: n for t, n in topics.items() if n}, self.size,
                              self.size - pos if problem else 0, self.dropped, problem,
                              footer and has_footer(self.in_path))

    def _skip(self, length: int) -> bytes:
        self.src.seek(length, os.SEEK_CUR)
        return b""

    # ---------------------------------------------------------------- records
    def _take(self, opcode: int, body: memoryview) -> None:
        if opcode == rec.HEADER and not self.header:
            cur = rec.Cursor(body)
            cur.str(), cur.str()  # profile, library: readers decode both
            self.header = True
            self._write(rec.record(opcode, bytes(body)))
            return
        if not self.header:  # the mcap reader expects a Header first
            self.header = True
            self._write(rec.header("", "hydrofdi recover"))
        if opcode in (rec.SCHEMA, rec.CHANNEL):
            if self._declare(opcode, body):
                self._write(rec.record(opcode, bytes(body)))
        elif opcode == rec.MESSAGE:
            cid, log = _message_head(body) if len(body) >= 22 else (-1, 0)
            if cid in self.channels:
                self._count(cid, log)
                self._write(rec.record(opcode, bytes(body)))
            else:
                self.dropped += 1
        elif opcode == rec.CHUNK:
            self._chunk(body)
        elif opcode == rec.METADATA:
            name = rec.parse_metadata(body)[0]
            at = self._write(rec.record(opcode, bytes(body)))
            self.indexes[rec.METADATA_INDEX].append(rec.record(rec.METADATA_INDEX, struct.pack(
                "<QQ", at, 9 + len(body)) + rec.pack_str(name)))
        elif opcode == rec.ATTACHMENT:
            self._attachment(body)
        elif opcode >= 0x80:  # a private record: readers skip it, so keep it
            self._write(rec.record(opcode, bytes(body)))

    def _declare(self, opcode: int, body: memoryview) -> bool:
        """Note a Schema or Channel; False for a repeat, or a channel of an unknown schema."""
        if opcode == rec.SCHEMA:
            info = rec.parse_schema(body)
            if info.id == 0 or info.id in self.schemas:
                return False
            self.schemas[info.id] = rec.record(opcode, bytes(body))
            return True
        channel = _parse_channel(body)
        if channel.id in self.channels or (channel.schema_id and channel.schema_id not in self.schemas):
            return False
        self.channels[channel.id] = (rec.record(opcode, bytes(body)), channel.topic)
        self.counts[channel.id] = 0
        return True

    def _count(self, cid: int, log: int) -> None:
        self.counts[cid] += 1
        self.span[:] = [min(self.span[0], log), max(self.span[1], log)] if self.span else [log, log]

    def _chunk(self, body: memoryview) -> None:
        content = rec.unpack_chunk(body, validate_crc=True)
        start_ns, end_ns, _, _, name_len = rec.CHUNK_FIXED.unpack_from(body)
        compression = str(body[rec.CHUNK_FIXED.size:rec.CHUNK_FIXED.size + name_len], "utf-8")
        kept, messages, whole, size = [], [], True, 0
        pos, n, view = 0, len(content), memoryview(content)
        while pos < n:
            if pos + 9 > n:
                raise ValueError(f"a record head at byte {pos} of the chunk is cut")
            opcode, length = rec.RECORD_HEAD.unpack_from(content, pos)
            end = pos + 9 + length
            if end > n:
                raise ValueError(f"a record at byte {pos} of the chunk runs past its end")
            record_body = view[pos + 9:end]
            keep = False
            if opcode in (rec.SCHEMA, rec.CHANNEL):
                keep = self._declare(opcode, record_body) or self._known(opcode, record_body)
            elif opcode == rec.MESSAGE and length >= 22:
                cid, log = _message_head(record_body)
                keep = cid in self.channels
                if keep:
                    messages.append((cid, log, size))
            self.dropped += not keep
            whole &= keep
            if keep:
                kept.append(view[pos:end])
                size += end - pos
            pos = end
        if whole:
            record = rec.record(rec.CHUNK, bytes(body))
            compressed_size = len(body) - rec.CHUNK_FIXED.size - name_len - 8
        else:
            content = b"".join(kept)
            logs = [log for _, log, _ in messages]
            start_ns, end_ns = (min(logs), max(logs)) if logs else (0, 0)
            compressed = rec.compress(content, compression)
            record = rec.chunk(start_ns, end_ns, content, compressed, compression)
            compressed_size = len(compressed)
        for cid, log, _ in messages:
            self._count(cid, log)
        self._chunk_out(record, messages, (start_ns, end_ns), compression, compressed_size,
                        len(content))

    def _known(self, opcode: int, body: memoryview) -> bool:
        """A repeat of a Schema or Channel already declared the same way: kept in place."""
        table = self.schemas if opcode == rec.SCHEMA else self.channels
        info = rec.parse_schema(body) if opcode == rec.SCHEMA else _parse_channel(body)
        entry = table.get(info.id)
        stored = entry if isinstance(entry, bytes) else entry[0] if entry else None
        return stored == rec.record(opcode, bytes(body))

    def _chunk_out(self, record: bytes, messages: list, span: tuple[int, int], compression: str,
                   compressed_size: int, uncompressed_size: int) -> None:
        at = self._write(record)
        index_start, offsets = self.offset, {}
        by_channel: dict[int, list[tuple[int, int]]] = {}
        for cid, log, where in messages:
            by_channel.setdefault(cid, []).append((log, where))
        for cid, pairs in sorted(by_channel.items()):
            pairs.sort(key=lambda pair: pair[0])  # by log time; stable for equal times
            offsets[cid] = self._write(rec.message_index(cid, np.array(pairs, "<u8").tobytes()))
        self.indexes[rec.CHUNK_INDEX].append(rec.chunk_index(
            span[0], span[1], at, len(record), offsets, self.offset - index_start, compression,
            compressed_size, uncompressed_size))
        self.chunks += 1

    def _attachment(self, body: memoryview) -> None:
        cur = rec.Cursor(body)
        log_ns, create_ns = cur.u64(), cur.u64()
        name, media_type = cur.str(), cur.str()
        data_size = cur.u64()
        cur.take(data_size + 4)  # data, crc
        at = self._write(rec.record(rec.ATTACHMENT, bytes(body)))
        self.indexes[rec.ATTACHMENT_INDEX].append(rec.record(rec.ATTACHMENT_INDEX, struct.pack(
            "<QQQQQ", at, 9 + len(body), log_ns, create_ns, data_size) + rec.pack_str(name)
            + rec.pack_str(media_type)))

    # ---------------------------------------------------------------- output
    def _write(self, data: bytes) -> int:
        """Append ``data``; returns the offset it starts at."""
        at = self.offset
        self.dst.write(data)
        self.crc = zlib.crc32(data, self.crc)
        self.offset += len(data)
        return at

    def _finish(self) -> None:
        if not self.header:
            self._write(rec.header("", "hydrofdi recover"))
        self._write(rec.record(rec.DATA_END, struct.pack("<I", self.crc)))
        span = self.span or [0, 0]
        stats = rec.statistics(sum(self.counts.values()), len(self.schemas), len(self.channels),
                               len(self.indexes[rec.METADATA_INDEX]), self.chunks, span[0], span[1],
                               self.counts, len(self.indexes[rec.ATTACHMENT_INDEX]))
        self.dst.write(rec.summary_and_footer(self.offset, [
            (rec.SCHEMA, list(self.schemas.values())),
            (rec.CHANNEL, [record for record, _ in self.channels.values()]),
            (rec.STATISTICS, [stats]), (rec.CHUNK_INDEX, self.indexes[rec.CHUNK_INDEX]),
            (rec.ATTACHMENT_INDEX, self.indexes[rec.ATTACHMENT_INDEX]),
            (rec.METADATA_INDEX, self.indexes[rec.METADATA_INDEX])]))
        self.dst.flush()
        os.fsync(self.dst.fileno())


def _parse_channel(body: memoryview) -> rec.ChannelInfo:
    """A Channel record, its metadata map included (the mcap reader decodes it too)."""
    cur = rec.Cursor(body)
    cur.pos = 4
    cur.str(), cur.str()
    cur.map()
    return rec.parse_channel(body)


def _message_head(body: memoryview) -> tuple[int, int]:
    """(channel id, log time ns) of a Message record body; ValueError if it is too short."""
    if len(body) < 22:
        raise ValueError("a message is shorter than its own header")
    cid, _, log = struct.unpack_from("<HIQ", body)
    return cid, log


def _open_out(path: str) -> BinaryIO:
    return open(path, "wb")  # noqa: SIM115 - closed by the caller's with


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def _reason(error: Exception) -> str:
    return (error.strerror if isinstance(error, OSError) else None) or str(error)


def _count_text(n: int) -> str:
    return f"{n:,}".replace(",", " ")
