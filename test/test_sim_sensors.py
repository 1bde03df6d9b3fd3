"""Sensor models: load cell (eq. 2.8), motion capture (rate, delay, noise), encoders."""
import math

import numpy as np
import pytest

from reathm_sim.sensors import (
    Encoder,
    LoadCell,
    LoadCellParameters,
    MotionCapture,
    MotionCaptureParameters,
)


def test_load_cell_follows_eq_2_8():
    cell = LoadCell(LoadCellParameters(scale_error=0.02, bias=0.3, noise=0.05),
                    np.random.default_rng(11))
    readings = np.array([cell.measure(10.0) for _ in range(20000)])
    assert readings.mean() == pytest.approx(1.02 * 10.0 + 0.3, abs=0.002)
    assert readings.std() == pytest.approx(0.05, rel=0.03)


def test_load_cell_is_reproducible_and_exact_without_noise():
    def run(seed):
        cell = LoadCell(LoadCellParameters(noise=0.1), np.random.default_rng(seed))
        return [cell.measure(5.0) for _ in range(5)]
    assert run(3) == run(3) and run(3) != run(4)
    exact = LoadCell(LoadCellParameters(scale_error=-0.01, bias=-0.2), np.random.default_rng(0))
    assert exact.measure(8.0) == pytest.approx(0.99 * 8.0 - 0.2)


def test_bias_is_settable_and_drifts():
    cell = LoadCell(LoadCellParameters(bias_rate=0.01), np.random.default_rng(0))
    assert cell.measure(4.0, time=10.0) == pytest.approx(4.1)
    cell.set_bias(0.5, time=20.0)
    assert cell.measure(4.0, time=30.0) == pytest.approx(4.0 + 0.5 + 0.1)


def test_tare_removes_the_bias_at_the_reference_load():
    cell = LoadCell(LoadCellParameters(scale_error=0.03, bias=0.7, noise=0.02),
                    np.random.default_rng(5))
    offset = cell.tare(10.0, samples=400)                 # ideal reference: the true 10 N
    assert offset == pytest.approx(0.3 + 0.7, abs=0.005)
    after = np.mean([cell.measure(10.0) for _ in range(2000)])
    assert after == pytest.approx(10.0, abs=0.003)
    # the scale error remains away from the tare load: alpha (f - f_tare)
    assert np.mean([cell.measure(20.0) for _ in range(2000)]) == pytest.approx(20.3, abs=0.005)
    cell.tare(10.0, reference_force=9.5, samples=400)     # the operator believed 9.5 N
    assert np.mean([cell.measure(10.0) for _ in range(2000)]) == pytest.approx(9.5, abs=0.003)


def test_load_cell_rejects_bad_input():
    with pytest.raises(ValueError, match="scale_error"):
        LoadCellParameters(scale_error=-1.0)
    with pytest.raises(ValueError, match="noise"):
        LoadCellParameters(noise=-0.1)
    cell = LoadCell(LoadCellParameters(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="force"):
        cell.measure(math.nan)
    with pytest.raises(ValueError, match="samples"):
        cell.tare(1.0, samples=0)


def feed(mocap, trajectory, duration, step=0.001):
    """Feed a true pose trajectory in steps, collect deliveries per step."""
    deliveries = []
    for k in range(int(round(duration / step))):
        t0, t1 = k * step, (k + 1) * step
        mocap.sample_interval(t0, trajectory(t0), t1, trajectory(t1))
        for sample in mocap.pop_delivered(t1):
            deliveries.append((t1, sample))
    return deliveries


def trajectory(time):
    return np.array([0.2 * math.cos(time), 0.1 * time, 0.0, 0.0, 0.0, 3.1 + 0.2 * time])


def test_mocap_samples_at_its_rate_and_delivers_after_the_delay():
    mocap = MotionCapture(MotionCaptureParameters(rate=200.0, delay=0.012),
                          np.random.default_rng(0))
    mocap.sample_interval(0.0, trajectory(0.0), 0.0, trajectory(0.0))
    deliveries = feed(mocap, trajectory, 0.5)
    stamps = np.array([sample.acquisition_time for _, sample in deliveries])
    np.testing.assert_allclose(np.diff(stamps), 0.005, atol=1e-12)
    assert stamps[0] == 0.0
    delivered_at = np.array([time for time, _ in deliveries])
    # delivered at the first 1 ms step at or after acquisition + delay
    np.testing.assert_allclose(delivered_at, np.ceil((stamps + 0.012) / 0.001 - 1e-6) * 0.001,
                               atol=1e-9)
    for _, sample in deliveries:                          # noise-free: the true pose at t_k
        expected = trajectory(sample.acquisition_time)
        expected[5] = (expected[5] + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(sample.pose, expected, atol=1e-6)   # linear interpolation
        assert -math.pi <= sample.pose[5] < math.pi
    assert mocap.pending_count == 3                       # 0.490, 0.495, 0.500 not yet due


def test_mocap_noise_is_gaussian_and_seeded():
    parameters = MotionCaptureParameters(rate=200.0, delay=0.0, position_noise=1e-3,
                                         angle_noise=2e-3)
    still = lambda time: np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.1])

    def errors(seed):
        mocap = MotionCapture(parameters, np.random.default_rng(seed))
        return np.array([s.pose - still(0.0) for _, s in feed(mocap, still, 10.0)])

    first, again, other = errors(4), errors(4), errors(5)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert first.shape[0] == 2001                         # t = 0, 0.005, ..., 10
    np.testing.assert_allclose(first[:, :3].std(axis=0), 1e-3, rtol=0.06)
    np.testing.assert_allclose(first[:, 3:].std(axis=0), 2e-3, rtol=0.06)
    assert np.all(np.abs(first.mean(axis=0)) < 1.5e-4)


def test_mocap_parameters_are_validated():
    with pytest.raises(ValueError, match="rate"):
        MotionCaptureParameters(rate=0.0)
    with pytest.raises(ValueError, match="delay"):
        MotionCaptureParameters(delay=-0.001)


def test_encoder_quantises_to_whole_counts():
    encoder = Encoder(4096)
    resolution = 2 * math.pi / 4096
    assert encoder.resolution == pytest.approx(resolution)
    for angle in (0.0, 0.1234, -2.5, 17.0):
        reading = encoder.read(angle)
        assert abs(reading - angle) <= resolution / 2 + 1e-15
        assert reading / resolution == pytest.approx(round(reading / resolution), abs=1e-9)
    assert Encoder().read(0.1234) == 0.1234
    with pytest.raises(ValueError, match="counts"):
        Encoder(-1)
