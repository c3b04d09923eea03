"""Diagnosis study: which fault, how large, how soon, on a plant that is not the monitor's.

The recordings come from ``bench/plant_twin.py``, a second implementation
of the valve-cylinder plant under closed-loop P control with the mismatch
(friction +6 %, bulk modulus −5 %), Coulomb friction, an external load,
valve asymmetry, pump ripple, noise (v 5 mm/s, pressures 20 kPa) and a
0.066 mm encoder. The monitor is ``Monitor(preset(name).replace(channels=...))``,
fed in batches of ``BATCH`` samples; it calibrates on its own (the first
10.5 s), the fault starts at ``ONSET_S`` = 15 s and the run goes on for
``AFTER_S`` = 15 s after it. Per run: detected or not (a ``fault-detected``
at or after the onset), the delay from the onset, the false alarms before
it, and the diagnosis of the first episode after the onset (its final one:
at the fault-cleared event or at the end of the run).

Sizes (thesis-sim, 1 kHz, all channels / thesis-rig, 200 Hz, no v), the
smallest at the time goals of :data:`GOALS`; every size with seeds 1, 2, 3:

    class             parameter   sizes                          truth (the faulty value)
    supply-pressure   p_s         ×0.95, ×0.90, ×0.80            Pa
    cross-port-leak   C_i         0.1, 0.3, 1 L/min at 1 MPa     m³/(s·Pa) (rig: 0.5, 1, 2)
    external-leak     C_o         0.1, 0.3, 1 L/min at 1 MPa     m³/(s·Pa) (rig: 0.5, 1, 2)
    bulk-modulus      beta        ×0.5, ×0.33, ×0.1              Pa
    friction          f_d         ×1.5, ×2, ×5                   N·s/m
    velocity-sensor   v gain      1.03, 1.08, 1.2  (sim only)    measured/true
    velocity-sensor   v bias      5, 10, 20 mm/s   (sim only)    m/s
    position-sensor   x gain      1.03, 1.08, 1.2                measured/true
    position-sensor   x bias      2, 5, 10 mm                    m
    pressure-sensor   p_a, p_b, p_s gain   1.03, 1.08, 1.2       measured/true
    pressure-sensor   p_a, p_b, p_s bias   0.1, 0.2, 0.5 MPa     Pa

(1 L/min at 1 MPa is C = 1/6e4/1e6 m³/(s·Pa).) Tolerances on the size
(:func:`within_tolerance`), judged only where the class, sensor and parameter
are right: leaks, β and f_d within a factor 1.5 of the faulty value;
supply within 5 % of the faulty value; gains within 0.03 absolute; biases
within 30 %. The tables also give the *change* ratio (estimated change /
true change from the healthy value), which is stricter for supply, β,
f_d and gains (a supply −5 % estimated as no change is within 5 % of the
value, but its change ratio is 0).

Healthy runs: ``--healthy-min`` (10) minutes per preset and seed, every
``fault-detected`` a false alarm. Runs go to a pool of ``--processes`` (2).

Variants (``--variants``, default all; ``bench/eval_variants.py``): the
twin as above, the harder plant, a real rig's instruments (``bench/instruments.py``)
with PI + feed-forward control and a valve dead band, a 100 Hz logger, noise
×2, and faults present from the first sample with the monitor calibrated on a
healthy run of its own. Beside the size table: healthy runs with load steps,
a spring and a swaying force, a duty change; two faults at once; an
intermittent sensor fault; and one condition at a time on thesis-sim
(which part hides which fault). Per variant the tables give the confusion
matrix, the size error, the 95 % interval coverage (does the diagnosis's
interval hold the true value), the delay and the false alarms per hour.

    python bench/eval_detection.py [--quick] [--variants twin,harder] [--json rows.json]
                                   [--markdown docs/evaluation.md] [--findings notes.md]
    python bench/eval_detection.py --report rows.json   # the tables again, no new runs
    python bench/eval_detection.py --delays [--minutes 5] [--seed 1]

``--quick`` runs seed 1 and 2-minute healthy runs only (all variants, 549
runs: 7 min 21 s on 2 shared cores; run it with ``nice``); ``--markdown`` writes the tables, the
command and the date to a Markdown file (``docs/evaluation.md`` is made so).
``--delays`` runs the
detection-delay study behind the default monitor instead (the monitor's own
simulator with perturbed parameters, thesis-sized faults; :func:`delays_study`;
``docs/decisions/004-default-monitor-block-cusum.md``). Dated output of the
study is in ``bench/results/``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from multiprocessing import Pool

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from eval_variants import (  # noqa: E402
    ABLATION,
    ABLATION_FAULTS,
    CONDITIONS,
    VARIANTS,
    covered,
    feed,
    new_monitor,
    onset_of,
    recording,
    run_ablation,
    run_condition,
)

from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402

ONSET_S, AFTER_S, BATCH = 15.0, 15.0, 1000
SEEDS = (1, 2, 3)
LPM = 1 / 6e4 / 1e6  # m³/(s·Pa) of 1 L/min at 1 MPa
PRESETS = {"thesis-sim": ("u", "x", "v", "p_a", "p_b", "p_s"), "thesis-rig": ("u", "x", "p_a", "p_b", "p_s")}
GAINS = (1.03, 1.08, 1.2)
# (fault, sensor, parameter): sizes as the twin takes them (factor, C, gain or SI bias)
SIZES = {
    ("supply-pressure", None, "p_s"): (0.95, 0.90, 0.80),
    ("cross-port-leak", None, "C_i"): (0.1 * LPM, 0.3 * LPM, 1 * LPM),
    ("external-leak", None, "C_o"): (0.1 * LPM, 0.3 * LPM, 1 * LPM),
    ("bulk-modulus", None, "beta"): (0.5, 0.33, 0.1),
    ("friction", None, "f_d"): (1.5, 2.0, 5.0),
    ("velocity-sensor", "v", "gain"): GAINS, ("velocity-sensor", "v", "bias"): (5e-3, 10e-3, 20e-3),
    ("position-sensor", "x", "gain"): GAINS, ("position-sensor", "x", "bias"): (2e-3, 5e-3, 10e-3),
    **{("pressure-sensor", s, "gain"): GAINS for s in ("p_a", "p_b", "p_s")},
    **{("pressure-sensor", s, "bias"): (1e5, 2e5, 5e5) for s in ("p_a", "p_b", "p_s")},
}
RIG_LEAKS = (0.5 * LPM, 1 * LPM, 2 * LPM)
HEALTHY_KEY = {"supply-pressure": "supply-pressure", "bulk-modulus": "bulk-modulus", "friction": "friction"}


def label(fault, sensor, parameter) -> str:
    """Short name of a class: ``cross-port-leak`` or ``pressure-sensor p_a bias``."""
    if fault is None:
        return "none"
    return fault if sensor is None else f"{fault} {sensor} {parameter}"


def cases(seeds=SEEDS, variants=("twin",)) -> list[dict]:
    """Every (variant, preset, class, size, seed) of the study (module docstring)."""
    return [{**c, "variant": v, "spec": {**c["spec"], "onset_s": onset_of(v, ONSET_S)}}
            for v in variants for c in _cases(seeds)]


def _cases(seeds) -> list[dict]:
    out = []
    for name, channels in PRESETS.items():
        for (fault, sensor, parameter), sizes in SIZES.items():
            if sensor is not None and sensor not in channels:
                continue
            if name == "thesis-rig" and fault.endswith("leak"):
                sizes = RIG_LEAKS
            for rank, size in enumerate(sizes):
                for seed in seeds:
                    spec = {"fault": fault, "value": size, "onset_s": ONSET_S}
                    if sensor is not None:
                        spec.update(sensor=sensor, parameter=parameter)
                    out.append({"preset": name, "label": label(fault, sensor, parameter), "rank": rank,
                                "size": size, "seed": seed, "spec": spec})
    return out


def within_tolerance(fault: str, parameter: str, estimate: float, truth: float) -> bool:
    """The size criterion of the study (the class being right): leaks, β, f_d within a factor
    1.5 of the faulty value, supply within 5 %, gains within 0.03, biases within 30 %."""
    if parameter == "gain":
        return abs(estimate - truth) <= 0.03
    if parameter == "bias":
        return abs(estimate / truth - 1) <= 0.3
    if fault == "supply-pressure":
        return abs(estimate / truth - 1) <= 0.05
    return 1 / 1.5 <= estimate / truth <= 1.5


def run_case(case: dict) -> dict:
    """One faulty run: detection, delay, early alarms and the first episode's diagnosis."""
    name, variant, onset = case["preset"], case.get("variant", "twin"), case["spec"]["onset_s"]
    samples, truth, rate = recording(variant, name, onset + AFTER_S, case["seed"], case["spec"])
    monitor = new_monitor(variant, name, rate, case["seed"], samples)
    events = feed(monitor, samples)
    detected = [e for e in events if e["type"] == "fault-detected"]
    early = [e for e in detected if e["t_s"] < onset]
    after = [e for e in detected if e["t_s"] >= onset]
    row = {k: case[k] for k in ("preset", "label", "rank", "size", "seed", "spec")}
    row["variant"] = variant
    row.update(truth=float(truth["value"]), healthy={k: float(v) for k, v in truth["healthy"].items()},
               early_alarms=len(early), detected=bool(after), delay_s=None, diagnosis=None)
    if not after:
        cleared = [e["t_s"] for e in events if e["type"] == "fault-cleared" and e["t_s"] < onset]
        row["in_fault_at_onset"] = bool(early) and (not cleared or cleared[-1] < early[-1]["t_s"])
        return judge(row)
    first = after[0]
    monitor.diagnosis()  # refresh the episode under way, if it still is
    d = monitor.diagnoses.get(first["sample"]) or first.get("diagnosis")
    row.update(delay_s=float(first["t_s"] - onset), channel=first.get("channel"),
               diagnosis={k: d.get(k) for k in ("fault", "sensor", "parameter", "estimate", "interval",
                                                "summary", "evidence", "window_s", "candidates", "others")})
    return judge(row)


