"""The plant and instrument variants of the diagnosis study, and the conditions run on each.

``bench/eval_detection.py`` runs every fault of its size table on each
variant of :data:`VARIANTS` (``--variants``): a recording made by
``plant_twin.run_twin`` with the variant's plant options, then, where the
variant has instruments, by ``instruments.record``; the monitor is the
preset at the recording's rate. Variants:

=================  ==================================================================
twin               the twin as it is (P control, mild mismatch, white noise, encoder)
harder             :data:`plant_twin.HARDER`: Coulomb friction ×5, a 1000 N/m spring
                   and a 300 N force swaying at 0.02 Hz, spool ×1.5 slower, valve
                   asymmetry 10 %, dead volumes ×1.5, pump ripple 2 % at 4 Hz
instruments        the twin under PI + feed-forward control and a 0.2 V valve dead band,
                   recorded by :data:`instruments.RIG` at the twin's rate (lag,
                   12/16-bit quantisation, mains, coloured noise, 0.3 ms jitter)
logger-100hz       the twin's own samples taken at 100 Hz (every 10th at 1 kHz, 2nd at 200 Hz)
noise-x2           the twin with its sensor noise doubled
calibration-file   the twin with the fault present from the first sample, the monitor
                   calibrated on a healthy run of its own (``analyze --calibration``)
harder-learned-    the harder plant, the monitor's model given the spool time constant its
spool              calibration learns (:func:`learned_spool`), which it then learns again
=================  ==================================================================

:data:`CONDITIONS` are the runs beside the size table, per preset on the
twin: healthy runs with load steps and a duty change (every alarm a false
one), two faults at once, and an intermittent sensor fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from instruments import RIG, Instruments, record
from plant_twin import HARDER, run_twin

from hydrofdi.model.params import preset
from hydrofdi.monitor.monitor import Monitor

LPM = 1 / 6e4 / 1e6
BATCH = 1000
PRESETS = {"thesis-sim": ("u", "x", "v", "p_a", "p_b", "p_s"), "thesis-rig": ("u", "x", "p_a", "p_b", "p_s")}
INSTRUMENTED = {"controller": "pi-ff", "dead_band_v": 0.2}



@dataclass(frozen=True)
class Variant:
    """A plant and its recording: run_twin options, instruments (or None), calibration on a
    separate healthy run, and a logger rate the twin's own samples are decimated to (or None)."""

    plant: dict = field(default_factory=dict)
    instruments: Instruments | None = None
    calibration_file: bool = False
    logger_hz: float | None = None
    learn_spool: bool = False


VARIANTS: dict[str, Variant] = {
    "twin": Variant(),
    "harder": Variant(plant=HARDER),
    "instruments": Variant(plant=INSTRUMENTED, instruments=replace(RIG, logger_hz=None)),
    "logger-100hz": Variant(logger_hz=100.0),
    "noise-x2": Variant(plant={"noise_factor": 2.0}),
    "calibration-file": Variant(calibration_file=True),
    "harder-learned-spool": Variant(plant=HARDER, learn_spool=True),
}

# name: (description, run_twin options, fault spec or list of them or None, seconds)
CONDITIONS: dict[str, tuple[str, dict, object, float]] = {
    "load-step-800": ("healthy; an extra 800 N on the rod from 90 s", {"load_steps": ((90.0, 800.0),)}, None, 120.0),
    "load-steps": ("healthy; load +400 N at 30 s, −800 N at 60 s, +400 N at 90 s",
                   {"load_steps": ((30.0, 400.0), (60.0, -800.0), (90.0, 400.0))}, None, 120.0),
    "spring-and-force": ("healthy; a 1000 N/m spring and a 300 N force swaying at 0.02 Hz",
                         {"spring_n_m": 1000.0, "sway_n": 300.0, "sway_hz": 0.02}, None, 120.0),
    "duty-change": ("healthy; faster motion of half the depth from 40 s", {"duty_change_s": 40.0}, None, 120.0),
    "leak+p_b-bias": ("cross-port leak 0.15 L/min and p_b bias 0.2 MPa at 15 s", {},
                      [{"fault": "cross-port-leak", "value": 0.15 * LPM, "onset_s": 15.0},
                       {"fault": "pressure-sensor", "sensor": "p_b", "parameter": "bias", "value": 2e5,
                        "onset_s": 15.0}], 30.0),
    "friction+x-bias": ("friction ×2 and position bias 5 mm at 15 s", {},
                        [{"fault": "friction", "value": 2.0, "onset_s": 15.0},
                         {"fault": "position-sensor", "sensor": "x", "parameter": "bias", "value": 5e-3,
                          "onset_s": 15.0}], 30.0),
    "intermittent-p_a-bias": ("p_a bias 0.3 MPa, 1 s on, 2 s off, from 15 s", {},
                              {"fault": "pressure-sensor", "sensor": "p_a", "parameter": "bias", "value": 3e5,
                               "onset_s": 15.0, "on_s": 1.0, "off_s": 2.0}, 30.0),
}


