"""A second, independent implementation of the valve-cylinder plant, under closed-loop control.

Written apart from ``hydrofdi.model`` (its own integrator, its own orifice
law and spool model), so that the diagnosis study and its tests judge the
monitor on data its own model did not make. It adds what a real rig has and
the monitor's model lacks: parameters off the nominal (friction +6 %, bulk
modulus −5 % by default), a valve whose two metering edges differ, Coulomb
friction, a constant external load (optionally one growing with position, or one that sways
slowly in time: an unknown load), pump ripple, sensor noise (v 5 mm/s,
pressures 20 kPa) and a 0.066 mm encoder; a P controller on the *measured*
position tracks a random multi-sine reference inside the stroke.

    from plant_twin import run_twin   # with bench/ on sys.path, as eval_detection.py and the tests do
    samples, truth = run_twin("thesis-sim", 30.0, seed=1,
                              fault={"fault": "cross-port-leak", "value": 1.7e-12, "onset_s": 15.0})

Faults: ``{"fault": KIND, "value": V, "onset_s": T}`` with KIND a plant class
(``supply-pressure``, ``bulk-modulus``, ``friction``: V a factor;
``cross-port-leak``, ``external-leak``: V in m³/(s·Pa)) or a sensor class
with ``"sensor"`` (v, x, p_a, p_b, p_s) and ``"parameter"`` (gain: V a
factor, bias: V in the sensor's SI unit). ``truth`` gives the faulty value
in the diagnosis's terms (the faulty parameter itself). An *intermittent*
fault adds ``"on_s"`` and ``"off_s"`` (it acts ``on_s`` of every
``on_s + off_s`` from its onset); a list of faults acts at once, where the
first acts (``truth`` is the first's, ``truth["others"]`` the rest's).
``truth["sensed"]`` holds what each sensor senses (the fault applied, no noise):
``bench/instruments.py`` turns it into a real rig's recording.

Options beyond the default twin: :data:`HARDER` (``run_twin(..., **HARDER)``:
Coulomb friction ×5, a spring and a slowly swaying force, a spool 1.5 times
slower than the model's, valve asymmetry 10 %, dead volumes ×1.5, pump ripple
2 % at 4 Hz); ``controller="pi-ff"`` (PI with velocity feed-forward of the
reference, anti-wind-up, :data:`CONTROLLERS`); ``dead_band_v`` (the valve opens
only beyond it: an overlapped spool); ``noise_factor``; ``load_steps``
(``((t_s, delta_n), ...)``: extra external force from each t_s on);
``duty_change_s`` (from then on, blended over 2 s, a faster motion of half
the depth); ``change`` (one operating change from its ``onset_s`` on: a load
step or ramp, a spring engaged, more sensor noise, another amplitude or
frequency of motion; :func:`_operating_change`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hydrofdi.model.params import preset

MISMATCH = {"friction": 1.06, "bulk_modulus": 0.95}
SUBSTEPS = 8


@njit(cache=True)
def _flow(coefficient, opening, dp):
    """Orifice flow with a laminar core below 5 kPa (not the monitor's regularisation)."""
    core = 5e3
    if abs(dp) < core:
        return coefficient * opening * dp / math.sqrt(core)
    return coefficient * opening * math.copysign(math.sqrt(abs(dp)), dp)


@njit(cache=True)
def _rates(state, u, c):
    x, v, p_a, p_b, x_sp = state[0], state[1], state[2], state[3], state[4]
    (p_s, p_r, f_v, f_c, load, beta, a_a, a_b, v_a0, v_b0, mass, tau, k_sp, kd_pa, kd_bt,
     kd_pb, kd_at, w, c_i, c_o, spring) = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9],
                                            c[10], c[11], c[12], c[13], c[14], c[15], c[16], c[17],
                                            c[18], c[19], c[20])
    if x_sp >= 0:
        q_in_a = _flow(kd_pa, w * x_sp, p_s - p_a)
        q_out_b = _flow(kd_bt, w * x_sp, p_b - p_r)
    else:
        q_in_a = -_flow(kd_at, -w * x_sp, p_a - p_r)
        q_out_b = -_flow(kd_pb, -w * x_sp, p_s - p_b)
    leak = c_i * (p_a - p_b)
    friction = f_v * v + f_c * math.tanh(v / 1e-3)
    out = np.empty(5)
    out[0] = v
    out[1] = (a_a * p_a - a_b * p_b - friction - load - spring * x) / mass
    out[2] = beta / (v_a0 + a_a * x) * (q_in_a - leak - a_a * v)
    out[3] = beta / (v_b0 - a_b * x) * (a_b * v + leak - c_o * p_b - q_out_b)
    out[4] = (k_sp * u - x_sp) / tau
    return out


