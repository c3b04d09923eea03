"""What a real rig's instruments and logger report of the twin's true signals.

``bench/plant_twin.py`` returns, beside its own idealised samples, the signals
each sensor senses (``truth["sensed"]``: the true x, v, p_a, p_b, p_s with a
sensor fault's gain or bias applied, no noise). :func:`record` turns them into
a recording as a rig's transducers and data logger would make it:

1. **Transducer lag**: a first-order lag per channel (time constant
   ``lag_s``), integrated exactly at the twin's rate.
2. **Mains interference**: 50 Hz with its 3rd and 5th harmonics (amplitudes
   1, 1/3, 1/5 of ``mains``) on every analogue channel, picked up on the cable.
3. **Noise**: white (``white``) plus coloured noise (``coloured``): an AR(1)
   at the logger rate whose corner is ``coloured_corner_hz`` (1 Hz: flat
   below, falling as 1/f² above, a drift-like spectrum), each with its
   stated standard deviation.
4. **Sampling**: a logger at ``logger_hz`` whose instants jitter by a
   Gaussian ``jitter_s``, truncated at ±0.45 of a period so that its time
   stamps still increase (they are the instants it actually sampled, so they
   are irregular); no anti-alias filter, so mains folds into the band as
   real loggers without one fold it.
5. **Quantisation**: ``bits`` over each channel's span ``ranges``.

The command ``u`` is digital: it is read as the controller holds it
(zero-order hold), quantised to 16 bits over ±10 V.

Levels (:data:`RIG`), per channel, chosen at those of common industrial
transducers and loggers:

==========  =====================  ========  =================  ===========  ==========
channel     span (range)           bits      lag                white noise  coloured
==========  =====================  ========  =================  ===========  ==========
p_a, p_b    0-25 MPa (250 bar)     12        2 ms               20 kPa       10 kPa
p_s         0-25 MPa               12        2 ms               20 kPa       10 kPa
x           0-1 m stroke           16        1 ms               15 µm        10 µm
v           ±1 m/s                 12        3 ms               5 mm/s       2 mm/s
==========  =====================  ========  =================  ===========  ==========

Where the figures come from: industrial pressure transmitters state a
reference accuracy of 0.1-0.5 % of span (vendors' accuracy notes, e.g.
Pondus PT03 0.35 %, VEGABAR S 14 < 0.5 %): over a 25 MPa span, 0.1 % is
25 kPa, the size of the twin's noise; the drift-like part (temperature, zero
drift: < 0.15 %/10 K on the same sheets) is the coloured share. Hydraulic
test transducers respond in about a millisecond (process transmitters with
damping, such as SITRANS P320 at T63 ≈ 0.14 s, are not used on servo rigs);
2 ms stands for transducer plus its 4-20 mA or 0-10 V amplifier. A 12-bit
converter over 25 MPa steps 6.1 kPa, a 16-bit one over a 1 m stroke 15 µm
(magnetostrictive position sensors with analogue output). Mains pickup on an
unscreened 0-10 V run is of the order of millivolts: 2 mV of 10 V is
0.02 % of span, 5 kPa on 25 MPa. Loggers on a PC time their samples to
about 0.1-1 ms (USB frames are 1 ms); ``jitter_s`` = 0.3 ms.

    from instruments import RIG, record
    samples, truth = run_twin("thesis-sim", 30.0, seed=1, **HARDER)
    recorded = record(truth["sensed"], RIG, seed=1)      # 100 Hz, irregular t

:data:`RIG` is the full set at a 100 Hz logger; :func:`scaled` multiplies the
noise (``noise ×2``); ``replace(RIG, logger_hz=None)`` keeps the twin's rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

MAINS_HZ = 50.0
U_RANGE_V = 10.0


@dataclass(frozen=True)
class Instruments:
    """Transducers and logger of a rig (module docstring); per-channel values keyed by channel."""

    logger_hz: float | None = 100.0
    jitter_s: float = 0.3e-3
    lag_s: dict[str, float] = field(default_factory=lambda: {"x": 1e-3, "v": 3e-3, "p_a": 2e-3,
                                                             "p_b": 2e-3, "p_s": 2e-3})
    ranges: dict[str, tuple[float, float]] = field(default_factory=lambda: {
        "x": (0.0, 1.0), "v": (-1.0, 1.0), "p_a": (0.0, 25e6), "p_b": (0.0, 25e6), "p_s": (0.0, 25e6)})
    bits: dict[str, int] = field(default_factory=lambda: {"x": 16, "v": 12, "p_a": 12, "p_b": 12, "p_s": 12})
    mains: dict[str, float] = field(default_factory=lambda: {"x": 2e-4, "v": 2e-4, "p_a": 5e3,
                                                             "p_b": 5e3, "p_s": 5e3})
    white: dict[str, float] = field(default_factory=lambda: {"x": 15e-6, "v": 5e-3, "p_a": 2e4,
                                                             "p_b": 2e4, "p_s": 2e4})
    coloured: dict[str, float] = field(default_factory=lambda: {"x": 10e-6, "v": 2e-3, "p_a": 1e4,
                                                                "p_b": 1e4, "p_s": 1e4})
    coloured_corner_hz: float = 1.0


RIG = Instruments()


def scaled(instruments: Instruments, factor: float) -> Instruments:
    """The same instruments with their white and coloured noise ``factor`` times as large."""
    return replace(instruments, white={k: v * factor for k, v in instruments.white.items()},
                   coloured={k: v * factor for k, v in instruments.coloured.items()})


def lag(signal: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """First-order lag y' = (x − y)/τ, exact for x held over each step, started settled."""
    if tau_s <= 0:
        return signal.copy()
    a = np.exp(-dt_s / tau_s)
    out = np.empty_like(signal)
    y = signal[0]
    for k in range(len(signal)):
        y = a * y + (1 - a) * signal[k]
        out[k] = y
    return out


