"""The page's Rigs view in a real headless Chromium, on a real server whose rigs' database
holds a commissioned twin-plant rig with six days of a growing leak (``bench/wear_story.py``):
the list shows the rig and its nearest forecast, the rig's view its history and a trend
chart of C_i with the forecast, all as the REST health object says."""

from __future__ import annotations

import sys

import httpx
import pytest
from server_process import start_server, stop_server

from web_support import ROOT, SCREENSHOTS

sys.path.insert(0, str(ROOT / "bench"))

from hydrofdi.rigs.store import RigStore  # noqa: E402
from wear_story import RIG, Story, run_story  # noqa: E402


@pytest.fixture(scope="module")
def rigs_server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rigs-server")
    url = f"sqlite:///{tmp / 'rigs.sqlite3'}"
    store = RigStore.open(url, tmp)
    try:
        run_story(store, Story(days=6, minutes=1.0, final_lpm=0.6, forecast_day=6), tmp)
    finally:
        store.close()
    running = start_server(tmp, {"HYDROFDI_DATABASE_URL": url, "HYDROFDI_STREAMS": "", "HYDROFDI_RECORD": "0"})
    yield running.url
    stop_server(running)


def test_the_rigs_view_lists_the_rig_with_its_forecast_and_charts_it(browser, rigs_server):
    health = httpx.get(f"{rigs_server}/api/rigs/{RIG}/health", timeout=30).json()
    forecast = health["C_i"]["forecast"]
    assert forecast is not None
    context = browser.new_context(viewport={"width": 1400, "height": 1400})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(f"{rigs_server}/#rigs")
        row = page.locator(f'#rigs-table tr[data-rig="{RIG}"]')
        row.wait_for(timeout=30_000)
        text = row.locator("td.forecast").inner_text()
        assert text.startswith("C_i reaches its limit around " + forecast["reaches_limit_at"][:10]), text
        assert forecast["interval"][0][:10] in text and forecast["interval"][1][:10] in text
        row.locator("button").click()
        chart = page.locator('#rig-charts figure[data-parameter="C_i"]')
        chart.wait_for(timeout=30_000)
        assert forecast["summary"] in chart.locator("figcaption").inner_text()
        page.wait_for_function("() => document.querySelector('#rig-charts figure .plot').data", timeout=30_000)
        names = page.evaluate("() => document.querySelector('#rig-charts figure .plot').data.map(t => t.name)")
        assert {"95 % interval", "estimate", "limit", "forecast"} <= set(names)
        assert page.locator("#rig-history tbody tr").count() >= 7  # a commissioning and six analyses
        assert "commissioned on" in page.locator("#rig-history tbody").inner_text()
        page.screenshot(path=str(SCREENSHOTS / "rigs-view.png"), full_page=True)
    finally:
        context.close()
    assert not errors, errors
