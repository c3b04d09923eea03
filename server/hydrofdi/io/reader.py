"""Read rig recordings (MCAP) into float64 arrays, fast and defensively.

:func:`open_recording` scans the file (``blocks.open_file``), reads the
``hydrofdi.rig`` metadata, finds the fields and checks the required ones
(``plan.make_plan``); :meth:`Recording.iter_batches`
then streams parallel arrays ``{"t": s, "u": V, "x": m, "v": m/s, "p_a": Pa,
...}`` in file order. The data section is read chunk by chunk in file order
(never through the footer), each chunk decoded in bulk (see ``decode.py``).

Policies (rig-data.md):

- Samples with a missing field, a NaN/null/inf value or a ``t`` not greater
  than every earlier ``t`` are dropped and counted in :attr:`Recording.dropped`
  (keys ``missing_field``, ``nan``, ``non_increasing_t``), with a warning.
- Messages that never become samples are skipped and counted in
  :attr:`Recording.skipped`, with a warning: ``unreadable`` (bytes that are
  not JSON: not UTF-8, empty, cut, nested too deep), ``undeclared_channel``
  (a channel id no Channel record declares), ``unknown_record`` (a record
  that does not belong inside a chunk, or a Message too short for its header).
- Only regular files are read: a FIFO or a device is refused up front.
- Message encoding ``json`` is matched in any case (``JSON`` too).
- A file cut short (crashed recorder) yields every complete chunk, then a
  warning saying how much was lost; if not one sample can be read it raises.
  ``recover.py`` writes a finished copy of such a file for other tools.
- A chunk that fails to decompress or whose CRC does not match raises
  :class:`RecordingError` naming the chunk and its byte offset. Batches before
  it have been yielded, but the file is not read past it: skipping a chunk
  would leave a silent gap that the observer would integrate across.
- ``/rig/fault`` is never read here; use :func:`read_faults`.
"""

from __future__ import annotations

import os
import struct
import threading
from collections import deque
from collections.abc import Generator, Mapping

import numpy as np

from hydrofdi import runtime
from hydrofdi.errors import ParameterError, RecordingError
from hydrofdi.io import plan as planning
from hydrofdi.io.blocks import RecordingFile, describe, open_file
from hydrofdi.io.channels import FAULT_TOPIC, Aligner
from hydrofdi.io.chunk_copy import SourceChunks, copyable_chunks
from hydrofdi.io.decode import PayloadError, column, decode_objects, decode_one
from hydrofdi.io.fastjson import flat_columns
from hydrofdi.io.scan import Block, NotRegularFile
from hydrofdi.io.writer import METADATA_NAME

#: Threads that load, decompress and decode chunks ahead of the consumer (one per core, at most 4).
READ_THREADS = min(4, os.cpu_count() or 1)
#: Payload bytes decoded into Python objects at a time (a dict a message, more for nested
#: ones): 1 MiB is about 25 000 plain samples.
DECODE_SLICE_BYTES = 1 << 20
LAST_LOG_TIME_NS = 2**63 - 1  # the largest log time an int64 holds (MCAP allows up to 2^64 - 1)
_DROP_TEXT = {"missing_field": "lacking a field", "nan": "with a NaN, null, inf or non-number",
              "non_increasing_t": "with a t not after the previous sample"}
_SKIP_TEXT = {"unreadable": "message(s) whose bytes are not JSON (not UTF-8, empty, cut or "
                            "nested too deep)",
              "undeclared_channel": "message(s) on a channel id no Channel record declares",
              "unknown_record": "record(s) that are no Schema, Channel or Message (an unknown "
                                "opcode, or a Message shorter than its header)"}


