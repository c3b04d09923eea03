"""Detection study: delays and false alarms on recordings the detector was not tuned on.

A stand-in for "an independent simulator with model mismatch": the plant is
simulated with perturbed parameters (orifice coefficient, bulk modulus,
friction, mass, volumes, spool dynamics) and an irregular command, with
sensor noise and a quantised encoder, while the monitor uses the nominal
preset. Prints, per preset and fault, the delay from onset to the first
detection, and the false alarms per hour on long fault-free runs.

    python bench/eval_detection.py [--minutes 5] [--seed 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hydrofdi.model.commands import Command
from hydrofdi.model.faults import Fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate
from hydrofdi.monitor.monitor import Monitor

MISMATCH = {"discharge_coefficient": 1.04, "bulk_modulus_pa": 0.8, "viscous_friction_n_s_m": 1.3,
            "mass_kg": 1.2, "dead_volume_a_m3": 1.1, "dead_volume_b_m3": 0.9,
            "spool_time_constant_s": 1.1, "spool_gain_m_v": 0.97}

FAULTS = {  # kind: (thesis-sim value, thesis-rig value)
    "supply-pressure": (0.7, 0.827), "cross-port-leak": (1e-11, 1e-11),
    "external-leak": (1e-11, 1e-11), "bulk-modulus": (0.05, 0.05), "friction": (5.0, 5.0),
    "velocity-gain": (1.4, 1.4), "velocity-bias": (0.02, 0.02), "position-gain": (1 / 1.3, 1 / 1.3),
    "position-bias": (2e-3, 2e-3), "pressure-gain": (1.15, 1.15), "pressure-bias": (3e5, 3e5),
}


def irregular_command(duration_s: float, params, rng: np.random.Generator) -> Command:
    """Random held steps that keep the piston inside its stroke (rough position bookkeeping)."""
    t, x, times, values = 0.0, params.initial_position_m, [], []
    scale = 0.3 if params.name == "thesis-sim" else 0.1
    while t < duration_s:
        amplitude = rng.uniform(0.3, 1.3) * scale
        sign = 1.0 if x < 0.35 else -1.0 if x > 0.65 else rng.choice([-1.0, 1.0])
        hold = rng.uniform(0.4, 1.5)
        times.append(t)
        values.append(sign * amplitude)
        x += sign * amplitude / scale * (0.4 if scale == 0.3 else 0.23) * hold
        t += hold
    return Command("table", table_t_s=tuple(times), table_u_v=tuple(values), text="irregular")


def plant_params(name: str):
    nominal = preset(name, channels=("u", "x", "v", "p_a", "p_b", "p_s"))
    if name == "thesis-rig":
        nominal = nominal.replace(noise_v_m_s=0.002)
    return nominal, nominal.replace(**{k: getattr(nominal, k) * f for k, f in MISMATCH.items()})


def run(name: str, channels, faults, duration_s, seed, noisy_sim=True):
    nominal, plant = plant_params(name)
    if name == "thesis-sim" and noisy_sim:
        plant = plant.replace(noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    plant = plant.replace(channels=channels)
    rng = np.random.default_rng(seed)
    command = irregular_command(duration_s, plant, rng)
    result = simulate(plant, command, faults, duration_s, seed=seed)
    monitor = Monitor(nominal.replace(channels=channels))
    samples = result.samples()
    events = []
    step = 5000
    for lo in range(0, len(result.t_s), step):
        frame = monitor.process({k: v[lo:lo + step] for k, v in samples.items()})
        events += [e for e in frame.events if e["type"] == "fault-detected"]
    return events


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    all_channels = ("u", "x", "v", "p_a", "p_b", "p_s")
    setups = [("thesis-sim", all_channels), ("thesis-rig", ("u", "x", "p_a", "p_b", "p_s")),
              ("thesis-rig", ("u", "x"))]
    started = time.perf_counter()
    for name, channels in setups:
        label = f"{name} [{','.join(channels)}]"
        quiet = run(name, channels, [], 60 * args.minutes, args.seed)
        print(f"{label}: {len(quiet)} false alarm(s) in {args.minutes:g} min fault-free"
              + (f" at {[round(e['t_s'], 2) for e in quiet]} ({[e['channel'] for e in quiet]})" if quiet else ""))
        for kind, values in FAULTS.items():
            if kind.startswith("velocity") and "v" not in channels:
                continue
            if kind.startswith("pressure") and "p_a" not in channels:
                continue
            value = values[0] if name == "thesis-sim" else values[1]
            onset = 20.0
            events = run(name, channels, [Fault(kind, value, onset)], onset + 5.0, args.seed)
            before = [e for e in events if e["t_s"] < onset]
            after = [e for e in events if e["t_s"] >= onset]
            delay = f"{after[0]['t_s'] - onset:6.3f} s via {after[0]['channel']}" if after else "MISSED"
            print(f"   {kind:16s} {value:<10.4g} delay {delay}" + (f"  ({len(before)} early alarm(s))" if before else ""))
    print(f"({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
