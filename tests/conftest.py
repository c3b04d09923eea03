"""Shared fixtures: simulated recordings written with the real writer."""

from __future__ import annotations

import pytest

from hydrofdi import recording
from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate


@pytest.fixture(scope="session")
def fault_recording(tmp_path_factory):
    """A noisy thesis-sim recording: 12 s healthy, then supply pressure -30 %."""
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    result = simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                      [parse_fault("supply-pressure:0.7@12")], 16.0, seed=4)
    path = tmp_path_factory.mktemp("rec") / "supply_fault.mcap"
    recording.save(result, path)
    return path
