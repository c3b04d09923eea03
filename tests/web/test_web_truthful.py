"""The page must not mislead: a gone server, lost events, cloud buttons,
a banner out of sight, stale charts, raw numbers, and the API token.

The link tests run their own server (they freeze and kill it); the rest use the
session server of conftest.py.
"""

from __future__ import annotations

import json
import os
import re
import signal
import time

import httpx
import pytest
import server_process
from server_process import start_server, stop_server, write_short_scenario
from waiting import wait_until

from web_support import ROOT, SCREENSHOTS, STREAM, wait_at_most

pytestmark = pytest.mark.browser

CHARTS = ["velocity", "p_a", "p_b", "residual_sum", "statistic"]
LINK_ERRORS = ["ERR_CONNECTION_REFUSED", "WebSocket connection to", "ERR_EMPTY_RESPONSE",
               "ERR_CONNECTION_RESET", "signal timed out", "ERR_TIMED_OUT"]


def open_live(page, url, stream=None):
    page.goto(f"{url}/#live")
    if stream:
        page.wait_for_function("(id) => window.hydrofdi && window.hydrofdi.live.streamId === id", arg=stream,
                               timeout=10000)
    page.wait_for_function(
        "() => { const g = document.getElementById('live-velocity');"
        " return g && g.data && g.data[0].x.length > 10; }", timeout=20000)


def banner_state(page) -> str:
    return page.get_attribute("#banner", "data-state")


def wait_banner(page, predicate: str, timeout_s: float) -> float:
    """Wait until the banner's data-state satisfies ``predicate`` (JS on ``s``); seconds taken."""
    t0 = time.monotonic()
    page.wait_for_function(
        f"() => {{ const s = document.getElementById('banner').dataset.state; return {predicate}; }}",
        timeout=timeout_s * 1000)
    return time.monotonic() - t0


# ── the link: DISCONNECTED when the server is gone ───────────────────────────

@pytest.fixture
def own_server(tmp_path, monkeypatch):
    """A server of its own (this test freezes, kills and restarts it), and a way to restart it."""
    write_short_scenario(tmp_path)
    env = {"HYDROFDI_STREAMS": "sim:short@4", "HYDROFDI_RECORD": "0"}
    state = {"server": start_server(tmp_path, env)}

    def restart():
        port = int(state["server"].url.rsplit(":", 1)[1])
        monkeypatch.setattr(server_process, "free_port", lambda: port)  # the page reconnects to the same address
        state["server"] = start_server(tmp_path, env)
        return state["server"]

    yield state["server"], restart
    process = state["server"].process
    if process.poll() is None:
        os.kill(process.pid, signal.SIGCONT)
        stop_server(state["server"])


def test_banner_says_disconnected_when_the_server_goes_and_recovers(watched_page, own_server):
    page, watch = watched_page
    watch.allowed_console.extend(LINK_ERRORS)
    running, restart = own_server
    open_live(page, running.url, "short")
    assert banner_state(page) in ("calibrating", "normal", "fault")

    # Frozen: the socket stays open but nothing comes. Grey DISCONNECTED within 5 s,
    # with the time of the last sample the page got.
    os.kill(running.process.pid, signal.SIGSTOP)
    try:
        taken = wait_banner(page, "s === 'disconnected'", 5)
        last_t = page.evaluate("() => window.hydrofdi.live.ring.lastT()")
        text = page.inner_text("#banner")
        # Read while still frozen: once resumed, the stream's own state may come back at once.
        banner_class = page.get_attribute("#banner", "class")
        grey = page.evaluate("() => getComputedStyle(document.getElementById('banner')).backgroundColor")
        page.screenshot(path=str(SCREENSHOTS / "live-disconnected.png"))
    finally:
        os.kill(running.process.pid, signal.SIGCONT)
    assert taken < 5
    assert "DISCONNECTED" in text and f"last sample t = {last_t:.3f} s" in text, text
    assert "state-disconnected" in banner_class
    r, g, b = (int(v) for v in re.findall(r"\d+", grey)[:3])
    assert max(r, g, b) - min(r, g, b) < 16, grey  # grey, neither green nor red

    # Data flows again: the stream's own state comes back.
    assert wait_banner(page, "s !== 'disconnected'", 5) < 5

    # Gone: the socket closes. DISCONNECTED again, within 5 s.
    stop_server(running)
    assert wait_banner(page, "s === 'disconnected'", 5) < 5
    assert "connection to the server lost" in page.inner_text("#banner")

    # Back on the same address: the page reconnects and shows the state again.
    restart()
    wait_banner(page, "s !== 'disconnected' && s !== 'unknown'", 20)
    assert banner_state(page) in ("calibrating", "normal", "fault")


