"""Recording a live stream: its accepted samples and their results to MCAP, in small chunks.

``HYDROFDI_RECORD=1`` gives every stream one file in ``DATA_DIR/live/``,
named ``<stream id>-<start time>.mcap``; a file is never overwritten: when that
name is taken (the stream restarted within the second), ``-1``, ``-2``, ... is
added before ``.mcap``. Chunks of :data:`RECORD_CHUNK_BYTES`
keep what a crash can lose to about a second at 1 kHz. The file is opened at
the first samples (their fields are the file's fields).

Each write's samples and results go into the file merged by log time, so the
file's messages are in time order (``RecordingWriter(ordered=True)``). Beside
``/rig/sample`` it holds the monitor's results of the same samples:
``/fdi/observer``, ``/fdi/residual``, ``/fdi/thesis_sprt``, ``/fdi/detector``
and ``/fdi/detection`` (schemas: :mod:`hydrofdi.monitor.topics`, as in
``results.mcap``). ``log_time`` is wall-clock ns since the Unix epoch (rig-data.md):
the first sample's log time is when its source handed it to the stream
(``Stream.clock_base_ns``), not when the first tick got through the monitor (a
cold start compiles for seconds), and later ones follow by their ``t`` (which
stays the stream's own time), so Foxglove places the file at the hour it was
recorded and a sample's log time is when it came.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np

from hydrofdi.io import RecordingWriter
from hydrofdi.model.params import Params
from hydrofdi.monitor.topics import (
    DETECTION_SCHEMA,
    DETECTION_TOPIC,
    FRAME_TOPICS,
    detection_message,
    frame_columns,
    schema_name,
    topic_schema,
)

RECORD_CHUNK_BYTES = 64 * 1024  # a crash loses at most one chunk, about 1 s at 1 kHz


class Recorder:
    """Writes a stream's accepted samples and results to ``path`` (metadata: preset, rate, source label).

    The file is made new: when ``path`` exists, the first of ``<stem>-1.mcap``, ``<stem>-2.mcap``, ...
    that does not is written instead, and ``path`` names it from the first samples on."""

    def __init__(self, path: str, params: Params, source: str) -> None:
        self.path = path
        self._meta = {"preset": params.name, "sample_rate_hz": str(params.sample_rate_hz),
                      "source": source}
        self._writer: RecordingWriter | None = None
        self._topics: dict[str, int] = {}  # result topic -> channel id

    @classmethod
    def in_folder(cls, folder: Path, stream_id: str, params: Params, source: str) -> Recorder:
        """A recorder for a new file of ``stream_id`` in ``folder`` (created if needed)."""
        folder.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%S")
        return cls(str(folder / f"{stream_id}-{stamp}.mcap"), params, source)

    def _new_file(self, **options) -> RecordingWriter:
        """The writer of a file made new at ``path`` or, when that is taken, at the first free
        ``<stem>-N.mcap`` (opened exclusively: a name taken meanwhile is skipped too)."""
        stem = self.path.removesuffix(".mcap")
        for n in itertools.count():
            path = f"{stem}-{n}.mcap" if n else self.path
            try:
                writer = RecordingWriter(path, self._meta, chunk_size=RECORD_CHUNK_BYTES, exclusive=True,
                                         ordered=True, **options)
            except FileExistsError:
                continue
            self.path = path
            return writer
        raise AssertionError("unreachable: itertools.count() does not end")

    def write(self, samples: dict[str, np.ndarray], frame: dict | None = None,
              clock_base_ns: int | None = None) -> None:
        """Write accepted ``samples`` and, when given, the ``frame`` the monitor made of them
        (``Frame.to_json``): its result topics and a detection per ``fault-detected`` event.

        ``clock_base_ns`` is the wall-clock ns of ``t = 0 s`` (the stream's, taken when its source
        handed over the first sample, ``Stream.clock_base_ns``); the first call's counts, and
        without it the first samples' log time is when they are written."""
        if self._writer is None:
            start_ns = (clock_base_ns if clock_base_ns is not None
                        else time.time_ns() - round(float(samples["t"][0]) * 1e9))
            self._writer = self._new_file(fields=list(samples), start_time_ns=max(start_ns, 0))
            self._topics = {topic: self._writer.add_topic(topic, schema_name(topic),
                                                          topic_schema(topic, ["t", *fields]))
                            for topic, fields in FRAME_TOPICS.items()}
            self._topics[DETECTION_TOPIC] = self._writer.add_topic(
                DETECTION_TOPIC, schema_name(DETECTION_TOPIC), DETECTION_SCHEMA)
        self._writer.write_batch(samples)
        if frame is not None and frame["t"]:
            for topic, columns in frame_columns(frame):
                self._writer.write_rows(self._topics[topic], columns)
            for event in frame["events"]:
                if event["type"] == "fault-detected":
                    self._writer.write_message(self._topics[DETECTION_TOPIC], event["t_s"],
                                               detection_message(event))
        self._writer.release()  # this write's topics merged by log time, into the chunk

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
