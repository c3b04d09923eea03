"""The live page never contradicts itself: one x-range on every chart while it runs, "waiting for
data" (not NORMAL over empty axes) until the first sample, STOPPED after Stop, and Stop of the
server's own stream asked about first."""

from __future__ import annotations

import httpx
import pytest

from web_support import STREAM, wait_at_most

pytestmark = pytest.mark.browser

CHARTS = ["velocity", "p_a", "p_b", "residual_sum", "statistic"]
RANGES = "(ids) => ids.map(id => document.getElementById(id).layout.xaxis.range)"


def _open(page, server: str, stream: str) -> None:
    page.goto(f"{server}/#live")
    page.wait_for_function("(id) => window.hydrofdi && window.hydrofdi.live.streamId === id", arg=stream,
                           timeout=10000)
    page.wait_for_function("() => (window.hydrofdi.live.ring?.length || 0) > 200", timeout=20000)


def test_every_chart_shows_the_same_time_range_while_the_stream_runs(watched_page, server):
    page, _ = watched_page
    page.set_viewport_size({"width": 1500, "height": 700})  # the lower charts are below the fold
    _open(page, server, STREAM)
    ids = [f"live-{c}" for c in CHARTS]
    spreads = []
    for _ in range(6):  # while it runs, not only when paused
        page.wait_for_timeout(400)
        ranges = page.evaluate(RANGES, ids)
        spreads.append(max(abs(r[1] - ranges[0][1]) for r in ranges))
    assert max(spreads) < 1e-9, spreads  # the detector chart used to lag 0.8-1.5 s


def test_the_page_says_waiting_until_the_first_sample(watched_page, server):
    page, _ = watched_page
    page.route_web_socket("**/ws/**", lambda ws: None)  # the socket opens, no data ever comes
    page.goto(f"{server}/#live")
    page.wait_for_function("(id) => window.hydrofdi && window.hydrofdi.live.state !== null", timeout=10000)
    page.wait_for_timeout(1500)
    assert page.get_attribute("#banner", "data-state") != "normal"
    assert page.inner_text("#banner-state") == "WAITING", page.inner_text("#banner")
    assert page.is_visible("#live-waiting")
    assert not page.is_visible("#live-velocity")  # no empty axes from -1 to 4


def test_stop_asks_for_the_default_stream_and_the_page_then_says_stopped(watched_page, server):
    page, _ = watched_page
    _open(page, server, STREAM)
    asked: list[str] = []

    def dismiss(dialog):
        asked.append(dialog.message)
        dialog.dismiss()

    page.on("dialog", dismiss)
    page.click("#stream-stop")
    page.wait_for_timeout(500)
    assert len(asked) == 1 and STREAM in asked[0], asked
    assert any(s["id"] == STREAM for s in httpx.get(f"{server}/api/streams").json())  # still running
    page.remove_listener("dialog", dismiss)

    other = httpx.post(f"{server}/api/streams", json={"scenario": STREAM, "speed": 2}).json()["id"]
    page.click("#stream-refresh")
    page.wait_for_function("(id) => [...document.querySelectorAll('#stream-select option')].some(o => o.value === id)",
                           arg=other, timeout=5000)
    page.select_option("#stream-select", other)
    page.wait_for_function("() => document.getElementById('banner').dataset.state === 'normal'"
                           " || document.getElementById('banner').dataset.state === 'calibrating'", timeout=20000)
    page.on("dialog", lambda d: asked.append(d.message) or d.accept())
    page.click("#stream-stop")  # a stream started here: no question
    page.wait_for_function("() => document.getElementById('banner').dataset.state === 'stopped'", timeout=5000)
    wait_at_most(page, "() => false", 1.5)  # the link check runs; the banner must stay STOPPED
    assert len(asked) == 1, asked
    assert page.get_attribute("#banner", "data-state") == "stopped"
    assert page.inner_text("#banner-state") == "STOPPED" and other in page.inner_text("#banner-text")
    assert "NORMAL" not in page.inner_text("#banner")


def test_the_tabs_and_the_stream_picker_fit_a_390_px_phone(watched_page, server):
    page, _ = watched_page
    page.set_viewport_size({"width": 390, "height": 844})
    _open(page, server, STREAM)
    boxes = page.evaluate("""() => ['#tab-live', '#tab-recorded', '#tab-scenarios', '#stream-select',
        '#stream-stop', '#banner'].map(s => {
          const r = document.querySelector(s).getBoundingClientRect(); return [s, r.left, r.right]; })""")
    for name, left, right in boxes:
        assert left >= 0 and right <= 390, (name, left, right)  # nothing cut off at the right edge


def test_a_chart_png_is_titled_with_the_stream_and_the_time(watched_page, server):
    page, _ = watched_page
    _open(page, server, STREAM)
    with page.expect_download() as download:
        page.click("[data-chart=velocity] .chart-head button")
    name = download.value.suggested_filename
    assert STREAM in name and "velocity" in name and name.endswith(".png"), name
