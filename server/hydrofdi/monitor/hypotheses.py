"""The fault hypotheses of the diagnosis and how each one moves the balance residuals.

A balance residual is r = y − φᵀθ₀ per window and equation
(:mod:`hydrofdi.model.balances`), θ₀ learned on healthy data. A fault of
size δ moves it by about J·δ, its *signature* (thesis §4.3: structured,
directional residuals; the fault code is the direction):

* a plant parameter that θ holds (C_i, C_o, b = 1/β, f_d): J is its column
  of φ in each equation that holds it (the measured signals obey the faulty
  plant);
* the supply pressure: where p_s is recorded only its level moves (the flows
  are computed from the measured, faulty p_s); otherwise the orifice flows
  computed with the nominal p_s miss it, J = ∂(φᵀθ₀)/∂p_s;
* a sensor fault (gain or bias on v, x, p_a, p_b, p_s): the residual of the
  measured signals minus that of the true ones, J = ∂r/∂(reading), by a
  finite difference. A position offset moves no increment: it shows only in
  the window where it appears (an impulse: Δx jumps while ∫v does not);
* a change of the external load F_0 (no fault: an operating condition, ``LOAD``): its
  column of φ, in the force balance only. A load moves the chamber pressures truly, so
  the continuities stay closed; a pressure-sensor bias moves the force balance the same
  way but also opens the continuities (the orifice flows computed from the biased reading
  disagree with Δx). The diagnosis judges every fault with the load accounted for
  (:mod:`hydrofdi.monitor.findings`), and :mod:`hydrofdi.monitor.operating` reports it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrofdi.model.balances import (
    EQUATIONS,
    SIGNALS,
    THETA_NAMES,
    window_rows_variants,
)
from hydrofdi.model.params import Params

SENSOR_CHANNELS = ("v", "x", "p_a", "p_b", "p_s")
# Finite-difference steps of the sensor signatures, in the reading's unit (gains: no unit).
BIAS_STEPS = {"v": 1e-3, "x": 1e-4, "p_a": 1e3, "p_b": 1e3, "p_s": 1e3}
GAIN_STEP = 1e-3
SUPPLY_STEP_PA = 1e4


@dataclass(frozen=True)
class Hypothesis:
    """One fault class: ``fault`` as the diagnosis names it, the ``sensor`` it sits on (or
    None), the ``parameter`` whose change δ is estimated, and whether it is an ``impulse``
    (it shows in one window only)."""

    fault: str
    sensor: str | None
    parameter: str
    impulse: bool = False

    @property
    def key(self) -> str:
        return f"{self.fault}/{self.sensor}/{self.parameter}" if self.sensor else self.fault


LOAD = "external-load"  # the hypothesis of a load change: an operating condition, not a fault


def hypotheses_for(channels: tuple[str, ...], equations: tuple[str, ...]) -> list[Hypothesis]:
    """Every hypothesis the recorded channels and their balances can speak to (the last, where
    the force balance is closed, the load change ``LOAD``)."""
    out = [Hypothesis("supply-pressure", None, "p_s")]
    if {"A", "B"} & set(equations):
        out += [Hypothesis("cross-port-leak", None, "C_i"), Hypothesis("bulk-modulus", None, "beta")]
    if "B" in equations:
        out.append(Hypothesis("external-leak", None, "C_o"))
    if "F" in equations:
        out.append(Hypothesis("friction", None, "f_d"))
    for sensor in SENSOR_CHANNELS:
        if sensor in channels:
            fault = {"v": "velocity-sensor", "x": "position-sensor"}.get(sensor, "pressure-sensor")
            out += [Hypothesis(fault, sensor, "gain"), Hypothesis(fault, sensor, "bias", sensor == "x")]
    if "F" in equations:
        out.append(Hypothesis(LOAD, None, "F_0"))
    return out


def load_index(hypotheses: list[Hypothesis]) -> int | None:
    """Where the load change ``LOAD`` is in ``hypotheses`` (None: the force balance is not closed)."""
    return next((k for k, h in enumerate(hypotheses) if h.fault == LOAD), None)


def accounted(a: np.ndarray, gram: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Σ J̃ᵀr̃ and Σ J̃ᵀJ̃ of every hypothesis once hypothesis ``k``'s best fit is taken out
    (the Schur complement: what is left of each signature orthogonal to k's, and of the
    residual): the evidence for a second cause beside the first. Row and column k become 0.

    >>> a, g = accounted(np.array([2.0, 1.0]), np.array([[1.0, 0.5], [0.5, 1.0]]), 0)
    >>> a.tolist(), g.tolist()
    ([0.0, 0.0], [[0.0, 0.0], [0.0, 0.75]])
    """
    if gram[k, k] <= 0:
        return a, gram
    column = gram[:, k] / gram[k, k]
    a_left = a - column * a[k]
    gram_left = gram - np.outer(column, gram[k])
    a_left[k] = 0.0
    gram_left[k] = 0.0
    gram_left[:, k] = 0.0
    return a_left, gram_left


