"""The diagnosis's alarm statistic per window, compiled: :class:`EvidenceRing`.

Each closed window pushes its whitened evidence (a = J̃ᵀr̃ and d = diag J̃ᵀJ̃, one
entry per hypothesis) into a ring of the newest windows; the statistic of that
window is the largest g over every horizon and hypothesis:

    g_f = max(|Σa_f| − m_f Σd_f, 0)² / Σd_f / κ        (0 where Σd_f = 0)

with m_f the relevance margin and κ the windows' correlation factor. Over more
than one window the impulse hypotheses do not count; over a horizon longer than
the ``late`` one, g counts only while the late horizon agrees: same sign,
g_late ≥ ``recent_g``, and its own size within √``recent_agree`` standard errors
of the horizon's. Sums run in window order, as numpy's sum over the ring did, so
a window's g does not depend on how the samples were batched. The loop over the
windows of a batch is compiled: in Python it cost 0.5 ms a window.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from hydrofdi.model.compiled import njit


class EvidenceRing:
    """The alarm evidence (a, d: one entry per hypothesis) of a stream's newest windows, and
    the statistic of each new window over horizons of ``horizons_s`` (module docstring)."""

    def __init__(self, horizons_s: Iterable[float], window_s: float, hypotheses: int) -> None:
        self.counts = np.array(sorted({max(1, int(round(x / window_s))) for x in horizons_s}), np.int64)
        # Each window is written twice (at i and i + size) so that the newest ``count`` always
        # lie contiguous in ring[:, end - count:end].
        self._ring = np.zeros((2, 2 * int(self.counts[-1]), hypotheses))
        self._next = 0
        self._filled = 0

    def clear(self) -> None:
        """Forget the newest windows (the stream jumped)."""
        self._filled = 0

    def push(self, a: np.ndarray, d: np.ndarray, margin: np.ndarray, not_impulse: np.ndarray,
             kappa: float, recent_g: float, recent_agree: float) -> np.ndarray:
        """Take in windows ``a``, ``d`` (W, H); returns the statistic g of each (W,)."""
        return self.push_each(a, d, margin, not_impulse, kappa, recent_g, recent_agree)[0]

    def push_each(self, a: np.ndarray, d: np.ndarray, margin: np.ndarray, not_impulse: np.ndarray,
                  kappa: float, recent_g: float, recent_agree: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`push`, also returning per window the hypothesis whose g it is (−1 where g
        is 0) and that hypothesis's size Σa/Σd over the horizon it is on."""
        g_each, best_each, size_each = np.empty(len(a)), np.empty(len(a), np.int64), np.empty(len(a))
        self._next, self._filled = largest_g_each(
            self._ring, self._next, self._filled, np.ascontiguousarray(a), np.ascontiguousarray(d),
            self.counts, margin, not_impulse, kappa, recent_g, recent_agree, g_each, best_each, size_each)
        return g_each, best_each, size_each


@njit(cache=True, nogil=True)
def _glr(a: float, d: float) -> float:
    return a * a / d if d > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True, nogil=True)
def largest_g_each(ring: np.ndarray, ring_next: int, ring_filled: int, new_a: np.ndarray,
                   new_d: np.ndarray, horizons: np.ndarray, margin: np.ndarray,
                   not_impulse: np.ndarray, kappa: float, recent_g: float, recent_agree: float,
                   g_out: np.ndarray, best_out: np.ndarray, size_out: np.ndarray) -> tuple[int, int]:
    """Push each row of ``new_a``/``new_d`` (W, H) into ``ring`` (2, 2·size, H; each window
    written at i and i + size so the newest lie contiguous) and write its statistic into
    ``g_out[w]``, the hypothesis it is of into ``best_out[w]`` (−1: none) and that
    hypothesis's Σa/Σd on its horizon into ``size_out[w]``. ``horizons`` are window counts,
    ascending, the second the late one. Returns the ring's (next, filled)."""
    size = ring.shape[1] // 2
    hyps = ring.shape[2]
    sums_a = np.zeros((horizons.shape[0], hyps))
    sums_d = np.zeros((horizons.shape[0], hyps))
    late_count = horizons[1] if horizons.shape[0] > 1 else horizons[0]
    late = 1 if horizons.shape[0] > 1 else 0
    for w in range(new_a.shape[0]):
        for f in range(hyps):
            ring[0, ring_next, f] = ring[0, ring_next + size, f] = new_a[w, f]
            ring[1, ring_next, f] = ring[1, ring_next + size, f] = new_d[w, f]
        ring_next = (ring_next + 1) % size
        ring_filled = min(ring_filled + 1, size)
        end = ring_next + size
        best = 0.0
        best_out[w] = -1
        size_out[w] = 0.0
        for i in range(horizons.shape[0]):
            count = horizons[i]
            if count > ring_filled:
                break
            for f in range(hyps):
                s_a, s_d = 0.0, 0.0
                for j in range(end - count, end):
                    s_a += ring[0, j, f]
                    s_d += ring[1, j, f]
                sums_a[i, f], sums_d[i, f] = s_a, s_d
        for i in range(horizons.shape[0]):
            count = horizons[i]
            if count > ring_filled:
                break
            for f in range(hyps):
                h_a, h_d = sums_a[i, f], sums_d[i, f]
                g = _glr(max(abs(h_a) - margin[f] * h_d, 0.0), h_d) / kappa
                if count > 1:
                    g = g * not_impulse[f]
                if count > late_count:
                    l_a, l_d = sums_a[late, f], sums_d[late, f]
                    holds = (_sign(l_a) == _sign(h_a) and _glr(l_a, l_d) / kappa >= recent_g
                             and _glr(l_a * h_d - h_a * l_d, l_d * h_d * h_d) / kappa < recent_agree)
                    if not holds:
                        g = 0.0
                if g > best:
                    best = g
                    best_out[w] = f
                    size_out[w] = h_a / h_d
        g_out[w] = best
    return ring_next, ring_filled