# ── events: a late page lists them; a restart or another stream starts afresh ─

@pytest.fixture
def early_fault_server(tmp_path):
    """One fault early (12-15 s), then 100 s healthy, at 5x: by t = 30 s the fault is
    older than the 10 s history a new viewer gets."""
    demo = json.loads((ROOT / "recordings" / "scenarios" / "demo.json").read_text())
    demo.update(name="early", duration_s=120.0, faults=[
        {"kind": "supply-pressure", "value": 0.7, "onset_s": 12.0, "end_s": 15.0}])
    (tmp_path / "early.json").write_text(json.dumps(demo))
    running = start_server(tmp_path, {"HYDROFDI_STREAMS": "sim:early@5", "HYDROFDI_RECORD": "0"})
    yield running
    stop_server(running)


def test_a_page_opened_after_a_fault_lists_its_events(watched_page, early_fault_server):
    page, _ = watched_page
    url = early_fault_server.url

    def cleared_long_ago() -> dict | None:
        state = httpx.get(f"{url}/api/streams/early/state").json()
        cleared = state["state"] == "normal" and state["since_t_s"] is not None
        return state if cleared and state["last_t_s"] > state["since_t_s"] + 12 else None

    state = wait_until(cleared_long_ago, "the fault cleared more than 12 s ago", timeout_s=30, poll_s=0.3)
    served = httpx.get(f"{url}/api/streams/early/events")
    assert served.status_code == 200, served.text
    open_live(page, url, "early")
    page.wait_for_selector("#event-list li .tag.det", timeout=3000)
    assert "last fault cleared at t" in page.inner_text("#banner")
    events = page.inner_text("#event-list")
    assert "No events yet." not in events
    assert "CLEAR" in events and f"t = {state['since_t_s']:.3f} s" in events, events


def test_a_restarted_stream_does_not_keep_the_old_runs_events(watched_page, server):
    page, _ = watched_page
    open_live(page, server, STREAM)
    live = "window.hydrofdi.live"
    page.evaluate(f"() => {live}.disconnect()")  # only the messages below reach the page
    old = {"type": "fault-detected", "t_s": 500.25, "sample": 500250, "channel": "v",
           "residual": 0.01, "statistic": 9.0, "threshold": 5.0}
    page.evaluate(f"(e) => {live}.addEvent(e)", old)
    assert "500.250" in page.inner_text("#event-list")
    stream = httpx.get(f"{server}/api/streams").json()[0]
    state = httpx.get(f"{server}/api/streams/{STREAM}/state").json()
    # The stream began again (a new hello, fewer samples): the old run's event goes,
    # whether or not the hello carries the stream's events.
    for hello in ({"type": "hello", "stream": stream, "state": {**state, "samples": 10}, "events": []},
                  {"type": "hello", "stream": stream, "state": {**state, "samples": 5}}):
        page.evaluate(f"(e) => {live}.addEvent(e)", old)
        page.evaluate(f"(m) => {live}.onMessage(m)", hello)
        page.wait_for_function("() => !document.getElementById('event-list').innerText.includes('500.250')",
                               timeout=3000)
    # A hello with the stream's own events shows exactly those.
    new = {**old, "t_s": 12.5, "sample": 12500}
    page.evaluate(f"(m) => {live}.onMessage(m)", {"type": "hello", "stream": stream, "state": state, "events": [new]})
    text = page.inner_text("#event-list")
    assert "12.500" in text and "500.250" not in text, text


