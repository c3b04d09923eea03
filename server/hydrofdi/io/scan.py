"""Find the blocks of an MCAP file and locate the messages of indexed chunks.

:func:`scan` walks the top-level records once, reading only their 9-byte
heads (and the small Metadata, Header and summary records), so it costs
milliseconds even for a large file. It never trusts the footer: the data
section is read in file order, which is how a file cut short by a crashed
recorder is still read up to its last complete chunk.
"""

from __future__ import annotations

import os
import stat
import struct
from dataclasses import dataclass, field, replace
from typing import BinaryIO, NamedTuple

import numpy as np

from hydrofdi.io import records as rec
from hydrofdi.io import unindexed


@dataclass(frozen=True)
class Block:
    """A run of records in the data section: one Chunk, or top-level messages."""

    number: int  # 0-based: the chunk number among chunks, or the run number among runs
    offset: int  # file offset of the first record, bytes
    length: int  # bytes
    is_chunk: bool
    index_end: int = 0  # end of the Message Index records right after the chunk, if any

    @property
    def end(self) -> int:
        return self.offset + self.length


@dataclass
class Scan:
    size: int  # file size, bytes
    profile: str = ""
    blocks: list[Block] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[int, rec.SchemaInfo] = field(default_factory=dict)
    channels: dict[int, rec.ChannelInfo] = field(default_factory=dict)
    counts: dict[int, int] | None = None  # per channel, from the summary's Statistics
    data_end: bool = False  # the DataEnd record was reached
    damaged_at: int | None = None  # offset of the first unreadable record
    damage: str = ""
    problems: list[str] = field(default_factory=list)
    numbered: dict[bool, int] = field(default_factory=lambda: {True: 0, False: 0})

    def register(self, info: rec.SchemaInfo | rec.ChannelInfo) -> rec.ChannelInfo | None:
        """Note a Schema or Channel (the first of an id wins); returns the channel if it is one."""
        if isinstance(info, rec.SchemaInfo):
            self.schemas.setdefault(info.id, info)
            return None
        self.channels.setdefault(info.id, info)
        return info


class NotMcap(Exception):
    """The file is not MCAP; ``args[0]`` says why."""


class NotRegularFile(Exception):
    """The path is a FIFO, a device, a directory or a socket; ``args[0]`` says which."""


_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISDIR, "a directory"),
          (stat.S_ISSOCK, "a socket"))


def open_regular(path: str) -> BinaryIO:
    """Open ``path`` for binary reading if it is a regular file, else ``NotRegularFile``.

    A FIFO would block the open (and every read) until a writer comes, and a
    device such as ``/dev/zero`` has no size: neither is a recording. The
    file is opened non-blocking and checked again, so a path swapped for a
    FIFO after the first check cannot stall the open either. ``OSError`` as
    ``open`` raises it (no such file, permission denied).
    """
    _check_regular(os.stat(path).st_mode)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    try:
        _check_regular(os.fstat(fd).st_mode)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _check_regular(mode: int) -> None:
    if not stat.S_ISREG(mode):
        kind = next((text for test, text in _KINDS if test(mode)), "something other than a file")
        raise NotRegularFile(f"it is {kind}, not a regular file; hydrofdi reads recordings "
                             "from regular files only (save the data to a file first)")


def scan(f: BinaryIO, size: int) -> Scan:
    """Index the blocks of an open file of ``size`` bytes (see module docstring)."""
    if size == 0:
        raise NotMcap("the file is empty (0 bytes)")
    magic = f.read(8)
    if magic != rec.MAGIC:
        raise NotMcap(f"not an MCAP file: it starts with {magic[:8]!r}, an MCAP file starts "
                      f"with {rec.MAGIC!r}")
    out = Scan(size)
    pos, raw_start = 8, None
    while pos < size:
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            out.damaged_at, out.damage = pos, "truncated"
            break
        opcode, length = rec.RECORD_HEAD.unpack(head)
        end = pos + 9 + length
        if opcode not in rec.KNOWN_OPCODES and opcode < 0x80:
            out.damaged_at, out.damage = pos, f"invalid record (opcode {opcode:#04x})"
            break
        if end > size:
            out.damaged_at, out.damage = pos, "truncated"
            break
        if opcode in (rec.SCHEMA, rec.CHANNEL, rec.MESSAGE):
            raw_start = pos if raw_start is None else raw_start
            pos = end
            continue
        if raw_start is not None:
            out.blocks.append(Block(_count(out, False), raw_start, pos - raw_start, False))
            raw_start = None
        if opcode == rec.CHUNK:
            out.blocks.append(Block(_count(out, True), pos, end - pos, True))
        elif opcode in (rec.METADATA, rec.HEADER):
            body = f.read(length)
            try:
                if opcode == rec.HEADER:
                    out.profile = rec.parse_header(body)
                else:
                    name, data = rec.parse_metadata(body)
                    out.metadata.setdefault(name, data)
            except (ValueError, UnicodeDecodeError):
                out.problems.append(f"unreadable {'header' if opcode == 1 else 'metadata'} "
                                    f"record at byte {pos} was skipped")
        elif opcode == rec.MESSAGE_INDEX and out.blocks and out.blocks[-1].is_chunk:
            last = out.blocks[-1]
            if (last.index_end or last.end) == pos:
                out.blocks[-1] = replace(last, index_end=end)
        elif opcode == rec.DATA_END:
            out.data_end = True
            _summary(f, end, size, out)
            break
        elif opcode == rec.FOOTER:
            break
        pos = end
    if raw_start is not None:
        out.blocks.append(Block(_count(out, False), raw_start, pos - raw_start, False))
    return out


