"""Fixtures for the browser tests: the real server in a subprocess, headless Chromium.

The server runs a short copy of the demo scenario (fault moved earlier, just
after the monitor's 0.5 s start-up + 10 s calibration) at several times real
time, so a fault appears within seconds. No request may leave the machine:
every non-local URL is aborted and recorded, and each test fails if any was.
"""

from __future__ import annotations

import json
from pathlib import Path
from urllib.parse import urlparse

import playwright.sync_api as playwright_sync
import pytest
from server_process import start_server, stop_server

from web_support import ROOT, SCREENSHOTS, STREAM

LOCAL_HOSTS = {"127.0.0.1", "localhost"}
SPEED = 3.0
FAULT_ONSET_S, FAULT_END_S, DURATION_S = 13.0, 18.0, 22.0
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def _scenarios(folder: Path) -> None:
    demo = json.loads((ROOT / "recordings" / "scenarios" / "demo.json").read_text())
    demo.update(name=STREAM, duration_s=DURATION_S,
                title=f"Short demo: supply pressure -30 % from {FAULT_ONSET_S:g} s to {FAULT_END_S:g} s",
                faults=[{"kind": "supply-pressure", "value": 0.7, "onset_s": FAULT_ONSET_S,
                         "end_s": FAULT_END_S}])
    (folder / f"{STREAM}.json").write_text(json.dumps(demo))
    # Three thesis cases whose names sort differently as text (8.10a < 8.2) and naturally.
    for name in ("fig8.2", "fig8.8a", "fig8.10a"):
        (folder / f"{name}.json").write_text((ROOT / "recordings" / "scenarios" / f"{name}.json").read_text())
    # A rig that records no chamber pressures: the page must hide the pressure charts.
    nop = dict(demo, name="no-pressure", title="Rig without pressure transducers", faults=[],
               set={**demo.get("set", {}), "channels": ["u", "x", "v"]})
    (folder / "no-pressure.json").write_text(json.dumps(nop))


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    """Base URL of the real hydrofdi server, started for this session."""
    tmp = tmp_path_factory.mktemp("server")
    scenarios = tmp_path_factory.mktemp("scenarios")
    _scenarios(scenarios)
    env = {"HYDROFDI_SCENARIO_DIR": str(scenarios), "HYDROFDI_STREAMS": f"sim:{STREAM}@{SPEED:g}",
           "HYDROFDI_RECORD": "0"}
    try:
        running = start_server(tmp, env)
    except RuntimeError as error:
        pytest.fail(str(error))
    yield running.url
    stop_server(running)


@pytest.fixture(scope="session")
def fault_recording(tmp_path_factory):
    """A recording of Fig. 8.8a (a fault) and the detections `hydrofdi analyze` reports for it."""
    from hydrofdi.analysis import analyze_file
    from hydrofdi.io.recording_metadata import save
    from hydrofdi.model.scenarios import load_scenario_file
    from hydrofdi.model.simulate import simulate

    sc = load_scenario_file(ROOT / "recordings" / "scenarios" / "fig8.8a.json")
    result = simulate(sc.params, sc.command, list(sc.faults), sc.duration_s, noise=sc.noise, seed=sc.seed)
    path = tmp_path_factory.mktemp("rec") / "fig8.8a.mcap"
    save(result, path, {"scenario": sc.name, "observer_start": sc.observer_start})
    detections = analyze_file(str(path)).result["detections"]
    assert detections, "the fault recording should give a detection"
    return path, detections


@pytest.fixture(scope="module")
def browser():
    """Headless Debian Chromium. Module scope: playwright's sync API keeps an event loop
    running in this thread while it lives, which would break asyncio.run in later tests."""
    with playwright_sync.sync_playwright() as p:
        exe = "/usr/bin/chromium"
        if not Path(exe).exists():
            pytest.fail("no /usr/bin/chromium: run ./scripts/test.sh, which installs it (apt-get install -y chromium)")
        b = p.chromium.launch(executable_path=exe, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


class PageWatch:
    """What a page did: JavaScript errors, console errors, requests that tried to leave."""

    def __init__(self):
        self.page_errors: list[str] = []
        self.console_errors: list[str] = []
        self.outside: list[str] = []
        self.requests: list[str] = []
        self.allowed_console: list[str] = []  # substrings a test expects (e.g. a 400 it provoked)

    def unexpected_console(self) -> list[str]:
        return [m for m in self.console_errors if not any(a in m for a in self.allowed_console)]


@pytest.fixture
def watched_page(browser, server, request):
    context = browser.new_context(viewport={"width": 1500, "height": 1400}, accept_downloads=True)
    page = context.new_page()
    watch = PageWatch()

    def route(r):
        host = urlparse(r.request.url).hostname
        if r.request.url.startswith(("data:", "blob:")) or host in LOCAL_HOSTS:
            r.continue_()
        else:
            watch.outside.append(r.request.url)
            r.abort()

    context.route("**/*", route)
    page.on("pageerror", lambda e: watch.page_errors.append(str(e)))
    page.on("console", lambda m: watch.console_errors.append(m.text) if m.type == "error" else None)
    page.on("request", lambda r: watch.requests.append(r.url))
    yield page, watch
    context.close()
    assert not watch.page_errors, f"JavaScript errors: {watch.page_errors}"
    assert not watch.unexpected_console(), f"console errors: {watch.unexpected_console()}"
    assert not watch.outside, f"requests tried to leave the machine: {watch.outside}"
    leaving = [u for u in watch.requests
               if not u.startswith(("data:", "blob:")) and urlparse(u).hostname not in LOCAL_HOSTS]
    assert not leaving, f"non-local requests: {leaving}"


def pytest_configure(config):
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
