"""Frames as the WebSocket sends them: the recent history a new viewer gets first.

A frame (docs/protocol.md) is a dict of parallel lists, one entry per sample
and one list per key of :data:`hydrofdi.monitor.frame.FRAME_KEYS`, as
:meth:`hydrofdi.monitor.frame.Frame.to_json` makes them; a ``*_measured`` key
is ``None`` as a whole when the rig does not record it. ``events`` is a list
and ``dropped`` a count per reason.
"""

from __future__ import annotations

from collections import deque

import orjson

from hydrofdi.monitor.frame import FRAME_KEYS

# Keys that are not per-sample arrays.
_META = ("events", "dropped")


def empty_frame() -> dict:
    """A frame without samples: every key of ``FRAME_KEYS`` an empty list."""
    return {key: [] for key in FRAME_KEYS} | {"events": [], "dropped": {}}


def merge(frames: list[dict]) -> dict:
    """One frame holding the samples, events and drop counts of ``frames`` in order."""
    out: dict = {}
    for key, value in frames[0].items():
        if key not in _META:
            out[key] = None if value is None else list(value)
    for frame in frames[1:]:
        for key, values in out.items():
            if values is not None and frame[key] is not None:
                values.extend(frame[key])
    out["events"] = [e for f in frames for e in f.get("events", ())]
    dropped: dict[str, int] = {}
    for frame in frames:
        for reason, count in frame.get("dropped", {}).items():
            dropped[reason] = dropped.get(reason, 0) + count
    out["dropped"] = dropped
    return out


class History:
    """The last ``window_s`` seconds of a stream (at most ``max_samples``), as frame chunks.

    Chunks are kept serialized (orjson bytes), which is a third of the memory
    of Python lists; :meth:`frame` merges them into one frame for a new client.
    """

    def __init__(self, window_s: float = 10.0, max_samples: int = 20_000) -> None:
        self.window_s = window_s
        self.max_samples = max_samples
        self._chunks: deque[tuple[float, int, bytes]] = deque()  # (last t, samples, body)
        self._samples = 0

    def add(self, frame: dict, body: bytes) -> None:
        """Keep ``frame`` (already serialized as ``body``); forget what fell out of the window."""
        t = frame["t"]
        if not t:
            return
        self._chunks.append((t[-1], len(t), body))
        self._samples += len(t)
        newest = t[-1]
        while self._chunks and (self._chunks[0][0] < newest - self.window_s
                                or self._samples - self._chunks[0][1] >= self.max_samples):
            self._samples -= self._chunks.popleft()[1]

    def frame(self, empty: dict) -> dict:
        """The kept samples as one frame (``empty`` when nothing was kept yet)."""
        if not self._chunks:
            return empty
        merged = merge([orjson.loads(body) for _, _, body in self._chunks])
        merged["events"], merged["dropped"] = [], {}
        return merged
