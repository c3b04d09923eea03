"""The last minutes a rig's live stream ran healthy: what commissioning from the stream learns on.

``POST /api/rigs/{id}/commission?minutes=N`` commissions a rig on its own live samples
instead of an uploaded recording. A stream itself keeps only seconds of samples, so the
rigs' memory keeps, for each rig's own stream (ingest socket or MQTT, not a simulated or
replayed one), a :class:`HealthyTail`: its samples while its state is ``normal``, at most
``keep_s`` seconds (``HYDROFDI_COMMISSION_KEEP_S``), started afresh by anything else (a
fault, a calibration, a stop), so that it never holds a fault's samples.

    tail = HealthyTail(keep_s=300.0)
    tail.add(samples, "normal")            # each tick's accepted samples
    tail.take(120.0)                       # the last 120 s, one dict of arrays; or None
"""

from __future__ import annotations

from collections import deque

import numpy as np

RIGS_OWN = ("ingest", "mqtt:")  # the source labels of streams fed by a rig itself


def is_rigs_own(source: str) -> bool:
    """Whether a stream of this source label carries a rig's own samples (not played here)."""
    return source == RIGS_OWN[0] or source.startswith(RIGS_OWN[1])


class HealthyTail:
    """See the module docstring. Samples are dicts of equal-length arrays with ``t`` (s)."""

    def __init__(self, keep_s: float) -> None:
        self.keep_s = keep_s
        self._batches: deque[dict[str, np.ndarray]] = deque()

    def add(self, samples: dict[str, np.ndarray] | None, state: str | None) -> None:
        """Keep ``samples`` when the stream is ``normal``; anything else empties the tail."""
        if state != "normal":
            self._batches.clear()
            return
        if not samples or not len(samples.get("t", ())):
            return
        self._batches.append(samples)
        last = float(samples["t"][-1])
        while self._batches and last - float(self._batches[0]["t"][-1]) > self.keep_s:
            self._batches.popleft()

    @property
    def seconds(self) -> float:
        """How many seconds of healthy samples are kept."""
        if not self._batches:
            return 0.0
        return float(self._batches[-1]["t"][-1] - self._batches[0]["t"][0])

    def take(self, seconds: float) -> dict[str, np.ndarray] | None:
        """The last ``seconds`` of healthy samples as one batch; None with fewer kept."""
        if not self._batches or self.seconds < seconds:
            return None
        keys = list(self._batches[-1])
        joined = {k: np.concatenate([b[k] for b in self._batches if k in b]) for k in keys}
        keep = joined["t"] >= joined["t"][-1] - seconds
        return {k: v[keep] for k, v in joined.items()}