def judge(row: dict) -> dict:
    """The verdicts of a run from its diagnosis: class (and sensor) right, size ratio, within
    tolerance. On p_s, whose reading hardly varies, a gain and a bias are one fault: the other
    parameter counts when the summary names it, its size converted with the healthy supply level."""
    spec, d = row["spec"], row["diagnosis"]
    row.update(diagnosed="missed", ratio=None, change_ratio=None, class_ok=False, size_ok=False, converted=False,
               covered=None)
    if d is None:
        return row
    fault, sensor, parameter = spec["fault"], spec.get("sensor"), spec.get("parameter")
    row["diagnosed"] = label(d["fault"], d["sensor"], d["parameter"])
    row["class_ok"] = d["fault"] == fault and d["sensor"] == sensor
    est = d["estimate"]
    if est is None or not row["class_ok"]:
        return row
    healthy = row.get("healthy") or _healthy_of(row["preset"])
    if sensor is not None and d["parameter"] != parameter:
        if sensor != "p_s" or parameter not in d["summary"]:
            return row
        level = healthy["supply-pressure"]
        est = 1 + est / level if parameter == "gain" else (est - 1) * level
        row["converted"] = True
    t = row["truth"]
    row["ratio"] = est / t
    base = 1.0 if parameter == "gain" else healthy.get(HEALTHY_KEY.get(fault, ""), 0.0)
    row["change_ratio"] = (est - base) / (t - base)
    row["size_ok"] = within_tolerance(fault, parameter or "", est, t)
    row["covered"] = None if row["converted"] else covered(d, t)
    return row


