"""The plant's balance equations in integral (windowed) form, linear in the parameters.

Over a window of samples t_0..t_N the equations of thesis §6.2 are integrated,
so that no signal is differentiated (measured pressures enter only through
their increments Δp, which telescope, and through sums over the window):

``F`` force balance, eq. 6.10:
    m Δv − Σ (A_a p_a − A_b p_b) dt = −f_d Σ v dt − F_0 Σ dt − F_c Σ sign(v) dt − k_x Σ x dt
    (F_0 a constant load, F_c Coulomb friction, k_x a load that grows with position, a
    spring or a lever arm: all learned, never assumed 0)
``A`` cap-side continuity, eq. 6.7:
    A_a Δx = k_a⁺ Φ_a⁺ + k_a⁻ Φ_a⁻ − C_i Σ (p_a − p_b) dt − b Σ V_a(x) Δp_a
``B`` rod-side continuity, eq. 6.8 (physical sign, see plant.py):
    A_b Δx = b Σ V_b(x) Δp_b − C_i Σ (p_a − p_b) dt + C_o Σ p_b dt + k_b⁺ Φ_b⁺ + k_b⁻ Φ_b⁻
``K`` kinematics, where both x and v are recorded:
    Σ v dt − Δx = c_g Σ v dt + c_b Σ dt  (healthy c ≈ 0)
``S`` supply level, where p_s is recorded:
    Σ p_s dt = p_s0 Σ dt

b = 1/β. Φ⁺/Φ⁻ are the orifice regressors of eqs. 6.1/6.2 per spool
direction, w x_sp √ΔP dt summed, with x_sp the spool position filtered from
u through eq. 6.9; their coefficients k (the discharge coefficient k_d per
side and direction) are learned in calibration, which absorbs a valve that is
asymmetric or not quite the model's. Each equation is ``y = φᵀθ``; a window
gives one row per equation.
"""

from __future__ import annotations

import math

import numpy as np
from hydrofdi.model.compiled import njit

from hydrofdi.model.filters import first_order
from hydrofdi.model.params import Params

EQUATIONS = ("F", "A", "B", "K", "S")
# Per equation, the names of θ's entries, in the order of φ's columns.
THETA_NAMES: dict[str, tuple[str, ...]] = {
    "F": ("f_d", "F_0", "F_c", "k_x"),
    "A": ("k_a+", "k_a-", "C_i", "b"),
    "B": ("b", "C_i", "C_o", "k_b+", "k_b-"),
    "K": ("c_g", "c_b"),
    "S": ("p_s0",),
}


def equations_for(channels: tuple[str, ...]) -> tuple[str, ...]:
    """The balances that the recorded ``channels`` close (u is always there).

    >>> equations_for(("u", "x", "p_a", "p_b", "p_s"))
    ('F', 'A', 'B', 'S')
    >>> equations_for(("u", "x"))
    ()
    """
    have = set(channels)
    eqs = []
    if {"p_a", "p_b"} <= have:
        eqs.append("F")
    if "x" in have or "v" in have:
        if "p_a" in have:
            eqs.append("A")
        if "p_b" in have:
            eqs.append("B")
    if {"x", "v"} <= have:
        eqs.append("K")
    if "p_s" in have:
        eqs.append("S")
    return tuple(eqs)


@njit(cache=True, error_model="numpy")
def _ssqrt(dp: float, dp_transition: float) -> float:
    """sign(ΔP)·√|ΔP|, regularised as the plant's (plant.signed_sqrt), √Pa."""
    return dp / math.sqrt(math.sqrt(dp * dp + dp_transition * dp_transition))


@njit(cache=True, error_model="numpy")
def _read(values, k, which, signal, gain, bias):
    """Sample k of signal ``which``, read as gain·s + bias if it is the perturbed ``signal``."""
    return values[k] * gain + bias if which == signal else values[k]


