"""Commissioning a rig on a healthy MCAP recording and analysing recordings against it
(``rigs/commissioning.py``, ``analysis.analyze.analyze_for_rig``), on real files of the
independent twin plant, with an in-memory stand-in for the rigs' store."""

from __future__ import annotations

import asyncio
import sys
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI, Request

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from eval_detection import within_tolerance  # noqa: E402
from hydrofdi.analysis.analyze import analyze_file, analyze_for_rig  # noqa: E402
from hydrofdi.api.errors import install as install_error_handlers  # noqa: E402
from hydrofdi.config.settings import Settings  # noqa: E402
from hydrofdi.io import write_recording  # noqa: E402
from hydrofdi.io.recording_metadata import metadata_for  # noqa: E402
from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.rigs.baseline import BaselineMismatch  # noqa: E402
from hydrofdi.rigs.commissioning import commission, commission_request, parse_time, recorded_at  # noqa: E402
from plant_twin import run_twin  # noqa: E402
from rigstore_stand_in import StandInRigStore  # noqa: E402

LPM = 1 / 6e4 / 1e6
NAME = "thesis-sim"
DAY0 = datetime(2027, 1, 4, 8, 0, tzinfo=UTC)


def _write(path: Path, duration_s: float, seed: int, at: datetime | None, leak_lpm: float = 0.0,
           drop: str | None = None) -> Path:
    fault = {"fault": "cross-port-leak", "value": leak_lpm * LPM, "onset_s": 0.0} if leak_lpm else None
    samples, _ = run_twin(NAME, duration_s, seed=seed, fault=fault)
    samples = {k: v for k, v in samples.items() if k != drop}
    start_ns = int(at.timestamp() * 1e9) if at else 0
    write_recording(path, samples, metadata_for(preset(NAME)), start_time_ns=start_ns)
    return path


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig")
    store = StandInRigStore()
    done = commission(store, "rig-3", _write(folder / "healthy.mcap", 20.0, 31, DAY0))
    return store, done, folder


def test_commissioning_stores_the_baseline_at_the_recordings_time(rig):
    store, done, folder = rig
    assert store.baselines["rig-3"]["preset"] == NAME and store.presets["rig-3"] == NAME
    assert store.commissionings == [("rig-3", DAY0, str(folder / "healthy.mcap"))]
    assert done["baseline"]["channels"] == ["t", "u", "x", "v", "p_a", "p_b", "p_s"]
    assert done["baseline"]["windows"] >= 100


def test_a_leak_from_the_first_sample_is_found_sized_and_its_health_recorded(rig):
    store, _, folder = rig
    day = DAY0 + timedelta(days=1)
    path = _write(folder / "leaking.mcap", 130.0, 32, day, leak_lpm=0.3)
    result = analyze_for_rig(store, "rig-3", str(path)).result
    assert result["commissioned"] and result["recorded_at"] == day.isoformat()
    first = result["detections"][0]
    assert first["t_s"] < 5.0 and first["diagnosis"]["fault"] == "cross-port-leak"
    assert within_tolerance("cross-port-leak", "C_i", first["diagnosis"]["estimate"], 0.3 * LPM)
    rig_id, summary, at, source = store.analyses[-1]
    assert (rig_id, at, source) == ("rig-3", day, str(path)) and summary["detections"] == result["detections"]
    history = store.health("rig-3", "C_i")["C_i"]
    times = [t for t, _ in history]
    assert len(history) == 3  # 0-60 s, 60-120 s and the last 10 s
    assert times[0] == pytest.approx(day + timedelta(seconds=60), abs=timedelta(seconds=1))
    for _, point in history:
        assert point.unit == "m^3/(s*Pa)" and point.low < point.estimate < point.high
        assert within_tolerance("cross-port-leak", "C_i", point.estimate, 0.3 * LPM)
    assert {"C_o", "beta", "f_d", "p_s", "p_a.bias", "v.gain"} <= set(store.health("rig-3"))


def test_an_uncommissioned_rig_is_analysed_as_today(rig, tmp_path):
    store, _, folder = rig
    path = _write(tmp_path / "plain.mcap", 30.0, 33, None, leak_lpm=0.3)
    got = analyze_for_rig(store, "rig-9", str(path), parse_time("2027-02-01T10:00:00Z")).result
    plain = analyze_file(str(path)).result
    assert not got["commissioned"] and got["detections"] == plain["detections"]
    assert store.analyses[-1][2] == datetime(2027, 2, 1, 10, tzinfo=UTC)


def test_a_recording_without_a_real_date_is_timed_now_or_as_given(tmp_path):
    path = _write(tmp_path / "clock.mcap", 2.0, 34, None)
    before = datetime.now(UTC)
    assert before <= recorded_at(path) <= datetime.now(UTC)
    assert recorded_at(path, datetime(2027, 3, 2, 8)) == datetime(2027, 3, 2, 8, tzinfo=UTC)
    with pytest.raises(ValueError, match="ISO 8601"):
        parse_time("yesterday")


def test_a_recording_with_other_channels_is_a_clear_error(rig, tmp_path):
    store, _, _ = rig
    path = _write(tmp_path / "no_ps.mcap", 5.0, 35, None, drop="p_s")
    with pytest.raises(BaselineMismatch, match="channels t, u, x, v, p_a, p_b, p_s, but"):
        analyze_for_rig(store, "rig-3", str(path))


def test_commissioning_over_http_takes_an_uploaded_recording(tmp_path):
    # A real FastAPI app, over ASGI, with the route's body (the rigs' router joins it at the merge).
    store = StandInRigStore()
    app = FastAPI()
    app.state.settings = Settings(data_dir=tmp_path / "data")
    install_error_handlers(app)

    @app.post("/api/rigs/{rig_id}/commission")
    async def route(request: Request, rig_id: str) -> dict:
        return await commission_request(request, store, rig_id)

    path = _write(tmp_path / "healthy.mcap", 15.0, 36, None)

    async def post() -> tuple[httpx.Response, httpx.Response]:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://rigs") as client:
            answer = await client.post("/api/rigs/rig-7/commission",
                                       files={"file": ("healthy.mcap", path.read_bytes())},
                                       data={"recorded_at": "2027-02-03T04:05:06Z"})
            return answer, await client.post("/api/rigs/rig-7/commission?minutes=5")

    answer, refused = asyncio.run(post())
    assert answer.status_code == 200, answer.text
    assert answer.json()["commissioned_at"] == "2027-02-03T04:05:06+00:00"
    assert store.commissionings == [("rig-7", datetime(2027, 2, 3, 4, 5, 6, tzinfo=UTC), "upload healthy.mcap")]
    assert refused.status_code == 422 and "healthy recording" in refused.json()["detail"]
    assert not list((tmp_path / "data").iterdir())  # the upload's folder is gone
