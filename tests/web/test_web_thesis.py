"""The thesis charts as a reader sees them, in headless Chromium: `reproduce`'s HTML, the live
page and the recorded view draw L0 and L1 apart, inside the y-range with the sum, and mark the
test's decisions; a thesis fault scenario's banner says FAULT and what it calibrated on."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from web_support import FROZEN_DRAWN, SCREENSHOTS, wait_at_most

pytestmark = pytest.mark.browser

# The two thesis lines and the sum of a Plotly chart, with the y-range the chart shows; only the
# points inside the x-range on show count (a zoomed chart need not hold the whole run).
THESIS_LINES = """([id, axis]) => {
  const gd = document.getElementById(id), layout = gd._fullLayout;
  const yname = axis === 'y' ? 'yaxis' : 'yaxis' + axis.slice(1);
  const xname = 'xaxis' + (axis === 'y' ? '' : axis.slice(1));
  const [xa, xb] = layout[xname].range, yr = layout[yname].range;
  const pick = (t) => {
    const ys = [];
    for (let j = 0; j < t.x.length; j++) if (t.x[j] >= xa && t.x[j] <= xb && Number.isFinite(t.y[j])) ys.push(t.y[j]);
    return {name: t.name, color: t.line && t.line.color, dash: t.line && t.line.dash, mode: t.mode,
            n: ys.length, lo: Math.min(...ys), hi: Math.max(...ys)};
  };
  const mine = gd._fullData.filter(t => (t.yaxis || 'y') === axis);
  return {range: yr, traces: mine.map(pick)};
}"""


def _check_lines(found: dict, sum_name: str) -> None:
    traces = {t["name"]: t for t in found["traces"]}
    l0, l1 = traces["L0, eq. 7.25"], traces["L1, eq. 7.26"]
    assert l0["color"] != l1["color"] and l0["dash"] != l1["dash"], (l0, l1)  # told apart two ways
    total = next(t for name, t in traces.items() if sum_name in name)
    lo, hi = found["range"]
    for t in (l0, l1):  # both lines whole
        assert t["n"] > 0 and lo <= t["lo"] and t["hi"] <= hi, (t, found["range"])
    # the sum shares the picture: its lowest point inside, and it is seen up to above the upper
    # line (a taller transient may leave through the top)
    assert total["n"] > 0 and lo <= total["lo"] <= hi, (total, found["range"])
    top, span = max(l0["hi"], l1["hi"]), max(l0["hi"], l1["hi"]) - min(l0["lo"], l1["lo"])
    assert hi >= min(total["hi"], top + span), (total, found["range"])


def _offline_page(browser):
    """A page that may read file:// and nothing else."""
    page = browser.new_page(viewport={"width": 1400, "height": 1500})
    outside: list[str] = []

    def route(r):
        if r.request.url.startswith(("file://", "data:", "blob:")):
            r.continue_()
        else:
            outside.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page, outside, errors