class Recording:
    """An opened recording; build it with :func:`open_recording`.

    Attributes: ``path``; ``metadata`` (the ``hydrofdi.rig`` record, ``{}`` if
    absent); ``preset``; ``channels`` (fields found, canonical order);
    ``topics`` (topic -> message encoding); ``message_count`` (samples in the
    file per its summary, else None); ``warnings``; ``dropped`` (samples of
    the last read, counted by reason) and ``skipped`` (messages and records
    of the last read that were no sample, by reason); ``file_size`` and
    ``bytes_read`` in bytes.
    """

    def __init__(self, file: RecordingFile, plan: planning.Plan, fast: bool = True,
                 preset_fallback: str = "thesis-sim") -> None:
        found = file.scan
        self.path, self.file, self.plan, self._fast = file.path, file, plan, fast
        self.file_size = found.size
        self.bytes_read = 0
        self.metadata: dict[str, str] = dict(found.metadata.get(METADATA_NAME, {}))
        self.warnings: list[str] = list(found.problems)
        self.dropped: dict[str, int] = {}
        self.skipped: dict[str, int] = {}
        self._skip_examples: dict[str, str] = {}
        self.channels: list[str] = plan.channels
        self.message_count: int | None = None
        if found.counts is not None:
            self.message_count = sum(n for cid, n in found.counts.items() if cid in found.channels
                                     and found.channels[cid].topic == plan.primary)
        self.preset = self.metadata.get("preset", preset_fallback)
        if "preset" not in self.metadata:
            self.warnings.append(f"no preset in a {METADATA_NAME} metadata record; "
                                 f"analysing with preset {preset_fallback}")
        self._open_warnings = len(self.warnings)

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message encoding; ``json`` in any case is reported as ``json``."""
        return self.file.topics

    @property
    def progress(self) -> float:
        """Fraction of the file read so far, 0 to 1 (for progress bars)."""
        return self.bytes_read / self.file_size if self.file_size else 1.0

    def iter_batches(self, batch_size: int = 65536, log_times: bool = False
                     ) -> Generator[dict[str, np.ndarray], None, None]:
        """Parallel float64 arrays per field, ``batch_size`` samples each (the last fewer).

        ``log_times``: each batch also has ``log_time_ns`` (int64), every sample's MCAP
        log time, so results written from it keep the recording's time base."""
        if batch_size < 1:
            raise ParameterError("batch_size", batch_size, "a positive number of samples")
        plan = self.plan
        del self.warnings[self._open_warnings:]
        self.dropped = dict.fromkeys(_DROP_TEXT, 0)
        self.skipped, self._skip_examples = dict.fromkeys(_SKIP_TEXT, 0), {}
        self._last_t, self._read, self.bytes_read = -np.inf, 0, 0
        self._t0: int | None = None
        pending: list[dict[str, np.ndarray]] = []
        held = 0
        aligner = Aligner(plan.primary, {t: [f for f, _ in plan.fields_of(t)]
                                         for t in plan.topics[1:]})
        for log, values, missing in self._runs(plan, aligner):
            part = self._clean(plan, log, values, missing, log_times)
            pending.append(part)
            held += len(part["t"])
            while held >= batch_size:
                merged = _concat(pending)
                yield {k: v[:batch_size] for k, v in merged.items()}
                pending, held = [{k: v[batch_size:] for k, v in merged.items()}], held - batch_size
        if held:
            yield _concat(pending)
        self.bytes_read = self.file_size
        self._finish_warnings()

    def own_chunks(self, log_time_ns: np.ndarray) -> SourceChunks | None:
        """The file's chunks, to copy into a results file as they are, if the samples
        read (``log_time_ns``: each one's log time, from ``iter_batches(log_times=True)``)
        are exactly its ``/rig/sample`` messages, fields under their own names; else None.
        See ``chunk_copy.py``."""
        plan = self.plan
        if not plan.own_samples or plan.t_from_log:
            return None
        try:
            return copyable_chunks(self.path, self.file.scan, log_time_ns)
        except (OSError, NotRegularFile, ValueError, struct.error):
            return None  # the file changed or went: encode the samples instead

    def read_all(self) -> dict[str, np.ndarray]:
        """Every sample as parallel float64 arrays (see :meth:`iter_batches`)."""
        batches = list(self.iter_batches(batch_size=1 << 62))
        return batches[0] if batches else {f: np.empty(0) for f in self.channels}

    # ---------------------------------------------------------------- reading
    def _runs(self, plan: planning.Plan, aligner: Aligner):
        """Yield (log_time_ns, {field: values}, missing) as chunks are decoded."""
        sc = self.file.scan
        by_topic: dict[str, tuple[list, list]] = {t: ([], []) for t in plan.topics}
        sinks = {c.id: by_topic[c.topic] for c in sc.channels.values() if c.topic in by_topic}

        def on_channel(channel) -> None:
            if channel.topic in by_topic:
                sinks.setdefault(channel.id, by_topic[channel.topic])

        flat = _flat_fields(plan) if self._fast else None
        primary_ids = {c.id for c in sc.channels.values() if c.topic == plan.primary}
        for block, (buf, located, columns) in self._loaded(sc.blocks, flat, primary_ids):
            if columns is not None:  # the compiled path: every message a plain sample
                log, values = columns
                self._read += len(log)
                aligner.add(plan.primary, log, values, np.zeros(len(log), bool))
                self.bytes_read = block.end
                yield aligner.emit()
                continue
            skipped = self.file.route(block, (buf, located), sinks, on_channel, sc.channels)
            if skipped:
                self._note_skipped(skipped, block)
            self.bytes_read = block.end
            for topic, (payloads, times) in by_topic.items():
                if payloads:
                    log, values, missing = self._decode(plan, topic, payloads, times, block)
                    payloads.clear()
                    times.clear()
                    if topic == plan.primary:
                        self._read += len(log)
                    aligner.add(topic, log, values, missing)
            yield aligner.emit()
            del buf
        yield aligner.emit(final=True)

    def _loaded(self, blocks: list[Block], flat: list[tuple[str, str]] | None, primary_ids: set[int]):
        """(block, (records, located, columns)) in file order, loaded and decoded ahead
        by a few threads (decompression and the compiled decoder release the GIL).

        ``columns`` is (log_time_ns, {field: values}) when the block holds only plain
        samples of the primary topic (``fastjson.py``), else None: walk it."""
        if not blocks:
            return
        workers = min(runtime.available(READ_THREADS), len(blocks))
        if workers < 2:
            with self.file.open() as f:
                for block in blocks:
                    yield block, self._decoded(f, block, flat, primary_ids)
            return
        local = threading.local()

        def task(block: Block):
            f = getattr(local, "f", None)
            if f is None:
                f = local.f = self.file.open()
                handles.append(f)
            return self._decoded(f, block, flat, primary_ids)

        handles: list = []
        with runtime.thread_pool(workers, "hydrofdi-read") as pool:
            try:
                ahead = deque(pool.submit(task, b) for b in blocks[:2 * workers])
                following = iter(blocks[2 * workers:])
                for block in blocks:
                    result = ahead.popleft().result()
                    nxt = next(following, None)
                    if nxt is not None:
                        ahead.append(pool.submit(task, nxt))
                    yield block, result
            finally:
                for future in ahead:
                    future.cancel()
                pool.shutdown(wait=True)
                for f in handles:
                    f.close()

    def _decoded(self, f, block: Block, flat: list[tuple[str, str]] | None, primary_ids: set[int]):
        buf, located = self.file.load(f, block)
        if flat is None or located is None or located.declarations:
            return buf, located, None  # declarations: walk it, so that they are noted
        chans, starts, ends, logs = located.chans, located.starts, located.ends, located.logs
        if not primary_ids.issuperset(np.unique(chans).tolist()):
            return buf, located, None
        values = flat_columns(buf, starts, ends, [key for _, key in flat])
        if values is None:
            return buf, located, None
        columns = {name: v for (name, _), v in zip(flat, values)}
        return buf, located, (self._log_times_ns(logs, "the samples' channel", block), columns)

    def _decode(self, plan: planning.Plan, topic: str, payloads: list, times: list, block: Block):
        """(log times, {field: values}, missing) of one topic's messages of a block, decoded
        :data:`DECODE_SLICE_BYTES` of payload at a time, so that the Python objects of a
        slice are all that is ever built, however large the chunk."""
        parts, kept = [], []
        for lo, hi in _slices(payloads):
            bad: list[int] = []
            part = payloads[lo:hi]
            try:
                objects = decode_objects(part, self._fast, bad)
            except PayloadError as error:
                raise RecordingError(self.path, f"message {lo + error.index} of {topic} in "
                                     f"{describe(block)} (byte {block.offset}) {error}") from None
            if bad:
                self._note_unreadable(topic, block, part, bad, lo)
            lost = set(bad)
            kept += [log for i, log in enumerate(times[lo:hi]) if i not in lost] if bad else times[lo:hi]
            values, missing = {}, np.zeros(len(objects), bool)
            for field, path in plan.fields_of(topic):
                values[field], lacking = column(objects, path, self._fast)
                missing |= lacking
            del objects
            parts.append((values, missing))
        fields = [field for field, _ in plan.fields_of(topic)]
        values = {f: np.concatenate([v[f] for v, _ in parts]) if parts else np.empty(0) for f in fields}
        missing = np.concatenate([m for _, m in parts]) if parts else np.zeros(0, bool)
        return self._log_times_ns(kept, topic, block), values, missing

    def _note_unreadable(self, topic: str, block: Block, part: list, bad: list[int], lo: int) -> None:
        self.skipped["unreadable"] += len(bad)
        if "unreadable" not in self._skip_examples:
            try:
                decode_one(part[bad[0]], lo + bad[0])
            except PayloadError as error:
                self._skip_examples["unreadable"] = (
                    f"message {lo + bad[0]} of {topic} in {describe(block)} (byte "
                    f"{block.offset}) {error}")

    def _log_times_ns(self, times, topic: str, block: Block) -> np.ndarray:
        """``times`` (a list, or uint64 as the file has them) as int64 ns; RecordingError
        naming the first log time at or above 2^63 ns, which no int64 holds."""
        logs = np.asarray(times, dtype=np.uint64) if len(times) else np.empty(0, np.uint64)
        beyond = np.flatnonzero(logs > LAST_LOG_TIME_NS)
        if len(beyond):
            raise RecordingError(self.path, f"message {int(beyond[0])} of {topic} in {describe(block)} (byte "
                                 f"{block.offset}) has log time {int(logs[beyond[0]])} ns, at or beyond 2^63 ns "
                                 f"(the year 2262): log times up to {LAST_LOG_TIME_NS} ns are read")
        return logs.astype(np.int64)

    def _clean(self, plan: planning.Plan, log: np.ndarray, values: dict, missing: np.ndarray,
               log_times: bool = False):
        if plan.t_from_log and len(log):
            self._t0 = int(log[0]) if self._t0 is None else self._t0
            values["t"] = (log - self._t0) / 1e9
        if not len(log):
            empty = {f: np.empty(0) for f in self.channels}
            return {**empty, "log_time_ns": np.empty(0, np.int64)} if log_times else empty
        finite = np.ones(len(log), bool)
        for field in self.channels:
            finite &= np.isfinite(values[field])
        keep = finite & ~missing
        t = values["t"][keep]
        before = np.maximum.accumulate(np.concatenate(([self._last_t], t)))[:-1]
        later = t > before
        self.dropped["missing_field"] += int(missing.sum())
        self.dropped["nan"] += int((~finite & ~missing).sum())
        self.dropped["non_increasing_t"] += int(len(t) - later.sum())
        if len(t):
            self._last_t = max(self._last_t, float(t.max()))
        rows = np.flatnonzero(keep)[later]
        out = {f: values[f][rows] for f in self.channels}
        if log_times:
            out["log_time_ns"] = np.asarray(log, np.int64)[rows]
        return out

    def _note_skipped(self, skipped, block: Block) -> None:
        """Count what ``walk`` skipped in ``block``; the first of each kind is described."""
        for (kind, number), count in skipped.items():
            key = "undeclared_channel" if kind == "channel" else "unknown_record"
            self.skipped[key] += count
            what = {"channel": f"channel id {number}", "opcode": f"opcode {number:#04x}"}.get(
                kind, "a Message shorter than its header")
            self._skip_examples.setdefault(key, f"{what} in {describe(block)} at byte "
                                                f"{block.offset}")

    def _finish_warnings(self) -> None:
        sc, read = self.file.scan, f"{self._read:,}".replace(",", " ")
        for key, count in self.skipped.items():
            if count:
                self.warnings.append(f"skipped {count} {_SKIP_TEXT[key]}; the first: "
                                     f"{self._skip_examples.get(key, '?')}")
        total = sum(self.dropped.values())
        if total:
            parts = [f"{n} {_DROP_TEXT[k]}" for k, n in self.dropped.items() if n]
            self.warnings.append(f"dropped {total} of {self._read} samples: " + ", ".join(parts)
                                 + " (rig-data.md: such samples are counted and dropped)")
        if sc.damaged_at is not None:
            lost = sc.size - sc.damaged_at
            if not self._read:
                raise RecordingError(self.path, planning.damage_text(sc) + "; not one complete "
                                     "chunk of samples precedes it, so nothing can be read")
            head = "file truncated" if sc.damage == "truncated" else f"file damaged ({sc.damage})"
            self.warnings.append(
                f"{head}: read {read} messages, the last {100 * lost / sc.size:.0f} % of the file "
                f"({_size(lost)}) could not be read; was the recorder stopped without closing it? "
                "(`hydrofdi recover IN OUT` writes a finished copy other tools can open)")
        elif not sc.data_end:
            self.warnings.append(f"the file has no summary or footer (the writer did not finish); "
                                 f"all {read} messages of its data section were read "
                                 "(`hydrofdi recover IN OUT` writes a finished copy)")