@njit(cache=True, error_model="numpy")
def _terms(k, x, v, vel, p_a, p_b, p_s, x_sp, has_pa, has_pb, c, out, signal, gain, bias, vel_gain):
    """The integrands of sample k: out = [force, sign(v), v, leak Δp, q_a⁺, q_a⁻, q_b⁺, q_b⁻, p_b, p_s, x]."""
    a_a, a_b, grad, p_r, dp_t = c[1], c[2], c[5], c[6], c[7]
    pa = _read(p_a, k, 2, signal, gain, bias)
    pb = _read(p_b, k, 3, signal, gain, bias)
    ps = _read(p_s, k, 4, signal, gain, bias)
    fwd = x_sp[k] >= 0.0
    opening = grad * x_sp[k]
    out[:] = 0.0
    out[0] = a_a * pa - a_b * pb
    speed = vel[k] * vel_gain
    out[1] = 0.0 if speed == 0.0 else math.copysign(1.0, speed)
    out[2] = _read(v, k, 1, signal, gain, bias)
    out[3] = pa - pb if (has_pa and has_pb) else 0.0
    if has_pa:
        s_a = _ssqrt(ps - pa, dp_t) if fwd else _ssqrt(pa - p_r, dp_t)
        out[4 if fwd else 5] = opening * s_a
    if has_pb:
        s_b = _ssqrt(pb - p_r, dp_t) if fwd else _ssqrt(ps - pb, dp_t)
        out[6 if fwd else 7] = opening * s_b
    out[8] = pb
    out[9] = ps
    out[10] = _read(x, k, 0, signal, gain, bias)


@njit(cache=True, error_model="numpy")
def _rows(t, x, v, vel, p_a, p_b, p_s, x_sp, n, has_x, has_v, has_pa, has_pb, c,
          signal=-1, gain=1.0, bias=0.0, vel_gain=1.0):
    """All five balances of every window; y (W, 5) and φ (W, 5, 5), unused entries 0.

    ``c`` = [m, A_a, A_b, V̄_a, V̄_b, w, p_r, Δp_t]. Trapezoid sums over each
    window's n steps (Σ V Δp with V at the step's middle); increments between its
    end samples. One signal (index into SIGNALS) may be read as ``gain·s + bias`` and the
    velocity estimate scaled by ``vel_gain`` (see ``_rows_variants``).
    """
    m, a_a, a_b, v_a0, v_b0 = c[0], c[1], c[2], c[3], c[4]
    w_count = (len(t) - 1) // n
    y = np.zeros((w_count, 5))
    phi = np.zeros((w_count, 5, 5))
    here = np.zeros(11)
    there = np.zeros(11)
    total = np.zeros(11)
    for w in range(w_count):
        lo, hi = w * n, (w + 1) * n
        total[:] = 0.0
        _terms(lo, x, v, vel, p_a, p_b, p_s, x_sp, has_pa, has_pb, c, here, signal, gain, bias, vel_gain)
        for k in range(lo, hi):
            _terms(k + 1, x, v, vel, p_a, p_b, p_s, x_sp, has_pa, has_pb, c, there, signal, gain, bias, vel_gain)
            dt = t[k + 1] - t[k]
            for j in range(11):
                total[j] += 0.5 * (here[j] + there[j]) * dt
            here[:] = there
            x_mid = 0.5 * (_read(x, k, 0, signal, gain, bias) + _read(x, k + 1, 0, signal, gain, bias))
            if has_pa:
                phi[w, 1, 3] -= (v_a0 + a_a * x_mid) * (_read(p_a, k + 1, 2, signal, gain, bias)
                                                        - _read(p_a, k, 2, signal, gain, bias))
            if has_pb:
                phi[w, 2, 0] += (v_b0 - a_b * x_mid) * (_read(p_b, k + 1, 3, signal, gain, bias)
                                                        - _read(p_b, k, 3, signal, gain, bias))
        span = t[hi] - t[lo]
        travel_v = total[2]
        dx = (_read(x, hi, 0, signal, gain, bias) - _read(x, lo, 0, signal, gain, bias)) if has_x else travel_v
        y[w, 0] = m * vel_gain * (vel[hi] - vel[lo]) - total[0]
        phi[w, 0, 0] = -(travel_v if has_v else dx)
        phi[w, 0, 1] = -span
        phi[w, 0, 2] = -total[1]
        phi[w, 0, 3] = -total[10]
        y[w, 1] = a_a * dx
        phi[w, 1, 0] = total[4]
        phi[w, 1, 1] = total[5]
        phi[w, 1, 2] = -total[3]
        y[w, 2] = a_b * dx
        phi[w, 2, 1] = -total[3]
        phi[w, 2, 2] = total[8]
        phi[w, 2, 3] = total[6]
        phi[w, 2, 4] = total[7]
        y[w, 3] = travel_v - dx
        phi[w, 3, 0] = travel_v
        phi[w, 3, 1] = span
        y[w, 4] = total[9]
        phi[w, 4, 0] = span
    return y, phi


# Signals a variant of window_rows_variants may perturb, by index.
SIGNALS = ("x", "v", "p_a", "p_b", "p_s")


