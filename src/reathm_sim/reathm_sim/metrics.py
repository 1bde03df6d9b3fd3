"""Force tracking metrics of J-3, shared by the co-simulation (:mod:`reathm_sim.cosim`) and
the bag analysis (``reathm_bringup.tracking``), so both compute the same figures.

    e_k = f'(t_k) - f_c(t_k),   f' = f_m low-passed at ``MAE_FILTER_CUTOFF`` = 10 Hz
                                     (second-order Butterworth, phase-free);
    MAE* = mean |e_k - b_0|,    b_0 = mean e_k                           (J-3 eq. (6)).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, filtfilt

__all__ = ["MAE_FILTER_CUTOFF", "mae_star", "lowpass"]

#: Post-processing low-pass of J-3 eq. (6), Hz.
MAE_FILTER_CUTOFF = 10.0


def mae_star(errors: np.ndarray) -> float:
    """Bias-adjusted mean absolute error, J-3 eq. (6): mean |e_k - b_0|, b_0 = mean e_k;
    NaN for no samples."""
    errors = np.asarray(errors, dtype=float)
    if errors.size == 0:
        return math.nan
    return float(np.mean(np.abs(errors - errors.mean())))


def lowpass(signal: np.ndarray, sample_period: float,
            cutoff: float = MAE_FILTER_CUTOFF) -> np.ndarray:
    """Phase-free second-order Butterworth low-pass (filtfilt), as in J-3 post-processing."""
    numerator, denominator = butter(2, cutoff, fs=1.0 / sample_period)
    return filtfilt(numerator, denominator, np.asarray(signal, dtype=float))
