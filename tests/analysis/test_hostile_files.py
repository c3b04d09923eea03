"""Files that used to freeze or crash `hydrofdi analyze` (hardening issue, defects 1-3)."""

import json

import numpy as np
from test_analyze import cli

from hydrofdi.io import write_recording
from hydrofdi.io.recording_metadata import save
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate


def _short(n: int = 300, rate_hz: float = 1000.0) -> dict[str, np.ndarray]:
    return {"t": np.arange(n) / rate_hz, "u": np.full(n, 0.1), "x": np.full(n, 0.3)}


def test_a_jump_in_t_is_reported_not_integrated(tmp_path):
    samples = _short()
    samples["t"][150:] += 1e5  # the second half shifted by a day and more
    path = tmp_path / "jump.mcap"
    write_recording(path, samples, {"preset": "thesis-sim", "sample_rate_hz": "1000"})
    proc = cli("analyze", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["samples"] == 300
    assert any(w.startswith("t jumped 1 time(s)") and "at t = 100000" in w for w in result["warnings"])


def test_a_stated_rate_beyond_the_bound_is_refused_up_front(tmp_path):
    for stated in ("1000000", "1e12"):
        path = tmp_path / f"rate-{stated}.mcap"
        write_recording(path, _short(), {"preset": "thesis-sim", "sample_rate_hz": stated})
        proc = cli("analyze", str(path))
        assert proc.returncode == 2
        assert "hydrofdi.rig metadata record is not usable" in proc.stderr and "0 < rate <= 100000" in proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_stated_rate_the_samples_contradict_is_replaced_by_the_measured_one(tmp_path):
    path = tmp_path / "misstated.mcap"
    write_recording(path, _short(rate_hz=200.0), {"preset": "thesis-rig", "sample_rate_hz": "1000"})
    result = json.loads(cli("analyze", str(path), "--json").stdout)
    assert result["sample_rate_hz"] == 200.0
    assert any("states sample_rate_hz = 1000" in w and "analysed at 200 Hz" in w for w in result["warnings"])
    assert not any(w.startswith("t jumped") for w in result["warnings"])


def test_one_impossible_value_costs_one_sample_not_the_file(tmp_path):
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4)
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"), [parse_fault("supply-pressure:0.7@12")],
                   14.0, seed=2).samples()
    run["u"][5000] = 1e308
    path = tmp_path / "spike.mcap"
    write_recording(path, run, {"preset": "thesis-sim", "sample_rate_hz": "1000", "noise_v_m_s": "0.002",
                                "noise_p_pa": "20000"})
    result = json.loads(cli("analyze", str(path), "--json").stdout)
    assert result["dropped"]["out_of_range"] == 1 and result["samples"] == len(run["t"]) - 1
    assert result["detections"] and 12.0 <= result["detections"][0]["t_s"] <= 14.0


def test_text_output_says_when_a_fault_cleared(tmp_path):
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4)
    path = tmp_path / "episode.mcap"
    save(simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                  [parse_fault("supply-pressure:0.7@12-14")], 20.0, seed=3), path)
    proc = cli("analyze", str(path))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    fault = next(i for i, line in enumerate(lines) if line.startswith("FAULT at t = 1"))
    assert any(line.strip().startswith("cleared at t = ") for line in lines[fault + 1:])


def test_negative_times_analyse_and_write_results(tmp_path, raw_writer):
    """The server job failed where the CLI did not: results.mcap could not hold t < 0."""
    messages = [("/rig/sample", 10**9 + i * 10**6, {"t": -0.1 + i * 1e-3, "u": 0.1, "x": 0.3})
                for i in range(300)]
    path = raw_writer(tmp_path / "negative.mcap", messages,
                      metadata={"preset": "thesis-sim", "sample_rate_hz": "1000"})
    out = tmp_path / "results.mcap"
    proc = cli("analyze", str(path), "--json", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["samples"] == 300 and out.stat().st_size > 0
