"""Time the detectors' array paths on a 600 000-sample residual (a long recording).

Run: ``python bench/bench_detect.py``. Prints the best of 5 runs per detector,
the prewhitening filter and a calibration, in milliseconds.
"""

from __future__ import annotations

import time

import numpy as np

from hydrofdi.detect import Cusum, ThesisSPRT, VarianceCusum, WaldSPRT, calibrate

CLASSES = {cls.name: cls for cls in (ThesisSPRT, WaldSPRT, Cusum, VarianceCusum)}


def best_ms(fn, repeat: int = 5) -> float:
    fn()  # compile or load the numba cache
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def main() -> None:
    x = np.random.default_rng(0).standard_normal(600_000)
    for name in CLASSES:
        d = CLASSES[name]()
        print(f"{name:16s} run      {best_ms(lambda d=d: d.run(x)):7.2f} ms")
        t0 = time.perf_counter()
        for v in x[:20_000]:
            d.update(v)
        per = (time.perf_counter() - t0) / 20_000 * 1e6
        print(f"{name:16s} update   {per:7.2f} us/sample")
    c = calibrate(x, 1000.0, sigma_floor=1e-9)
    pw = c.prewhitener()
    print(f"{'prewhitener':16s} run      {best_ms(lambda: pw.run(x)):7.2f} ms (AR({c.order}))")
    print(f"{'calibrate':16s}          {best_ms(lambda: calibrate(x, 1000.0, 1e-9), 2):7.2f} ms")


if __name__ == "__main__":
    main()