def open_recording(path: str | os.PathLike[str], channel_map: Mapping[str, str] | None = None,
                   preset_fallback: str = "thesis-sim", *, fast: bool = True,
                   validate_crc: bool = True) -> Recording:
    """Open an MCAP recording for reading; see the module docstring for the policies.

    ``channel_map`` sends fields to ``TOPIC.PATH`` of a foreign file (see
    ``channels.py``); ``preset_fallback`` is used when the metadata names no
    preset; ``fast=False`` decodes message by message (same result, slower).
    Raises ``RecordingError`` (or ``MissingChannelError``) with what to do.
    """
    file = open_file(os.fspath(path), validate_crc)
    return Recording(file, planning.make_plan(file, dict(channel_map or {})), fast, preset_fallback)


def read_faults(path: str | os.PathLike[str]) -> list[dict]:
    """Ground-truth faults ``{"t": s, "kind": str, "value": SI}`` from ``/rig/fault`` (tests, charts)."""
    file = open_file(os.fspath(path))
    sink: tuple[list, list] = ([], [])
    sinks = {c.id: sink for c in file.scan.channels.values() if c.topic == FAULT_TOPIC}
    out: list[dict] = []

    def on_channel(channel) -> None:
        if channel.topic == FAULT_TOPIC:
            sinks[channel.id] = sink

    with file.open() as f:
        for block in file.scan.blocks:
            file.route(block, file.load(f, block), sinks, on_channel)
            try:
                out += decode_objects(sink[0])
            except PayloadError as error:
                raise RecordingError(file.path, f"fault message {error.index}: {error}") from None
            sink[0].clear()
    return out


def _flat_fields(plan: planning.Plan) -> list[tuple[str, str]] | None:
    """(field, key) pairs for the compiled path: all fields of one topic, each a top-level key."""
    if len(plan.topics) != 1 or any(len(path) != 1 for _, path in plan.fields_of(plan.primary)):
        return None
    return [(name, path[0]) for name, path in plan.fields_of(plan.primary)]


def _slices(payloads: list) -> Generator[tuple[int, int], None, None]:
    """(lo, hi) ranges of ``payloads`` of at most :data:`DECODE_SLICE_BYTES` each (one payload
    larger than that is a range of its own)."""
    if not payloads:
        return
    ends = np.cumsum(np.fromiter(map(len, payloads), np.int64, len(payloads)))
    lo = 0
    while lo < len(payloads):
        base = ends[lo - 1] if lo else 0
        hi = max(lo + 1, int(np.searchsorted(ends, base + DECODE_SLICE_BYTES, "right")))
        yield lo, hi
        lo = hi


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if len(parts) == 1:
        return parts[0]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _size(n: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"
