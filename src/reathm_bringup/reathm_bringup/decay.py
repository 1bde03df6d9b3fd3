"""Decay-test analysis of C-2 section 2.2: natural period, decay rate and linear damping.

The amplitudes a_i of a free decay with linear damping follow C-2 eq. (7),
``beta_0 + sign(a_i) beta_1 exp(beta_2 t)``, fitted by least squares; then C-2 eq. (8):
``T = 2 (t_n - t_0) / n``, ``w_d = 2 pi / T``, ``M = K / (w_d^2 + beta_2^2)``, ``D = -2 M beta_2``
with K the (numerical) mooring stiffness and n the number of half periods between the first
and the last extremum used.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import find_peaks

__all__ = ["DecayResult", "DecayAnalysisError", "find_extrema", "analyse_decay",
           "relative_difference"]


class DecayAnalysisError(ValueError):
    """The record does not hold a decay that can be analysed (too short, too few swings)."""


@dataclass(frozen=True)
class DecayResult:
    period: float              # s, T of C-2 eq. (8) (damped natural period)
    damped_frequency: float    # rad/s, w_d
    decay_rate: float          # 1/s, beta_2 (negative for a decaying motion)
    offset: float              # m, beta_0
    initial_amplitude: float   # m, beta_1
    mass: float                # kg, M = M_A + M_RB of C-2 eq. (8)
    damping: float             # N s/m, D of C-2 eq. (8)
    extremum_times: list[float]
    extremum_values: list[float]

    def as_dict(self) -> dict:
        return asdict(self)


def find_extrema(times: np.ndarray, values: np.ndarray, min_amplitude: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Alternating maxima and minima of ``values``, each refined by a parabola through the
    samples around it; swings whose peak-to-peak height is below ``2 * min_amplitude`` and the
    ones after them are dropped (noise)."""
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if times.shape != values.shape or times.ndim != 1 or times.size < 10:
        raise DecayAnalysisError("need matching 1-D time and value records of 10 samples or more")
    step = float(np.median(np.diff(times)))
    distance = max(1, int(0.2 / step))  # extrema of a floating platform are > 0.2 s apart
    maxima, _ = find_peaks(values, prominence=min_amplitude, distance=distance)
    minima, _ = find_peaks(-values, prominence=min_amplitude, distance=distance)
    indices = np.sort(np.concatenate([maxima, minima]))
    kinds = np.isin(indices, maxima)
    kept_indices, kept_kinds = [], []
    for index, is_max in zip(indices, kinds):  # enforce alternation: keep the larger swing
        if kept_kinds and kept_kinds[-1] == is_max:
            previous = kept_indices[-1]
            if (values[index] > values[previous]) == is_max:
                kept_indices[-1] = index
            continue
        kept_indices.append(index)
        kept_kinds.append(is_max)
    extremum_times, extremum_values = [], []
    spacing = np.median(np.diff(times[kept_indices])) if len(kept_indices) > 1 else 0.5
    half_window = max(2, int(0.15 * spacing / step))  # 15 % of a half period each side
    for index in kept_indices:
        lo, hi = max(0, index - half_window), min(values.size, index + half_window + 1)
        local_t = times[lo:hi] - times[index]
        coefficients = np.polyfit(local_t, values[lo:hi], 2)
        if coefficients[0] != 0.0:
            vertex = -coefficients[1] / (2.0 * coefficients[0])
            if abs(vertex) <= local_t.max() - local_t.min():
                extremum_times.append(times[index] + vertex)
                extremum_values.append(float(np.polyval(coefficients, vertex)))
                continue
        extremum_times.append(times[index])
        extremum_values.append(values[index])
    extremum_times = np.array(extremum_times)
    extremum_values = np.array(extremum_values)
    swings = np.abs(np.diff(extremum_values))
    too_small = np.flatnonzero(swings < 2.0 * min_amplitude)
    if too_small.size:
        last = too_small[0] + 1
        extremum_times, extremum_values = extremum_times[:last], extremum_values[:last]
    return extremum_times, extremum_values


def analyse_decay(times: np.ndarray, values: np.ndarray, stiffness: float,
                  min_amplitude: float = 0.002) -> DecayResult:
    """Period, decay rate, mass and linear damping of a free decay (C-2 eqs. 7-8).

    times: s from release; values: the decaying coordinate (m); stiffness: K in N/m.
    """
    if not np.isfinite(stiffness) or stiffness <= 0.0:
        raise DecayAnalysisError(f"stiffness must be a positive number, got {stiffness}")
    extremum_times, extremum_values = find_extrema(times, values, min_amplitude)
    if extremum_times.size < 4:
        raise DecayAnalysisError(
            f"only {extremum_times.size} extrema above {min_amplitude} m: not a decay record")
    half_periods = extremum_times.size - 1
    period = 2.0 * (extremum_times[-1] - extremum_times[0]) / half_periods
    signs = np.where(np.arange(extremum_values.size) % 2 == 0, 1.0, -1.0)
    if extremum_values[0] < extremum_values[1]:
        signs = -signs

    def residual(beta: np.ndarray) -> np.ndarray:  # C-2 eq. (7)
        return beta[0] + signs * beta[1] * np.exp(beta[2] * extremum_times) - extremum_values

    first = float(abs(extremum_values[0] - extremum_values[1]) / 2.0)
    fit = least_squares(residual, x0=[0.0, first, -0.05], method="lm")
    offset, amplitude, decay_rate = (float(value) for value in fit.x)
    damped_frequency = 2.0 * np.pi / period
    mass = stiffness / (damped_frequency ** 2 + decay_rate ** 2)   # C-2 eq. (8)
    return DecayResult(
        period=float(period), damped_frequency=float(damped_frequency), decay_rate=decay_rate,
        offset=offset, initial_amplitude=amplitude, mass=float(mass),
        damping=float(-2.0 * mass * decay_rate),
        extremum_times=[float(t) for t in extremum_times],
        extremum_values=[float(v) for v in extremum_values])


def relative_difference(value: float, reference: float) -> float:
    """(value - reference) / |reference|."""
    return float((value - reference) / abs(reference))