def test_another_stream_starts_with_its_own_events_and_fresh_charts(watched_page, server):
    """Picking another stream clears the events and every chart, the off-screen ones too."""
    page, _ = watched_page
    page.set_viewport_size({"width": 1500, "height": 700})  # the statistic chart is below the fold
    open_live(page, server, STREAM)
    # Below the fold and never scrolled to, the statistic chart is drawn all the same.
    page.wait_for_function("() => document.getElementById('live-statistic').data[0].x.length > 10", timeout=5000)
    assert page.evaluate("() => document.getElementById('live-statistic').getBoundingClientRect().top") > 700
    page.evaluate("(e) => window.hydrofdi.live.addEvent(e)",
                  {"type": "fault-detected", "t_s": 500.25, "sample": 500250, "channel": "v"})
    other = httpx.post(f"{server}/api/streams", json={"scenario": STREAM, "speed": 2}).json()["id"]
    try:
        page.click("#stream-refresh")
        page.wait_for_function(
            "(id) => [...document.querySelectorAll('#stream-select option')].some(o => o.value === id)",
            arg=other, timeout=5000)
        page.select_option("#stream-select", other)
        assert "500.250" not in page.inner_text("#event-list")
        page.wait_for_function("() => window.hydrofdi.live.ring.length > 50", timeout=10000)
        page.click("#pause-btn")
        # An off-screen chart catches up within a second: at most 1.6 s until every chart shows
        # the range of the first, with the frozen snapshot's last sample in it (the assertions
        # below tell what did not).
        wait_at_most(page, """(ids) => {
            const r = ids.map(id => document.getElementById(id).layout.xaxis.range);
            const frozen = window.hydrofdi.live.frozen, last = frozen ? frozen.lastT() : NaN;
            return r.every(x => Math.abs(x[0] - r[0][0]) < 1e-9 && Math.abs(x[1] - r[0][1]) < 1e-9)
                && r[0][0] <= last && last <= r[0][1] + 1e-9;
        }""", 1.6, [f"live-{c}" for c in CHARTS])
        ranges = page.evaluate("(ids) => ids.map(id => document.getElementById(id).layout.xaxis.range)",
                               [f"live-{c}" for c in CHARTS])
        last = page.evaluate("() => window.hydrofdi.live.frozen.lastT()")
        page.click("#pause-btn")
        for chart, r in zip(CHARTS, ranges):
            assert r == pytest.approx(ranges[0], abs=1e-9), (chart, ranges)
        assert ranges[0][0] <= last <= ranges[0][1] + 1e-9, (ranges[0], last)
    finally:
        httpx.delete(f"{server}/api/streams/{other}")


# ── charts: nothing talks to the internet; the modebar covers no legend ──────

def _modebar_report(page, chart_ids):
    return page.evaluate("""(ids) => ids.map(id => {
        const gd = document.getElementById(id);
        const bar = gd.querySelector('.modebar');
        const buttons = bar ? [...bar.querySelectorAll('.modebar-btn')] : [];
        const box = (el) => { const r = el.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; };
        return {
            id,
            titles: buttons.map(b => b.getAttribute('data-title') || ''),
            attrs: buttons.map(b => b.getAttribute('data-attr') || b.getAttribute('data-val') || ''),
            links: [...(bar ? bar.querySelectorAll('a[href]') : [])].map(a => a.getAttribute('href')),
            context: {cloud: gd._context.showSendToCloud, url: gd._context.plotlyServerURL,
                      logo: gd._context.displaylogo},
            bar: bar ? box(bar) : null,
            legend: gd.querySelector('.legend') ? box(gd.querySelector('.legend')) : null,
        };
    })""", chart_ids)


