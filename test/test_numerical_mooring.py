"""LinearMooring (C-2 eq. 1), HarmonicExcitation (C-2 eq. 13) and LinearMooringModel (both)."""
import math

import numpy as np
import pytest

from reathm_numerical.excitation import HarmonicExcitation
from reathm_numerical.mooring import LinearMooring, wrap_angle
from reathm_numerical.linear_model import LinearMooringModel

STIFFNESS = (16.0, 30.0, 12.0)


def pose(x=0.0, y=0.0, yaw=0.0, z=0.0, roll=0.0, pitch=0.0):
    return np.array([x, y, z, roll, pitch, yaw])


def test_mooring_restores_each_dof_with_its_stiffness():
    mooring = LinearMooring(STIFFNESS)
    wrench = mooring.load(pose(x=0.2, y=-0.1, yaw=0.05, z=0.3, roll=0.1, pitch=-0.2))
    np.testing.assert_allclose(wrench, [-3.2, 3.0, 0.0, 0.0, 0.0, -0.6], atol=1e-12)


def test_mooring_is_zero_at_equilibrium_and_linear():
    mooring = LinearMooring(STIFFNESS)
    np.testing.assert_array_equal(mooring.load(pose()), np.zeros(6))
    a, b = pose(x=0.1, y=0.2, yaw=0.3), pose(x=-0.05, y=0.4, yaw=-0.1)
    np.testing.assert_allclose(mooring.load(a + b), mooring.load(a) + mooring.load(b), atol=1e-12)


def test_mooring_wraps_yaw_to_the_nearest_heading():
    mooring = LinearMooring(STIFFNESS)
    near_full_turn = mooring.load(pose(yaw=2.0 * math.pi - 0.1))
    assert near_full_turn[5] == pytest.approx(12.0 * 0.1)        # restores towards +, not -
    assert mooring.load(pose(yaw=math.pi))[5] == pytest.approx(12.0 * math.pi)   # [-pi, pi)


@pytest.mark.parametrize("angle, expected", [
    (0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi), (3 * math.pi / 2, -math.pi / 2),
    (-7.0, -7.0 + 2 * math.pi), (13.0, 13.0 - 4 * math.pi)])
def test_wrap_angle(angle, expected):
    assert wrap_angle(angle) == pytest.approx(expected)
    assert -math.pi <= wrap_angle(angle) < math.pi


@pytest.mark.parametrize("bad", [(1.0, 2.0), (-1.0, 0.0, 0.0), (float("nan"), 1.0, 1.0)])
def test_mooring_rejects_bad_stiffness(bad):
    with pytest.raises(ValueError, match="stiffness"):
        LinearMooring(bad)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 6)), pose(x=float("nan")),
                                 pose(yaw=float("inf"))])
def test_mooring_rejects_bad_pose(bad):
    with pytest.raises(ValueError, match="pose"):
        LinearMooring(STIFFNESS).load(bad)


def test_excitation_matches_c2_eq_13():
    excitation = HarmonicExcitation(frequency=0.25, amplitude=(2.0, 1.5, 0.5),
                                    phase=(0.1, 0.2, 0.3))
    for time in (0.0, 0.7, 3.3, 11.1):
        expected = [2.0 * math.sin(2.0 * math.pi * 0.25 * time + 0.1),
                    1.5 * math.sin(1.8 * math.pi * 0.25 * time + 0.2), 0.0, 0.0, 0.0,
                    0.5 * math.sin(1.2 * math.pi * 0.25 * time + 0.3)]
        np.testing.assert_allclose(excitation.load(time), expected, atol=1e-12)


def test_excitation_periods_are_1_over_w0_and_its_fractions():
    frequency = 0.4
    excitation = HarmonicExcitation(frequency=frequency, phase=(0.3, 0.6, 0.9))
    base = excitation.load(1.234)
    assert excitation.load(1.234 + 1.0 / frequency)[0] == pytest.approx(base[0])
    assert excitation.load(1.234 + 1.0 / (0.9 * frequency))[1] == pytest.approx(base[1])
    assert excitation.load(1.234 + 1.0 / (0.6 * frequency))[5] == pytest.approx(base[5])
    assert excitation.load(1.234 + 0.5 / frequency)[0] == pytest.approx(-base[0])


@pytest.mark.parametrize("kwargs, word", [
    ({"frequency": 0.0}, "frequency"),
    ({"frequency": -1.0}, "frequency"),
    ({"frequency": 1.0, "amplitude": (1.0, 2.0)}, "amplitude"),
    ({"frequency": 1.0, "phase": (0.0, float("nan"), 0.0)}, "phase")])
def test_excitation_rejects_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        HarmonicExcitation(**kwargs)


def started(model, time=0.0):
    model.start(time, pose(), np.zeros(6))
    return model


def test_model_sums_mooring_and_excitation():
    mooring = LinearMooring(STIFFNESS)
    excitation = HarmonicExcitation(frequency=0.2, amplitude=(1.0, 1.0, 0.5))
    eta = pose(x=0.1, y=0.05, yaw=-0.02)
    np.testing.assert_allclose(started(LinearMooringModel(mooring, excitation)).step(
        2.5, eta, np.zeros(6)), mooring.load(eta) + excitation.load(2.5), atol=1e-12)
    assert started(LinearMooringModel(mooring)).step(2.5, eta, np.ones(6)) == pytest.approx(
        mooring.load(eta))                                 # the velocity does not enter


def test_model_rejects_non_finite_input():
    model = started(LinearMooringModel(LinearMooring(STIFFNESS)))
    with pytest.raises(ValueError, match="pose"):
        model.step(0.1, pose(y=float("nan")), np.zeros(6))
    with pytest.raises(ValueError, match="time"):
        model.step(float("nan"), pose(), np.zeros(6))
    with pytest.raises(ValueError, match="velocity"):
        model.step(0.1, pose(), np.full(6, float("inf")))
    with pytest.raises(ValueError, match="velocity"):
        model.start(0.0, pose(), np.zeros(3))
    assert model.time == 0.0                               # nothing was accepted
