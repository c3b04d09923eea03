"""Recording a live stream: its accepted samples to MCAP, in small chunks.

``HYDROFDI_RECORD=1`` gives every stream one file in ``DATA_DIR/live/``,
named ``<stream id>-<start time>.mcap``. Chunks of :data:`RECORD_CHUNK_BYTES`
keep what a crash can lose to about a second at 1 kHz. The file is opened at
the first samples (their fields are the file's fields).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hydrofdi.io import RecordingWriter
from hydrofdi.model.params import Params

RECORD_CHUNK_BYTES = 64 * 1024  # a crash loses at most one chunk, about 1 s at 1 kHz


class Recorder:
    """Writes a stream's accepted samples to ``path`` (metadata: preset, rate, source label)."""

    def __init__(self, path: str, params: Params, source: str) -> None:
        self.path = path
        self._meta = {"preset": params.name, "sample_rate_hz": str(params.sample_rate_hz),
                      "source": source}
        self._writer: RecordingWriter | None = None

    @classmethod
    def in_folder(cls, folder: Path, stream_id: str, params: Params, source: str) -> Recorder:
        """A recorder for a new file of ``stream_id`` in ``folder`` (created if needed)."""
        folder.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%S")
        return cls(str(folder / f"{stream_id}-{stamp}.mcap"), params, source)

    def write(self, samples: dict[str, np.ndarray]) -> None:
        if self._writer is None:
            self._writer = RecordingWriter(self.path, self._meta, chunk_size=RECORD_CHUNK_BYTES,
                                           fields=list(samples))
        self._writer.write_batch(samples)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