def check_modebars(page, chart_ids):
    for chart_id in chart_ids:
        page.hover(f"#{chart_id} .nsewdrag")  # the modebar shows on hover
        page.wait_for_function("(id) => getComputedStyle(document.querySelector(`#${id} .modebar`)).opacity === '1'",
                               arg=chart_id, timeout=3000)
        report = _modebar_report(page, [chart_id])[0]
        assert report["titles"], report  # the modebar is there (zoom, pan, reset)
        words = " ".join(report["titles"] + report["attrs"]).lower()
        for leaving in ("cloud", "share", "chart studio", "edit in", "plotly"):
            assert leaving not in words, (chart_id, report["titles"])
        assert all(not re.match(r"^(https?:)?//", h) for h in report["links"]), report["links"]
        assert report["context"] == {"cloud": False, "url": "", "logo": False}, report
        bar, legend = report["bar"], report["legend"]
        assert legend is not None
        overlap = min(bar[2], legend[2]) > max(bar[0], legend[0]) and min(bar[3], legend[3]) > max(bar[1], legend[1])
        assert not overlap, (chart_id, bar, legend)


def test_no_modebar_button_talks_to_the_internet_nor_covers_a_legend(watched_page, server):
    page, _ = watched_page
    open_live(page, server, STREAM)
    page.wait_for_function("() => document.getElementById('live-statistic').data[0].x.length > 10", timeout=5000)
    check_modebars(page, [f"live-{c}" for c in CHARTS])
    page.mouse.move(5, 5)
    page.screenshot(path=str(SCREENSHOTS / "live-modebar.png"))


# ── the banner stays in sight ────────────────────────────────────────────────

def test_banner_stays_in_sight_when_scrolling(watched_page, server):
    page, _ = watched_page
    page.set_viewport_size({"width": 1500, "height": 700})
    open_live(page, server, STREAM)
    page.evaluate("() => window.scrollTo(0, document.body.scrollHeight)")
    wait_at_most(page, "() => window.scrollY > 300", 0.3)
    assert page.evaluate("() => window.scrollY") > 300
    seen = page.evaluate("""() => {
        const b = document.getElementById('banner').getBoundingClientRect();
        const top = document.querySelector('.topbar').getBoundingClientRect();
        const hit = document.elementFromPoint(b.left + b.width / 2, b.top + b.height / 2);
        return {top: b.top, bottom: b.bottom, bar: top.bottom, onTop: !!hit && !!hit.closest('#banner')};
    }""")
    assert seen["bar"] <= seen["top"] <= seen["bar"] + 12 and seen["bottom"] < 700, seen
    assert seen["onTop"], seen  # nothing (a chart, its modebar) is drawn over it
    page.screenshot(path=str(SCREENSHOTS / "live-scrolled.png"))


# ── numbers: times with 3 decimals, counts grouped one way ───────────────────

SECONDS_RE = re.compile(r"(-?\d+(?:\.\d+)?) s\b")  # every "<number> s": times and durations
UNGROUPED_RE = re.compile(r"\d{4,}")
GROUPED = r"\d{1,3}(\u2009\d{3})*"


def check_numbers(text: str) -> None:
    """Seconds with 3 decimals; sample numbers grouped by thin spaces ("25 102")."""
    seconds = SECONDS_RE.findall(text)
    assert all(re.fullmatch(r"-?\d+\.\d{3}", t) for t in seconds), seconds
    for match in re.finditer(r"sample ([\d\u2009]+)", text):
        assert re.fullmatch(GROUPED, match.group(1)), match.group(0)


def test_live_numbers_are_formatted_one_way(watched_page, server):
    page, _ = watched_page
    open_live(page, server, STREAM)
    # After the newest event the stream has had (the list keeps the newest 50), with the
    # float noise a time picks up on its way through JSON.
    base = page.evaluate("() => Math.floor(Math.max(0, ...window.hydrofdi.live.events.map(e => e.t_s))) + 10")
    page.evaluate("(e) => window.hydrofdi.live.addEvent(e)",
                  {"type": "fault-cleared", "t_s": base + 0.20599999999996, "sample": 42306})
    page.evaluate("(e) => window.hydrofdi.live.addEvent(e)",
                  {"type": "fault-detected", "t_s": base - 3 + 0.1000000001, "sample": 39910, "channel": "v"})
    text = page.inner_text("#banner") + "\n" + page.inner_text("#event-list")
    check_numbers(text)
    assert f"{base}.206" in text and "sample 42\u2009306" in text, text
    assert re.fullmatch(GROUPED, page.inner_text("#fact-samples")), page.inner_text("#fact-samples")
    assert re.fullmatch(r"\d+\.\d{3} s", page.inner_text("#fact-t")), page.inner_text("#fact-t")