def _spec_of(row: dict) -> dict:
    """The fault spec of a row saved without it (from its label)."""
    parts = row["label"].split()
    spec = {"fault": parts[0], "value": row["size"], "onset_s": ONSET_S}
    if len(parts) == 3:
        spec.update(sensor=parts[1], parameter=parts[2])
    return spec


def _healthy_of(name: str) -> dict:
    """The twin's healthy values (for rows saved without them)."""
    from plant_twin import MISMATCH
    p = preset(name)
    return {"friction": p.viscous_friction_n_s_m * MISMATCH["friction"],
            "bulk-modulus": p.bulk_modulus_pa * MISMATCH["bulk_modulus"], "supply-pressure": p.supply_pressure_pa}


def run_healthy(job: tuple) -> dict:
    """A fault-free run of ``minutes`` of a variant: its false alarms."""
    name, seed, minutes, variant = (*job, "twin")[:4]
    samples, _, rate = recording(variant, name, 60 * minutes, seed)
    monitor = new_monitor(variant, name, rate, seed, samples)
    events = feed(monitor, samples)
    alarms = [e for e in events if e["type"] == "fault-detected"]
    d = [monitor.diagnoses.get(e["sample"], {}) for e in alarms]
    return {"variant": variant, "preset": name, "seed": seed, "minutes": minutes, "alarms": len(alarms),
            "at_s": [round(e["t_s"], 2) for e in alarms], "channels": [e.get("channel") for e in alarms],
            "diagnosed": [label(x.get("fault"), x.get("sensor"), x.get("parameter")) for x in d],
            "budget_per_h": monitor.options.get("false_alarms_per_hour")}


def _task(job):
    kind, payload = job
    run = {"case": run_case, "healthy": run_healthy, "condition": run_condition, "ablation": run_ablation}[kind]
    return kind, run(payload)


def run_all(jobs: list, processes: int):
    """Run the jobs on a pool, yielding (kind, result) as each ends; progress on stderr."""
    started = time.perf_counter()
    with Pool(processes) as pool:
        for i, (kind, result) in enumerate(pool.imap_unordered(_task, jobs), 1):
            what = (f"{result['variant']} {result['preset']} {result['label']} #{result['rank']} seed "
                    f"{result['seed']}: {result['diagnosed']}" if kind == "case" else
                    f"{result['preset']} {result['condition']} seed {result['seed']}: {result['alarms']}"
                    if kind == "condition" else f"{result['preset']} ablation {result['ablation']}"
                    if kind == "ablation" else
                    f"{result['variant']} {result['preset']} healthy seed {result['seed']}: "
                    f"{result['alarms']} alarm(s)")
            print(f"[{i}/{len(jobs)} {time.perf_counter() - started:5.0f} s] {what}", file=sys.stderr, flush=True)
            yield kind, result


