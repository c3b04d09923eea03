"""Write rig recordings as MCAP files that follow ``rig-data.md``.

Samples go to ``/rig/sample`` as JSON objects (schema ``hydrofdi.RigSample``,
encoding ``jsonschema``), ground-truth faults to ``/rig/fault``
(``hydrofdi.RigFault``), analysis results to topics added with
:meth:`RecordingWriter.add_topic`. ``log_time`` = ``publish_time`` =
``start_time_ns + round(t * 1e9)``. Schemas and channels are written as
top-level records before the first message that uses them, so a file cut
short keeps them; every finished chunk is flushed to the OS, so a crash loses
at most the chunk in memory (use ``chunk_size=64 * 1024`` for live recording).

With ``ordered=True`` messages are in log-time order in the file, across topics
and chunks, as ``mcap doctor --strict-message-order`` wants and a reader
streaming in order needs: messages written are held until :meth:`RecordingWriter.release` (the caller says
"nothing before this log time is to come", e.g. once every topic of a block is
written), :meth:`~RecordingWriter.flush` or :meth:`~RecordingWriter.close`, then
placed into chunks merged by log time (ties, and each topic's own messages, in
the order written). At most :data:`HOLD_BYTES` are held; beyond, everything
held is placed at once. Without it (the default) every message goes into the
chunk in progress as it is written.

A NaN or infinite value is written as JSON ``null`` (the reader counts and
drops it); an absent field is never written.

Example::

    with RecordingWriter("run.mcap", {"preset": "thesis-sim", "sample_rate_hz": "1000"}) as w:
        w.write_batch({"t": t, "u": u, "x": x, "v": v})
        w.write_fault(2.0, "cross-port-leak", 1e-11)
"""

from __future__ import annotations

import os
import zlib
from collections import deque
from collections.abc import Iterable, Mapping
from types import TracebackType
from typing import overload

import numpy as np
import orjson
from numpy.typing import ArrayLike

from hydrofdi import runtime
from hydrofdi.errors import ParameterError, RecordingError, SampleError
from hydrofdi.io import records as rec
from hydrofdi.io.chunk_copy import SourceChunk
from hydrofdi.io.gather import gathered, message_records
from hydrofdi.io.rows import EncodedRows, NumberText
from hydrofdi.io.channels import (
    FAULT_JSON_SCHEMA,
    FAULT_SCHEMA,
    FAULT_TOPIC,
    FIELDS,
    SAMPLE_SCHEMA,
    SAMPLE_TOPIC,
    missing_fields,
    sample_schema,
)

METADATA_NAME = "hydrofdi.rig"
_LOG_LIMIT_NS = 2**63  # log times are uint64 ns; int64 arithmetic here keeps them below 2**63
_ROWS_PER_SLICE = 50_000  # bounds the Python objects alive while serializing
#: threads compressing chunks ahead: zstd releases the GIL, and writing a results file
#: encodes the next chunks faster than one thread compresses them
COMPRESS_THREADS = 2
#: bytes of message records held for merging by log time before all are placed at once
HOLD_BYTES = 256 << 20