def test_scenarios_in_the_servers_natural_order(watched_page, server):
    page, _ = watched_page
    page.goto(f"{server}/#scenarios")
    page.wait_for_selector("button[data-scenario='fig8.10a']")
    shown = page.evaluate(
        "() => [...document.querySelectorAll('#scn-table tbody button')].map(b => b.dataset.scenario)")
    assert shown == [s["name"] for s in httpx.get(f"{server}/api/scenarios").json()]
    assert shown.index("fig8.2") < shown.index("fig8.8a") < shown.index("fig8.10a"), shown
    durations = page.evaluate(
        "() => [...document.querySelectorAll('#scn-table tbody tr')].map(r => r.cells[4].innerText)")
    assert all(re.fullmatch(r"\d+\.\d{3} s", d) for d in durations), durations


# ── recorded: its own subtitle, and a bad upload keeps the previous result ───

def test_recorded_view_keeps_its_result_after_a_bad_upload(watched_page, server, fault_recording, tmp_path):
    page, watch = watched_page
    watch.allowed_console.append("status of 400")
    path, detections = fault_recording
    page.goto(f"{server}/#recorded")
    page.set_input_files("#file-input", str(path))
    page.wait_for_function("() => document.getElementById('rec-residual_sum')?.data?.[0]?.x?.length > 10",
                           timeout=30000)
    sub = page.inner_text("#rec-charts [data-chart=residual_sum] .chart-sub")
    assert "live" not in sub and "whole recording" in sub, sub
    assert "live" not in page.inner_text("#rec-charts").lower()
    check_numbers(page.inner_text("#rec-summary"))  # (the warnings are the server's words)
    rows = page.evaluate(
        "() => [...document.querySelectorAll('#det-table tbody tr')]"
        ".map(r => [...r.cells].map(c => c.innerText))")
    assert rows[0][1] == f"{detections[0]['t_s']:.3f}", rows[0]
    for row in rows:
        assert re.fullmatch(r"\d+\.\d{3}", row[1]) and re.fullmatch(GROUPED, row[2]), row
    samples = page.evaluate("() => [...document.querySelectorAll('#rec-summary div')]"
                            ".find(d => d.firstChild.textContent === 'samples').lastChild.textContent")
    assert re.fullmatch(GROUPED, samples), samples
    check_modebars(page, [f"rec-{c}" for c in ("velocity", "residual_sum", "statistic")])

    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an MCAP file" * 20)
    page.set_input_files("#file-input", str(junk))
    page.wait_for_function("() => document.getElementById('rec-error').classList.contains('error')"
                           " && document.getElementById('rec-error').textContent.length > 0", timeout=10000)
    assert page.is_visible("#rec-result")
    assert page.evaluate("() => document.getElementById('rec-residual_sum').data[0].x.length") > 10
    kept = page.inner_text("#rec-kept")
    assert path.name in kept and "previous" in kept, kept
    assert path.name in page.inner_text("#rec-shown")
    page.screenshot(path=str(SCREENSHOTS / "recorded-kept.png"), full_page=True)


# ── the API token: taken from the page's address, sent on writes and uploads ─

def _capture(page, pattern, status, body):
    seen = []

    def handle(route):
        seen.append(route.request.headers)
        route.fulfill(status=status, content_type="application/json", body=json.dumps(body))

    page.route(pattern, handle)
    return seen


