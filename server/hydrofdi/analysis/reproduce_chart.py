"""The Fig. 8.x-style chart of one reproduced scenario (HTML that opens offline).

Four panels share the time axis: (a) velocity, (b) p_a, (c) p_b, measured
and observed in the same two colours on every chart, and (d) the thesis's
test: the cumulative sum of the read residual with L0 (eq. 7.25) and L1
(eq. 7.26) drawn apart (colour and dash). The y-range of (d) spans the sum
and both lines up to a little after the decision, so they share the picture;
panel (e) zooms on the decision, where the lines are σ²/(θ0−θ1)·ln(...)
apart and plainly two. A marker stands wherever either detector fired: the
thesis test's decision (the sum reaching the upper line) and the default
monitor's first detection. The dashed orange line is the fault's onset and is
labelled so; iterations m ≤ 0 are the lead-in (the axes say so); a crossing
before the onset is explained on the chart (:func:`early_crossing`).
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from hydrofdi.detect import ThesisSPRT
from hydrofdi.monitor.detectors import thesis_options

# Charts open offline on a rig PC: no modebar button that talks to the internet.
OFFLINE_CHART = {"displaylogo": False, "showSendToCloud": False, "plotlyServerURL": "", "showTips": False,
                 "modeBarButtonsToRemove": ["sendDataToCloud", "editInChartStudio"]}
# The same two colours on every chart of the product (web/charts.js COLORS).
MEASURED, OBSERVED = "#1f4e9c", "#d9480f"
SUM, L0_STYLE, L1_STYLE = "#1b2430", {"color": "#a3201a", "dash": "dash", "width": 2}, \
    {"color": "#2c6e49", "dash": "dot", "width": 2}
THESIS_MARK, MONITOR_MARK = "#c62828", "#5a3d99"
ZOOM_HALF = 20  # iterations either side of the decision in panel (e)
ONSET = "#e67700"  # the dashed line where the fault starts
LEAD_IN_AXIS = "iteration m (m ≤ 0: the lead-in, the plant running before the test starts)"
ITERATION_AXIS = "iteration m (1 = the test's first sample)"


def early_crossing(run, before: int) -> str:
    """Why the sum crosses the upper line ``before`` iterations ahead of the fault's onset."""
    if "v" in run.scenario.params.channels:
        return f"the sum crosses {before} iterations before the onset: the start-up residual outruns the line"
    half = run.scenario.params.velocity_fit_samples // 2
    return (f"the sum crosses {before} iterations before the onset: the velocity is a 20-point line fitted "
            f"around each sample, so it sees {half} samples ahead, into the fault")