def residuals(rows: dict[str, tuple[np.ndarray, np.ndarray]], theta: dict[str, np.ndarray],
              equations: tuple[str, ...]) -> np.ndarray:
    """r = y − φᵀθ per window (rows) and equation (columns, in ``equations`` order)."""
    return np.column_stack([rows[e][0] - rows[e][1] @ theta[e] for e in equations])


class Signatures:
    """How to compute r and the signature J of every hypothesis in one pass over the windows.

    Each sensor hypothesis is one variant of the signals (a reading moved by a small
    gain or bias step) of :func:`window_rows_variants`; a plant parameter that θ holds
    is its column of φ; the supply without a p_s sensor is a variant too (the nominal
    p_s that stands in, moved).
    """

    def __init__(self, hypotheses: list[Hypothesis], channels: tuple[str, ...],
                 equations: tuple[str, ...], params: Params) -> None:
        self.hypotheses, self.equations, self.params = hypotheses, equations, params
        self.eq_index = np.array([EQUATIONS.index(e) for e in equations])
        signal, gain, bias, scale_vel = [-1], [1.0], [0.0], [False]
        self.plan: list[tuple[Any, ...]] = []
        for hyp in hypotheses:
            column = {"beta": "b", "p_s": "p_s0"}.get(hyp.parameter, hyp.parameter)
            if hyp.fault == "supply-pressure" and "p_s" not in channels:
                signal.append(SIGNALS.index("p_s"))
                gain.append(1.0)
                bias.append(SUPPLY_STEP_PA)
                scale_vel.append(False)
                self.plan.append(("variant", len(signal) - 1, -SUPPLY_STEP_PA))
            elif hyp.sensor is None:
                self.plan.append(("column", column))
            elif hyp.impulse:
                self.plan.append(("impulse",))
            else:
                step = GAIN_STEP if hyp.parameter == "gain" else BIAS_STEPS[hyp.sensor]
                signal.append(SIGNALS.index(hyp.sensor))
                gain.append(1 + step if hyp.parameter == "gain" else 1.0)
                bias.append(0.0 if hyp.parameter == "gain" else step)
                scale_vel.append(hyp.sensor == "x" and hyp.parameter == "gain" and "v" not in channels)
                self.plan.append(("variant", len(signal) - 1, step))
        self.variants = (np.array(signal), np.array(gain), np.array(bias), np.array(scale_vel))
        self.has_v = "v" in channels
        # The plan as index arrays, so that run() gathers every signature in a few numpy calls.
        self._variant_h = np.array([h for h, st in enumerate(self.plan) if st[0] == "variant"], int)
        self._variant_p = np.array([st[1] for st in self.plan if st[0] == "variant"], int)
        self._variant_step = np.array([st[2] for st in self.plan if st[0] == "variant"], float)
        cells = [(h, k, self.eq_index[k], THETA_NAMES[e].index(st[1]))
                 for h, st in enumerate(self.plan) if st[0] == "column"
                 for k, e in enumerate(equations) if st[1] in THETA_NAMES[e]]
        self._column = tuple(np.array(c, int) for c in zip(*cells)) if cells else None
        self._impulse_h = [h for h, st in enumerate(self.plan) if st[0] == "impulse"]

    def run(self, s: dict[str, np.ndarray], x_sp: np.ndarray, v: np.ndarray, n: int,
            theta: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """r of shape (W, E) and J of shape (W, H, E) for the windows of ``s``."""
        y, phi = window_rows_variants(s, x_sp, v, self.params, n, *self.variants)
        matrix = np.zeros((len(EQUATIONS), 5))
        for e, values in theta.items():
            matrix[EQUATIONS.index(e), :len(values)] = values
        r_all = (y - np.einsum("pwej,ej->pwe", phi, matrix))[:, :, self.eq_index]
        base = r_all[0]
        out = np.zeros((base.shape[0], len(self.hypotheses), len(self.equations)))
        if len(self._variant_h):
            out[:, self._variant_h] = ((r_all[self._variant_p] - base) / self._variant_step[:, None, None]
                                       ).transpose(1, 0, 2)
        if self._column is not None:
            h, k, eq, col = self._column
            out[:, h, k] = phi[0][:, eq, col]
        for impulse in self._impulse_h:
            out[:, impulse] = _position_jump(self.equations, self.params, theta, self.has_v)
        return base, out


def _position_jump(equations: tuple[str, ...], params: Params, theta: dict[str, np.ndarray],
                   has_v: bool) -> np.ndarray:
    """A position offset appearing inside a window: Δx moves by it, nothing else does."""
    effect = {"A": params.area_a_m2, "B": params.area_b_m2, "K": -1.0,
              "F": 0.0 if has_v else float(theta["F"][0])}
    return np.array([effect.get(e, 0.0) for e in equations])