def _writes(page, server, tmp_path):
    """Apply the detector and upload a file (both answered by the page's own routes); their headers."""
    state = httpx.get(f"{server}/api/streams/{STREAM}/state").json()
    puts = _capture(page, "**/api/streams/*/detector", 200, state)
    posts = _capture(page, "**/api/analyses", 400, {"detail": "captured"})
    page.click("#detector-form button[type='submit']")
    page.wait_for_function("() => document.getElementById('detector-msg').textContent.startsWith('Applied')",
                           timeout=5000)
    page.click("#tab-recorded")
    upload = tmp_path / "x.mcap"
    upload.write_bytes(b"x" * 100)
    page.set_input_files("#file-input", str(upload))
    page.wait_for_function("() => document.getElementById('rec-error').textContent === 'captured'", timeout=5000)
    return puts, posts


def _sockets_seen(page, sockets):
    """The WebSocket URLs the page opened (playwright reports them a little after the fact)."""
    deadline = time.monotonic() + 5
    while not sockets and time.monotonic() < deadline:
        page.wait_for_timeout(100)
    return list(sockets)


def test_a_token_in_the_address_goes_with_every_write_and_upload_never_a_socket_url(watched_page, server, tmp_path):
    page, watch = watched_page
    watch.allowed_console.append("status of 400")
    sockets = []
    page.on("websocket", lambda ws: sockets.append(ws.url))
    page.goto(f"{server}/?token=s3cr%20t#live")
    page.wait_for_function("() => window.hydrofdi && window.hydrofdi.live.ring && window.hydrofdi.live.ring.length > 0",
                           timeout=20000)
    assert "token" not in page.url  # out of the address bar (bookmarks, screenshots)
    assert page.evaluate("() => sessionStorage.getItem('hydrofdi.token')") == "s3cr t"
    seen = _sockets_seen(page, sockets)
    # Viewer sockets are reads: they need no token, and a URL is what logs and proxies keep.
    assert seen and all("token" not in u for u in seen), seen
    puts, posts = _writes(page, server, tmp_path)
    assert [h.get("authorization") for h in puts] == ["Bearer s3cr t"]
    assert [h.get("authorization") for h in posts] == ["Bearer s3cr t"]
    # Kept for this tab: a reload without ?token= still sends it.
    sockets.clear()
    page.reload()
    page.wait_for_function("() => window.hydrofdi && window.hydrofdi.live.ring && window.hydrofdi.live.ring.length > 0",
                           timeout=20000)
    page.click("#tab-live")
    puts, posts = _writes(page, server, tmp_path)
    assert [h.get("authorization") for h in puts + posts] == ["Bearer s3cr t"] * 2


def test_without_a_token_nothing_is_added(watched_page, server, tmp_path):
    page, watch = watched_page
    watch.allowed_console.append("status of 400")
    sockets = []
    page.on("websocket", lambda ws: sockets.append(ws.url))
    open_live(page, server, STREAM)
    seen = _sockets_seen(page, sockets)
    assert seen and all("token" not in u for u in seen), seen
    puts, posts = _writes(page, server, tmp_path)
    assert [h.get("authorization") for h in puts + posts] == [None, None]


@pytest.fixture
def token_server(tmp_path):
    """A server that wants the API token on writes (HYDROFDI_API_TOKEN)."""
    write_short_scenario(tmp_path)
    running = start_server(tmp_path, {"HYDROFDI_STREAMS": "sim:short@4", "HYDROFDI_RECORD": "0",
                                      "HYDROFDI_API_TOKEN": "tok-1"})
    yield running
    stop_server(running)


def test_a_server_with_a_token_takes_the_pages_writes_only_with_it(watched_page, token_server):
    page, watch = watched_page
    watch.allowed_console.append("status of 401")
    url = token_server.url
    open_live(page, url, "short")  # reads and the viewer socket need no token
    page.click("#detector-form button[type='submit']")
    page.wait_for_function("() => document.getElementById('detector-msg').classList.contains('error')", timeout=5000)
    refused = page.inner_text("#detector-msg")
    assert "/?token=" in refused, refused  # the page says how to give it
    page.goto(f"{url}/?token=tok-1#live")
    page.wait_for_function("() => window.hydrofdi && window.hydrofdi.live.streamId === 'short'", timeout=10000)
    page.click("#detector-form button[type='submit']")
    page.wait_for_function("() => document.getElementById('detector-msg').textContent.startsWith('Applied')",
                           timeout=5000)
