"""monitor/horizons.py against the statistic written out in numpy, window by window."""

import numpy as np
import pytest
from hydrofdi.monitor.horizons import largest_g_each

HORIZONS = [1, 10, 50, 100]
RECENT_G, RECENT_AGREE = 4.0, 9.0


def glr(a, d):
    out = np.zeros(np.shape(a))
    np.divide(np.square(a), d, out=out, where=d > 0)
    return out


def reference(a_rows, d_rows, margin, not_impulse, kappa):
    """The statistic of each window from the formula: the newest ``count`` windows summed."""
    out = []
    for w in range(len(a_rows)):
        best = 0.0
        sums = {c: (a_rows[w + 1 - c:w + 1].sum(axis=0), d_rows[w + 1 - c:w + 1].sum(axis=0))
                for c in HORIZONS if c <= w + 1}
        late, late_d = sums.get(HORIZONS[1], (None, None))
        for count, (h_a, h_d) in sums.items():
            g = glr(np.maximum(np.abs(h_a) - margin * h_d, 0.0), h_d) / kappa
            if count > 1:
                g = g * not_impulse
            if count > HORIZONS[1]:
                holds = ((np.sign(late) == np.sign(h_a)) & (glr(late, late_d) / kappa >= RECENT_G)
                         & (glr(late * h_d - h_a * late_d, late_d * h_d * h_d) / kappa < RECENT_AGREE))
                g = g * holds
            best = max(best, float(g.max()))
        out.append(best)
    return np.array(out)


def evidence(windows=400, hyps=6, seed=3):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.5, 2.0, (windows, hyps))
    d[:, 2] = 0.0  # a hypothesis no window informs
    a = rng.normal(0.0, 1.0, (windows, hyps)) * np.sqrt(d)
    a[150:260, 1] += 0.8 * d[150:260, 1]  # a fault on hypothesis 1, then gone
    return a, d


@pytest.mark.parametrize("batches", [[400], [1] * 400, [7, 93, 1, 150, 149]])
def test_matches_the_formula_whatever_the_batches(batches):
    a, d = evidence()
    margin = np.array([0.0, 0.1, 0.0, 0.3, 0.0, 0.05])
    not_impulse = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0])
    ring = np.zeros((2, 2 * HORIZONS[-1], a.shape[1]))
    nxt, filled, got, start, named, sized = 0, 0, [], 0, [], []
    for size in batches:
        g, best, sizes = np.empty(size), np.empty(size, np.int64), np.empty(size)
        nxt, filled = largest_g_each(ring, nxt, filled, a[start:start + size], d[start:start + size],
                                     np.array(HORIZONS), margin, not_impulse, 1.7, RECENT_G,
                                     RECENT_AGREE, g, best, sizes)
        got.append(g)
        named.append(best)
        sized.append(sizes)
        start += size
    expected = reference(a, d, margin, not_impulse, 1.7)
    np.testing.assert_allclose(np.concatenate(got), expected, rtol=1e-12, atol=0)
    assert expected[150:260].max() > 50 and expected[:150].max() < 20  # the fault shows
    strong = expected > 50  # the fault's windows name its hypothesis and size it (0.8 added)
    assert (np.concatenate(named)[strong] == 1).all()
    # the strongest horizon is the one shown, which favours the larger sums: within a standard
    # error of a 10-window horizon (1/√(10·1.25) ≈ 0.28) of the size added
    assert abs(np.median(np.concatenate(sized)[strong]) - 0.8) < 0.28
    assert (np.concatenate(named)[expected == 0] == -1).all()