def test_reproduce_chart_draws_l0_and_l1_apart_with_the_decision(browser, tmp_path: Path):
    proc = subprocess.run([sys.executable, "-m", "hydrofdi.cli", "reproduce", "--out-dir", str(tmp_path),
                           "--only", "fig8.8a"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    page, outside, errors = _offline_page(browser)
    page.goto((tmp_path / "fig8.8a.html").as_uri())
    page.wait_for_function("() => document.getElementById('reproduce-chart')?._fullLayout", timeout=20000)
    for axis in ("y4", "y5"):  # the test over the run, and zoomed on the decision
        _check_lines(page.evaluate(THESIS_LINES, ["reproduce-chart", axis]), "cumulative sum")
    names = page.evaluate("() => document.getElementById('reproduce-chart').data.map(t => t.name)")
    assert any(n.startswith("thesis test: fault at iteration") for n in names), names
    colours = page.evaluate("""() => document.getElementById('reproduce-chart').data
        .filter(t => t.name === 'measured' || t.name === 'observed').map(t => [t.name, t.line.color])""")
    assert len(colours) == 6 and len({c for _, c in colours}) == 2  # the same two colours on every panel
    shapes = page.evaluate("() => document.getElementById('reproduce-chart').layout.shapes.map(s => s.x0)")
    assert len(shapes) >= 5  # decision, monitor and onset markers
    page.screenshot(path=str(SCREENSHOTS / "reproduce-fig8.8a.png"), full_page=True)
    page.close()
    assert not outside and not errors, (outside, errors)


def _open_stream(page, server: str, stream_id: str) -> None:
    page.goto(f"{server}/#live")
    page.click("#stream-refresh")
    page.wait_for_function("(id) => [...document.querySelectorAll('#stream-select option')].some(o => o.value === id)",
                           arg=stream_id, timeout=10000)
    page.select_option("#stream-select", stream_id)
    page.wait_for_function("() => (window.hydrofdi.live.ring?.length || 0) > 200", timeout=20000)


def test_live_fault_scenario_shows_fault_banner_lines_apart_and_decisions(watched_page, server):
    page, _ = watched_page
    stream_id = httpx.post(f"{server}/api/streams", json={"scenario": "fig8.8a", "speed": 2}).json()["id"]
    try:
        _open_stream(page, server, stream_id)
        page.wait_for_function("() => document.getElementById('banner').dataset.state === 'fault'", timeout=20000)
        banner = page.inner_text("#banner-text")
        assert "healthy twin of fig8.8a" in banner and "one loop" in banner, banner
        # Within a second the repeated test's decisions of fault are on the chart.
        wait_at_most(page, """() => document.getElementById('live-residual_sum').data
            .some(t => t.name.startsWith('thesis test: fault') && t.x.length > 0)""", 1.0)
        page.click("#pause-btn")
        wait_at_most(page, FROZEN_DRAWN, 0.5, "live-residual_sum")
        found = page.evaluate(THESIS_LINES, ["live-residual_sum", "y"])
        _check_lines(found, "cumulative residual sum")
        marks = next(t for t in found["traces"] if t["name"].startswith("thesis test: fault"))
        assert marks["mode"] == "markers" and marks["n"] > 0, marks  # the repeated test decides "fault" again and again
        title = page.evaluate("() => document.getElementById('live-residual_sum').layout.yaxis.title.text")
        unit = httpx.get(f"{server}/api/vocabulary").json()["frame_keys"]["residual_sum"].split()[0]
        assert f"({unit})" in title, (title, unit)
        page.screenshot(path=str(SCREENSHOTS / "live-fig8.8a.png"), full_page=True)
        page.click("#pause-btn")
    finally:
        httpx.delete(f"{server}/api/streams/{stream_id}")


def test_live_healthy_thesis_scenario_stays_normal_without_decisions_of_fault(watched_page, server):
    page, _ = watched_page
    stream_id = httpx.post(f"{server}/api/streams", json={"scenario": "fig8.2", "speed": 2}).json()["id"]
    try:
        _open_stream(page, server, stream_id)
        time.sleep(2.5)  # more than a loop: it must stay normal all that time
        state = httpx.get(f"{server}/api/streams/{stream_id}/state").json()
        events = httpx.get(f"{server}/api/streams/{stream_id}/events").json()
        assert page.evaluate("() => document.getElementById('banner').dataset.state") == "normal", (state, events)
        page.click("#pause-btn")
        wait_at_most(page, FROZEN_DRAWN, 0.5, "live-residual_sum")
        found = page.evaluate(THESIS_LINES, ["live-residual_sum", "y"])
        _check_lines(found, "cumulative residual sum")
        page.click("#pause-btn")
    finally:
        httpx.delete(f"{server}/api/streams/{stream_id}")


def test_recorded_view_draws_the_lines_apart_and_marks_the_decision(watched_page, server, fault_recording):
    page, _ = watched_page
    path, _ = fault_recording
    page.goto(f"{server}/#recorded")
    page.wait_for_selector("#dropzone")
    page.set_input_files("#file-input", str(path))
    page.wait_for_selector("#rec-result:not([hidden])", timeout=30000)
    page.wait_for_function("() => document.getElementById('rec-residual_sum')?.data?.[0]?.x?.length > 10",
                           timeout=10000)
    found = page.evaluate(THESIS_LINES, ["rec-residual_sum", "y"])
    _check_lines(found, "cumulative residual sum")
    marks = next(t for t in found["traces"] if t["name"].startswith("thesis test: fault"))
    assert marks["n"] >= 1, marks
    page.screenshot(path=str(SCREENSHOTS / "recorded-thesis.png"), full_page=True)


# The thesis chart as drawn: its sum's extent, the y-range, the markers, the passes in view.
THESIS_DRAWN = """(id) => {
  const gd = document.getElementById(id), [xa, xb] = gd._fullLayout.xaxis.range;
  const sum = gd._fullData[0], marks = gd._fullData.find(t => t.mode === 'markers');
  const ys = [...sum.y].filter((y, j) => Number.isFinite(y) && sum.x[j] >= xa && sum.x[j] <= xb);
  const words = gd.closest('.chart-card').querySelector('.chart-words');
  return {range: gd._fullLayout.yaxis.range, lo: Math.min(...ys), hi: Math.max(...ys), xa, xb,
          marks: marks ? marks.x.length : 0, markT: marks ? [...marks.x] : [],
          words: words.hidden ? '' : words.textContent,
          fault: (gd.layout.shapes || []).some(s => s.type === 'rect' && String(s.fillcolor).includes('198,40,40'))};
}"""


def _passes_in_view(found: dict, pass_s: float) -> int:
    return int((found["xb"] - found["xa"]) // pass_s) + 2


def test_live_demo_thesis_chart_marks_one_decision_a_pass_and_says_it_fires_on_noise(watched_page, server):
    page, _ = watched_page
    page.goto(f"{server}/#live")
    page.wait_for_function("() => (window.hydrofdi.live.ring?.length || 0) > 2000", timeout=30000)
    page.wait_for_timeout(4000)  # a few passes' worth of the demo's healthy noise
    page.click("#pause-btn")
    wait_at_most(page, FROZEN_DRAWN, 0.5, "live-residual_sum")
    found = page.evaluate(THESIS_DRAWN, "live-residual_sum")
    chart = httpx.get(f"{server}/api/vocabulary").json()["thesis_chart"]
    assert found["marks"] <= _passes_in_view(found, chart["pass_s"]), found  # not 475 markers
    lo, hi = found["range"]
    assert lo <= found["lo"] and found["hi"] <= hi, found  # the y-axis follows the sum
    # a decision where the monitor saw no fault is said to be the test firing on noise
    assert found["marks"] == 0 or found["fault"] or "healthy noise" in found["words"], found
    assert re.search(r"Pass: [0-9.]+ s", found["words"]), found  # the pass length is stated
    page.locator("[data-chart=residual_sum]").screenshot(path=str(SCREENSHOTS / "live-demo-thesis.png"))
    page.click("#pause-btn")


def test_recorded_fig8_9_thesis_chart_follows_the_sum_with_one_marker_after_the_lead_in(
        watched_page, server, tmp_path: Path):
    page, _ = watched_page
    path = tmp_path / "fig8.9.mcap"
    proc = subprocess.run([sys.executable, "-m", "hydrofdi.cli", "simulate", "--scenario", "fig8.9",
                           "--out", str(path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    page.goto(f"{server}/#recorded")
    page.wait_for_selector("#dropzone")
    page.set_input_files("#file-input", str(path))
    page.wait_for_selector("#rec-result:not([hidden])", timeout=60000)
    page.wait_for_function("() => document.getElementById('rec-residual_sum')?.data?.[0]?.x?.length > 10",
                           timeout=10000)
    found = page.evaluate(THESIS_DRAWN, "rec-residual_sum")
    lead_s = httpx.get(f"{server}/api/vocabulary").json()["thesis_chart"]["lead_s"]
    lo, hi = found["range"]
    assert lo <= found["lo"] and found["hi"] <= hi, found  # the sum no longer runs off the top
    assert found["marks"] == 1 and found["markT"][0] >= lead_s, found  # one, after the lead-in, not at t = 0
    assert "healthy noise" not in found["words"], found  # the monitor saw this fault too
    card = page.locator("#rec-charts [data-chart=residual_sum]")
    card.screenshot(path=str(SCREENSHOTS / "recorded-fig8.9-thesis.png"))