def recording(variant: str, name: str, duration_s: float, seed: int, fault=None,
              **options) -> tuple[dict[str, np.ndarray], dict, float]:
    """Samples, truth and sample rate of one run of ``variant`` (``options`` go to run_twin)."""
    v = VARIANTS[variant]
    samples, truth = run_twin(name, duration_s, seed=seed, fault=fault, **{**v.plant, **options})
    rate = preset(name).sample_rate_hz
    if v.instruments is not None:
        samples = {k: x for k, x in record(truth["sensed"], v.instruments, seed).items() if k in samples}
        rate = v.instruments.logger_hz or rate
    if v.logger_hz is not None:
        step = int(round(rate / v.logger_hz))
        samples, rate = {k: x[::step].copy() for k, x in samples.items()}, rate / step
    return samples, truth, rate


def new_monitor(variant: str, name: str, rate_hz: float, seed: int,
                samples: dict[str, np.ndarray] | None = None) -> Monitor:
    """The study's monitor for ``variant``: calibrated on a healthy 12 s run of its own where
    the variant says so (else it calibrates on the run's first seconds), with the spool time
    constant learned from ``samples``' calibration seconds where it says so."""
    params = preset(name).replace(channels=PRESETS[name], sample_rate_hz=rate_hz)
    if VARIANTS[variant].learn_spool and samples is not None:
        params = params.replace(spool_time_constant_s=params.spool_time_constant_s * learned_spool(params, samples))
    monitor = Monitor(params)
    if VARIANTS[variant].calibration_file:
        healthy, _, _ = recording(variant, name, 12.0, seed + 1000)
        monitor.calibrate_from(healthy)
    return monitor


def learned_spool(params, samples: dict[str, np.ndarray]) -> float:
    """The spool time constant (as a factor of ``params``') that calibration learns on
    ``samples``' first 11 s (``hydrofdi.monitor.valve_fit``); 1.0 where it learns none."""
    head = {k: v[samples["t"] < samples["t"][0] + 11.0] for k, v in samples.items()}
    monitor = Monitor(params)
    feed(monitor, head)
    healthy = monitor.diagnoser.healthy if monitor.diagnoser is not None else None
    return healthy.valve.spool_factor if healthy is not None else 1.0


def feed(monitor: Monitor, samples: dict[str, np.ndarray]) -> list[dict]:
    """Feed ``samples`` in batches; the events."""
    events: list[dict] = []
    for lo in range(0, len(samples["t"]), BATCH):
        events += monitor.process({k: v[lo:lo + BATCH] for k, v in samples.items()}).events
    return events


def onset_of(variant: str, onset_s: float) -> float:
    """The fault's onset in ``variant`` (from the first sample where it calibrates apart)."""
    return 0.0 if VARIANTS[variant].calibration_file else onset_s


def covered(diagnosis: dict | None, truth: float) -> bool | None:
    """Whether the diagnosis's 95 % interval holds ``truth`` (None without an interval)."""
    interval = (diagnosis or {}).get("interval")
    if not interval or interval[0] is None or interval[1] is None:
        return None
    low, high = sorted(interval)
    return bool(low <= truth <= high)


def named(diagnosis: dict | None, truth: dict) -> bool:
    """Whether the diagnosis names the true fault: as its own class or in ``others``."""
    if not diagnosis:
        return False
    every = [diagnosis, *(diagnosis.get("others") or [])]
    return any(d.get("fault") == truth["fault"] and d.get("sensor") == truth.get("sensor") for d in every)


def run_condition(job: tuple[str, str, int]) -> dict:
    """One run of :data:`CONDITIONS` on the twin: alarms, delay, what the diagnosis names."""
    key, name, seed = job
    text, options, fault, duration_s = CONDITIONS[key]
    samples, truth, rate = recording("twin", name, duration_s, seed, fault, **options)
    monitor = new_monitor("twin", name, rate, seed)
    events = feed(monitor, samples)
    alarms = [e for e in events if e["type"] == "fault-detected"]
    operating = [e for e in events if e["type"] == "operating-change"]
    row = {"condition": key, "text": text, "preset": name, "seed": seed, "minutes": duration_s / 60,
           "alarms": [round(e["t_s"], 2) for e in alarms], "operating_changes": len(operating)}
    if fault is None:
        return row
    onset = truth["onset_s"]
    after = [e for e in alarms if e["t_s"] >= onset]
    monitor.diagnosis()
    d = (monitor.diagnoses.get(after[0]["sample"]) or after[0].get("diagnosis")) if after else None
    truths = [truth, *truth.get("others", [])]
    row.update(delay_s=round(after[0]["t_s"] - onset, 2) if after else None,
               early=sum(e["t_s"] < onset for e in alarms),
               summary=(d or {}).get("summary"), named=[named(d, t) for t in truths],
               faults=[t["fault"] + (f" {t['sensor']} {t['parameter']}" if t.get("sensor") else "")
                       for t in truths])
    return row


