"""The MCAP binary format, as far as hydrofdi writes and reads it.

Every record is ``opcode (uint8) | length (uint64 LE) | body``; strings are a
uint32 byte length then UTF-8, maps a uint32 byte length then entries. See the
MCAP specification (mcap.dev/spec). Times are uint64 ns (``log_time_ns``).

This module only packs and unpacks bytes; it knows nothing about rig data.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass

import lz4.frame
import zstandard

MAGIC = b"\x89MCAP0\r\n"

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT, ATTACHMENT_INDEX = 0x06, 0x07, 0x08, 0x09, 0x0A
STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
KNOWN_OPCODES = frozenset(range(0x01, 0x10))

RECORD_HEAD = struct.Struct("<BQ")  # opcode, body length
MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
MESSAGE_WALK = struct.Struct("<BQHIQ")  # the first 23 bytes, enough to route a message
CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression len
#: Largest uncompressed chunk read (bytes): hydrofdi writes 64 KiB-1 MiB, the mcap CLI 4 MiB.
MAX_CHUNK_BYTES = 256 << 20
#: Largest ratio of a chunk's records to its compressed bytes read, for chunks above
#: :data:`RATIO_FREE_BYTES`: hydrofdi's own chunks measured 3.4-7.3 (7.3: samples whose values do
#: not change), a stream of such samples alone 85; 255 MiB of zeros in 8 KB is 32 000. Beyond it a
#: chunk is named a decompression bomb before a byte of it is decompressed.
MAX_COMPRESSION_RATIO = 1000
#: Chunks up to this size (bytes of records) are read at any ratio: four times the mcap CLI's
#: chunk, so a foreign file's chunk of a blank camera image is not refused.
RATIO_FREE_BYTES = 16 << 20
FOOTER_SIZE = 9 + 20  # record head + summary_start, summary_offset_start, crc
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


# --------------------------------------------------------------------------- packing
def pack_str(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


def pack_map(data: Mapping[str, str]) -> bytes:
    body = b"".join(pack_str(k) + pack_str(v) for k, v in data.items())
    return _U32.pack(len(body)) + body


def record(opcode: int, body: bytes) -> bytes:
    return RECORD_HEAD.pack(opcode, len(body)) + body


def header(profile: str, library: str) -> bytes:
    return record(HEADER, pack_str(profile) + pack_str(library))


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    body = _U16.pack(schema_id) + pack_str(name) + pack_str(encoding) + _U32.pack(len(data))
    return record(SCHEMA, body + data)


def channel(channel_id: int, schema_id: int, topic: str, encoding: str) -> bytes:
    body = struct.pack("<HH", channel_id, schema_id) + pack_str(topic) + pack_str(encoding)
    return record(CHANNEL, body + pack_map({}))


def metadata(name: str, data: Mapping[str, str]) -> bytes:
    return record(METADATA, pack_str(name) + pack_map(data))


def chunk(start_ns: int, end_ns: int, content: bytes, compressed: bytes, compression: str,
          crc: int | None = None) -> bytes:
    """``crc``: ``zlib.crc32(content)`` if already known (computed here otherwise)."""
    crc = zlib.crc32(content) if crc is None else crc
    return chunk_head(start_ns, end_ns, len(content), crc, compression, len(compressed)) + compressed


def chunk_head(start_ns: int, end_ns: int, content_size: int, crc: int, compression: str,
               compressed_size: int) -> bytes:
    """A Chunk record up to its compressed bytes, which follow it in the file (so a large
    chunk is not copied to be framed)."""
    fixed = struct.pack("<QQQI", start_ns, end_ns, content_size, crc) + pack_str(compression)
    return RECORD_HEAD.pack(CHUNK, len(fixed) + 8 + compressed_size) + fixed + _U64.pack(compressed_size)


def message_index(channel_id: int, pairs: bytes) -> bytes:
    """``pairs``: packed (log_time_ns uint64, offset uint64) entries."""
    return record(MESSAGE_INDEX, _U16.pack(channel_id) + _U32.pack(len(pairs)) + pairs)


def chunk_index(start_ns: int, end_ns: int, offset: int, length: int,
                index_offsets: Mapping[int, int], index_length: int,
                compression: str, compressed_size: int, uncompressed_size: int) -> bytes:
    offsets = b"".join(struct.pack("<HQ", k, v) for k, v in index_offsets.items())
    body = (struct.pack("<QQQQ", start_ns, end_ns, offset, length) + _U32.pack(len(offsets))
            + offsets + _U64.pack(index_length) + pack_str(compression)
            + struct.pack("<QQ", compressed_size, uncompressed_size))
    return record(CHUNK_INDEX, body)


def statistics(message_count: int, schema_count: int, channel_count: int, metadata_count: int,
               chunk_count: int, start_ns: int, end_ns: int, per_channel: Mapping[int, int],
               attachment_count: int = 0) -> bytes:
    counts = b"".join(struct.pack("<HQ", k, v) for k, v in per_channel.items())
    body = struct.pack("<QHIIIIQQ", message_count, schema_count, channel_count, attachment_count,
                       metadata_count, chunk_count, start_ns, end_ns)
    return record(STATISTICS, body + _U32.pack(len(counts)) + counts)


def summary_and_footer(start: int, groups: list[tuple[int, list[bytes]]]) -> bytes:
    """Summary section at file offset ``start`` (record groups by opcode), offsets, footer, magic."""
    body, offsets, pos = [], [], start
    for opcode, items in groups:
        data = b"".join(items)
        if data:
            body.append(data)
            offsets.append(record(SUMMARY_OFFSET, struct.pack("<BQQ", opcode, pos, len(data))))
            pos += len(data)
    summary = b"".join(body) + b"".join(offsets)
    head = RECORD_HEAD.pack(FOOTER, 20) + struct.pack("<QQ", start, pos)
    crc = zlib.crc32(head, zlib.crc32(summary))  # summary bytes, then the footer up to its crc
    return summary + head + _U32.pack(crc) + MAGIC


#: zstd level of written chunks: level 1 measured 2x faster than the default 3 on rig
#: chunks, and no larger (JSON numbers: 0.38 of the records' size against 0.40).
ZSTD_LEVEL = 1
#: log2 of zstd's match table: level 1 has 14. With 12 the table stays in the CPU's cache:
#: on rig samples' chunks 1.2x as fast and 4 % smaller, on analysis results' chunks 1.1x
#: as fast and 4 % smaller (medians of 4 runs; docs/decisions/030-zstd-settings.md).
ZSTD_HASH_LOG = 12
_ZSTD_PARAMETERS = zstandard.ZstdCompressionParameters.from_level(ZSTD_LEVEL, hash_log=ZSTD_HASH_LOG)


def compress(content: bytes, compression: str) -> bytes:
    if compression == "zstd":
        return zstandard.ZstdCompressor(compression_params=_ZSTD_PARAMETERS).compress(content)
    if compression == "lz4":
        return lz4.frame.compress(content)
    return content


def compress_parts(parts: list, compression: str) -> tuple[bytes, int, int]:
    """(compressed, CRC-32, size) of the content that is ``parts`` (bytes-like) joined. The
    join is here so that it runs on the thread that compresses, not the writer's."""
    content = b"".join(parts)
    return compress(content, compression), zlib.crc32(content), len(content)


