"""Fault episodes: opened at each fault, extended by the balances' windows, closed when it clears.

An episode is the run of windows that a fault's diagnosis judges
(:class:`~hydrofdi.monitor.findings.Episode` sums their evidence). At a
``fault-detected`` event it opens where the evidence begins: of the windows
of the last ``HISTORY_S`` after the previous episode, the start that
maximises g. Every window judged after that extends it. At ``fault-cleared``
the alarm-free wait before the clear is taken out again, and the episode
closes. A change of the external load is no fault: it opens no episode and
comes as an ``operating-change`` event (:mod:`hydrofdi.monitor.operating`).
The event that opens an episode carries its diagnosis so far (the
windows ended by then); the one that closes it, the final diagnosis.
:attr:`Episodes.diagnoses` keeps each episode's latest, by the sample of its
``fault-detected`` event.

Example
-------
The monitor keeps one per stream; fed with the events of its fault state::

    episodes = Episodes(diagnoser, clear_after_s=2.0)
    episodes.extend(diagnoser.run(kept, v, calibrating))
    episodes.advance(run.events)          # run: FaultState.advance's
    episodes.diagnosis()                  # the episode under way, or None
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from hydrofdi.monitor.balance_alarms import BalanceRun
from hydrofdi.monitor.diagnosis import WINDOW_S, Diagnoser, glr
from hydrofdi.monitor.findings import Episode, diagnose
from hydrofdi.monitor.operating import LoadWatch

HISTORY_S = 60.0  # how far back an episode's start is searched
Window = tuple[float, np.ndarray, np.ndarray]  # (t_end_s, a (H,), J̃ᵀJ̃ (H, H)) of one judged window


class Episodes:
    """The fault episodes of one stream, diagnosed by its ``diagnoser`` (module docstring)."""

    def __init__(self, diagnoser: Diagnoser, clear_after_s: float) -> None:
        self.diagnoser = diagnoser
        self.clear_after_s = clear_after_s
        self.history: deque[Window] = deque(maxlen=int(HISTORY_S / WINDOW_S))
        self.current: Episode | None = None
        self.diagnoses: dict[int, dict[str, Any]] = {}  # sample of each fault-detected -> its diagnosis
        self._closed_at_s = -math.inf  # the last alarm of the previous episode
        self._sample: int | None = None  # the fault-detected sample of the episode under way
        self._shown: tuple[int, int] | None = None  # (episode, windows) whose diagnosis is in diagnoses
        self.loads = LoadWatch(diagnoser)  # changes of the external load: no fault (operating.py)

    def extend(self, run: BalanceRun) -> None:
        """Keep the windows the balances judged; the episode under way takes them in, and the
        load watch judges them (:meth:`operating_events`)."""
        self.loads.extend(run)
        for k, t_end in enumerate(run.t_end_s.tolist()):
            self.history.append((t_end, run.a[k], run.gram[k]))
            if self.current is not None:
                self.current.add(run.a[k], run.gram[k], t_end)

    def advance(self, events: list[dict[str, Any]], t_s: np.ndarray | None = None, first_index: int = 0) -> None:
        """Open an episode at each ``fault-detected`` event and close it at ``fault-cleared``,
        each event given the diagnosis of its episode (see the module docstring); with the
        batch's times ``t_s`` (``first_index`` the stream index of ``t_s[0]``), append the
        ``operating-change`` events of the windows taken in since (:meth:`operating_events`),
        none from a fault's detection until it clears (the episode's diagnosis accounts for
        a load)."""
        operating = self.operating_events(t_s, first_index) if t_s is not None else []
        in_fault = self._sample is not None  # at the batch's start
        for event in events:
            if event["type"] == "fault-detected":
                until = next((e["t_s"] - self.clear_after_s for e in events
                              if e["type"] == "fault-cleared" and e["t_s"] > event["t_s"]), None)
                self._open(event["t_s"], until)
                self._sample = event["sample"]
                event["diagnosis"] = diagnose(self.diagnoser, self._as_at(event["t_s"]))
                self.diagnoses[event["sample"]] = diagnose(self.diagnoser, self.current)
            elif event["type"] == "fault-cleared" and self._sample is not None:
                self._end(event["t_s"] - self.clear_after_s)
                event["diagnosis"] = self.diagnoses[self._sample] = diagnose(self.diagnoser, self.current)
                self.current = None
                self._sample = None
                self._shown = None
        for change in operating:
            if _in_fault(change["t_s"], events, in_fault):
                self.loads.level_n -= change["change_n"]  # not reported: not taken as the level
            else:
                events.append(change)

    def operating_events(self, t_s: np.ndarray, first_index: int) -> list[dict[str, Any]]:
        """The ``operating-change`` events of the windows taken in since the last call, placed
        on the batch's times ``t_s`` (``first_index`` the stream index of ``t_s[0]``)."""
        return self.loads.events(t_s, first_index)

    def diagnosis(self) -> dict[str, Any] | None:
        """The diagnosis of the episode under way (None when there is none); made again only
        when the episode took in a window since the last call."""
        if self._sample is None:
            return None
        key = (self._sample, self.current.windows if self.current is not None else -1)
        if self._shown != key:
            self.diagnoses[self._sample] = diagnose(self.diagnoser, self.current)
            self._shown = key
        return self.diagnoses[self._sample]

    def _open(self, t_detect_s: float, until_s: float | None) -> None:
        """A fault was declared at ``t_detect_s``: start its episode where the evidence begins
        and take the windows from there up to now, or up to ``until_s`` (the fault's last
        alarm, when it cleared within the batch)."""
        if self.diagnoser.healthy is None or not self.history:
            self.current = None
            return
        items = [item for item in self.history if item[0] > self._closed_at_s] or list(self.history)[-1:]
        past = [item for item in items if item[0] <= t_detect_s + 1e-9] or items[:1]
        a = np.array([item[1] for item in past])
        diag = np.array([np.diag(item[2]) for item in past])
        g = glr(np.cumsum(a[::-1], axis=0)[::-1], np.cumsum(diag[::-1], axis=0)[::-1])
        g[:, self.diagnoser.impulse] = 0.0
        start = int(np.unravel_index(np.argmax(g), g.shape)[0])
        self.current = self._summed(items[start:], until_s)

    def _summed(self, items: list[Window], until_s: float | None) -> Episode:
        episode = Episode(len(self.diagnoser.hypotheses), self.diagnoser.impulse)
        for t_end, a_w, gram in items:
            if until_s is not None and t_end > until_s + 1e-9:
                break
            episode.add(a_w, gram, t_end)
        return episode

    def _as_at(self, t_s: float) -> Episode | None:
        """The episode under way as it stood at ``t_s``: its windows that ended by then (the
        same whatever the batches were: every such window is judged before ``t_s``'s
        sample is)."""
        if self.current is None or self.current.t_first_s is None:
            return self.current
        first = self.current.t_first_s + WINDOW_S - 1e-9
        return self._summed([item for item in self.history if item[0] >= first], t_s)

    def _end(self, last_alarm_s: float) -> None:
        """The fault cleared: drop from the episode the windows after its last alarm (the
        alarm-free wait before a clear is not fault evidence) and after its evidence ends
        (:meth:`Episode.evidence_end_s`); the next episode starts after the last alarm."""
        episode = self.current
        cut_s = last_alarm_s if episode is None else episode.evidence_end_s(last_alarm_s)
        if episode is not None and episode.t_last_s is not None and episode.t_last_s > cut_s:
            for t_end, a_w, gram in reversed(self.history):
                if cut_s < t_end <= episode.t_last_s and episode.windows > 1:
                    episode.remove(a_w, gram)
            first_s = episode.t_first_s if episode.t_first_s is not None else cut_s
            episode.t_last_s = max(cut_s, first_s + WINDOW_S)
        self._closed_at_s = last_alarm_s


def _in_fault(t_s: float, events: list[dict[str, Any]], at_start: bool) -> bool:
    """Whether a fault was under way at ``t_s``: by the last detection or clear of the batch's
    ``events`` before it, else by the state at the batch's start (``at_start``)."""
    before = [e for e in events if e["type"] in ("fault-detected", "fault-cleared") and e["t_s"] <= t_s]
    return before[-1]["type"] == "fault-detected" if before else at_start