class RecordingWriter:
    """Context manager writing one MCAP recording; see the module docstring.

    Parameters: ``path``; ``metadata`` str->str with at least ``preset`` and
    ``sample_rate_hz``; ``start_time_ns`` (log time of t = 0 s);
    ``chunk_size`` in bytes of uncompressed records (1 MiB for files, ~64 KiB
    live); ``compression`` ``"zstd"``, ``"lz4"`` or ``""``; ``fields`` of the
    samples, else taken from the first sample or batch; ``compress_ahead``: chunks
    compressed on a background thread while the next ones are encoded (0: none, each
    chunk is on disk when it is finished, as a live recording needs; 2 or more for files,
    compressed by up to ``COMPRESS_THREADS`` threads); ``exclusive``: the file must not
    exist yet (FileExistsError when it does), so that no recording is ever overwritten;
    ``ordered``: messages merged by log time (module docstring, :meth:`release`).
    """

    def __init__(self, path: str | os.PathLike[str], metadata: Mapping[str, str], *,
                 start_time_ns: int = 0, chunk_size: int = 1 << 20,
                 compression: str = "zstd", fields: Iterable[str] | None = None,
                 compress_ahead: int = 0, exclusive: bool = False, ordered: bool = False) -> None:
        meta = {str(k): str(v) for k, v in metadata.items()}
        for key in ("preset", "sample_rate_hz"):
            if key not in meta:
                raise ParameterError(f"metadata[{key!r}]", None, "the hydrofdi.rig record "
                                     "needs preset (thesis-sim or thesis-rig) and sample_rate_hz")
        if compression not in ("zstd", "lz4", ""):
            raise ParameterError("compression", compression, 'one of "zstd", "lz4", ""')
        if chunk_size < 1024:
            raise ParameterError("chunk_size", chunk_size, "at least 1024 bytes")
        if fields is not None:
            fields = _checked_fields(list(fields))
        self.start_time_ns, self.chunk_size, self.compression = int(start_time_ns), chunk_size, compression
        self._compress_ahead = max(0, int(compress_ahead))
        self._pool = (runtime.thread_pool(min(self._compress_ahead, COMPRESS_THREADS), "hydrofdi-zstd")
                      if self._compress_ahead else None)
        self._pending: deque = deque()
        try:
            self._file = open(path, "xb" if exclusive else "wb")  # noqa: SIM115 - closed in close()
        except FileExistsError:
            raise
        except OSError as error:
            raise RecordingError(os.fspath(path), f"cannot be written ({error.strerror or error}); "
                                 "check that the folder exists and is writable") from None
        self._offset = self._crc = 0
        self._schemas: list[bytes] = []
        self._schema_ids: set[int] = set()
        self._channels: list[bytes] = []
        self._topics: list[str] = []
        self._counts: dict[int, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._span: list[int] = []  # [first, last] log_time_ns of the whole file
        self._last_log = self.start_time_ns
        self._held: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._held_bytes = 0
        self.ordered = ordered
        self._new_chunk()
        self._write(rec.MAGIC + rec.header("", "hydrofdi"))
        offset, meta_record = self._offset, rec.metadata(METADATA_NAME, meta)
        self._write(meta_record)
        self._metadata_index = rec.record(rec.METADATA_INDEX, np.array(
            [offset, len(meta_record)], "<u8").tobytes() + rec.pack_str(METADATA_NAME))
        self._fields: list[str] | None = list(fields) if fields is not None else None
        self._sample_channel = self._fault_channel = 0
        self.closed = False
        if self._fields is not None:
            self._open_samples(self._fields)

    # ---------------------------------------------------------------- public
    def add_topic(self, topic: str, schema_name: str, json_schema: dict) -> int:
        """Register a JSON topic (e.g. ``/fdi/residual``); returns its channel id."""
        if topic in self._topics:
            raise ParameterError("topic", topic, f"a topic not yet in the file ({self._topics})")
        channel_id = max(self._counts, default=0) + 1
        schema_id = max(self._schema_ids, default=0) + 1
        self._declare(channel_id, topic, "json", schema_id, schema_name, "jsonschema",
                      orjson.dumps(json_schema))
        return channel_id

    def adopt_channel(self, channel: rec.ChannelInfo, schema: rec.SchemaInfo | None) -> None:
        """Declare a channel of another MCAP file under its own id (and its schema under
        its own id), so that file's chunks can be copied in (:meth:`copy_chunk`)."""
        if channel.id in self._counts or channel.topic in self._topics:
            raise ParameterError("channel", channel.topic, "a channel id and topic not yet in the file")
        schema_id = schema.id if schema is not None else 0
        if schema is not None and schema_id in self._schema_ids:
            raise ParameterError("schema", schema.name, "a schema id not yet in the file")
        self._declare(channel.id, channel.topic, channel.encoding, schema_id,
                      schema.name if schema else "", schema.encoding if schema else "",
                      schema.data if schema else b"")

    def _declare(self, channel_id: int, topic: str, message_encoding: str, schema_id: int,
                 schema_name: str, schema_encoding: str, schema_data: bytes) -> None:
        while self._pending:  # after the chunks before it, however many are compressed ahead
            self._write_pending()
        self._topics.append(topic)
        records = b""
        if schema_id:
            self._schema_ids.add(schema_id)
            self._schemas.append(rec.schema(schema_id, schema_name, schema_encoding, schema_data))
            records = self._schemas[-1]
        self._channels.append(rec.channel(channel_id, schema_id, topic, message_encoding))
        self._write(records + self._channels[-1])
        self._counts[channel_id] = 0

    def copy_chunk(self, chunk: SourceChunk, record: bytes, indexes: bytes) -> None:
        """Add a Chunk record of another file as it is, with its Message Index records
        (``chunk_copy.py``); its channels must have been adopted. It goes into the file
        after the chunks already finished, without waiting for their compression."""
        unknown = set(chunk.counts) - set(self._counts)
        if unknown:
            raise ParameterError("chunk", sorted(unknown), "channels adopted with adopt_channel")
        self.release()
        self._finish_chunk()  # the copy goes after every message written before it
        self._pending.append((None, chunk, record, indexes))
        while len(self._pending) > self._compress_ahead:
            self._write_pending()
        for cid, n in chunk.counts.items():
            self._counts[cid] += n
        if chunk.counts:
            _widen(self._span, chunk.start_ns, chunk.end_ns)

    def copy_messages(self, chunk_record: bytes) -> None:
        """Write the Message records of another file's Chunk record (its whole record, with
        opcode and length) as they are (bytes, sequence numbers, log times); its channels must
        have been adopted. Unlike :meth:`copy_chunk` they are merged with the other topics
        when the writer is ``ordered``."""
        content = np.frombuffer(rec.unpack_chunk(memoryview(chunk_record)[9:]), np.uint8)
        starts, sizes, channels, logs = message_records(content)
        unknown = set(np.unique(channels).tolist()) - set(self._counts)
        if unknown:
            raise ParameterError("chunk", sorted(unknown), "channels adopted with adopt_channel")
        for cid in np.unique(channels):
            mine = channels == cid
            block = gathered(content, starts[mine], sizes[mine])
            self._add_records(int(cid), block.data, sizes[mine], logs[mine])

    def write_message(self, channel_id: int, t_s: float, message: Mapping[str, object],
                      log_time_ns: int | None = None) -> None:
        """Write one JSON message at ``t_s`` (s since start) on a channel from add_topic;
        ``log_time_ns`` overrides its log time (e.g. the source recording's)."""
        if channel_id not in self._counts:
            raise ParameterError("channel_id", channel_id, f"one of {sorted(self._counts)}")
        payload = orjson.dumps(message, option=orjson.OPT_SERIALIZE_NUMPY)
        log = self._log_ns(t_s, self._counts[channel_id]) if log_time_ns is None else int(log_time_ns)
        self._add_one(channel_id, log, payload)

    def write_rows(self, channel_id: int, columns: Mapping[str, ArrayLike],
                   log_time_ns: np.ndarray | None = None) -> None:
        """Write many flat numeric messages at once: parallel arrays including ``t`` (s).

        NaN becomes JSON null. For the analysis's ``/fdi/...`` result topics.
        ``log_time_ns``: each message's log time (the source recording's), else
        ``start_time_ns + round(t * 1e9)``.
        """
        if channel_id not in self._counts:
            raise ParameterError("channel_id", channel_id, f"one of {sorted(self._counts)}")
        names = list(columns)
        cols = [np.asarray(columns[k], dtype=np.float64).reshape(-1) for k in names]
        if "t" not in names or len({len(c) for c in cols}) > 1:
            raise ParameterError("columns", names, "parallel arrays of one length, including t")
        log = _checked_log_times(log_time_ns, len(cols[0]))
        for lo in range(0, len(cols[0]), _ROWS_PER_SLICE):
            self._add_rows(channel_id, names, [c[lo:lo + _ROWS_PER_SLICE] for c in cols],
                           None if log is None else log[lo:lo + _ROWS_PER_SLICE])

    def write_text_rows(self, channel_id: int, numbers: NumberText, fields: Mapping[str, str],
                        log_time_ns: np.ndarray | None = None) -> None:
        """Write each row of ``numbers`` (numbers encoded once, ``rows.py``, e.g. for several
        topics and a CSV) as one message ``{key: that row's number of column fields[key]}``,
        the bytes :meth:`write_rows` writes; ``log_time_ns`` as there."""
        if channel_id not in self._counts:
            raise ParameterError("channel_id", channel_id, f"one of {sorted(self._counts)}")
        if "t" not in fields or set(fields.values()) - set(numbers.names):
            raise ParameterError("fields", dict(fields), f"keys including t, each naming a column "
                                 f"of the text ({numbers.names})")
        log = _checked_log_times(log_time_ns, len(numbers))
        if not len(numbers):
            return
        if log is None:
            log = self._row_log_times(channel_id, numbers.column(fields["t"]))
        self._add_text_rows(channel_id, numbers, fields, log)

    def write_encoded(self, rows: EncodedRows) -> None:
        """Write message records made ahead (``NumberText.encoded``, e.g. on another thread);
        their sequence numbers must go on from the channel's messages so far."""
        if rows.channel_id not in self._counts:
            raise ParameterError("channel_id", rows.channel_id, f"one of {sorted(self._counts)}")
        if rows.first_sequence != self._counts[rows.channel_id]:
            raise ParameterError("first_sequence", rows.first_sequence, f"{self._counts[rows.channel_id]}, "
                                 f"the number of messages written on channel {rows.channel_id} so far")
        self._add_records(rows.channel_id, rows.records, rows.sizes,
                          _checked_log_times(rows.log_ns, len(rows.sizes)))

    def write_sample(self, sample: Mapping[str, float]) -> None:
        """Write one sample ``{"t": s, "u": V, "x": m, ...}`` (floats, SI units)."""
        fields = self._check_fields(sample.keys(), self._counts.get(self._sample_channel, 0))
        payload = orjson.dumps({f: float(sample[f]) for f in fields})
        cid = self._sample_channel
        self._add_one(cid, self._log_ns(float(sample["t"]), self._counts[cid]), payload)

    def write_batch(self, samples: Mapping[str, np.ndarray], log_time_ns: np.ndarray | None = None) -> None:
        """Write parallel arrays ``{"t": [...], "u": [...], ...}`` (SI units), in time order;
        ``log_time_ns`` as in :meth:`write_rows`."""
        cols = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in samples.items()}
        lengths = {len(c) for c in cols.values()}
        if len(lengths) > 1:
            raise ParameterError("samples", {k: len(c) for k, c in cols.items()},
                                 "arrays of one length (parallel arrays, one entry per sample)")
        first = self._counts.get(self._sample_channel, 0)
        fields = self._check_fields(cols.keys(), first)
        n = lengths.pop() if lengths else 0
        log = _checked_log_times(log_time_ns, n)
        for lo in range(0, n, _ROWS_PER_SLICE):
            part = [cols[f][lo:lo + _ROWS_PER_SLICE] for f in fields]
            self._add_rows(self._sample_channel, fields, part,
                           None if log is None else log[lo:lo + _ROWS_PER_SLICE])

    def write_fault(self, t_s: float, kind: str, value: float) -> None:
        """Write a ground-truth fault onset ``{t (s), kind, value (SI)}`` on ``/rig/fault``."""
        if not self._fault_channel:
            self._fault_channel = self.add_topic(FAULT_TOPIC, FAULT_SCHEMA, FAULT_JSON_SCHEMA)
        self.write_message(self._fault_channel, t_s, {"t": t_s, "kind": kind, "value": value})

    @property
    def last_log_ns(self) -> int:
        """The log time of the last message written (``start_time_ns`` before any)."""
        return self._last_log

    def release(self, until_ns: int | None = None) -> None:
        """Place the messages held with log times up to ``until_ns`` (all: None) into chunks,
        merged by log time; the caller writes no message before ``until_ns`` after this."""
        if not self._held:
            return
        channels, data, starts, sizes, logs = (np.concatenate(parts) for parts in zip(*self._held))
        self._held, self._held_bytes = [], 0
        # Merged by log time, each channel's messages in the order written (a channel whose own
        # log times go back stays as written: its key is the greatest log time so far).
        key = logs.copy()
        for cid in np.unique(channels):
            mine = np.flatnonzero(channels == cid)
            key[mine] = np.maximum.accumulate(logs[mine])
        due = np.ones(len(logs), bool) if until_ns is None else key <= until_ns
        order = np.flatnonzero(due)
        order = order[np.argsort(key[order], kind="stable")]
        if not due.all():
            kept = np.flatnonzero(~due)
            self._hold(channels[kept], *_gathered(data, starts[kept], sizes[kept]), logs[kept])
        self._place(channels[order], data, starts[order], sizes[order], logs[order])

    def flush(self) -> None:
        """Finish the chunk in progress and hand everything to the OS."""
        self.release()
        self._finish_chunk()
        while self._pending:
            self._write_pending()
        self._file.flush()

    def close(self) -> None:
        """Write the last chunk, the summary and the footer, then close the file."""
        if self.closed:
            return
        self.closed = True
        try:
            self.release()
            self._finish_chunk()
            while self._pending:
                self._write_pending()
            self._write(rec.record(rec.DATA_END, np.uint32(self._crc).tobytes()))
            self._write_summary()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
            self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()

    # ---------------------------------------------------------------- samples
    def _open_samples(self, fields: list[str]) -> None:
        self._fields = _checked_fields(fields)
        self._sample_channel = self.add_topic(SAMPLE_TOPIC, SAMPLE_SCHEMA,
                                              sample_schema(self._fields))

    def _check_fields(self, keys: Iterable[str], index: int) -> list[str]:
        keys = list(keys)
        if not self._sample_channel:
            self._open_samples(keys)
        assert self._fields is not None, "the sample channel is opened with its fields"
        if set(keys) != set(self._fields):
            raise SampleError(index, f"has fields {sorted(keys)}, the recording has "
                              f"{self._fields}; every sample must carry the same fields")
        return self._fields

    def _log_ns(self, t_s: float, index: int) -> int:
        if not np.isfinite(t_s):
            return self._last_log
        at = self.start_time_ns + t_s * 1e9  # float: t_s * 1e9 may be inf
        if at >= _LOG_LIMIT_NS:
            raise SampleError(index, f"t={t_s} s is past the last log time MCAP holds "
                              f"(log time = start + t must stay below {_LOG_LIMIT_NS} ns, "
                              "the year 2262); check the time column")
        if at < 0:
            raise SampleError(index, f"t={t_s} s is before the start (log time < 0); "
                              "raise start_time_ns or shift t")
        return max(self.start_time_ns + round(t_s * 1e9), 0)

    # ---------------------------------------------------------------- chunks
    def _write(self, data: bytes) -> None:
        self._file.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._offset += len(data)

    def _new_chunk(self) -> None:
        self._parts: list[bytes | memoryview] = []
        self._size = 0
        # per channel: its messages' (log times, offsets) in this chunk, in pieces
        self._index: dict[int, list[tuple[np.ndarray | list[int], np.ndarray | list[int]]]] = {}
        self._chunk_span: list[int] = []

    def _note(self, channel_id: int, logs: np.ndarray | list[int], offsets: np.ndarray | list[int],
              first_ns: int, last_ns: int) -> None:
        """Index messages of this chunk; ``first_ns``/``last_ns``: their earliest/latest log time."""
        self._index.setdefault(channel_id, []).append((logs, offsets))
        for span in (self._chunk_span, self._span):
            _widen(span, first_ns, last_ns)

    def _add_one(self, channel_id: int, log_ns: int, payload: bytes) -> None:
        seq = self._counts[channel_id] & 0xFFFFFFFF
        head = rec.MESSAGE_HEAD.pack(rec.MESSAGE, 22 + len(payload), channel_id, seq, log_ns, log_ns)
        record = np.frombuffer(head + payload, np.uint8)
        self._add_records(channel_id, record.data, np.array([len(record)]), np.array([log_ns], np.int64))

    def _add_rows(self, channel_id: int, fields: list[str], cols: list[np.ndarray],
                  log_ns: np.ndarray | None = None) -> None:
        """Encode rows in one pass (``rows.py``) and add them chunk by chunk.

        ``log_ns``: each row's log time; by default ``start_time_ns + round(t * 1e9)``."""
        if not len(cols[0]):
            return
        log = self._row_log_times(channel_id, cols[fields.index("t")]) if log_ns is None else log_ns
        self._add_text_rows(channel_id, NumberText(dict(zip(fields, cols))), {f: f for f in fields}, log)

    def _add_text_rows(self, channel_id: int, numbers: NumberText, fields: Mapping[str, str],
                       log: np.ndarray) -> None:
        """Add the rows of ``numbers`` as messages."""
        if len(numbers):
            rows = numbers.encoded(fields, channel_id, self._counts[channel_id], log)
            self._add_records(channel_id, rows.records, rows.sizes, log)

    def _add_records(self, channel_id: int, records: memoryview, size: np.ndarray, log: np.ndarray) -> None:
        """Hold Message records (each ``size[i]`` bytes, at log time ``log[i]``) until released."""
        n = len(size)
        if not n:
            return
        self._counts[channel_id] += n
        self._last_log = int(log[-1])
        data = np.frombuffer(records, np.uint8, int(np.sum(size)))
        self._hold(np.full(n, channel_id, np.int64), data, np.cumsum(size) - size, np.asarray(size, np.int64),
                   np.asarray(log, np.int64))

    def _hold(self, channels: np.ndarray, data: np.ndarray, starts: np.ndarray, sizes: np.ndarray,
              logs: np.ndarray) -> None:
        if len(sizes):
            at = self._held_bytes
            self._held.append((channels, data, starts + at, sizes, logs))
            self._held_bytes += len(data)
            if not self.ordered or self._held_bytes > HOLD_BYTES:
                self.release()

    def _place(self, channels: np.ndarray, data: np.ndarray, starts: np.ndarray, sizes: np.ndarray,
               logs: np.ndarray) -> None:
        """Put the records at ``data[starts[i]:starts[i] + sizes[i]]`` into chunks in this order."""
        n = len(sizes)
        ends = np.cumsum(sizes)
        lo = 0
        while lo < n:  # one group per chunk: fill up to chunk_size, then finish it
            base = int(ends[lo - 1]) if lo else 0
            hi = min(n, int(np.searchsorted(ends, base + self.chunk_size - self._size, side="left")) + 1)
            block, _, _ = _gathered(data, starts[lo:hi], sizes[lo:hi])
            offsets = self._size + ends[lo:hi] - sizes[lo:hi] - base
            group, group_logs = channels[lo:hi], logs[lo:hi]
            for cid in np.unique(group):
                mine = group == cid
                self._note(int(cid), group_logs[mine], offsets[mine], int(group_logs[mine].min()),
                           int(group_logs[mine].max()))
            self._parts.append(block.data)
            self._size += len(block)
            if self._size >= self.chunk_size:
                self._finish_chunk()
            lo = hi

    def _row_log_times(self, channel_id: int, t: np.ndarray) -> np.ndarray:
        """``start_time_ns + round(t * 1e9)`` per row; a NaN t takes the previous log time."""
        n = len(t)
        ok = np.isfinite(t)
        with np.errstate(over="ignore", invalid="ignore"):
            at = self.start_time_ns + np.where(ok, t, 0.0) * 1e9
        far = (at >= _LOG_LIMIT_NS) | (at < 0)
        if far.any():
            first = int(np.flatnonzero(far)[0])
            self._log_ns(float(t[first]), self._counts[channel_id] + first)  # raises
        log = self.start_time_ns + np.round(np.where(ok, t, 0.0) * 1e9).astype(np.int64)
        if not ok.all():  # NaN t: reuse the previous message's log time
            prev = np.maximum.accumulate(np.where(ok, np.arange(n), -1))
            log = np.where(prev >= 0, log[np.maximum(prev, 0)], self._last_log)
        if (log < 0).any():
            first = int(np.flatnonzero(log < 0)[0])
            self._log_ns(float(t[first]), self._counts[channel_id] + first)  # raises
        return log

    def _finish_chunk(self) -> None:
        if not self._index:
            return
        parts = self._parts
        if self._pool is None:
            self._write_chunk(rec.compress_parts(parts, self.compression), self._chunk_span, self._index)
        else:  # compress and check-sum on the background thread (both release the GIL)
            future = self._pool.submit(rec.compress_parts, parts, self.compression)
            self._pending.append((future, self._chunk_span, self._index))
            while len(self._pending) > self._compress_ahead:
                self._write_pending()
        self._new_chunk()

    def _write_pending(self) -> None:
        future, *rest = self._pending.popleft()
        if future is None:
            self._write_copied(*rest)
        else:
            span, index = rest
            self._write_chunk(future.result(), span, index)

    def _write_copied(self, chunk: SourceChunk, record: bytes, indexes: bytes) -> None:
        chunk_offset = self._offset
        self._write(record)
        index_offsets = {cid: self._offset + at for cid, at in sorted(chunk.index_at.items())}
        self._write(indexes)
        self._chunk_indexes.append(rec.chunk_index(
            chunk.start_ns, chunk.end_ns, chunk_offset, len(record), index_offsets, len(indexes),
            chunk.compression, chunk.compressed_size, chunk.uncompressed_size))
        self._file.flush()

    def _write_chunk(self, packed: tuple[bytes, int, int], span: list[int],
                     index: dict[int, list[tuple[np.ndarray | list[int], np.ndarray | list[int]]]]) -> None:
        """The Chunk record of ``packed`` (compressed, CRC-32 and size of its content), then its
        Message Index records."""
        start, end = span
        chunk_offset = self._offset
        compressed, crc, content_size = packed
        self._write(rec.chunk_head(start, end, content_size, crc, self.compression, len(compressed)))
        self._write(compressed)
        record_length = self._offset - chunk_offset
        index_offsets, index_start = {}, self._offset
        for cid, pieces in sorted(index.items()):
            pairs = np.column_stack([np.concatenate([np.asarray(t, np.int64) for t, _ in pieces]),
                                     np.concatenate([np.asarray(o, np.int64) for _, o in pieces])])
            index_offsets[cid] = self._offset
            self._write(rec.message_index(cid, pairs.astype("<u8").tobytes()))
        self._chunk_indexes.append(rec.chunk_index(
            start, end, chunk_offset, record_length, index_offsets, self._offset - index_start,
            self.compression, len(compressed), content_size))
        self._file.flush()

    def _write_summary(self) -> None:
        span = self._span or [0, 0]
        stats = rec.statistics(sum(self._counts.values()), len(self._schemas), len(self._channels),
                               1, len(self._chunk_indexes), span[0], span[1], self._counts)
        self._file.write(rec.summary_and_footer(self._offset, [
            (rec.SCHEMA, self._schemas), (rec.CHANNEL, self._channels),
            (rec.STATISTICS, [stats]), (rec.CHUNK_INDEX, self._chunk_indexes),
            (rec.METADATA_INDEX, [self._metadata_index])]))