# --------------------------------------------------------------------------- unpacking
class Cursor:
    """Reads fields from a record body; raises ``ValueError`` past its end."""

    def __init__(self, body: bytes | memoryview) -> None:
        self.body, self.pos = memoryview(body), 0

    def take(self, size: int) -> memoryview:
        if self.pos + size > len(self.body):
            raise ValueError("field runs past the end of its record")
        out = self.body[self.pos:self.pos + size]
        self.pos += size
        return out

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def string(self) -> str:
        return str(self.take(self.u32()), "utf-8")

    def map(self) -> dict[str, str]:
        end = self.u32() + self.pos
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out

    def id_map(self) -> dict[int, int]:
        end = self.u32() + self.pos
        out = {}
        while self.pos < end:
            key = self.u16()
            out[key] = self.u64()
        return out


@dataclass(frozen=True)
class SchemaInfo:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelInfo:
    id: int
    schema_id: int
    topic: str
    encoding: str


def parse_schema(body: bytes | memoryview) -> SchemaInfo:
    cur = Cursor(body)
    sid, name, encoding = cur.u16(), cur.string(), cur.string()
    return SchemaInfo(sid, name, encoding, bytes(cur.take(cur.u32())))


def parse_channel(body: bytes | memoryview) -> ChannelInfo:
    cur = Cursor(body)
    cid, sid = cur.u16(), cur.u16()
    return ChannelInfo(cid, sid, cur.string(), cur.string())


