"""Polynomial prediction by weighted least squares (J-3 section III-4, eqs. (14)-(16)).

At time t_N the N most recent samples y = (y(t_1), ..., y(t_N)), taken every T seconds
(t_k = t_N - (N - k) T, oldest first), are fitted by a p-th order polynomial in the time
relative to the newest sample,

    y(t) = x_t(t - t_N) beta_t,   x_t(tau) = [1, tau, tau^2, ..., tau^p]          (15)

with the weighted least squares of eq. (14),

    beta_t = ((W X)^T (W X))^-1 (W X)^T W y = H y,
    X = [1, t'^1, ..., t'^p],  t'^i = ((t_1 - t_N)^i, ..., (t_N - t_N)^i)^T,
    W = diag(w_1, ..., w_N),  w_k = exp(-(c_0 + (t_N - t_k))^2 / c_1)  (Gaussian-like),

(J-3 uses c_0 = 0.015 s, c_1 = 0.02 s^2, N = 23, p = 3). Note that with W applied to both
X and y this minimises sum_k (w_k (x_t(t_k - t_N) beta - y_k))^2. The prediction a horizon
tau ahead of the newest sample is eq. (16),

    y_hat(t_N + tau) = x_t(tau) beta_t = x_t(tau) H y,

and its q-th derivative is (d^q x_t / d tau^q)(tau) H y (J-3 footnote 2). As in footnote 2,
H (shape (p+1, N)) is computed once at construction, and so is the row x_t(tau) H for the
configured horizon, so that predicting is a single dot product.

H is obtained with a least-squares solve of (W X) H = W (numerically better conditioned than
forming the normal equations; the result is the same matrix when W X has full column rank,
which holds whenever N > p and T > 0).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["PolynomialPredictor", "gaussian_weights", "J3_WEIGHT_OFFSET", "J3_WEIGHT_SCALE"]

#: c_0 of the J-3 weights w_k = exp(-(c_0 + (t_N - t_k))^2 / c_1), s.
J3_WEIGHT_OFFSET = 0.015
#: c_1 of the J-3 weights, s^2.
J3_WEIGHT_SCALE = 0.02


def gaussian_weights(ages: np.ndarray, offset: float = J3_WEIGHT_OFFSET,
                     scale: float = J3_WEIGHT_SCALE) -> np.ndarray:
    """J-3 III-4 weights w_k = exp(-(offset + age_k)^2 / scale), age_k = t_N - t_k >= 0."""
    ages = np.asarray(ages, dtype=float)
    return np.exp(-((offset + ages) ** 2) / scale)


class PolynomialPredictor:
    """Weighted least-squares polynomial extrapolation over a sliding window (J-3 eqs. 14-16).

    Args:
        window: N, the number of samples in the window (> order).
        order: p, the polynomial order (>= 0).
        sample_period: T, s, the spacing of the samples (> 0).
        horizon: tau_pred, s, the default prediction horizon whose row is precomputed.
        weight_offset: c_0 of the weights, s (J-3: 0.015).
        weight_scale: c_1 of the weights, s^2 (J-3: 0.02), > 0.

    ``history`` arguments are the N samples oldest first, shape (N,) for one signal or
    (N, k) for k signals predicted at once (columns are independent signals).
    """

    def __init__(self, window: int = 23, order: int = 3, sample_period: float = 0.005,
                 horizon: float = 0.0, weight_offset: float = J3_WEIGHT_OFFSET,
                 weight_scale: float = J3_WEIGHT_SCALE):
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
            raise ValueError(f"window must be an integer, got {window!r}")
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise ValueError(f"order must be an integer, got {order!r}")
        if order < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        if window <= order:
            raise ValueError(f"window (N = {window}) must exceed order (p = {order}): "
                             f"a p-th order fit needs at least p + 1 samples")
        sample_period = float(sample_period)
        if not math.isfinite(sample_period) or sample_period <= 0.0:
            raise ValueError(f"sample_period must be finite and > 0, got {sample_period}")
        horizon = float(horizon)
        if not math.isfinite(horizon):
            raise ValueError(f"horizon must be finite, got {horizon}")
        weight_offset = float(weight_offset)
        weight_scale = float(weight_scale)
        if not math.isfinite(weight_offset):
            raise ValueError(f"weight_offset must be finite, got {weight_offset}")
        if not math.isfinite(weight_scale) or weight_scale <= 0.0:
            raise ValueError(f"weight_scale must be finite and > 0, got {weight_scale}")
        self._window = int(window)
        self._order = int(order)
        self._sample_period = sample_period
        self._horizon = horizon
        # Sample times relative to the newest sample, oldest first: t_k - t_N = -(N - k) T.
        self._relative_times = -sample_period * np.arange(window - 1, -1, -1, dtype=float)
        self._weights = gaussian_weights(-self._relative_times, weight_offset, weight_scale)
        design = np.vander(self._relative_times, order + 1, increasing=True)     # X
        weighted_design = self._weights[:, None] * design                         # W X
        # H = ((WX)^T WX)^-1 (WX)^T W, via the least-squares solve (WX) H = W.
        self._fit_matrix, _, rank, _ = np.linalg.lstsq(weighted_design, np.diag(self._weights),
                                                       rcond=None)
        if rank < order + 1:
            raise ValueError(f"the weighted design matrix is rank deficient "
                             f"({rank} < {order + 1});"
                             f" check window, order and the weights")
        self._fit_matrix.setflags(write=False)
        self._prediction_row = self.row(horizon)
        self._prediction_row.setflags(write=False)

    # ------------------------------------------------------------------ properties
    @property
    def window(self) -> int:
        """N, samples per window."""
        return self._window

    @property
    def order(self) -> int:
        """p, polynomial order."""
        return self._order

    @property
    def sample_period(self) -> float:
        """T, s."""
        return self._sample_period

    @property
    def horizon(self) -> float:
        """Default prediction horizon tau_pred, s (the precomputed row)."""
        return self._horizon

    @property
    def weights(self) -> np.ndarray:
        """w_k, oldest first, shape (N,)."""
        return self._weights.copy()

    @property
    def fit_matrix(self) -> np.ndarray:
        """H of J-3 footnote 2, shape (p+1, N): beta_t = H y (read-only)."""
        return self._fit_matrix

    @property
    def prediction_row(self) -> np.ndarray:
        """x_t(horizon) H, shape (N,): the precomputed hot-path row (read-only)."""
        return self._prediction_row

    # ------------------------------------------------------------------ rows
    def regressor(self, horizon: float, derivative: int = 0) -> np.ndarray:
        """d^q x_t / d tau^q at tau = horizon (eq. 15 and J-3 footnote 2), shape (p+1,)."""
        horizon = float(horizon)
        if not math.isfinite(horizon):
            raise ValueError(f"horizon must be finite, got {horizon}")
        if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) \
                or derivative < 0:
            raise ValueError(f"derivative order must be an integer >= 0, got {derivative!r}")
        powers = np.arange(self._order + 1)
        vector = np.zeros(self._order + 1)
        for power in powers[powers >= derivative]:
            vector[power] = (math.factorial(power) // math.factorial(power - derivative)) \
                * horizon ** (power - derivative)
        return vector

    def row(self, horizon: float, derivative: int = 0) -> np.ndarray:
        """(d^q x_t / d tau^q)(horizon) H, shape (N,): dot it with a history to predict."""
        return self.regressor(horizon, derivative) @ self._fit_matrix

    # ------------------------------------------------------------------ prediction
    def _check_history(self, history: Sequence[float] | np.ndarray) -> np.ndarray:
        array = np.asarray(history, dtype=float)
        if array.ndim not in (1, 2) or array.shape[0] != self._window:
            raise ValueError(f"history must have shape ({self._window},) or ({self._window}, k),"
                             f" oldest sample first, got shape {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError("history must be finite")
        return array

    def coefficients(self, history: Sequence[float] | np.ndarray) -> np.ndarray:
        """beta_t = H y (eq. 14), shape (p+1,) or (p+1, k); beta_t[i] multiplies tau^i."""
        return self._fit_matrix @ self._check_history(history)

    def predict(self, history: Sequence[float] | np.ndarray,
                horizon: float | None = None) -> float | np.ndarray:
        """y_hat(t_N + horizon) = x_t(horizon) H y (eq. 16).

        ``horizon`` None uses the precomputed row of the default horizon (one dot product).
        Returns a float for a (N,) history and an array (k,) for a (N, k) history.
        """
        array = self._check_history(history)
        row = self._prediction_row if horizon is None else self.row(horizon)
        result = row @ array
        return float(result) if array.ndim == 1 else result

    def predict_derivative(self, history: Sequence[float] | np.ndarray,
                           horizon: float | None = None, order: int = 1) -> float | np.ndarray:
        """The order-th time derivative of the fitted polynomial at t_N + horizon
        (J-3 footnote 2: velocity for order 1, acceleration for order 2)."""
        array = self._check_history(history)
        row = self.row(self._horizon if horizon is None else horizon, order)
        result = row @ array
        return float(result) if array.ndim == 1 else result
