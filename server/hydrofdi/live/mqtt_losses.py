"""Samples that never came over MQTT: the span of ``t`` missing after a reconnect.

A broker that keeps the server's session (a fixed client id, clean session
off, persistence on) delivers, after a reconnect, everything the rigs
published meanwhile. One that does not (persistence off and restarted, a
session expired, a persistence file older than a ``kill -9``) drops it, and
the only trace is a jump in ``t``, where the broker's backlog ends and the
rig's live messages begin (after a ``kill -9`` the backlog saved before
comes first). :class:`LossTracker` watches for that jump for
:data:`WATCH_S` after each connect (:meth:`LossTracker.reconnected`): a
batch whose first ``t`` lies more than :data:`GAP_PERIODS` sample periods
after the last ``t`` its stream took is a :class:`Loss`, the open span
``(from_t_s, to_t_s)`` of ``t`` that never came (samples a rig could not
publish meanwhile count too: they never came either). The bridge adds it to
the stream's events and counts it for ``/metrics``.

>>> tracker = LossTracker(clock=lambda: 0.0)
>>> tracker.check("rig7", {"t": [5.0, 5.001]}, last_t_s=2.0, sample_rate_hz=1000.0) is None  # not connected yet
True
>>> tracker.reconnected(session_present=False)
>>> loss = tracker.check("rig7", {"t": [5.0, 5.001]}, last_t_s=2.0, sample_rate_hz=1000.0)
>>> loss.from_t_s, loss.to_t_s, loss.samples
(2.0, 5.0, 2999)
>>> tracker.check("rig7", {"t": [5.002]}, last_t_s=5.001, sample_rate_hz=1000.0) is None  # no jump
True
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

GAP_PERIODS = 1.5  # a jump in t of more than this many sample periods after a reconnect is a loss
WATCH_S = 60.0  # how long after a connect jumps in t are losses (the broker's backlog arrives meanwhile)
EVENT_TYPE = "samples-lost"


@dataclass(frozen=True)
class Loss:
    """The samples of one stream that never came: ``t`` in the open span (``from_t_s``, ``to_t_s``)."""

    stream_id: str
    from_t_s: float  # the last t the stream took before
    to_t_s: float  # the first t that came after
    samples: int  # about how many, at the stream's sample rate
    session_present: bool  # whether the broker said it had kept the server's session

    def event(self) -> dict:
        """The stream event (``GET /api/streams/{id}/events``, ``.../events`` on MQTT)."""
        kept = "kept" if self.session_present else "did not keep"
        return {"type": EVENT_TYPE, "t_s": self.to_t_s, "from_t_s": self.from_t_s, "to_t_s": self.to_t_s,
                "samples": self.samples, "session_present": self.session_present,
                "detail": f"about {self.samples} samples with t between {self.from_t_s:.6g} s and "
                          f"{self.to_t_s:.6g} s never came over MQTT (the broker {kept} this "
                          f"server's session across the reconnect)"}


def first_t(batch: dict) -> float | None:
    """The first ``t`` of a sample or a batch (None when it has no number there)."""
    t = batch.get("t")
    value = t[0] if isinstance(t, list) and t else t
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


class LossTracker:
    """Losses per stream: jumps in ``t`` within :data:`WATCH_S` of a connect (``clock``: seconds)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.lost_samples: dict[str, int] = {}  # stream id -> samples lost, for /metrics
        self.last_loss: dict[str, Loss] = {}  # stream id -> its latest loss
        self._clock = clock
        self._session_present = True
        self._watch_until = -float("inf")

    def reconnected(self, session_present: bool) -> None:
        """The bridge is subscribed (again): watch the streams' batches for :data:`WATCH_S`."""
        self._session_present = session_present
        self._watch_until = self._clock() + WATCH_S

    def check(self, stream_id: str, batch: dict, last_t_s: float | None, sample_rate_hz: float) -> Loss | None:
        """The loss just before ``batch`` of ``stream_id``, or None."""
        if self._clock() > self._watch_until:
            return None
        t0 = first_t(batch)
        if last_t_s is None or t0 is None or t0 - last_t_s <= GAP_PERIODS / sample_rate_hz:
            return None
        loss = Loss(stream_id, float(last_t_s), t0, max(1, round((t0 - last_t_s) * sample_rate_hz) - 1),
                    self._session_present)
        self.lost_samples[stream_id] = self.lost_samples.get(stream_id, 0) + loss.samples
        self.last_loss[stream_id] = loss
        return loss