def parse_metadata(body: bytes | memoryview) -> tuple[str, dict[str, str]]:
    cur = Cursor(body)
    return cur.string(), cur.map()


def parse_header(body: bytes | memoryview) -> str:
    """The profile string (``""``, ``"ros1"``, ``"ros2"``, ...)."""
    return Cursor(body).string()


def parse_statistics(body: bytes | memoryview) -> tuple[int, dict[int, int]]:
    """(message_count, {channel_id: message_count})."""
    cur = Cursor(body)
    count = cur.u64()
    cur.take(2 + 4 + 4 + 4 + 4 + 8 + 8)
    return count, cur.id_map()


def unpack_chunk(body: bytes | memoryview, validate_crc: bool = True) -> bytes:
    """Decompress a Chunk record body to its records; ``ValueError`` if damaged.

    The output is bounded by the size the chunk states (at most
    :data:`MAX_CHUNK_BYTES`), so a hostile chunk cannot make it allocate more.
    """
    _, _, size, crc, name_len = CHUNK_FIXED.unpack_from(body, 0)
    cur = Cursor(body)
    cur.pos = CHUNK_FIXED.size
    compression = str(cur.take(name_len), "utf-8")
    data = cur.take(cur.u64())
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"it says it holds {size} bytes of records, more than the "
                         f"{MAX_CHUNK_BYTES >> 20} MiB hydrofdi accepts in one chunk")
    if compression and size > max(RATIO_FREE_BYTES, MAX_COMPRESSION_RATIO * len(data)):
        raise ValueError(f"it says its {len(data)} compressed bytes hold {size} bytes of records, "
                         f"{size / max(len(data), 1):.0f} times as many: a decompression bomb, not "
                         f"a recording (recordings compress at most {MAX_COMPRESSION_RATIO} times; "
                         "it was not decompressed)")
    try:
        content = _decompress(data, compression, size)
    except MemoryError:
        raise ValueError(f"there is not enough memory to decompress its {size} bytes of records "
                         "(free some, or raise the process's limit)") from None
    except (zstandard.ZstdError, RuntimeError, OverflowError) as error:
        raise ValueError(f"{compression} decompression failed ({error or type(error).__name__})"
                         ) from error
    if len(content) != size:
        raise ValueError(f"decompressed to {len(content)} bytes, the chunk says {size}")
    if validate_crc and crc and zlib.crc32(content) != crc:
        raise ValueError(f"CRC mismatch (stored {crc:#010x}, computed {zlib.crc32(content):#010x})")
    return content


def _decompress(data: memoryview, compression: str, size: int) -> bytes:
    """At most ``size + 1`` bytes of ``data`` decompressed (one more tells it is too long)."""
    if compression == "zstd":
        stated = zstandard.get_frame_parameters(data).content_size
        if stated not in (0, zstandard.CONTENTSIZE_UNKNOWN) and stated != size:
            raise ValueError(f"its zstd frame says {stated} bytes, the chunk says {size}")
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size + 1)
    if compression == "lz4":
        decompressor = lz4.frame.LZ4FrameDecompressor()
        content = decompressor.decompress(data, max_length=size + 1)
        if len(content) <= size and not decompressor.eof:
            raise ValueError("its lz4 frame is incomplete")
        return content
    if compression == "":
        return bytes(data)
    raise ValueError(f"unsupported compression {compression!r} (zstd, lz4 or none)")