@njit(cache=True, error_model="numpy")
def _rows_variants(t, x, v, vel, p_a, p_b, p_s, x_sp, n, has_x, has_v, has_pa, has_pb, c,
                   signal, gain, bias, scale_vel):
    """_rows for the unperturbed signals and for each variant i: signal ``signal[i]``
    (index into SIGNALS, −1 for none) read as ``gain[i]·s + bias[i]``; ``scale_vel[i]``
    scales the velocity estimate too (a position gain where v is fitted from x)."""
    count = len(signal)
    w_count = (len(t) - 1) // n
    ys = np.zeros((count, w_count, 5))
    phis = np.zeros((count, w_count, 5, 5))
    for i in range(count):
        y, phi = _rows(t, x, v, vel, p_a, p_b, p_s, x_sp, n, has_x, has_v, has_pa, has_pb, c,
                       signal[i], gain[i], bias[i], gain[i] if scale_vel[i] else 1.0)
        ys[i] = y
        phis[i] = phi
    return ys, phis


def window_rows_variants(s: dict[str, np.ndarray], x_sp: np.ndarray, v: np.ndarray, params: Params,
                         n: int, signal: np.ndarray, gain: np.ndarray, bias: np.ndarray,
                         scale_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y (variants, W, 5) and φ (variants, W, 5, 5) of all five balances (EQUATIONS order,
    θ columns in THETA_NAMES order, unused entries 0), for consecutive windows of ``n``
    sample steps, once per variant of the signals (see ``_rows_variants``; variant 0 is
    usually the signals as they are).

    ``s`` holds time ``t`` (s) and the recorded channels (x m, v m/s, p_* Pa), all of
    length ``W·n + 1`` (windows share their end samples); ``x_sp`` (m) is the filtered
    spool position and ``v`` (m/s) the velocity (measured or fitted) at the same samples.
    Without p_s the nominal supply pressure stands in; without x, the integrated velocity.
    """
    p = params
    t = np.ascontiguousarray(s["t"], float)
    zeros = np.zeros(len(t))
    x = s.get("x")
    if x is None:
        x = p.initial_position_m + np.concatenate(([0.0], np.cumsum(v[:-1] * np.diff(t))))
    p_s = s["p_s"] if "p_s" in s else np.full(len(t), p.supply_pressure_pa)
    c = np.array([p.mass_kg, p.area_a_m2, p.area_b_m2, p.dead_volume_a_m3, p.dead_volume_b_m3,
                  p.orifice_gradient_m, p.return_pressure_pa, p.orifice_transition_pa])
    return _rows_variants(t, np.asarray(x, float), np.asarray(s.get("v", zeros), float), np.asarray(v, float),
                          np.asarray(s.get("p_a", zeros), float), np.asarray(s.get("p_b", zeros), float),
                          np.asarray(p_s, float), np.asarray(x_sp, float), n, "x" in s, "v" in s,
                          "p_a" in s, "p_b" in s, c, np.asarray(signal, np.int64),
                          np.asarray(gain, float), np.asarray(bias, float), np.asarray(scale_vel, np.bool_))


def window_rows(s: dict[str, np.ndarray], x_sp: np.ndarray, v: np.ndarray, params: Params,
                n: int, equations: tuple[str, ...]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Rows ``(y, φ)`` of each of ``equations`` for the signals as they are: ``y`` of shape
    (W,) and ``φ`` of shape (W, len(THETA_NAMES[eq])) (see :func:`window_rows_variants`)."""
    y, phi = window_rows_variants(s, x_sp, v, params, n, np.array([-1]), np.ones(1), np.zeros(1),
                                  np.zeros(1, bool))
    return {e: (y[0][:, EQUATIONS.index(e)], phi[0][:, EQUATIONS.index(e), :len(THETA_NAMES[e])])
            for e in equations}


def spool_positions(u_v: np.ndarray, params: Params, x_sp0: float) -> np.ndarray:
    """Spool position x_sp (m) at each sample: eq. 6.9, τ ẋ_sp = k_sp u − x_sp, held u.

    Exact discretisation of the first-order lag at the nominal sample period.
    ``x_sp0`` is the spool at the first sample; the command of sample k acts
    until sample k+1.

    >>> p = Params(sample_rate_hz=1000.0, spool_time_constant_s=0.033, spool_gain_m_v=0.00161)
    >>> float(spool_positions(np.ones(400), p, 0.0)[-1]) / 0.00161 > 0.99
    True
    """
    a = float(np.exp(-params.sample_period_s / params.spool_time_constant_s))
    drive = (1 - a) * params.spool_gain_m_v * u_v[:-1]
    rest = first_order(drive, 1.0, a, x_sp0)
    return np.concatenate(([x_sp0], rest))