def lines(sc, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Iterations m = 1..n, L0 (a_m, eq. 7.25) and L1 (r_m, eq. 7.26) of the scenario's preset."""
    test = ThesisSPRT(**thesis_options(sc.params))
    m = np.arange(1, n + 1)
    return m, test.h0 + m * test.slope, test.h1 + m * test.slope


def y_range(values: list[np.ndarray]) -> list[float]:
    """A range holding every value given, padded by 8 %."""
    lo = min(float(np.nanmin(v)) for v in values)
    hi = max(float(np.nanmax(v)) for v in values)
    pad = 0.08 * max(hi - lo, 1e-9)
    return [lo - pad, hi + pad]


def _thesis_panel(fig, run, row: int, window: slice, show_legend: bool) -> list[float]:
    import plotly.graph_objects as go

    sc = run.scenario
    total = run.thesis.statistic
    m, l0, l1 = lines(sc, len(total))
    label = run.reading.residual.describe()
    sl = window
    fig.add_trace(go.Scatter(x=m[sl], y=total[sl], name=f"{label} (cumulative sum)", legendgroup="sum",
                             showlegend=show_legend, line={"color": SUM, "width": 2}), row, 1)
    fig.add_trace(go.Scatter(x=m[sl], y=l0[sl], name="L0, eq. 7.25", legendgroup="l0", showlegend=show_legend,
                             line=L0_STYLE), row, 1)
    fig.add_trace(go.Scatter(x=m[sl], y=l1[sl], name="L1, eq. 7.26", legendgroup="l1", showlegend=show_legend,
                             line=L1_STYLE), row, 1)
    return y_range([total[sl], l0[sl], l1[sl]])


def _window(run) -> slice:
    """Iterations shown in panel (d): the run up to twice the decision (or the fault's onset), at least 60."""
    n = len(run.thesis.statistic)
    anchor = run.iteration or (run.monitor_iteration if run.monitor_iteration and run.monitor_iteration > 0
                               else None) or n
    return slice(0, int(min(n, max(60, 2 * anchor))))


def chart(run, path: Path) -> None:
    """Write the chart of ``run`` (a :class:`~hydrofdi.analysis.reproduce.Run`) to ``path``."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    sc, s, res, lead = run.scenario, run.samples, run.residuals, run.lead
    m_all = np.arange(len(s["t"])) - lead + 1  # iterations; ≤ 0 during the lead-in
    k = run.iteration
    fig = make_subplots(rows=5, cols=1, vertical_spacing=0.06, row_heights=[1, 1, 1, 1.4, 1.0], subplot_titles=(
        "(a) velocity", "(b) cap-side pressure p_a", "(c) rod-side pressure p_b",
        f"(d) thesis test: {run.reading.residual.describe()}, summed, between L0 and L1",
        "(e) the same around the decision" if k else "(e) the same, first iterations"))
    truth = run.truth
    for row, (col, name, scale, unit) in enumerate(((0, "v", 1.0, "m/s"), (1, "p_a", 1e-6, "MPa"),
                                                     (2, "p_b", 1e-6, "MPa")), start=1):
        measured = res.velocity_m_s if name == "v" else s.get(name, truth.true(name))
        fig.add_trace(go.Scatter(x=m_all, y=measured * scale, name="measured", legendgroup="measured",
                                 showlegend=row == 1, line={"color": MEASURED}), row, 1)
        fig.add_trace(go.Scatter(x=m_all, y=res.estimate[:, col] * scale, name="observed", legendgroup="observed",
                                 showlegend=row == 1, line={"color": OBSERVED, "dash": "dash"}), row, 1)
        fig.update_yaxes(title_text=unit, row=row, col=1)
    fig.update_yaxes(range=_thesis_panel(fig, run, 4, _window(run), True), row=4, col=1)
    zoom = slice(max(0, k - 1 - ZOOM_HALF), k - 1 + ZOOM_HALF) if k else slice(0, 2 * ZOOM_HALF)
    fig.update_yaxes(range=_thesis_panel(fig, run, 5, zoom, False), row=5, col=1)
    for fault in truth.faults:
        onset = round((fault.onset_s - run.reading.lead_s) * sc.params.sample_rate_hz) + 1
        for row in range(1, 5):
            fig.add_vline(x=onset, line={"color": ONSET, "dash": "dash", "width": 1}, row=row, col=1)
        fig.add_annotation(x=onset, y=0, yref="y domain", row=2, col=1, showarrow=False, xanchor="left",
                           yanchor="bottom", text=f"fault onset ({fault.kind}), iteration {onset}",
                           font={"color": ONSET})
        if k is not None and k < onset:
            fig.add_annotation(x=k, y=1, yref="y domain", row=4, col=1, showarrow=False, xanchor="left",
                               yanchor="top", font={"color": THESIS_MARK}, text=early_crossing(run, onset - k))
    if k is not None:
        for row in range(1, 6):
            fig.add_vline(x=k, line={"color": THESIS_MARK, "width": 2}, row=row, col=1)
        y = float(run.thesis.statistic[k - 1])
        for row in (4, 5):
            fig.add_trace(go.Scatter(x=[k], y=[y], mode="markers", name=f"thesis test: fault at iteration {k}",
                                     legendgroup="decision", showlegend=row == 4,
                                     marker={"color": THESIS_MARK, "size": 11, "symbol": "x"}), row, 1)
    if run.monitor_iteration is not None:
        for row in range(1, 5):
            fig.add_vline(x=run.monitor_iteration, line={"color": MONITOR_MARK, "width": 2, "dash": "dashdot"},
                          row=row, col=1)
        fig.add_annotation(x=run.monitor_iteration, y=1, yref="y domain", row=1, col=1, showarrow=False,
                           text=f"monitor: fault at iteration {run.monitor_iteration} ({run.monitor_channel})",
                           font={"color": MONITOR_MARK}, xanchor="left", yanchor="top")
    fig.update_yaxes(title_text=f"Σ ({run.reading.unit})", row=4, col=1)
    fig.update_yaxes(title_text=f"Σ ({run.reading.unit})", row=5, col=1)
    for row in range(1, 6):
        fig.update_xaxes(title_text=LEAD_IN_AXIS if row < 5 else ITERATION_AXIS, row=row, col=1)
    fig.update_layout(title=f"Fig. {sc.figure}: {html.escape(sc.title)}", height=1350, template="plotly_white",
                      legend={"orientation": "h", "y": -0.06})
    fig.write_html(str(path), include_plotlyjs="directory", full_html=True, config=OFFLINE_CHART,
                   div_id="reproduce-chart")
