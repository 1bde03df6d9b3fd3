"""LoadReferencePredictor: w_I -> w_ref with J-3 III-4 prediction, warm-up, gaps, bad input."""
import math

import numpy as np
import pytest

from reathm_numerical.delay_compensation import LoadReferencePredictor
from reathm_numerical.prediction import PolynomialPredictor

T = 0.005


def wrench_at(time):
    return np.array([math.sin(2.0 * time), 0.5 * math.cos(1.3 * time), 0.0, 0.0, 0.0,
                     0.1 * time ** 2])


def test_warm_up_passes_the_latest_value_through():
    predictor = LoadReferencePredictor(23, 3, T, horizon=0.03)
    for k in range(22):
        w = wrench_at(k * T)
        np.testing.assert_array_equal(predictor.push(k * T, w), w)
        assert not predictor.warmed_up
    predictor.push(22 * T, wrench_at(22 * T))
    assert predictor.warmed_up and predictor.sample_count == 23


def test_prediction_after_warm_up_equals_the_polynomial_predictor():
    reference = LoadReferencePredictor(23, 3, T, horizon=0.03)
    polynomial = PolynomialPredictor(23, 3, T, horizon=0.03)
    stamps = 0.2 + T * np.arange(60)
    history = np.array([wrench_at(t) for t in stamps])
    for index, stamp in enumerate(stamps):
        result = reference.push(stamp, history[index])
    np.testing.assert_allclose(result, polynomial.predict(history[-23:]), atol=1e-12)
    np.testing.assert_allclose(result, wrench_at(stamps[-1] + 0.03), atol=5e-5)


def test_constant_load_is_unchanged():
    reference = LoadReferencePredictor(23, 3, T, horizon=0.03)
    w = np.array([-3.2, 1.0, 0.0, 0.0, 0.0, 0.4])
    for k in range(40):
        result = reference.push(k * T, w)
    np.testing.assert_allclose(result, w, atol=1e-12)


@pytest.mark.parametrize("next_stamp", [29 * T + 1.6 * T, 29 * T, 29 * T - 0.5 * T, 0.0])
def test_gap_or_backward_stamp_restarts_the_warm_up(next_stamp):
    reference = LoadReferencePredictor(23, 3, T, horizon=0.03)
    for k in range(30):
        reference.push(k * T, wrench_at(k * T))
    assert reference.warmed_up
    w = wrench_at(next_stamp) + 5.0
    np.testing.assert_array_equal(reference.push(next_stamp, w), w)
    assert reference.sample_count == 1 and reference.reset_count == 1 and not reference.warmed_up


def test_small_jitter_does_not_reset():
    reference = LoadReferencePredictor(23, 3, T, horizon=0.03)
    stamp = 0.0
    for k in range(30):
        stamp += T * (1.4 if k % 2 else 0.7)
        reference.push(stamp, wrench_at(stamp))
    assert reference.reset_count == 0 and reference.warmed_up


def test_non_finite_input_is_rejected_without_corrupting_the_window():
    clean = LoadReferencePredictor(23, 3, T, horizon=0.03)
    dirty = LoadReferencePredictor(23, 3, T, horizon=0.03)
    for k in range(30):
        stamp = k * T
        clean.push(stamp, wrench_at(stamp))
        dirty.push(stamp, wrench_at(stamp))
        if k == 25:
            bad = wrench_at(stamp)
            bad[3] = math.nan
            with pytest.raises(ValueError, match="wrench"):
                dirty.push(stamp + T, bad)
            with pytest.raises(ValueError, match="stamp"):
                dirty.push(math.inf, wrench_at(stamp))
            with pytest.raises(ValueError, match="shape"):
                dirty.push(stamp + T, np.zeros(3))
    final = 30 * T
    np.testing.assert_array_equal(dirty.push(final, wrench_at(final)),
                                  clean.push(final, wrench_at(final)))
    assert dirty.reset_count == 0


def test_rejects_bad_configuration():
    with pytest.raises(ValueError, match="gap_factor"):
        LoadReferencePredictor(gap_factor=1.0)
    with pytest.raises(ValueError, match="window"):
        LoadReferencePredictor(window=3, order=3)