SHORT = {"supply-pressure": "p_s-lvl", "cross-port-leak": "C_i", "external-leak": "C_o", "bulk-modulus": "beta",
         "friction": "f_d", "missed": "missed", "none": "none"}


def short(name: str) -> str:
    """Column name of a class in the confusion matrix (``p_a:b`` for a p_a bias)."""
    if name in SHORT:
        return SHORT[name]
    _, sensor, parameter = name.split()
    return f"{sensor}:{parameter[0]}"


def size_text(row: dict) -> str:
    """A size as the study's table states it."""
    fault, size = row["label"].split()[0], row["size"]
    if fault.endswith("leak"):
        return f"{size / LPM:g} L/min"
    if row["label"].endswith("bias"):
        return f"{size * 1e3:g} mm/s" if " v " in row["label"] else (
            f"{size * 1e3:g} mm" if " x " in row["label"] else f"{size / 1e6:g} MPa")
    return f"×{size:g}"


def _stats(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{np.median(values):.3g} [{min(values):.3g}, {max(values):.3g}]"


def confusion(rows: list[dict], name: str) -> list[str]:
    """True class (rows) against diagnosed class (columns) for one preset."""
    rows = [r for r in rows if r["preset"] == name]
    truths = list(dict.fromkeys(r["label"] for r in rows))
    seen = list(dict.fromkeys([*truths, *sorted({r["diagnosed"] for r in rows} - set(truths))]))
    cols = [c for c in seen if any(r["diagnosed"] == c for r in rows)]
    head = f"{'true / diagnosed':26s}" + "".join(f"{short(c):>8s}" for c in cols)
    out = [head]
    for t in truths:
        counts = [sum(r["label"] == t and r["diagnosed"] == c for r in rows) for c in cols]
        out.append(f"{t:26s}" + "".join(f"{(str(n) if n else '.'):>8s}" for n in counts))
    return out


def per_class(rows: list[dict], name: str) -> list[str]:
    """Per class and size: detection, delay, size ratio, class and size right."""
    out = [f"{'class':26s} {'size':>10s} {'det':>4s} {'delay med/max s':>16s} {'class':>5s} "
           f"{'size ok':>7s} {'estimate/truth med [min, max]':>30s} {'change ratio med':>16s} {'early':>5s}"]
    keys = list(dict.fromkeys((r["label"], r["rank"]) for r in rows if r["preset"] == name))
    for lab, rank in keys:
        group = [r for r in rows if r["preset"] == name and r["label"] == lab and r["rank"] == rank]
        n = len(group)
        delays = [r["delay_s"] for r in group if r["detected"]]
        delay = f"{np.median(delays):.2f}/{max(delays):.2f}" if delays else "-"
        ratios = [r["ratio"] for r in group if r["ratio"] is not None]
        changes = [r["change_ratio"] for r in group if r["change_ratio"] is not None]
        out.append(f"{lab:26s} {size_text(group[0]):>10s} {len(delays)}/{n:<2d} {delay:>16s} "
                   f"{sum(r['class_ok'] for r in group)}/{n:<3d} {sum(r['size_ok'] for r in group)}/{n:<5d} "
                   f"{_stats(ratios):>30s} {(f'{np.median(changes):.3g}' if changes else '-'):>16s} "
                   f"{sum(r['early_alarms'] for r in group):>5d}")
    return out


# The time goals: (preset, class label, size rank 0) -> the time allowed after the onset, s
GOALS = {("thesis-sim", "cross-port-leak"): 10.0, ("thesis-sim", "external-leak"): 10.0,
         ("thesis-sim", "supply-pressure"): 5.0, ("thesis-sim", "position-sensor x bias"): 5.0,
         ("thesis-sim", "velocity-sensor v gain"): 5.0,
         **{("thesis-sim", f"pressure-sensor {s} bias"): 5.0 for s in ("p_a", "p_b", "p_s")},
         ("thesis-rig", "cross-port-leak"): 10.0, ("thesis-rig", "external-leak"): 10.0}


def goals(rows: list[dict]) -> list[str]:
    """The time goals: the smallest sizes detected within their time, every seed."""
    out = [f"{'preset':11s} {'class':26s} {'size':>9s} {'goal':>6s} {'delays s (seeds)':>24s} {'met':>4s} "
           f"{'and diagnosed right':>20s}"]
    for (name, lab), limit in GOALS.items():
        group = sorted((r for r in rows if r["preset"] == name and r["label"] == lab and r["rank"] == 0),
                       key=lambda r: r["seed"])
        if not group:
            continue
        delays = ["miss" if r["delay_s"] is None else f"{r['delay_s']:.2f}" for r in group]
        met = all(r["delay_s"] is not None and r["delay_s"] <= limit and r["early_alarms"] == 0 for r in group)
        right = sum(r["class_ok"] and r["diagnosed"] == r["label"] for r in group)
        out.append(f"{name:11s} {lab:26s} {size_text(group[0]):>9s} {limit:5.0f}s {' '.join(delays):>24s} "
                   f"{'yes' if met else 'NO':>4s} {f'{right}/{len(group)}':>20s}")
    return out


def overall(rows: list[dict]) -> list[str]:
    """Shares of the right class and of the size within tolerance, per preset and in all."""
    out = []
    for name in (*PRESETS, "all"):
        group = [r for r in rows if name == "all" or r["preset"] == name]
        n = len(group)
        det = sum(r["detected"] for r in group)
        ok = sum(r["class_ok"] for r in group)
        exact = sum(r["class_ok"] and r["diagnosed"] == r["label"] for r in group)
        size = sum(r["size_ok"] for r in group)
        out.append(f"{name:11s} faults {n:3d}  detected {det / n:6.1%}  class (and sensor) right {ok / n:6.1%} "
                   f"(goal 90 %; with gain/bias right too {exact / n:6.1%})  size within tolerance "
                   f"{size / n:6.1%} (goal 80 %)  runs with early alarms {sum(r['early_alarms'] > 0 for r in group)}"
                   "  p_s gain/bias named as alike and judged converted "
                   f"{sum(r.get('converted', False) for r in group)}")
    return out


def healthy_table(healthy: list[dict]) -> list[str]:
    """False alarms per hour on the fault-free runs, per preset."""
    out = []
    for name in PRESETS:
        group = [h for h in healthy if h["preset"] == name]
        if not group:
            continue
        minutes = sum(h["minutes"] for h in group)
        alarms = sum(h["alarms"] for h in group)
        detail = "; ".join(f"seed {h['seed']}: {h['alarms']}" + (f" at {h['at_s']} via {h['channels']} "
                                                                 f"diagnosed {h['diagnosed']}" if h["alarms"] else "")
                           for h in sorted(group, key=lambda h: h["seed"]))
        out.append(f"{name:11s} {minutes:5.0f} min healthy: {alarms} false alarm(s), "
                   f"{alarms / minutes * 60:.2f} per hour (budget {group[0]['budget_per_h']} per hour); {detail}")
    return out


def failure_line(r: dict) -> str:
    """One run whose fault was missed, misdiagnosed or sized out of tolerance, with its evidence."""
    head = f"{r['preset']} {r['label']} {size_text(r)} seed {r['seed']}"
    if not r["detected"]:
        return f"{head}: MISSED (early alarms {r['early_alarms']}, in fault at onset {r.get('in_fault_at_onset')})"
    d = r["diagnosis"]
    cands = ", ".join(f"{label(c['fault'], c['sensor'], c['parameter'])} {c['score']:.3g}"
                      for c in d["candidates"][:3])
    what = ("WRONG CLASS" if not r["class_ok"] else "WRONG PARAMETER" if r["ratio"] is None
            else "SIZE OUT OF TOLERANCE")
    est = "-" if d["estimate"] is None else f"{d['estimate']:.4g}"
    ratio = "-" if r["ratio"] is None else f"{r['ratio']:.3g}"
    return (f"{head}: {what}: diagnosed {r['diagnosed']} estimate {est} (truth {r['truth']:.4g}, "
            f"ratio {ratio}) evidence {d['evidence']} "
            f"delay {r['delay_s']:.2f} s; top candidates: {cands}; summary: {d['summary']}")


def variant_report(rows: list[dict], healthy: list[dict]) -> list[str]:
    """The tables of one variant, as printed text."""
    out = []
    for name in PRESETS:
        if not any(r["preset"] == name for r in rows):
            continue
        out += [f"## {name}: confusion matrix (rows true, columns diagnosed; p_a:g = p_a gain, :b = bias)", ""]
        out += confusion(rows, name)
        seeds = ", ".join(map(str, sorted({r["seed"] for r in rows})))
        out += ["", f"## {name}: per class and size (seeds {seeds})", ""]
        out += per_class(rows, name) + [""]
    out += ["## Time goals: the smallest sizes within their time (and no early alarm)", "", *goals(rows), ""]
    out += ["## Overall", "", *overall(rows), "", "## Healthy runs", "", *healthy_table(healthy), ""]
    bad = [r for r in rows if not (r["detected"] and r["class_ok"] and r["size_ok"])]
    out += [f"## Runs missed, misdiagnosed or out of tolerance ({len(bad)} of {len(rows)})", ""]
    return out + ([failure_line(r) for r in bad] or ["none"])


def _share(k: int, n: int) -> str:
    return f"{k}/{n} ({k / n:.0%})" if n else "-"


def headline(rows: list[dict], healthy: list[dict]) -> list[str]:
    """Per variant and preset: class right, size right, size error, interval coverage, delay,
    false alarms per hour (a Markdown table)."""
    out = ["| variant | preset | faults | detected | class right | size within tolerance | "
           "size error median | 95 % interval holds truth | delay median / max s | false alarms per hour |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for variant in dict.fromkeys(r.get("variant", "twin") for r in rows):
        for name in PRESETS:
            group = [r for r in rows if r.get("variant", "twin") == variant and r["preset"] == name]
            if not group:
                continue
            n = len(group)
            errors = [abs(r["ratio"] - 1) for r in group if r["ratio"] is not None]
            cover = [r["covered"] for r in group if r.get("covered") is not None]
            delays = [r["delay_s"] for r in group if r["detected"]]
            quiet = [h for h in healthy if h.get("variant", "twin") == variant and h["preset"] == name]
            minutes = sum(h["minutes"] for h in quiet)
            alarms = sum(h["alarms"] for h in quiet)
            rate = f"{alarms / minutes * 60:.2g} ({alarms} in {minutes:g} min)" if minutes else "-"
            out.append(f"| {variant} | {name} | {n} | {_share(sum(r['detected'] for r in group), n)} | "
                       f"{_share(sum(r['class_ok'] for r in group), n)} | "
                       f"{_share(sum(r['size_ok'] for r in group), n)} | "
                       f"{(f'{np.median(errors):.1%}' if errors else '-')} | {_share(sum(cover), len(cover))} | "
                       f"{(f'{np.median(delays):.2f} / {max(delays):.2f}' if delays else '-')} | {rate} |")
    return out


def coverage_by_class(rows: list[dict]) -> list[str]:
    """Per variant and class: how often the 95 % interval holds the truth (Markdown)."""
    variants = list(dict.fromkeys(r.get("variant", "twin") for r in rows))
    classes = list(dict.fromkeys(r["label"] for r in rows))
    out = ["| class | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
    for lab in classes:
        cells = []
        for v in variants:
            cover = [r["covered"] for r in rows if r["label"] == lab and r.get("variant", "twin") == v
                     and r.get("covered") is not None]
            cells.append(f"{sum(cover)}/{len(cover)}" if cover else "-")
        out.append(f"| {lab} | " + " | ".join(cells) + " |")
    return out


def conditions_table(conditions: list[dict]) -> list[str]:
    """The runs beside the size table: load steps, duty change, two faults, intermittent."""
    out = ["| condition | preset | seed | fault-detected at s | operating-change events | delay s | "
           "faults named | summary |", "|---|---|---|---|---|---|---|---|"]
    for c in conditions:
        names = ", ".join(f"{f}: {'yes' if ok else 'NO'}" for f, ok in zip(c.get("faults", []), c.get("named", [])))
        out.append(f"| {c['condition']} ({c['text']}) | {c['preset']} | {c['seed']} | "
                   f"{', '.join(map(str, c['alarms'])) or 'none'} | {c['operating_changes']} | "
                   f"{c.get('delay_s', '-') if c.get('delay_s') is not None else '-'} | {names or '-'} | "
                   f"{c.get('summary') or '-'} |")
    return out


def ablation_table(ablations: list[dict]) -> list[str]:
    """One condition at a time (thesis-sim): each fault's delay (class right or not), healthy
    alarms, and what calibration learned (Markdown)."""
    out = ["| condition | " + " | ".join(f"{f}: delay s" for f in ABLATION_FAULTS) + " | healthy minute: alarms "
           "| κ | chamber-A balance misfit, m³/s | v block allowance, m/s |",
           "|---|" + "---|" * (len(ABLATION_FAULTS) + 4)]
    for a in sorted(ablations, key=lambda a: list(ABLATION).index(a["ablation"])):
        cells = []
        for f in ABLATION_FAULTS:
            r = a["faults"][f]
            cells.append("missed" if r["delay_s"] is None else
                         f"{r['delay_s']:.2f}" + ("" if r["right"] else " (wrong class)"))
        fmt = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
        out.append(f"| {a['ablation']} | " + " | ".join(cells) + f" | {a['alarms']} | {fmt(a['kappa'], '.3g')} | "
                   f"{fmt(a['misfit_a'], '.3g')} | {fmt(a['v_allowance'], '.3g')} |")
    return out


def report(rows: list[dict], healthy: list[dict], conditions: list[dict] | None = None,
           command: str = "", markdown: str | None = None, ablations: list[dict] | None = None,
           date: str | None = None) -> None:
    """Print every table of the study (run on ``date``, default today); with ``markdown``,
    write them there too."""
    lines = [f"# The diagnosis study: {date or time.strftime('%Y-%m-%d', time.gmtime())}", "",
             "Made by `bench/eval_detection.py` (its docstring and `bench/eval_variants.py` give the sizes, "
             "the variants and the rules) with:", "", f"    {command}", "",
             "## Per variant", "", *headline(rows, healthy), "",
             "Size error: |estimate / truth − 1| where class and parameter are right. The interval column "
             "counts the runs whose diagnosis gave a 95 % interval in the true parameter's terms.", "",
             "## 95 % interval coverage per class", "", *coverage_by_class(rows), ""]
    if conditions:
        lines += ["## Load steps, duty change, two faults, an intermittent fault (twin)", "",
                  *conditions_table(conditions), ""]
    if ablations:
        lines += ["## One condition at a time (thesis-sim, seed 1, the monitor calibrating on the run's start)", "",
                  *ablation_table(ablations), "",
                  "The misfit is the healthy calibration's spread of the chamber-A continuity per 0.1 s window "
                  "(the diagnosis's Σ); κ its long-run variance factor (clipped at 19).", ""]
    for variant in dict.fromkeys(r.get("variant", "twin") for r in rows):
        lines += [f"## Variant `{variant}`", "", "```text",
                  *variant_report([r for r in rows if r.get("variant", "twin") == variant],
                                  [h for h in healthy if h.get("variant", "twin") == variant]), "```", ""]
    text = "\n".join(lines)
    print(text)
    if markdown:
        with open(markdown, "w") as f:
            f.write(text)


def _results_only(argv: list[str]) -> list[str]:
    """The arguments that decide the results (not where they are written)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in ("--json", "--findings", "--report"):
            skip = True
        elif not arg.startswith(("--json=", "--findings=", "--report=")):
            out.append(arg)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="seed 1 only, 2-minute healthy runs")
    parser.add_argument("--healthy-min", type=float, default=10.0)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--variants", default="all",
                        help=f"comma-separated, of {', '.join(VARIANTS)} (default all)")
    parser.add_argument("--markdown", help="write the tables to this Markdown file (docs/evaluation.md)")
    parser.add_argument("--json", help="write every run's row here")
    parser.add_argument("--findings", help="append each failing run's line to this file as it comes")
    parser.add_argument("--only", help="run only the classes whose label contains this")
    parser.add_argument("--report", help="print the tables of a run saved with --json (no new runs)")
    parser.add_argument("--delays", action="store_true",
                        help="the detection-delay study of the default monitor instead")
    parser.add_argument("--minutes", type=float, default=5.0, help="--delays: fault-free minutes")
    parser.add_argument("--seed", type=int, default=1, help="--delays: seed")
    args = parser.parse_args()
    command = "python bench/eval_detection.py " + " ".join(_results_only(sys.argv[1:]))
    if args.delays:
        delays_study(args.minutes, args.seed)
        return
    if args.report:
        with open(args.report) as f:
            saved = json.load(f)
        report([judge({**r, "spec": r.get("spec") or _spec_of(r)}) for r in saved["rows"]], saved["healthy"],
               saved.get("conditions"), saved.get("command", command), args.markdown, saved.get("ablations"),
               saved.get("date"))
        return
    variants = tuple(VARIANTS) if args.variants == "all" else tuple(args.variants.split(","))
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant(s) {', '.join(unknown)}; choose from {', '.join(VARIANTS)}")
    seeds = (1,) if args.quick else SEEDS
    minutes = 2.0 if args.quick else args.healthy_min
    jobs = [("case", c) for c in cases(seeds, variants) if not args.only or args.only in c["label"]]
    if not args.only:
        jobs = ([("healthy", (name, s, minutes, v)) for v in variants for name in PRESETS for s in seeds]
                + [("condition", (k, name, s)) for k in CONDITIONS for name in PRESETS for s in seeds]
                + [("ablation", (k, "thesis-sim", 1)) for k in ABLATION] + jobs)
    started = time.perf_counter()
    rows, healthy, conditions, ablations = [], [], [], []
    for kind, result in run_all(jobs, args.processes):
        {"case": rows, "healthy": healthy, "condition": conditions, "ablation": ablations}[kind].append(result)
        if args.findings and kind == "case" and not (result["detected"] and result["class_ok"] and result["size_ok"]):
            with open(args.findings, "a") as f:
                f.write(f"- {failure_line(result)}\n")
    index = {(c["variant"], c["preset"], c["label"], c["rank"], c["seed"]): i
             for i, c in enumerate(cases(seeds, variants))}
    rows.sort(key=lambda r: index[(r["variant"], r["preset"], r["label"], r["rank"], r["seed"])])
    conditions.sort(key=lambda c: (list(CONDITIONS).index(c["condition"]), c["preset"], c["seed"]))
    elapsed = time.perf_counter() - started
    command = f"{command}   # {len(jobs)} runs in {elapsed:.0f} s on {args.processes} processes"
    report(rows, healthy, conditions, command, args.markdown, ablations)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "healthy": healthy, "conditions": conditions, "ablations": ablations,
                       "command": command, "date": time.strftime("%Y-%m-%d", time.gmtime())}, f,
                      indent=1, default=float)


# --- the detection-delay study of the default monitor (--delays) ------------------------
DELAY_MISMATCH = {"discharge_coefficient": 1.04, "bulk_modulus_pa": 0.8, "viscous_friction_n_s_m": 1.3,
                  "mass_kg": 1.2, "dead_volume_a_m3": 1.1, "dead_volume_b_m3": 0.9,
                  "spool_time_constant_s": 1.1, "spool_gain_m_v": 0.97}
DELAY_FAULTS = {  # kind: (thesis-sim value, thesis-rig value)
    "supply-pressure": (0.7, 0.827), "cross-port-leak": (1e-11, 1e-11),
    "external-leak": (1e-11, 1e-11), "bulk-modulus": (0.05, 0.05), "friction": (5.0, 5.0),
    "velocity-gain": (1.4, 1.4), "velocity-bias": (0.02, 0.02), "position-gain": (1 / 1.3, 1 / 1.3),
    "position-bias": (2e-3, 2e-3), "pressure-gain": (1.15, 1.15), "pressure-bias": (3e5, 3e5),
}


def irregular_command(duration_s: float, params, rng: np.random.Generator):
    """Random held steps that keep the piston inside its stroke (rough position bookkeeping)."""
    from hydrofdi.model.commands import Command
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


def _delay_run(name: str, channels, faults, duration_s: float, seed: int) -> list[dict]:
    """The monitor's own simulator with perturbed parameters; the fault-detected events."""
    from hydrofdi.model.simulate import simulate
    nominal = preset(name, channels=("u", "x", "v", "p_a", "p_b", "p_s"))
    if name == "thesis-rig":
        nominal = nominal.replace(noise_v_m_s=0.002)
    plant = nominal.replace(**{k: getattr(nominal, k) * f for k, f in DELAY_MISMATCH.items()})
    if name == "thesis-sim":
        plant = plant.replace(noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    plant = plant.replace(channels=channels)
    command = irregular_command(duration_s, plant, np.random.default_rng(seed))
    result = simulate(plant, command, faults, duration_s, seed=seed)
    monitor = Monitor(nominal.replace(channels=channels))
    samples = result.samples()
    events = []
    for lo in range(0, len(result.t_s), 5000):
        frame = monitor.process({k: v[lo:lo + 5000] for k, v in samples.items()})
        events += [e for e in frame.events if e["type"] == "fault-detected"]
    return events


def delays_study(minutes: float, seed: int) -> None:
    """Per preset and thesis-sized fault, the delay to the first detection; false alarms."""
    from hydrofdi.model.faults import Fault
    all_channels = ("u", "x", "v", "p_a", "p_b", "p_s")
    setups = [("thesis-sim", all_channels), ("thesis-rig", ("u", "x", "p_a", "p_b", "p_s")),
              ("thesis-rig", ("u", "x"))]
    started = time.perf_counter()
    for name, channels in setups:
        tag = f"{name} [{','.join(channels)}]"
        quiet = _delay_run(name, channels, [], 60 * minutes, seed)
        print(f"{tag}: {len(quiet)} false alarm(s) in {minutes:g} min fault-free"
              + (f" at {[round(e['t_s'], 2) for e in quiet]} ({[e['channel'] for e in quiet]})" if quiet else ""))
        for kind, values in DELAY_FAULTS.items():
            if (kind.startswith("velocity") and "v" not in channels) or (
                    kind.startswith("pressure") and "p_a" not in channels):
                continue
            value, onset = values[0] if name == "thesis-sim" else values[1], 20.0
            events = _delay_run(name, channels, [Fault(kind, value, onset)], onset + 5.0, seed)
            before = [e for e in events if e["t_s"] < onset]
            after = [e for e in events if e["t_s"] >= onset]
            delay = f"{after[0]['t_s'] - onset:6.3f} s via {after[0]['channel']}" if after else "MISSED"
            print(f"   {kind:16s} {value:<10.4g} delay {delay}"
                  + (f"  ({len(before)} early alarm(s))" if before else ""))
    print(f"({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