# --- one condition at a time: which part of the harder plant or the instruments hides what ----
QUIET = Instruments(logger_hz=None, jitter_s=0.0, lag_s={}, bits={k: 53 for k in RIG.bits}, mains={},
                    white=dict(RIG.white), coloured={})
# name: (run_twin options, instruments or None[, the monitor's spool time constant factor]);
# QUIET is the twin's white noise, nothing else. The rows with the factor show what learning
# the spool's time constant in calibration would give.
ABLATION: dict[str, tuple] = {
    "twin": ({}, None),
    "Coulomb friction ×5": ({"coulomb_n": 150.0}, None),
    "spring + swaying force": ({"spring_n_m": 1000.0, "sway_n": 300.0, "sway_hz": 0.02}, None),
    "spool ×1.5 slower": ({"spool_factor": 1.5}, None),
    "spool ×1.5 slower, monitor's τ ×1.5": ({"spool_factor": 1.5}, None, 1.5),
    "valve asymmetry 10 %": ({"asymmetry": 0.1}, None),
    "dead volumes ×1.5": ({"dead_volume_factor": 1.5}, None),
    "pump ripple 2 % at 4 Hz": ({"ripple": 0.02, "ripple_hz": 4.0}, None),
    "PI + feed-forward": ({"controller": "pi-ff"}, None),
    "valve dead band 0.2 V": ({"dead_band_v": 0.2}, None),
    "white noise only (instruments)": ({}, QUIET),
    "transducer lag": ({}, replace(QUIET, lag_s=RIG.lag_s)),
    "quantisation": ({}, replace(QUIET, bits=RIG.bits)),
    "mains 50 Hz + harmonics": ({}, replace(QUIET, mains=RIG.mains)),
    "coloured noise": ({}, replace(QUIET, coloured=RIG.coloured)),
    "sampling jitter 0.3 ms": ({}, replace(QUIET, jitter_s=RIG.jitter_s)),
    "harder plant (all of its conditions)": (HARDER, None),
    "harder plant, monitor's τ ×1.5": (HARDER, None, 1.5),
    "instruments variant (all of the above)": (INSTRUMENTED, replace(RIG, logger_hz=None)),
}
ABLATION_FAULTS = {
    "leak 0.15 L/min": {"fault": "cross-port-leak", "value": 0.15 * LPM, "onset_s": 15.0},
    "friction ×1.5": {"fault": "friction", "value": 1.5, "onset_s": 15.0},
    "p_a bias 0.1 MPa": {"fault": "pressure-sensor", "sensor": "p_a", "parameter": "bias", "value": 1e5,
                         "onset_s": 15.0},
    "x bias 2 mm": {"fault": "position-sensor", "sensor": "x", "parameter": "bias", "value": 2e-3,
                    "onset_s": 15.0},
}


def _spread(whitening: np.ndarray, k: int) -> float:
    """Standard deviation of balance ``k`` from the whitening L⁻¹ (Σ = LLᵀ)."""
    low = np.linalg.inv(whitening)
    return float(np.sqrt((low @ low.T)[k, k]))


def run_ablation(job: tuple[str, str, int]) -> dict:
    """thesis-sim with one condition: each fault's delay and class, a healthy minute's alarms,
    and what calibration learned (the chamber-A balance's misfit, κ, the v block allowance)."""
    key, name, seed = job
    plant, instruments, spool = (*ABLATION[key], 1.0)[:3]
    out: dict = {"ablation": key, "preset": name, "seed": seed, "faults": {}}
    for label, fault in [("healthy", None), *ABLATION_FAULTS.items()]:
        samples, truth = run_twin(name, 60.0 if fault is None else 30.0, seed=seed, fault=fault, **plant)
        if instruments is not None:
            samples = {k: x for k, x in record(truth["sensed"], instruments, seed).items() if k in samples}
        params = preset(name)
        params = params.replace(channels=PRESETS[name], spool_time_constant_s=params.spool_time_constant_s * spool)
        monitor = Monitor(params)
        events = [e for e in feed(monitor, samples) if e["type"] == "fault-detected"]
        if fault is None:
            healthy = monitor.diagnoser.healthy if monitor.diagnoser is not None else None
            blocks = monitor.calibration_summary()["channels"].get("v", {}).get("blocks") or {}
            out.update(alarms=len(events), kappa=healthy.kappa if healthy else None,
                       misfit_a=_spread(healthy.whitening, 1) if healthy else None,
                       v_allowance=blocks.get("mean_allowance"))
            continue
        after = [e for e in events if e["t_s"] >= fault["onset_s"]]
        monitor.diagnosis()
        d = (monitor.diagnoses.get(after[0]["sample"]) or after[0].get("diagnosis")) if after else None
        out["faults"][label] = {"delay_s": after[0]["t_s"] - fault["onset_s"] if after else None,
                                "right": named(d, truth), "early": len(events) - len(after)}
    return out