@njit(cache=True)
def _simulate(n, dt, x0, p0a, p0b, ref, control, c_healthy, c_faulty, active, sensor_mask, gains,
              biases, noise, encoder, ripple, ripple_hz, sway_n, sway_hz, extra, dead_band_v, seed):
    np.random.seed(seed)
    out = np.empty((n, 12))  # t, u, x, v, p_a, p_b, p_s (measured), x, v, p_a, p_b, p_s (sensed, no noise)
    state = np.array([x0, 0.0, p0a, p0b, 0.0])
    h = dt / SUBSTEPS
    u = 0.0
    kp, ki, kff = control[0], control[1], control[2]
    integral = 0.0
    for k in range(n):
        c = c_faulty if active[k] else c_healthy
        t = k * dt
        supply = c[0] * (1.0 + ripple * math.sin(2 * math.pi * ripple_hz * t))
        cc = c.copy()
        cc[0] = supply
        cc[4] = c[4] + sway_n * math.sin(2 * math.pi * sway_hz * t) + extra[k, 0]
        cc[20] = c[20] + extra[k, 1]
        true = np.array([state[0], state[1], state[2], state[3], supply])
        meas = np.empty(5)
        for j in range(5):
            value = true[j]
            if active[k] and sensor_mask[j]:
                value = value * gains[j] + biases[j]
            out[k, 7 + j] = value
            meas[j] = value + noise[j] * extra[k, 2] * np.random.randn()
        if encoder > 0:
            meas[0] = encoder * math.floor(meas[0] / encoder + 0.5)
        out[k, 0] = t
        out[k, 2:7] = meas[:5]
        error = ref[k] - meas[0]
        feed_forward = kff * (ref[min(k + 1, n - 1)] - ref[k]) / dt
        u = kp * error + ki * integral + feed_forward
        if abs(u) < 10.0:  # no wind-up while saturated
            integral += error * dt
        u = max(-10.0, min(10.0, u))
        out[k, 1] = u
        if abs(u) <= dead_band_v:  # the valve's overlap: no opening below the dead band
            u = 0.0
        else:
            u = u - math.copysign(dead_band_v, u)
        for _ in range(SUBSTEPS):  # classical RK4
            k1 = _rates(state, u, cc)
            k2 = _rates(state + 0.5 * h * k1, u, cc)
            k3 = _rates(state + 0.5 * h * k2, u, cc)
            k4 = _rates(state + h * k3, u, cc)
            state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def _constants(p, mismatch, asymmetry, coulomb_n, load_n, spring_n_m, spool_factor=1.05,
               dead_volume_factor=1.0):
    kd = p.discharge_coefficient
    return np.array([
        p.supply_pressure_pa, p.return_pressure_pa, p.viscous_friction_n_s_m * mismatch["friction"],
        coulomb_n, load_n, p.bulk_modulus_pa * mismatch["bulk_modulus"], p.area_a_m2, p.area_b_m2,
        p.dead_volume_a_m3 * dead_volume_factor, p.dead_volume_b_m3 * dead_volume_factor, p.mass_kg,
        p.spool_time_constant_s * spool_factor,
        p.spool_gain_m_v, kd * (1 + asymmetry), kd * (1 - asymmetry), kd * (1 + asymmetry / 2), kd,
        p.orifice_gradient_m, 0.0, 0.0, spring_n_m])


PLANT_INDEX = {"supply-pressure": 0, "friction": 2, "bulk-modulus": 5, "cross-port-leak": 18,
               "external-leak": 19}
SENSOR_INDEX = {"x": 0, "v": 1, "p_a": 2, "p_b": 3, "p_s": 4}


# The harder plant: further from the monitor's model than the default twin (module docstring).
HARDER = {"coulomb_n": 150.0, "spring_n_m": 1000.0, "sway_n": 300.0, "sway_hz": 0.02, "spool_factor": 1.5,
          "asymmetry": 0.1, "dead_volume_factor": 1.5, "ripple": 0.02, "ripple_hz": 4.0}
