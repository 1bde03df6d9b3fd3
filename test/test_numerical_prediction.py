"""PolynomialPredictor: J-3 III-4 eqs. (14)-(16)."""
import math

import numpy as np
import pytest

from reathm_numerical.prediction import PolynomialPredictor, gaussian_weights

T = 0.005


def samples(function, window=23, period=T, now=1.0):
    times = now - period * np.arange(window - 1, -1, -1)
    return times, function(times)


def test_fit_matrix_is_the_weighted_least_squares_formula():
    predictor = PolynomialPredictor(23, 3, T)
    ages = T * np.arange(22, -1, -1)
    weights = np.diag(np.exp(-(0.015 + ages) ** 2 / 0.02))
    design = np.vander(-ages, 4, increasing=True)
    weighted = weights @ design
    expected = np.linalg.inv(weighted.T @ weighted) @ weighted.T @ weights    # J-3 footnote 2
    np.testing.assert_allclose(predictor.fit_matrix, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(predictor.weights, np.diag(weights))


def test_j3_weights_favour_recent_samples():
    weights = gaussian_weights(T * np.arange(23))
    assert weights[0] == pytest.approx(math.exp(-0.015 ** 2 / 0.02))
    assert np.all(np.diff(weights) < 0.0)


@pytest.mark.parametrize("order", [0, 1, 2, 3])
def test_exact_on_polynomials_up_to_the_order(order):
    rng = np.random.default_rng(7)
    predictor = PolynomialPredictor(23, 3, T, horizon=0.03)
    coefficients = rng.normal(size=order + 1)
    polynomial = np.polynomial.Polynomial(coefficients)
    times, history = samples(polynomial)
    assert predictor.predict(history) == pytest.approx(polynomial(times[-1] + 0.03), abs=1e-9)
    assert predictor.predict(history, 0.05) == pytest.approx(polynomial(times[-1] + 0.05),
                                                             abs=1e-9)
    derivative = polynomial.deriv()
    assert predictor.predict_derivative(history, 0.03) == pytest.approx(
        derivative(times[-1] + 0.03), abs=1e-6)
    second = polynomial.deriv(2)
    assert predictor.predict_derivative(history, 0.0, order=2) == pytest.approx(
        second(times[-1]), abs=1e-4)


def test_not_exact_above_the_order():
    predictor = PolynomialPredictor(23, 2, T, horizon=0.03)
    times, history = samples(lambda t: 1e3 * (t - 1.0) ** 3)
    assert abs(predictor.predict(history) - 1e3 * 0.03 ** 3) > 1e-6


def test_accurate_on_a_sine_at_the_j3_horizon():
    # J-3: N = 23, p = 3, 15 ms ahead, end-effector motions up to 1.4 Hz.
    predictor = PolynomialPredictor(23, 3, T, horizon=0.015)
    omega = 2.0 * math.pi * 1.4
    errors, lag_errors = [], []
    for now in np.linspace(1.0, 2.0, 37):
        times, history = samples(lambda t: np.sin(omega * t), now=now)
        truth = math.sin(omega * (now + 0.015))
        errors.append(abs(predictor.predict(history) - truth))
        lag_errors.append(abs(history[-1] - truth))        # no compensation at all
    assert max(errors) < 3e-3                              # 0.3 % of the amplitude
    assert max(errors) < 0.03 * max(lag_errors)         # the 15 ms lag is ~0.13


def test_several_signals_at_once_match_one_by_one():
    predictor = PolynomialPredictor(23, 3, T, horizon=0.02)
    rng = np.random.default_rng(3)
    history = rng.normal(size=(23, 6)).cumsum(axis=0)
    together = predictor.predict(history)
    assert together.shape == (6,)
    for column in range(6):
        assert together[column] == pytest.approx(predictor.predict(history[:, column]))
    assert predictor.predict_derivative(history).shape == (6,)


def test_precomputed_row_is_the_hot_path():
    predictor = PolynomialPredictor(23, 3, T, horizon=0.03)
    np.testing.assert_allclose(predictor.prediction_row, predictor.row(0.03))
    assert predictor.prediction_row.sum() == pytest.approx(1.0)     # constants pass through
    with pytest.raises(ValueError):
        predictor.prediction_row[0] = 1.0                            # read-only


@pytest.mark.parametrize("kwargs", [dict(window=3, order=3), dict(window=2, order=5),
                                    dict(order=-1), dict(window=2.5), dict(sample_period=0.0),
                                    dict(sample_period=float("nan")), dict(horizon=float("inf")),
                                    dict(weight_scale=0.0)])
def test_rejects_bad_configuration(kwargs):
    with pytest.raises(ValueError):
        PolynomialPredictor(**kwargs)


def test_rejects_bad_history():
    predictor = PolynomialPredictor(23, 3, T)
    with pytest.raises(ValueError, match="shape"):
        predictor.predict(np.zeros(22))
    with pytest.raises(ValueError, match="finite"):
        predictor.predict(np.r_[np.zeros(22), np.nan])
    with pytest.raises(ValueError, match="derivative"):
        predictor.predict_derivative(np.zeros(23), order=-1)
