"""Decide where each rig field of a recording comes from, or say why it cannot.

Without a channel map the fields are the keys of the first ``/rig/sample``
message. A channel map overrides fields one by one (``u=/valve/cmd.data``);
fields it does not name still come from ``/rig/sample`` if the file has it.
The topic of ``u`` defines the samples. ``t`` is the message's own ``t`` when
it comes from that topic, else the log time relative to the first sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hydrofdi.errors import MissingChannelError, RecordingError, SpecError
from hydrofdi.io.channels import FIELDS, SAMPLE_TOPIC, missing_fields, parse_channel_map, split_target
from hydrofdi.io.blocks import RecordingFile, Sink
from hydrofdi.io.decode import PayloadError, decode_one, leaf_paths
from hydrofdi.io.scan import Located, Scan

Source = tuple[str, tuple[str, ...]]  # (topic, path inside the JSON message)
TOPICS_LISTED = 40  # topics an error message lists, of a file that has more
#: Messages of each channel of a chunk looked at for its first readable one.
PEEKED = 1024
_NOT_JSON = ("hydrofdi reads JSON messages only (message encoding json, as Foxglove and "
             "the MCAP CLI write them); convert the topics to JSON, then name the fields "
             "with --map FIELD=TOPIC.PATH, e.g. --map u=/valve/cmd.data")


@dataclass
class Plan:
    primary: str  # topic whose messages are the samples
    sources: dict[str, Source]  # field -> source; no "t" when t comes from log time
    t_from_log: bool
    _by_topic: dict[str, list[tuple[str, tuple[str, ...]]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._by_topic = {self.primary: []}
        for name, (topic, path) in self.sources.items():
            self._by_topic.setdefault(topic, []).append((name, path))

    @property
    def topics(self) -> list[str]:
        return list(self._by_topic)

    @property
    def channels(self) -> list[str]:
        return [f for f in FIELDS if f in self.sources or f == "t"]

    def fields_of(self, topic: str) -> list[tuple[str, tuple[str, ...]]]:
        return self._by_topic.get(topic, [])

    @property
    def own_samples(self) -> bool:
        """Whether the samples are hydrofdi's own: ``/rig/sample`` messages, every field under
        its own name at the top level (the layout the reader's fast path is for)."""
        return (self.primary == SAMPLE_TOPIC and len(self._by_topic) == 1
                and all(path == (name,) for name, path in self.fields_of(self.primary)))


def damage_text(sc: Scan) -> str:
    if sc.damage == "truncated":
        return f"the file is truncated at byte {sc.damaged_at} of {sc.size}"
    return f"the file is damaged at byte {sc.damaged_at} of {sc.size} ({sc.damage})"


class _Unseen:
    """The sinks of one block for :func:`~hydrofdi.io.blocks.walk`: one, made when its first
    message comes, for each declared channel whose first message is still wanted. Made on
    demand, so a block costs its own messages, not the file's channel count."""

    def __init__(self, peek: _Peek) -> None:
        self.peek = peek
        self.sinks: dict[int, Sink] = {}

    def _wanted(self, cid: int) -> bool:
        return cid not in self.peek.first and cid in self.peek.sc.channels

    def get(self, cid: int, default: Sink | None = None) -> Sink | None:
        if cid in self.sinks:
            return self.sinks[cid]
        return self.sinks.setdefault(cid, ([], [])) if self._wanted(cid) else default

    def __contains__(self, cid: object) -> bool:
        return isinstance(cid, int) and (cid in self.sinks or self._wanted(cid))

    def __getitem__(self, cid: int) -> Sink:
        sink = self.get(cid)
        if sink is None:
            raise KeyError(cid)
        return sink

    def setdefault(self, cid: int, sink: Sink) -> Sink:
        return self.sinks.setdefault(cid, sink)


def _first_of_each(located: Located | None) -> Located | None:
    """The first :data:`PEEKED` messages of each channel of an indexed chunk (in file order),
    so that planning a chunk of millions of messages costs a few of them."""
    if located is None or len(located.chans) <= PEEKED:
        return located
    order = np.argsort(located.chans, kind="stable")
    sorted_chans = located.chans[order]
    group_start = np.flatnonzero(np.r_[True, sorted_chans[1:] != sorted_chans[:-1]])
    rank = np.arange(len(order)) - np.repeat(group_start, np.diff(np.r_[group_start, len(order)]))
    keep = np.sort(order[rank < PEEKED])
    return located._replace(chans=located.chans[keep], starts=located.starts[keep],
                            ends=located.ends[keep], logs=located.logs[keep])


class _Peek:
    """First messages of each channel, found by walking blocks from the start.

    A message whose bytes are not JSON (``decode.py``) is passed over for the
    next one: the reader drops it, so it must not decide the fields. The first
    such message of a channel is kept in ``unreadable`` to name the problem
    when no message of the channel can be read. Each block costs its own
    messages, and asking for a topic costs one look-up, however many channels
    the file declares.
    """

    def __init__(self, file: RecordingFile) -> None:
        self.file, self.sc = file, file.scan
        self.first: dict[int, bytes] = {}
        self.unreadable: dict[int, PayloadError] = {}
        self.first_of_topic: dict[str, int] = {}  # topic -> the channel of its first message
        self.unreadable_of_topic: dict[str, int] = {}
        self.walked = 0

    def until(self, done: Callable[[], bool], max_blocks: int | None = None) -> None:
        sc = self.sc
        with self.file.open() as f:
            while self.walked < len(sc.blocks) and not (self.walked and done()):
                if max_blocks is not None and self.walked >= max_blocks:
                    return
                block = sc.blocks[self.walked]
                sinks = _Unseen(self)

                def on_channel(channel, sinks=sinks):
                    if channel.id not in self.first:
                        sinks.setdefault(channel.id, ([], []))

                buf, located = self.file.load(f, block)
                self.file.route(block, (buf, _first_of_each(located)), sinks, on_channel)  # type: ignore[arg-type]
                for cid, (payloads, _) in sinks.sinks.items():
                    if payloads:
                        self._keep_first(cid, payloads)
                self.walked += 1

    def _keep_first(self, cid: int, payloads: list) -> None:
        topic = self.sc.channels[cid].topic if cid in self.sc.channels else None
        for payload in payloads:
            try:
                decode_one(payload, 0)
            except PayloadError as error:
                if error.unreadable:
                    self.unreadable.setdefault(cid, error)
                    if topic is not None:
                        self.unreadable_of_topic.setdefault(topic, cid)
                    continue
            self.first[cid] = bytes(payload)
            if topic is not None:
                self.first_of_topic.setdefault(topic, cid)
            return

    def has(self, topic: str) -> bool:
        return topic in self.first_of_topic

    def message(self, topic: str) -> dict | None:
        cid = self.first_of_topic.get(topic)
        if cid is not None:
            try:
                return decode_one(self.first[cid], 0)
            except PayloadError as error:
                raise RecordingError(self.file.path, f"the first message of {topic} {error}") from None
        cid = self.unreadable_of_topic.get(topic)
        if cid is not None:
            raise RecordingError(self.file.path, f"the first message of {topic} "
                                 f"{self.unreadable[cid]}, and so is every later one looked at")
        return None

    def found(self) -> list[str]:
        """What the file offers, for error messages: topics with their fields, the first
        :data:`TOPICS_LISTED` of them (then how many more)."""
        self.until(lambda: len(self.first) == len(self.sc.channels), max_blocks=32)
        topics = self.file.topics
        out = []
        for topic, encoding in list(topics.items())[:TOPICS_LISTED]:
            if encoding != "json":
                out.append(f"{topic} ({encoding} messages, not JSON)")
                continue
            if not self.has(topic) and topic in self.unreadable_of_topic:
                out.append(f"{topic} (no message seen is valid JSON)")
                continue
            obj = self.message(topic)
            fields = " ".join(leaf_paths(obj)) if obj else ""
            out.append(f"{topic} (fields: {fields})" if obj else f"{topic} (no messages seen)")
        if len(topics) > TOPICS_LISTED:
            out.append(f"and {len(topics) - TOPICS_LISTED} more topics")
        return out


def make_plan(file: RecordingFile, channel_map: dict[str, str]) -> Plan:
    """Resolve the sources of every field; raises with what was found if one is missing."""
    cmap = parse_channel_map(channel_map)
    peek, path = _Peek(file), file.path

    def ready() -> bool:
        topics = file.topics
        for target in cmap.values():
            hit = split_target(target, topics)
            if hit is None or not peek.has(hit[0]):
                return False
        return peek.has(SAMPLE_TOPIC) if (SAMPLE_TOPIC in topics or not cmap) else True

    peek.until(ready)
    topics = file.topics
    sources: dict[str, Source] = {}
    if SAMPLE_TOPIC in topics and topics[SAMPLE_TOPIC] != "json" and not cmap:
        raise RecordingError(path, f"{SAMPLE_TOPIC} holds {topics[SAMPLE_TOPIC]} messages; {_NOT_JSON}")
    first = peek.message(SAMPLE_TOPIC) if topics.get(SAMPLE_TOPIC) == "json" else None
    if first is not None:
        sources = {f: (SAMPLE_TOPIC, (f,)) for f in FIELDS if f in first}
    elif not cmap and topics and all(e != "json" for e in topics.values()):
        profile = f" (profile {file.scan.profile})" if file.scan.profile else ""
        encodings = ", ".join(sorted(set(topics.values())))
        raise RecordingError(path, f"its topics hold {encodings} messages{profile}; {_NOT_JSON}")
    elif SAMPLE_TOPIC in topics and not cmap:
        why = damage_text(file.scan) if file.scan.damaged_at is not None else ""
        raise RecordingError(path, f"{SAMPLE_TOPIC} has no readable message"
                             + (f": {why} and its first chunk is incomplete" if why else ""))
    for name, target in cmap.items():
        sources[name] = _resolve(file, peek, name, target)
    missing = missing_fields(list(sources) + (["t"] if cmap else []))
    if missing and not topics and file.scan.damaged_at is not None:
        raise RecordingError(path, f"{damage_text(file.scan)}, before its first message; "
                             "nothing can be read (re-record or re-export the file)")
    if missing:
        raise MissingChannelError(path, missing, peek.found())
    primary = sources["u"][0]
    if "t" in cmap and sources["t"][0] != primary:
        raise SpecError("channel map", f"t={cmap['t']}",
                        f"t must come from the topic of u ({primary}); leave t out to use log time")
    t_from_log = "t" not in sources or sources["t"][0] != primary
    if t_from_log:
        sources.pop("t", None)
    return Plan(primary, sources, t_from_log)


def _resolve(file: RecordingFile, peek: _Peek, name: str, target: str) -> Source:
    topics, path = file.topics, file.path
    hit = split_target(target, topics)
    if hit is None:
        raise MissingChannelError(path, [f"{name}={target} (no such topic)"], peek.found())
    topic, keys = hit
    if topics[topic] != "json":
        raise RecordingError(path, f"{name}={target}: {topic} holds {topics[topic]} messages; "
                             + _NOT_JSON)
    value: object = peek.message(topic)
    if value is None:
        raise MissingChannelError(path, [f"{name}={target} (topic has no messages)"], peek.found())
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            raise MissingChannelError(path, [f"{name}={target} (no such field)"], peek.found())
        value = value[key]
    if type(value) not in (int, float) and value is not None:
        here = f"{topic}." + ".".join(keys)
        leaves = ", ".join(f"{here}.{p}" for p in leaf_paths(value)[:4]) or "a numeric field"
        raise RecordingError(path, f"{name}={target} is a JSON {type(value).__name__}, not a "
                             f"number; map a numeric field such as {leaves}")
    return topic, keys