def _count(out: Scan, chunks: bool) -> int:
    """Number the next chunk (or run of top-level records) among its kind."""
    out.numbered[chunks] += 1
    return out.numbered[chunks] - 1


def _summary(f: BinaryIO, start: int, size: int, out: Scan) -> None:
    """Read Schema, Channel and Statistics records after DataEnd, if intact."""
    f.seek(start)
    data = f.read(size - start)
    if not data.endswith(rec.MAGIC):
        out.problems.append("the footer is missing or damaged; the data section was read anyway")
    pos = 0
    try:
        while pos + 9 <= len(data):
            opcode, length = rec.RECORD_HEAD.unpack_from(data, pos)
            body = memoryview(data)[pos + 9:pos + 9 + length]
            if len(body) < length or opcode == rec.FOOTER:
                break
            if opcode == rec.SCHEMA:
                out.register(rec.parse_schema(body))
            elif opcode == rec.CHANNEL:
                out.register(rec.parse_channel(body))
            elif opcode == rec.STATISTICS:
                out.counts = rec.parse_statistics(body)[1]
            pos += 9 + length
    except (ValueError, UnicodeDecodeError, struct.error):
        out.problems.append("the summary section is damaged; the data section was read anyway")


def load(f: BinaryIO, block: Block, validate_crc: bool = True) -> tuple[bytes, bytes]:
    """(records of a block, decompressed; its Message Index records or b"").

    ``ValueError`` says what is damaged.
    """
    f.seek(block.offset)
    stop = block.index_end or block.end
    data = f.read(stop - block.offset)
    if len(data) != stop - block.offset:
        raise ValueError("the file changed while it was read")
    if not block.is_chunk:
        return data, b""
    try:
        content = rec.unpack_chunk(memoryview(data)[9:block.length], validate_crc)
    except struct.error as error:
        raise ValueError(f"chunk header is damaged ({error})") from None
    return content, data[block.length:]


_LEN_BYTES, _LOG_BYTES = np.arange(1, 9), np.arange(15, 23)


class Located(NamedTuple):
    """The messages of a chunk, from its Message Index, in file order."""

    chans: np.ndarray  # channel id of each message
    starts: np.ndarray  # offset of each payload in the chunk's records, bytes
    ends: np.ndarray  # offset after each payload, bytes
    logs: np.ndarray  # log time of each message, ns
    #: Schema and Channel records before the first message (the mcap CLI's and library's
    #: first chunk has them), empty for hydrofdi's own chunks.
    declarations: tuple[rec.SchemaInfo | rec.ChannelInfo, ...] = ()


def locate(buf: bytes, index: bytes) -> Located | None:
    """Message offsets from the Message Index, if they account for every byte of ``buf``
    after a leading run of Schema and Channel records (read through ``unindexed.py``).

    None if there is no usable index, or the chunk also holds other records.
    """
    try:
        return _from_index(buf, index)
    except (ValueError, IndexError, struct.error):  # a damaged index: walk the chunk instead
        return None


def _from_index(buf: bytes, index: bytes) -> Located | None:
    pos, parts = 0, []
    while pos + 15 <= len(index):
        opcode, length = rec.RECORD_HEAD.unpack_from(index, pos)
        if opcode == rec.MESSAGE_INDEX:
            cid, nbytes = struct.unpack_from("<HI", index, pos + 9)
            if nbytes > length - 6:
                return None
            pairs = np.frombuffer(index, "<u8", count=nbytes // 8, offset=pos + 15)
            parts.append((cid, pairs[1::2].astype(np.int64)))
        pos += 9 + length
    if not parts or not any(len(o) for _, o in parts):
        return None
    offs = np.concatenate([o for _, o in parts])
    chans = np.concatenate([np.full(len(o), c, np.int64) for c, o in parts])
    order = np.argsort(offs, kind="stable")
    offs, chans = offs[order], chans[order]
    a = np.frombuffer(buf, np.uint8)
    if offs[-1] + 31 > len(a):
        return None
    declarations = _declarations(buf[:offs[0]]) if offs[0] else ()
    if declarations is None:
        return None
    lens = a[offs[:, None] + _LEN_BYTES].view("<u8").ravel().astype(np.int64)
    ends = offs + 9 + lens
    if (ends[-1] != len(a) or (ends[:-1] != offs[1:]).any() or (a[offs] != rec.MESSAGE).any()
            or (lens < 22).any()
            or ((a[offs + 9].astype(np.int64) | (a[offs + 10].astype(np.int64) << 8)) != chans).any()):
        return None
    logs = a[offs[:, None] + _LOG_BYTES].view("<u8").ravel()
    return Located(chans, offs + 31, ends, logs, declarations)


def _declarations(head: bytes) -> tuple[rec.SchemaInfo | rec.ChannelInfo, ...] | None:
    """The Schema and Channel records that ``head`` is made of, or None if it holds others."""
    from mcap.records import Channel, Schema  # the library, as unindexed.records reads through it

    out: list[rec.SchemaInfo | rec.ChannelInfo] = []
    for _, _, _, item in unindexed.records(head):
        if isinstance(item, Schema):
            out.append(unindexed.schema_info(item))
        elif isinstance(item, Channel):
            out.append(unindexed.channel_info(item))
        else:
            return None
    return tuple(out)


def prepare(f: BinaryIO, block: Block, validate_crc: bool = True):
    """:func:`load` a block and locate its messages from the index: (records, located).

    (Loading one block ahead in a worker thread was measured: no gain.)
    """
    buf, index = load(f, block, validate_crc)
    return buf, (locate(buf, index) if index else None)
