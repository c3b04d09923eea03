"""The diagnosis through the live API: an ingest stream with a cross-port leak.

A real server, a rig simulated with ``hydrofdi.model.simulate`` (all channels at
1 kHz, velocity noise 2 mm/s, pressure noise 20 kPa) fed over ``/ws/ingest``:
12 s healthy, then a cross-port leak C_i = 1e-11 m³/(s·Pa) (about 0.6 L/min at
1 MPa). The REST state, a viewer's events, the events endpoint and a new
viewer's hello all carry the diagnosis object of ``monitor/findings.py``.
"""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest
from server_process import Server
from waiting import async_wait_until, wait_until
from websockets.asyncio.client import connect

from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import Fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate

LEAK_M3_S_PA, ONSET_S, DURATION_S = 1e-11, 12.0, 15.0
BATCH = 250  # samples per ingest message (0.25 s at 1 kHz)
SIZE_FACTOR = 1.5  # the tolerance on a leak's size
KEYS = {"fault", "sensor", "parameter", "estimate", "unit", "interval", "summary", "evidence", "window_s",
        "candidates", "others"}


@pytest.fixture(scope="module")
def leak_run() -> dict[str, list[float]]:
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4)
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                   [Fault("cross-port-leak", LEAK_M3_S_PA, ONSET_S)], DURATION_S, seed=4).samples()
    return {k: v.tolist() for k, v in run.items()}


def _batches(run: dict[str, list[float]]) -> list[dict[str, list[float]]]:
    return [{k: v[lo:lo + BATCH] for k, v in run.items()} for lo in range(0, len(run["t"]), BATCH)]


def check_leak_diagnosis(d: dict) -> None:
    """The diagnosis object names the leak, sizes it within the issue's factor, with an interval."""
    assert set(d) == KEYS, d
    assert (d["fault"], d["sensor"], d["parameter"], d["unit"]) == ("cross-port-leak", None, "C_i", "m^3/(s*Pa)"), d
    low, high = d["interval"]
    assert low <= d["estimate"] <= high, d
    assert LEAK_M3_S_PA / SIZE_FACTOR <= d["estimate"] <= LEAK_M3_S_PA * SIZE_FACTOR, d
    assert "cross-port leak" in d["summary"] and "L/min at 1 MPa" in d["summary"], d["summary"]
    assert d["candidates"][0]["fault"] == "cross-port-leak", d["candidates"]
    scores = [c["score"] for c in d["candidates"]]
    assert scores == sorted(scores, reverse=True) and 0 < scores[0] <= 1, scores


def test_rest_state_and_viewer_events_carry_the_diagnosis(server: Server, client: httpx.Client,
                                                          leak_run: dict[str, list[float]]) -> None:
    batches = _batches(leak_run)

    async def scenario() -> tuple[list[dict], dict]:
        async with connect(f"{server.ws_url}/ws/ingest/diag-leak") as rig:
            await rig.send(json.dumps({"type": "hello", "preset": "thesis-sim", "sample_rate_hz": 1000}))
            await rig.recv()
            await rig.send(json.dumps(batches[0]))
            assert json.loads(await rig.recv())["accepted"] == BATCH
            async with connect(f"{server.ws_url}/ws/streams/diag-leak", max_size=None) as viewer:
                events: list[dict] = []

                async def watch() -> None:
                    while True:
                        message = json.loads(await viewer.recv())
                        if message["type"] == "event":  # (a frame's `events` repeats them)
                            events.append(message["event"])

                watcher = asyncio.create_task(watch())
                for b in batches[1:]:
                    await rig.send(json.dumps(b))
                    ack = json.loads(await asyncio.wait_for(rig.recv(), 30))
                    assert ack["accepted"] == len(b["t"]), ack
                await async_wait_until(
                    lambda: client.get("/api/streams/diag-leak/state").json()["last_t_s"] >= leak_run["t"][-1] - 1e-9,
                    "the stream processes the samples", timeout_s=60)
                await asyncio.sleep(0.5)  # the last tick's messages reach the viewer
                watcher.cancel()
            async with connect(f"{server.ws_url}/ws/streams/diag-leak", max_size=None) as late:
                hello = json.loads(await late.recv())
        return events, hello

    events, hello = asyncio.run(scenario())
    state = client.get("/api/streams/diag-leak/state").json()
    assert state["state"] == "fault" and state["since_t_s"] > ONSET_S, state
    check_leak_diagnosis(state["diagnosis"])
    assert state["diagnosis"]["window_s"][1] >= state["last_t_s"] - 0.2, state  # the whole episode so far

    detected = [e for e in events if e["type"] == "fault-detected"]
    assert len(detected) == 1, events
    assert detected[0]["t_s"] == state["since_t_s"]
    check_leak_diagnosis(detected[0]["diagnosis"])
    # The event's is the diagnosis at detection; the state's has seen the evidence since.
    assert detected[0]["diagnosis"]["window_s"][1] < state["diagnosis"]["window_s"][1]
    assert state["diagnosis"]["evidence"] > detected[0]["diagnosis"]["evidence"]

    listed = [e for e in client.get("/api/streams/diag-leak/events").json() if e["type"] == "fault-detected"]
    assert listed == detected
    assert hello["state"]["state"] == "fault"
    check_leak_diagnosis(hello["state"]["diagnosis"])
    assert [e for e in hello["events"] if e["type"] == "fault-detected"] == detected


def test_a_healthy_stream_has_no_diagnosis(client: httpx.Client) -> None:
    """Outside the fault state ``diagnosis`` is null (the short scenario calibrates first)."""
    def out_of_fault() -> dict | None:
        state = client.get("/api/streams/short/state").json()
        return state if state["state"] != "fault" else None

    state = wait_until(out_of_fault, "the short scenario leaves the fault state", timeout_s=30)
    assert "diagnosis" in state and state["diagnosis"] is None, state
