"""The prior of a recording too short to calibrate on: a reference run as noisy as the recording.

A short recording cannot teach the monitor its healthy residuals, so the
detectors are calibrated on a simulated healthy run of the recording's preset
(:func:`hydrofdi.model.reference.reference_samples`). That run must be at
least as noisy as the recording: a noise-free prior against a noisy rig
alarms at once (8 s of the demo recorded without its noise parameters: a
FAULT at 0.7 s). :func:`sensor_noise` measures the noise of each recorded
channel from the recording itself, robustly: the median absolute second
difference, which a smooth signal sampled fast barely moves,

    σ ≈ median(|y[i+1] − 2 y[i] + y[i−1]|) / (0.6745 · √6),

(the second difference of white noise has variance 6σ²). An encoder's
quantisation shows up the same way (its error is about q/√12).
"""

from __future__ import annotations

import numpy as np

from hydrofdi.model.params import Params
from hydrofdi.model.reference import reference_samples

MAD_TO_SIGMA = 1.0 / 0.6745  # Gaussian: σ = MAD / 0.6745
SECOND_DIFFERENCE_GAIN = np.sqrt(6.0)  # std of y[i+1] − 2y[i] + y[i−1] for white y of unit std
# Which noise parameter of the model a recorded channel's noise sets.
NOISE_PARAMETERS = {"v": "noise_v_m_s", "x": "noise_x_m", "p_a": "noise_p_pa", "p_b": "noise_p_pa",
                    "p_s": "noise_p_pa", "u": "noise_u_v"}
MIN_SAMPLES = 20
# A σ below these is a smooth signal's curvature or float rounding, not sensor noise.
NEGLIGIBLE = {"v": 1e-6, "x": 1e-7, "p_a": 10.0, "p_b": 10.0, "p_s": 10.0, "u": 1e-6}
GRID_TOLERANCE = 1e-3  # steps within this share of a whole number of counts: an encoder grid


def encoder_resolution(x_m: np.ndarray) -> float:
    """The count of a quantised position signal (m), 0.0 if it does not look quantised.

    Example
    -------
    >>> round(encoder_resolution(np.round(np.linspace(0.3, 0.31, 400) / 6.6e-5) * 6.6e-5), 9)
    6.6e-05
    """
    steps = np.abs(np.diff(np.asarray(x_m, float)))
    steps = steps[steps > 0]
    if len(steps) < MIN_SAMPLES:
        return 0.0
    count = float(steps.min())
    counts = steps / count
    return count if np.all(np.abs(counts - np.round(counts)) < GRID_TOLERANCE * np.maximum(counts, 1)) else 0.0


def sensor_noise(samples: dict[str, np.ndarray]) -> dict[str, float]:
    """The white-noise σ of each recorded channel (SI units), as the module docstring says.

    Example
    -------
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(5000) / 1000.0
    >>> noisy = {"v": 0.1 * np.sin(2 * np.pi * t) + rng.normal(0.0, 0.002, 5000)}
    >>> round(sensor_noise(noisy)["v"], 4)
    0.002
    """
    out = {}
    for name, values in samples.items():
        if name in NOISE_PARAMETERS and len(values) >= MIN_SAMPLES:
            second = np.diff(np.asarray(values, float), 2)
            sigma = float(np.median(np.abs(second)) * MAD_TO_SIGMA / SECOND_DIFFERENCE_GAIN)
            if sigma > NEGLIGIBLE[name]:
                out[name] = sigma
    return out


def prior_params(params: Params, noise: dict[str, float]) -> Params:
    """``params`` with every sensor noise raised to at least what was measured."""
    raised: dict[str, float] = {}
    for channel, sigma in noise.items():
        name = NOISE_PARAMETERS[channel]
        raised[name] = max(raised.get(name, getattr(params, name)), sigma)
    return params.replace(**raised)


def _quantised(params: Params, head: dict[str, np.ndarray]) -> Params:
    if "x" not in head:
        return params
    return params.replace(encoder_resolution_m=max(params.encoder_resolution_m, encoder_resolution(head["x"])))


def prior_samples(params: Params, head: dict[str, np.ndarray], channels: tuple[str, ...],
                  duration_s: float) -> tuple[dict[str, np.ndarray], str]:
    """The reference run for a short recording whose first samples are ``head``, and a
    sentence for the warning that says how noisy it was made."""
    noise = sensor_noise(head)
    noisy = _quantised(prior_params(params, noise), head)
    described = ", ".join(f"{channel} {sigma:.3g}" for channel, sigma in sorted(noise.items()))
    if noisy.encoder_resolution_m > 0:
        described += f"{', ' if described else ''}encoder count {noisy.encoder_resolution_m:.3g} m"
    sentence = (f"with sensor noise at least the recording's own (measured, SI units: {described})"
                if described else "noise-free like the recording")
    return reference_samples(noisy, channels, duration_s), sentence