# Controllers: (kp V/m, ki V/(m·s), kff V/(m/s)) per preset; "p" is the twin's own.
CONTROLLERS = {"p": {"thesis-sim": (4.0, 0.0, 0.0), "thesis-rig": (3.0, 0.0, 0.0)},
               "pi-ff": {"thesis-sim": (3.0, 1.5, 2.0), "thesis-rig": (2.5, 1.0, 2.5)}}


def reference(duration_s: float, rate_hz: float, rng: np.random.Generator, stroke_m: float,
              band_hz: tuple[float, float] = (0.05, 0.4), depth: float = 0.3) -> np.ndarray:
    """A random multi-sine position reference inside the middle of the stroke, m."""
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    freqs = rng.uniform(band_hz[0], band_hz[1], 3)
    phases = rng.uniform(0, 2 * np.pi, 3)
    amps = rng.uniform(0.3, 1.0, 3)
    wave = sum(a * np.sin(2 * np.pi * f * t + ph) for a, f, ph in zip(amps, freqs, phases))
    return stroke_m * (0.5 + depth * wave / amps.sum())


def _duty_changed(ref: np.ndarray, rate_hz: float, rng: np.random.Generator, stroke_m: float,
                  change_s: float) -> np.ndarray:
    """``ref`` until ``change_s``, then (blended over 2 s) a faster motion of half the depth."""
    other = reference(len(ref) / rate_hz, rate_hz, rng, stroke_m, band_hz=(0.2, 0.8), depth=0.15)
    t = np.arange(len(ref)) / rate_hz
    blend = np.clip((t - change_s) / 2.0, 0.0, 1.0)
    return (1 - blend) * ref + blend * other


def _load_profile(extra: np.ndarray, rate_hz: float, load_steps: tuple[tuple[float, float], ...]) -> None:
    """Add the steps of external force, N, to ``extra[:, 0]``: each (t_s, delta_n) adds delta_n
    from t_s on."""
    for t_s, delta_n in load_steps:
        extra[int(round(t_s * rate_hz)):, 0] += delta_n


def _operating_change(change: dict | None, n: int, rate: float, stroke_m: float, ref: np.ndarray,
                      rng: np.random.Generator) -> np.ndarray:
    """Per sample: the extra external load (N), the extra spring rate (N/m) and the noise factor
    of an operating change from ``change["onset_s"]`` on, with any of the keys ``load_n`` (a
    step), ``ramp_n_s`` (a force growing at this rate), ``spring_n_m`` (a spring about mid-
    stroke engaged), ``noise`` (a factor on the sensor noise) and ``amplitude``,
    ``frequency`` (another multi-sine from then on, its swing about mid-stroke and its speed
    scaled by these factors, blended in over 2 s: another duty cycle; ``ref`` is changed in
    place)."""
    extra = np.zeros((n, 3))
    extra[:, 2] = 1.0
    if not change:
        return extra
    k0 = min(n, int(round(change["onset_s"] * rate)))
    after = np.arange(n - k0) / rate
    extra[k0:, 0] = change.get("load_n", 0.0) + change.get("ramp_n_s", 0.0) * after
    spring = change.get("spring_n_m", 0.0)
    extra[k0:, 0] -= spring * 0.5 * stroke_m  # no force at mid-stroke
    extra[k0:, 1] = spring
    extra[k0:, 2] = change.get("noise", 1.0)
    if "amplitude" in change or "frequency" in change:
        fresh = reference(after[-1] * change.get("frequency", 1.0) + 1.0 / rate, rate, rng, stroke_m)
        speed = change.get("frequency", 1.0)
        wave = np.interp(after * speed, np.arange(len(fresh)) / rate, fresh) - 0.5 * stroke_m
        fade = np.clip(after / 2.0, 0.0, 1.0)  # over 2 s from the old motion to the new
        ref[k0:] = (1 - fade) * ref[k0:] + fade * (0.5 * stroke_m + change.get("amplitude", 1.0) * wave)
    return extra


def _active(n: int, rate_hz: float, fault: dict) -> np.ndarray:
    """Samples where the fault acts: from its onset on, or, with ``on_s`` and ``off_s``, in
    bursts of ``on_s`` every ``on_s + off_s`` (an intermittent fault)."""
    t = np.arange(n) / rate_hz - fault["onset_s"]
    if "on_s" in fault:
        return (t >= 0) & (np.mod(t, fault["on_s"] + fault["off_s"]) < fault["on_s"])
    return t >= -0.5 / rate_hz


