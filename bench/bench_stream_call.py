"""What one live stream's tick costs, all of it in one process: the CPU of a played stream.

Run: ``python bench/bench_stream_call.py [--samples 250]``. Plays the demo
scenario (60 s at 1 kHz) through the path of a stream whose monitor runs in a
monitor process, without the pipes: the server's validation of each batch
(``Intake.accept``), the request pickled and unpickled as it crosses, the
host's work (``monitor_hosts._process``: the monitor and the viewers' JSON),
and the reply pickled and unpickled. Prints the CPU per second of stream
time after the calibration (15 s), fed ``--samples`` samples a call (250: a
played stream's tick when 100 play).

``PYTHONPATH=<other checkout>/server`` (and its own ``NUMBA_CACHE_DIR``) runs
the code of another checkout: compare the two in one sitting, alternating,
as the machine's load changes CPU times by half.
"""

from __future__ import annotations

import argparse
import pickle
import time
from multiprocessing.reduction import ForkingPickler

import hydrofdi.live.monitor_hosts as hosts
from hydrofdi.live.sources.simulation import simulate_scenario
from hydrofdi.model.scenarios import load_scenario
from hydrofdi.monitor.contract import Intake, PhysicalLimits
from hydrofdi.monitor.monitor import Monitor

CALIBRATED_S = 15.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=250, help="samples a call")
    args = parser.parse_args()
    scenario = load_scenario("demo")
    samples = simulate_scenario(scenario)
    rate = scenario.params.sample_rate_hz
    monitors = {1: Monitor(scenario.params)}
    intake = Intake(PhysicalLimits.for_params(scenario.params))
    blocks = hasattr(hosts, "_block")  # this checkout: the samples cross as one block

    def call(i: int) -> None:
        kept, counts = intake.accept({k: v[i:i + args.samples] for k, v in samples.items()})
        request = (*hosts._block(kept), counts, False) if blocks else (kept, counts)
        reply = hosts._process(monitors, 1, *pickle.loads(ForkingPickler.dumps(request)))
        pickle.loads(ForkingPickler.dumps(reply))

    start = int(CALIBRATED_S * rate)
    for i in range(0, start, args.samples):
        call(i)
    cpu = time.process_time()
    for i in range(start, len(samples["t"]), args.samples):
        call(i)
    cpu = time.process_time() - cpu
    stream_s = (len(samples["t"]) - start) / rate
    print(f"{args.samples} samples a call: {1e3 * cpu / stream_s:.2f} ms CPU per stream-second")


if __name__ == "__main__":
    main()
