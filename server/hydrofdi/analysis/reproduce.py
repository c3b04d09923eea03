"""Reproduce thesis Ch. 8: every scenario, Fig. 8.x-style charts and a table.

For each scenario of ``recordings/scenarios`` the plant is simulated, the
observer (eq. 7.1) started as the scenario says, and three detectors run on
the same residuals:

* ``thesis-sprt`` exactly as written: eqs. 7.25/7.26 on the velocity residual
  in m/s, fault when the sum crosses the upper line;
* the same with the residual in mm/s: an *assumption*, shown because with the
  thesis's θ0, θ1 and σ the lines rise by 0.0845 (sim) or 0.1345 (rig) per
  sample, faster than any velocity residual in m/s our plant produces, so the
  test as written can never declare a fault; in mm/s it does, near the
  thesis's iteration counts for the supply-pressure cases;
* the default monitor (priors from the preset, as the runs are too short to
  calibrate on).

Charts are written as HTML next to one shared ``plotly.min.js`` (from the
installed plotly package), so they open offline.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from hydrofdi.detect import ThesisSPRT
from hydrofdi.model.scenarios import Scenario, list_scenarios
from hydrofdi.model.reference import reference_samples
from hydrofdi.model.simulate import simulate
from hydrofdi.observe.observer import plant_initial_estimate, thesis_initial_estimate
from hydrofdi.monitor.detectors import thesis_options
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.monitor.residuals import ResidualGenerator


# Charts open offline on a rig PC: no modebar button that talks to the internet.
OFFLINE_CHART = {"displaylogo": False, "showSendToCloud": False, "showEditInChartStudio": False,
                 "showLink": False, "plotlyServerURL": "", "showTips": False}


def _first(alarm: np.ndarray) -> int | None:
    hits = np.flatnonzero(alarm)
    return int(hits[0]) if len(hits) else None


def run_scenario(sc: Scenario) -> dict:
    result = simulate(sc.params, sc.command, list(sc.faults), sc.duration_s, noise=sc.noise, seed=sc.seed)
    samples = result.samples()
    start = plant_initial_estimate(sc.params) if sc.observer_start == "plant" else thesis_initial_estimate(sc.params)
    res = ResidualGenerator(sc.params, tuple(samples), start).run(samples)
    r = res.residuals["v"]
    thesis = ThesisSPRT(**thesis_options(sc.params)).run(r)
    thesis_mm = ThesisSPRT(**thesis_options(sc.params)).run(r * 1000.0)
    monitor = Monitor(sc.params, initial_estimate=start)
    prior = reference_samples(sc.params, tuple(samples), monitor.startup_s + monitor.calibration_s)
    monitor.calibrate_from(prior, prior=True)
    frame = monitor.process(samples)
    detected = [e for e in frame.events if e["type"] == "fault-detected"]
    return {"scenario": sc, "samples": samples, "result": result, "res": res, "thesis": thesis,
            "thesis_iteration": _first(thesis.alarm), "thesis_mm_iteration": _first(thesis_mm.alarm),
            "thesis_mm": thesis_mm,
            "monitor_iteration": detected[0]["sample"] if detected else None,
            "monitor_channel": detected[0]["channel"] if detected else None}


def why(run: dict) -> str:
    sc = run["scenario"]
    onset = f"onset {sc.faults[0].onset_s:g} s (our choice; the thesis gives none)" if sc.faults else "no fault"
    if not sc.faults:
        return "no fault: none expected" + ("" if run["thesis_iteration"] is None else "; the thesis test fired")
    reasons = [onset, "the control signal of Figs. 8.1/8.13 is not given"]
    if run["thesis_iteration"] is None:
        reasons.append("as written (m/s) the lines outrun any residual")
    if sc.faults[0].value < 1 and sc.faults[0].kind == "supply-pressure" and run["thesis_mm_iteration"] is not None \
            and run["thesis_mm_iteration"] > 2 * sc.faults[0].onset_s * sc.params.sample_rate_hz + 100:
        reasons.append("a pressure drop makes the residual negative; the thesis rule needs a positive sum")
    return "; ".join(reasons)


def chart(run: dict, path: Path) -> None:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    sc, s, res = run["scenario"], run["samples"], run["res"]
    t = s["t"]
    fig = make_subplots(rows=4, cols=1, shared_xaxes=True, vertical_spacing=0.05, subplot_titles=(
        "(a) velocity", "(b) cap-side pressure p_a", "(c) rod-side pressure p_b",
        "cumulative velocity residual and the thesis's lines (eqs. 7.25/7.26), residual in mm/s"))
    fig.add_trace(go.Scatter(x=t, y=res.velocity_m_s, name="measured v", line={"color": "#1f77b4"}), 1, 1)
    fig.add_trace(go.Scatter(x=t, y=res.estimate[:, 0], name="observed v", line={"color": "#d62728", "dash": "dash"}), 1, 1)
    truth = run["result"]
    for row, (col, name) in enumerate(((1, "p_a"), (2, "p_b")), start=2):
        measured = s.get(name, truth.true(name))
        fig.add_trace(go.Scatter(x=t, y=measured / 1e6, name=f"measured {name}", line={"color": "#1f77b4"}), row, 1)
        fig.add_trace(go.Scatter(x=t, y=res.estimate[:, col] / 1e6, name=f"observed {name}",
                                 line={"color": "#d62728", "dash": "dash"}), row, 1)
    trace = run["thesis_mm"]
    fig.add_trace(go.Scatter(x=t, y=trace.statistic, name="cumulative residual", line={"color": "black"}), 4, 1)
    fig.add_trace(go.Scatter(x=t, y=trace.lower, name="lower line", line={"dash": "dot", "color": "gray"}), 4, 1)
    fig.add_trace(go.Scatter(x=t, y=trace.upper, name="upper line", line={"dash": "dot", "color": "gray"}), 4, 1)
    k = run["thesis_mm_iteration"]
    if k is not None:
        fig.add_vline(x=t[k], line={"color": "crimson"}, row=4, col=1)
        fig.add_annotation(x=t[k], y=float(trace.statistic[k]), text=f"fault at {t[k]:.3f} s (iteration {k})",
                           row=4, col=1, showarrow=True)
    for fault in sc.faults:
        fig.add_vline(x=fault.onset_s, line={"color": "orange", "dash": "dash"})
    fig.update_yaxes(title_text="m/s", row=1, col=1)
    fig.update_yaxes(title_text="MPa", row=2, col=1)
    fig.update_yaxes(title_text="MPa", row=3, col=1)
    fig.update_yaxes(title_text="Σ residual (mm/s)", row=4, col=1)
    fig.update_xaxes(title_text="t (s)", row=4, col=1)
    fig.update_layout(title=f"Fig. {sc.figure}: {html.escape(sc.title)}", height=1100, template="plotly_white")
    fig.write_html(str(path), include_plotlyjs="directory", full_html=True, config=OFFLINE_CHART)


def reproduce(out_dir: str, only: list[str] | None = None) -> int:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = [s for s in list_scenarios() if s.name != "demo" and (not only or s.name in only)]
    rows = []
    for sc in scenarios:
        run = run_scenario(sc)
        chart(run, out / f"{sc.name}.html")
        rows.append((sc.figure, sc.name, sc.thesis_detection_iteration, run["thesis_iteration"],
                     run["thesis_mm_iteration"], run["monitor_iteration"], run["monitor_channel"], why(run)))
    header = ("fig", "scenario", "thesis", "ours: thesis-sprt (m/s)", "ours: thesis-sprt (mm/s)",
              "ours: monitor", "via", "why they differ")
    text = [" | ".join(header), " | ".join("---" for _ in header)]
    for row in rows:
        text.append(" | ".join("-" if v is None else str(v) for v in row))
    table = "\n".join(text)
    (out / "table.md").write_text(table + "\n")
    print(table)
    print(f"\ncharts and table.md written to {out}/ (open {out}/fig8.8a.html)")
    return 0