def _apply(fault: dict, healthy: np.ndarray, faulty: np.ndarray, mask, gains, biases) -> dict:
    """Put one fault into the faulty constants or the sensor arrays; its truth."""
    kind, value = fault["fault"], float(fault["value"])
    if kind in PLANT_INDEX:
        i = PLANT_INDEX[kind]
        faulty[i] = value if kind.endswith("leak") else healthy[i] * value
        return {"fault": kind, "sensor": None, "value": faulty[i], "onset_s": fault["onset_s"]}
    j = SENSOR_INDEX[fault["sensor"]]
    mask[j] = True
    if fault["parameter"] == "gain":
        gains[j] = value
    else:
        biases[j] = value
    return {"fault": kind, "sensor": fault["sensor"], "parameter": fault["parameter"], "value": value,
            "onset_s": fault["onset_s"]}


def run_twin(preset_name: str, duration_s: float, seed: int = 1, fault: dict | list[dict] | None = None,
             channels: tuple[str, ...] | None = None, mismatch: dict | None = None,
             asymmetry: float = 0.03, coulomb_n: float = 30.0, load_n: float = 200.0,
             ripple: float = 0.005, ripple_hz: float = 37.0,
             spring_n_m: float = 0.0, sway_n: float = 0.0,
             sway_hz: float = 0.05, spool_factor: float = 1.05, dead_volume_factor: float = 1.0,
             controller: str = "p", dead_band_v: float = 0.0, noise_factor: float = 1.0,
             load_steps: tuple[tuple[float, float], ...] = (),
             duty_change_s: float | None = None,
             change: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """Samples (t, u and the recorded channels) and the truth of the fault (see module docstring);
    ``fault`` may be a list of faults (the truth of the first, its ``others`` the rest), and
    ``change`` an operating change that is no fault (:func:`_operating_change`)."""
    p = preset(preset_name)
    rate = p.sample_rate_hz
    channels = channels or (("u", "x", "v", "p_a", "p_b", "p_s") if preset_name == "thesis-sim"
                            else ("u", "x", "p_a", "p_b", "p_s"))
    mismatch = {**MISMATCH, **(mismatch or {})}
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate))
    ref = reference(duration_s, rate, rng, p.stroke_m)
    extra = _operating_change(change, n, rate, p.stroke_m, ref, rng)
    _load_profile(extra, rate, load_steps)
    if duty_change_s is not None:
        ref = _duty_changed(ref, rate, rng, p.stroke_m, duty_change_s)
    healthy = _constants(p, mismatch, asymmetry, coulomb_n, load_n, spring_n_m, spool_factor,
                         dead_volume_factor)
    faulty = healthy.copy()
    mask, gains, biases = np.zeros(5, np.bool_), np.ones(5), np.zeros(5)
    faults = [] if not fault else [fault] if isinstance(fault, dict) else list(fault)
    active = np.zeros(n, np.bool_)
    truths = [_apply(f, healthy, faulty, mask, gains, biases) for f in faults]
    for f in faults[:1]:  # every fault of a list acts where the first does
        active = _active(n, rate, f)
    truth = {**truths[0], "others": truths[1:]} if truths else {"fault": None}
    noise = np.array([0.0, 5e-3, 2e4, 2e4, 2e4]) * noise_factor
    encoder = 0.066e-3
    x0 = float(ref[0])
    p_mid = 0.5 * p.supply_pressure_pa
    control = np.array(CONTROLLERS[controller][preset_name])
    out = _simulate(n, 1.0 / rate, x0, p_mid, p_mid * p.area_a_m2 / p.area_b_m2 * 0.9, ref, control,
                    healthy, faulty, active, mask, gains, biases, noise, encoder, ripple, ripple_hz,
                    sway_n, sway_hz, extra, dead_band_v, seed)
    columns = {"t": 0, "u": 1, "x": 2, "v": 3, "p_a": 4, "p_b": 5, "p_s": 6}
    samples = {k: out[:, columns[k]].copy() for k in ("t", *channels)}
    truth["healthy"] = {"friction": healthy[2], "bulk-modulus": healthy[5], "supply-pressure": healthy[0]}
    truth["sensed"] = {"t": out[:, 0].copy(), "u": out[:, 1].copy(),
                       **{k: out[:, 7 + j].copy() for k, j in SENSOR_INDEX.items() if k in channels}}
    return samples, truth
