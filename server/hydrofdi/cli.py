"""The ``hydrofdi`` command: simulate, scenarios, analyze, batch, recover, observer-check, reproduce, rigs,
history, health, serve."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import orjson

from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.runtime import keep_freed_memory

EPILOG = "Units are SI (s, m, m/s, Pa, V). See README.md for the data contract."


def _scenario_dir() -> Path:
    """The folder of the scenario files (``HYDROFDI_SCENARIO_DIR``, else the shipped ones)."""
    from hydrofdi.config import Settings

    return Settings.from_env().scenario_dir


def _simulate(args: argparse.Namespace) -> int:
    from hydrofdi.io import recording_metadata as recording
    from hydrofdi.model.commands import parse_command
    from hydrofdi.model.faults import parse_fault
    from hydrofdi.model.params import preset
    from hydrofdi.model.scenarios import load_scenario
    from hydrofdi.model.simulate import simulate

    extra = {}
    if args.scenario:
        sc = load_scenario(args.scenario, _scenario_dir())
        params, command, faults, duration, noise, seed = (sc.params, sc.command, list(sc.faults),
                                                          sc.duration_s, sc.noise, sc.seed)
        extra = {"scenario": sc.name, "observer_start": sc.observer_start}
    else:
        params = preset(args.preset or "thesis-sim")
        command = parse_command(args.command or "square:0.3:2.0")
        faults, duration, noise, seed = [], 2.0, True, 0
    if args.preset and args.scenario:
        raise HydroFDIError("--preset and --scenario: a scenario names its own preset; "
                            "change single parameters with --set NAME=VALUE")
    if args.duration is not None:
        duration = args.duration
    if args.command and args.scenario:
        command = parse_command(args.command)
    faults += [parse_fault(text) for text in args.fault]
    overrides = {}
    if args.rate is not None:
        overrides["sample_rate_hz"] = str(args.rate)
    if args.initial_position is not None:
        overrides["initial_position_m"] = str(args.initial_position)
    if args.channels:
        overrides["channels"] = args.channels
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise HydroFDIError(f"--set {item!r}: write NAME=VALUE, e.g. --set bulk_modulus_pa=2.5e8")
        overrides[name.strip()] = value.strip()
    params = params.replace_from_text(overrides) if overrides else params
    if args.no_noise:
        noise = False
    if args.seed is not None:
        seed = args.seed
    from hydrofdi.io.replacing import replacing
    from hydrofdi.progress import ProgressBar

    started = time.perf_counter()
    bar = ProgressBar(sys.stderr, label=f"simulating {duration:g} s")
    result = simulate(params, command, faults, duration, noise=noise, seed=seed,
                      progress=lambda fraction: bar.update(0.9 * fraction))
    with replacing(args.out) as partial:  # a new file, renamed over the old when whole
        recording.save(result, partial, {"command": command.text, "seed": str(seed), **extra})
    bar.update(1.0)
    bar.close()
    elapsed = time.perf_counter() - started
    print(f"wrote {args.out}: {len(result.t_s)} samples, {duration:g} s at {params.sample_rate_hz:g} Hz, "
          f"preset {params.name}, channels {','.join(params.channels)}, "
          f"{len(faults)} fault(s) ({elapsed:.2f} s)")
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from hydrofdi.model.scenarios import list_scenarios

    rows = list_scenarios(_scenario_dir())
    width = max(len(s.name) for s in rows)
    for s in rows:
        faults = ", ".join(f.spec() for f in s.faults) or "no fault"
        print(f"{s.name:<{width}}  {s.params.name:<10}  {s.duration_s:>5g} s  {s.title} [{faults}]")
    return 0


def _observer_check(args: argparse.Namespace) -> int:
    from hydrofdi.model.params import preset
    from hydrofdi.observe.stability import check

    print(f"preset {args.preset}: can the observer's convergence be proven (thesis §7.2-7.3)?")
    print(check(preset(args.preset)).text())
    return 0


def _open_rigs(url: str | None):
    """The rigs' database: ``--db URL``, else ``HYDROFDI_DATABASE_URL``, else SQLite in
    ``HYDROFDI_DATA_DIR`` (the one the server opens with the same environment)."""
    from hydrofdi.config import Settings
    from hydrofdi.rigs.store import RigStore

    settings = Settings.from_env()
    return RigStore.open(url or settings.database_url, settings.data_dir)


def _analyze_for_rig(args: argparse.Namespace, run: dict):
    from hydrofdi.analysis.analyze import analyze_for_rig
    from hydrofdi.rigs.commissioning import parse_time

    if args.calibration:
        raise ParameterError("--calibration", args.calibration, "none with --rig: the rig starts from its baseline")
    at = parse_time(args.recorded_at) if args.recorded_at else None
    store = _open_rigs(args.db)
    try:
        return analyze_for_rig(store, args.rig, args.file, at, **{k: v for k, v in run.items()
                                                                  if k != "calibration_path"})
    finally:
        store.close()


def _commission(args: argparse.Namespace) -> int:
    from hydrofdi.rigs.commissioning import commission, parse_time

    at = parse_time(args.recorded_at) if args.recorded_at else None
    store = _open_rigs(args.db)
    try:
        done = commission(store, args.rig, args.file, at, preset=args.preset)
    finally:
        store.close()
    if args.json:
        print(json.dumps(done, allow_nan=False, default=str))
        return 0
    base = done["baseline"]
    print(f"commissioned {done['rig']} ({done['preset']}, {', '.join(base['channels'])}) at "
          f"{done['commissioned_at']} on {done['source']}: {base['windows']} balance windows learned")
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from hydrofdi.analysis import analyze_file, write_results
    from hydrofdi.io import parse_channel_map
    from hydrofdi.progress import ProgressBar

    keep_freed_memory()
    options = orjson.loads(args.options) if args.options else None  # a JSONDecodeError beyond 1024 levels
    for flag, path in (("--out", args.out), ("--csv", args.csv)):
        _check_writable(flag, path)  # before the analysis, not after it
        _check_not_input(flag, path, [args.file, args.calibration])
    if args.out and args.csv and os.path.abspath(args.out) == os.path.abspath(args.csv):
        raise ParameterError("--csv", args.csv, "a file other than --out's")
    for folder in dict.fromkeys(os.path.dirname(os.path.abspath(p)) for p in (args.out, args.csv) if p):
        _remove_dead_partials(folder)
    bar = ProgressBar(sys.stderr, label=f"analysing {args.file}", enabled=not args.quiet)
    run = dict(preset=args.preset, detector=args.detector, options=options, calibration_s=args.calibration_s,
               calibration_path=args.calibration, channel_map=parse_channel_map(args.map) if args.map else None,
               progress=bar.update, keep_traces=bool(args.out or args.csv))
    analysis = _analyze_for_rig(args, run) if args.rig else analyze_file(args.file, **run)
    bar.close()
    write_results(analysis, args.out, args.csv)
    result = analysis.result
    if args.json:
        print(json.dumps(result, allow_nan=False, default=str))
        return 0
    print(f"{args.file}: {result['samples']} samples, {result['duration_s']:.3f} s at "
          f"{result['sample_rate_hz']:g} Hz, preset {result['preset']}, detector {result['detector']['name']}")
    print(f"residuals: {', '.join(result['residuals'])}")
    for warning in result["warnings"]:
        print(f"warning: {warning}")
    if not result["detections"]:
        print("no fault detected")
    episodes = [("FAULT", d) for d in result["detections"]] + [("cleared", c) for c in result["cleared"]]
    for kind, e in sorted(episodes, key=lambda pair: pair[1]["sample"]):
        if kind == "cleared":
            print(f"  cleared at t = {e['t_s']:.4f} s (sample {e['sample']})")
        else:
            print(f"FAULT at t = {e['t_s']:.4f} s (sample {e['sample']}), residual {e['channel']}: "
                  f"statistic {e['statistic']:.4g} >= threshold {e['threshold']:.4g}")
    for path in (args.out, args.csv):
        if path:
            print(f"wrote {path}")
    return 0


def _remove_dead_partials(folder: str) -> None:
    """Remove the half-written outputs that killed runs left in ``folder``; say how many."""
    from hydrofdi.io.replacing import remove_dead_partials

    removed = remove_dead_partials(folder)
    if removed:
        print(f"removed {len(removed)} partial file{'s' if len(removed) > 1 else ''} left in {folder} "
              f"by runs killed while writing: {', '.join(os.path.basename(p) for p in removed)}",
              file=sys.stderr)


def _check_writable(flag: str, path: str | None) -> None:
    """A file can be made at ``path``: its folder exists and is writable."""
    if not path:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ParameterError(flag, path, f"a path in a folder that exists ({folder} does not)")
    if os.path.isdir(path):
        raise ParameterError(flag, path, "the name of a file, not of a folder")
    if not os.access(folder, os.W_OK):
        raise ParameterError(flag, path, f"a file in a folder this user can write ({folder} is not)")


def _check_not_input(flag: str, path: str | None, inputs: list[str | None]) -> None:
    """``path`` is none of the recordings read: writing it would destroy what is being read."""
    for source in inputs:
        if path and source and os.path.exists(path) and os.path.exists(source) \
                and os.path.samefile(path, source):
            raise ParameterError(flag, path, f"a file other than the recording it reads ({source}): "
                                 "writing there would overwrite it while it is read")


def _batch(args: argparse.Namespace) -> int:
    from hydrofdi.analysis.batch import run_batch
    from hydrofdi.progress import ProgressBar

    options = {k: v for k, v in (("preset", args.preset), ("detector", args.detector)) if v}
    _remove_dead_partials(args.out_dir)
    bar = ProgressBar(sys.stderr, label="analysing", enabled=not args.quiet)
    database = None
    if args.rig_from:
        from hydrofdi.config import Settings

        settings = Settings.from_env()
        database = (args.db or settings.database_url, str(settings.data_dir))
    rows = run_batch(args.files, args.out_dir, scheduler=args.scheduler, workers=args.workers,
                     options=options, progress=bar.update, rig_from=args.rig_from, database=database)
    bar.close()
    failed = [r for r in rows if r["error"]]
    print(f"analysed {len(rows) - len(failed)} of {len(rows)} recordings; wrote {args.out_dir}/summary.csv")
    for row in failed:
        print(f"  failed: {row['file']}: {row['error']}")
    return 0


def _recover(args: argparse.Namespace) -> int:
    from hydrofdi.io.recover import recover

    report = recover(args.file, args.out)
    print(report.text())
    print(f"wrote {args.out} with a summary and footer: it opens in hydrofdi and in the mcap "
          "package's reader")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from hydrofdi.analysis.reproduce import reproduce

    return reproduce(args.out_dir, only=args.only, as_json=args.json, scenario_dir=_scenario_dir())


def _serve(args: argparse.Namespace) -> int:
    from hydrofdi.api.serve import run

    run(host=args.host, port=args.port)
    return 0


def _rig_command(args: argparse.Namespace) -> int:
    """``rigs``, ``history RIG``, ``health RIG``: the REST object with ``--json``, else a table."""
    from hydrofdi.rigs import reports

    answer: Any
    text: Callable[[Any], str]
    store = _open_rigs(args.db)
    try:
        if args.command_name == "rigs":
            answer, text = reports.rigs_report(store), reports.rigs_text
        elif args.command_name == "history":
            answer = reports.history_report(store, args.rig, reports.parse_time(args.since, "--since"),
                                            reports.parse_time(args.until, "--until"), args.page, args.per_page)
            text = reports.history_text
        else:
            answer = reports.health_reports(store, args.rig, args.parameter,
                                            reports.parse_time(args.since, "--since"), args.span_days)
            text = reports.health_text
    finally:
        store.close()
    print(orjson.dumps(answer).decode() if args.json else text(answer))
    return 0


def _add_rig_commands(sub: Any) -> None:
    db_help = "the rigs' database, sqlite:///FILE or postgresql://... (default: HYDROFDI_DATABASE_URL, else " \
              "hydrofdi.sqlite3 in HYDROFDI_DATA_DIR)"
    json_help = "print the REST object (GET /api/rigs...) as JSON"
    rigs = sub.add_parser("rigs", help="list the rigs the server knows: state, commissioning, last seen")
    his = sub.add_parser("history", help="a rig's fault episodes, events, analyses and commissionings")
    his.add_argument("rig")
    his.add_argument("--since", metavar="ISO8601", help="from this time (UTC when no zone)")
    his.add_argument("--until", metavar="ISO8601", help="up to this time")
    his.add_argument("--page", type=int, default=1, help="page, 1 is the newest (default 1)")
    his.add_argument("--per-page", type=int, default=100, help="items a page (default 100, at most 1000)")
    hea = sub.add_parser("health", help="a rig's health parameters: points, trend and forecast")
    hea.add_argument("rig")
    hea.add_argument("--parameter", help="one parameter: C_i, C_o, beta, f_d, p_s, SENSOR.gain, SENSOR.bias")
    hea.add_argument("--since", metavar="ISO8601", help="points from this time")
    hea.add_argument("--span-days", type=float, help="fit the trend over the last DAYS (default: all points)")
    for command in (rigs, his, hea):
        command.add_argument("--db", metavar="URL", help=db_help)
        command.add_argument("--json", action="store_true", help=json_help)
        command.set_defaults(func=_rig_command)


def _fault_help() -> str:
    from hydrofdi.model.faults import PLANT_FAULTS, SENSOR_FAULTS

    kinds = [f"{kind} ({meaning})" for kind, (_, _, meaning) in {**PLANT_FAULTS, **SENSOR_FAULTS}.items()]
    text = ("a fault, repeatable: VALUE from ONSET s (until END s, drifting in over RAMP s); "
            "KIND: " + "; ".join(kinds))
    return text.replace("%", "%%")  # argparse %-formats help ("a 30 % drop")


def build_parser() -> argparse.ArgumentParser:
    from hydrofdi.model.params import PRESETS
    from hydrofdi.monitor.detectors import DETECTORS

    presets = list(PRESETS)
    detectors = "; ".join(f"{name}: {spec.summary}" for name, spec in DETECTORS.items())
    parser = argparse.ArgumentParser(prog="hydrofdi", epilog=EPILOG,
                                     description="Fault detection for electro-hydraulic servo actuators.")
    sub = parser.add_subparsers(dest="command_name", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="simulate the valve-cylinder plant and write an MCAP recording")
    sim.add_argument("--preset", choices=presets, default=None,
                     help="parameter set: thesis-sim (thesis §8.1) or thesis-rig (§8.3); default thesis-sim")
    sim.add_argument("--scenario", help="a named scenario (see `hydrofdi scenarios`)")
    sim.add_argument("--duration", type=float, help="simulated time, s (default 2)")
    sim.add_argument("--rate", type=float, help="sample rate, Hz (preset default)")
    sim.add_argument("--command", help="step:AMP | square:AMP:PERIOD[:DUTY] | sine:AMP:FREQ | csv:PATH")
    sim.add_argument("--fault", action="append", default=[], metavar="KIND:VALUE@ONSET[-END][~RAMP]",
                     help=_fault_help())
    sim.add_argument("--no-noise", action="store_true", help="noise-free sensors")
    sim.add_argument("--seed", type=int, help="noise seed")
    sim.add_argument("--initial-position", type=float, metavar="M")
    sim.add_argument("--channels", help="recorded channels, e.g. u,x,p_a,p_b,p_s")
    sim.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter")
    sim.add_argument("--out", required=True, help="output .mcap")
    sim.set_defaults(func=_simulate)

    sub.add_parser("scenarios", help="list the named thesis scenarios").set_defaults(func=_scenarios)

    chk = sub.add_parser("observer-check", help="the stability condition of thesis §7.2-7.3")
    chk.add_argument("--preset", choices=presets, default="thesis-sim", help="parameter set to check")
    chk.set_defaults(func=_observer_check)

    ana = sub.add_parser("analyze", help="detect faults in an MCAP recording")
    ana.add_argument("file")
    ana.add_argument("--json", action="store_true", help="print one JSON object")
    ana.add_argument("--detector", choices=list(DETECTORS), help=detectors)
    ana.add_argument("--options", help='detector options as JSON, e.g. \'{"false_alarms_per_hour": 0.5}\'')
    ana.add_argument("--preset", choices=presets,
                     help="parameter set of the rig (default: the file's, else thesis-sim)")
    cal = ana.add_mutually_exclusive_group()
    cal.add_argument("--calibration-s", type=float, default=10.0,
                     help="fault-free seconds at the start (default 10)")
    cal.add_argument("--calibration", metavar="HEALTHY.mcap", help="calibrate on a healthy recording")
    ana.add_argument("--map", action="append", default=[], metavar="FIELD=TOPIC.PATH",
                     help="read FIELD (t, u, x, v, p_a, p_b, p_s) from another topic and JSON path, "
                          "e.g. --map x=/encoder/state.position; repeatable")
    ana.add_argument("--out", help="write results as /fdi/... MCAP topics")
    ana.add_argument("--csv", help="write results as CSV")
    ana.add_argument("--quiet", action="store_true", help="no progress bar")
    ana.add_argument("--rig", help="the rig it was recorded on: start from its baseline if commissioned, "
                                   "and record the analysis and its health in the rigs' database")
    _rig_time_and_db(ana)
    ana.set_defaults(func=_analyze)

    com = sub.add_parser("commission", help="learn a rig's healthy baseline from a recording and store it")
    com.add_argument("rig", help="the rig's id (its stream's id, or a name of your choice)")
    com.add_argument("file", metavar="HEALTHY.mcap", help="a healthy recording of the rig")
    com.add_argument("--preset", choices=presets, help="as for analyze")
    com.add_argument("--json", action="store_true", help="print one JSON object")
    _rig_time_and_db(com)
    com.set_defaults(func=_commission)

    bat = sub.add_parser("batch", help="analyse many recordings on a Dask cluster (local by default)")
    bat.add_argument("files", nargs="+", metavar="FILES_OR_DIRS", help=".mcap files or folders of them")
    bat.add_argument("--out-dir", required=True, metavar="DIR",
                     help="writes DIR/<name>.json, DIR/<name>.results.mcap and DIR/summary.csv")
    bat.add_argument("--scheduler", metavar="tcp://HOST:8786",
                     help="a running Dask scheduler (default: one local worker process per core)")
    bat.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    bat.add_argument("--detector", choices=list(DETECTORS), help="as for analyze")
    bat.add_argument("--preset", choices=presets, help="as for analyze")
    bat.add_argument("--quiet", action="store_true", help="no progress bar")
    bat.add_argument("--rig-from", metavar="PATTERN|metadata",
                     help="analyse each recording as its rig's (from its baseline, into its history): "
                     "the rig id is the group 'rig' (or the first group) of PATTERN in the file name, "
                     "or with 'metadata' the 'rig' key of its hydrofdi.rig metadata")
    bat.add_argument("--db", metavar="URL", help="with --rig-from, the rigs' database (default: "
                     "HYDROFDI_DATABASE_URL, else SQLite in HYDROFDI_DATA_DIR)")
    bat.set_defaults(func=_batch)

    rcv = sub.add_parser("recover", help="rewrite a recording whose writer never finished "
                         "(crash, kill -9) as a finished MCAP file")
    rcv.add_argument("file", metavar="IN.mcap", help="the unfinished recording (left unchanged)")
    rcv.add_argument("out", metavar="OUT.mcap", help="the recovered file: every complete chunk, "
                     "with a summary and footer")
    rcv.set_defaults(func=_recover)

    rep = sub.add_parser("reproduce", help="run every thesis scenario, write Fig. 8.x charts")
    rep.add_argument("--out-dir", default="reproduction")
    rep.add_argument("--only", action="append", help="scenario name (repeatable)")
    rep.add_argument("--json", action="store_true",
                     help="print {reading, rows} as JSON instead of the table (also written to table.json)")
    rep.set_defaults(func=_reproduce)

    _add_rig_commands(sub)

    srv = sub.add_parser("serve", help="start the web server (built-in simulated rig by default)")
    srv.add_argument("--host", default="127.0.0.1")
    srv.add_argument("--port", type=int, default=8000)
    srv.set_defaults(func=_serve)
    return parser


def _rig_time_and_db(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recorded-at", metavar="ISO8601",
                        help="when the recording was made (default: its first log time if a real date, else now)")
    parser.add_argument("--db", metavar="URL", help="the rigs' database (default: HYDROFDI_DATABASE_URL, "
                                                    "else the SQLite file in HYDROFDI_DATA_DIR)")


def main(argv: list[str] | None = None) -> int:
    """Run one command (``argv`` without the program name; sys.argv's when None)."""
    return _run(build_parser().parse_args(argv))


# Commands that leave nothing to release when they return (no server, child process or
# temporary directory; ``batch`` has closed its cluster, and multiprocessing's fork server
# ends when this process does): the installed command ends them with os._exit once their
# output is flushed. That skips the interpreter's teardown of numba's code generator,
# 0.25 s of every run, and of ``distributed``.
QUICK_EXIT_COMMANDS = frozenset({"analyze", "batch", "simulate", "scenarios", "observer-check", "rigs", "history",
                                 "health"})


def entry() -> None:
    """The installed ``hydrofdi`` command and ``python -m hydrofdi.cli``."""
    args = build_parser().parse_args()
    code = _run(args)
    if args.command_name not in QUICK_EXIT_COMMANDS:
        sys.exit(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):  # a reader gone (`| head`) or the stream closed
            pass
    os._exit(code)


def _run(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except HydroFDIError as error:
        print(f"hydrofdi {args.command_name}: {error}", file=sys.stderr)
        return 2
    except json.JSONDecodeError as error:
        print(f"hydrofdi {args.command_name}: --options is not valid JSON: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # e.g. `hydrofdi scenarios | head`
        sys.stderr.close()
        return 0
    except OSError as error:  # a disk full or a file gone while writing: say so, no traceback
        print(f"hydrofdi {args.command_name}: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    entry()
