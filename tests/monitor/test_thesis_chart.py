"""The thesis chart: the read residual, in passes after a lead-in, one "fault" marker per pass."""

import numpy as np
import pytest
from hydrofdi.detect import ThesisSPRT
from hydrofdi.detect.sprt import THESIS_SPRT_SIM
from hydrofdi.errors import ParameterError
from hydrofdi.monitor.frame import FRAME_KEYS
from hydrofdi.monitor.thesis_chart import THESIS_RESIDUAL, ResidualReading, ThesisChart


def test_the_reading_scales_and_signs_the_velocity_residual():
    r = np.array([0.001, -0.002])
    assert ResidualReading("mm/s", "measured-observed").apply(r) == pytest.approx([1.0, -2.0])
    assert ResidualReading("cm/s", "observed-measured").apply(r) == pytest.approx([-0.1, 0.2])
    assert ResidualReading("m/s", "magnitude").apply(r) == pytest.approx([0.001, 0.002])
    with pytest.raises(ParameterError, match="sign"):
        ResidualReading("m/s", "up")
    assert FRAME_KEYS["residual_sum"].startswith(THESIS_RESIDUAL.unit)  # the frame says the unit it carries


def test_a_pass_is_the_verbatim_test_after_its_lead_in_with_one_decision():
    rng = np.random.default_rng(1)
    r = rng.normal(0.002, 0.001, 1400)
    chart = ThesisChart(THESIS_SPRT_SIM, restart=False, sample_rate_hz=1000.0, pass_s=1.0)
    lead = np.arange(1400) < 200  # the observer converging: the first 0.2 s
    first = chart.run(np.arange(700.0), r[:700], lead_in=lead[:700])
    second = chart.run(np.arange(700.0, 1400), r[700:], lead_in=lead[700:])
    total = np.concatenate([first.trace.statistic, second.trace.statistic])
    alarm = np.concatenate([first.trace.alarm, second.trace.alarm])
    assert np.isnan(total[:200]).all() and not alarm[:200].any()  # the lead-in: no sum, no lines
    verbatim = ThesisSPRT(**THESIS_SPRT_SIM).run(THESIS_RESIDUAL.apply(r[200:1200]))
    assert np.array_equal(total[200:1200], verbatim.statistic)  # m = 1 at the pass's first sample after it
    assert np.flatnonzero(alarm[:1200]).tolist() == [200 + int(np.flatnonzero(verbatim.alarm)[0])]  # one marker
    assert np.flatnonzero(np.concatenate([first.restart, second.restart])).tolist() == [0, 1200]


def test_a_live_pass_starts_at_an_observer_restart_and_marks_one_decision_each():
    rng = np.random.default_rng(2)
    r = np.concatenate([rng.normal(0, 1e-5, 300), rng.normal(0.004, 1e-4, 300)])  # healthy, then a fault
    chart = ThesisChart(THESIS_SPRT_SIM, restart=True, sample_rate_hz=100.0, pass_s=100.0)
    parts = [chart.run(np.arange(0, 300.0), r[:300])]
    chart.new_pass()  # the loop starts over, the observer paused for 10 samples
    lead = np.arange(300) < 10
    parts += [chart.run(np.arange(a, a + 150.0), r[a:a + 150], lead_in=lead[a - 300:a - 150]) for a in (300, 450)]
    alarm = np.concatenate([p.trace.alarm for p in parts])
    restart = np.concatenate([p.restart for p in parts])
    assert np.flatnonzero(restart).tolist() == [0, 300]
    assert not alarm[:300].any() and alarm[300:].sum() == 1  # healthy: none; the fault: one, not a carpet
    e = THESIS_RESIDUAL.apply(r[310:])
    total = np.concatenate([p.trace.statistic for p in parts])[310:]
    assert np.allclose(total, ThesisSPRT(**THESIS_SPRT_SIM).run(e).statistic)  # the sum goes on past it
    off = ThesisChart(THESIS_SPRT_SIM, restart=False, sample_rate_hz=100.0)
    off.run(np.arange(10.0), r[:10])
    off.new_pass()  # a file's passes follow the clock only
    assert not off.run(np.arange(10.0, 20), r[10:20]).restart.any()