def ar1(n: int, sigma: float, pole: float, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) noise of standard deviation ``sigma`` and pole ``pole``."""
    e = rng.standard_normal(n) * sigma * np.sqrt(1 - pole ** 2)
    out = np.empty(n)
    y = rng.standard_normal() * sigma
    for k in range(n):
        y = pole * y + e[k]
        out[k] = y
    return out


def quantise(values: np.ndarray, span: tuple[float, float], bits: int) -> np.ndarray:
    """Round to the converter's step over ``span`` and clip to it."""
    low, high = span
    step = (high - low) / (2 ** bits - 1)
    return np.clip(low + step * np.round((values - low) / step), low, high)


def sample_times(t_s: np.ndarray, instruments: Instruments, rng: np.random.Generator) -> np.ndarray:
    """The logger's sampling instants inside the twin's time span (increasing)."""
    if instruments.logger_hz is None:
        nominal = t_s.copy()
    else:
        nominal = np.arange(t_s[0], t_s[-1], 1.0 / instruments.logger_hz)
    period = float(np.median(np.diff(nominal)))
    # a logger's time stamps increase: its jitter stays within ±0.45 of a period
    jitter = np.clip(rng.normal(0.0, instruments.jitter_s, len(nominal)), -0.45 * period, 0.45 * period)
    return np.clip(nominal + jitter, t_s[0], t_s[-1])


def record(sensed: dict[str, np.ndarray], instruments: Instruments = RIG, seed: int = 1) -> dict[str, np.ndarray]:
    """The recording the instruments make of ``sensed`` (the twin's ``truth["sensed"]``)."""
    rng = np.random.default_rng(seed + 7919)
    t = sensed["t"]
    dt = float(t[1] - t[0])
    at = sample_times(t, instruments, rng)
    held = np.searchsorted(t, at, side="right") - 1
    out = {"t": at, "u": quantise(sensed["u"][held], (-U_RANGE_V, U_RANGE_V), 16)}
    for name, signal in sensed.items():
        if name in ("t", "u"):
            continue
        lagged = lag(signal, dt, instruments.lag_s.get(name, 0.0))
        value = np.interp(at, t, lagged)
        amplitude = instruments.mains.get(name, 0.0)
        for harmonic in (1, 3, 5):
            phase = rng.uniform(0, 2 * np.pi)
            value += amplitude / harmonic * np.sin(2 * np.pi * MAINS_HZ * harmonic * at + phase)
        value += rng.normal(0.0, instruments.white.get(name, 0.0), len(at))
        pole = float(np.exp(-2 * np.pi * instruments.coloured_corner_hz * np.median(np.diff(at))))
        value += ar1(len(at), instruments.coloured.get(name, 0.0), pole, rng)
        out[name] = quantise(value, instruments.ranges[name], instruments.bits[name])
    return out