def _gathered(data: np.ndarray, starts: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The byte ranges ``data[starts[i]:starts[i] + sizes[i]]`` one after another, with their
    new starts and sizes."""
    new_starts = np.cumsum(sizes) - sizes
    if len(starts) and starts[0] == 0 and np.array_equal(starts, new_starts) and len(data) == int(sizes.sum()):
        return data, new_starts, sizes
    return gathered(data, starts, sizes), new_starts, sizes


def _widen(span: list[int], first_ns: int, last_ns: int) -> None:
    """Make ``span`` ([first, last] log time, or [] for none yet) cover first_ns..last_ns."""
    span[:] = [min(span[0], first_ns), max(span[1], last_ns)] if span else [first_ns, last_ns]


@overload
def _checked_log_times(log_time_ns: np.ndarray, n: int) -> np.ndarray: ...
@overload
def _checked_log_times(log_time_ns: None, n: int) -> None: ...
@overload
def _checked_log_times(log_time_ns: np.ndarray | None, n: int) -> np.ndarray | None: ...


def _checked_log_times(log_time_ns: np.ndarray | None, n: int) -> np.ndarray | None:
    """``log_time_ns`` as int64, one per row and within MCAP's range; ParameterError if not."""
    if log_time_ns is None:
        return None
    log = np.asarray(log_time_ns).reshape(-1)
    if len(log) != n or (n and (log.min() < 0 or log.max() >= _LOG_LIMIT_NS)):
        raise ParameterError("log_time_ns", f"{len(log)} values", f"{n} log times in [0, 2**63) ns, "
                             "one per row")
    return log.astype(np.int64)


def _checked_fields(fields: list[str]) -> list[str]:
    """The sample fields in canonical order; ``ParameterError`` if unknown or incomplete."""
    unknown = [f for f in fields if f not in FIELDS]
    if unknown or missing_fields(fields):
        raise ParameterError("fields", fields, "t, u, one of x/v, optionally p_a, p_b, "
                             f"p_s (unknown: {unknown}, missing: {missing_fields(fields)})")
    return [f for f in FIELDS if f in fields]


def write_recording(path: str | os.PathLike[str], samples: Mapping[str, np.ndarray],
                    metadata: Mapping[str, str], faults: Iterable[Mapping[str, object]] = (),
                    start_time_ns: int = 0, chunk_size: int = 1 << 20) -> None:
    """Write a whole recording: parallel sample arrays (SI units), metadata, faults ``{t, kind, value}``.

    The faults are written first and held until the samples reach them, so the file is in
    log-time order while it holds no more than a slice of samples at a time."""
    with RecordingWriter(path, metadata, start_time_ns=start_time_ns, chunk_size=chunk_size,
                         compress_ahead=2, ordered=True, fields=list(samples)) as writer:
        for fault in faults:
            writer.write_fault(float(fault["t"]), str(fault["kind"]), fault["value"])  # type: ignore[arg-type]
        n = len(np.asarray(samples["t"]).reshape(-1)) if "t" in samples else 0
        for lo in range(0, n, _ROWS_PER_SLICE):
            writer.write_batch({k: np.asarray(v).reshape(-1)[lo:lo + _ROWS_PER_SLICE] for k, v in samples.items()})
            writer.release(writer.last_log_ns)
