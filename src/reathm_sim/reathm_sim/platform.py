"""3-DOF (surge, sway, yaw) dynamics of a floating platform: thesis eq. 2.6.

Eq. 2.6 restricted to the horizontal plane, with no current (nu_r = nu), no wave excitation
(omega_ph = 0), linear damping D(nu_r) = D and no restoring (g_r = 0 in surge, sway, yaw):

    (M_RB + M_A) nu_dot + C_RB(nu) nu + C_A(nu) nu + D nu = tau,
    eta_dot = R(psi) nu,

with eta = (x, y, psi) in {a}, nu = (u, v, r) in {b}, the origin O^b at the centre of gravity
and (Fossen 2011, ch. 6-7, 3-DOF form with x_g = 0, diagonal added mass)

    M_RB = diag(m, m, I_z),            M_A = diag(a_u, a_v, a_r)  (a_u = -X_udot, ...),
    C_RB(nu) = [[0, 0, -m v], [0, 0, m u], [m v, -m u, 0]],
    C_A(nu)  = [[0, 0, -a_v v], [0, 0, a_u u], [a_v v, -a_u u, 0]],
    D = diag(d_u, d_v, d_r),           R(psi) = [[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]].

C_RB + C_A is skew-symmetric, so without load and damping the kinetic energy
0.5 nu^T (M_RB + M_A) nu is conserved, and with D > 0 it can only decay.

The applied load is given as a wrench in {a} (forces in {a}, yaw moment about O^b), the
convention of w = W f (eq. 2.4); the body-frame generalised force is
tau = [R(psi)^T [Fx, Fy]; Mz] (the yaw moment is the same about the vertical in both frames).
Integration: classic fixed-step Runge-Kutta 4.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["PlatformParameters", "PlatformModel", "planar_wrench_to_body", "LoadFunction"]

#: A planar load: (time [s], state (x, y, psi, u, v, r) as 6 floats) -> (Fx, Fy, Mz) in {a}.
LoadFunction = Callable[[float, Sequence[float]], Sequence[float]]


def _nonnegative_triple(name: str, values: Sequence[float]) -> tuple[float, float, float]:
    array = np.asarray(values, dtype=float).ravel()
    if array.shape != (3,):
        raise ValueError(f"{name} must have 3 values (surge, sway, yaw), got {array.size}")
    if not np.all(np.isfinite(array)) or np.any(array < 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {array.tolist()}")
    return (float(array[0]), float(array[1]), float(array[2]))


@dataclass(frozen=True)
class PlatformParameters:
    """Inertia and damping of the platform in surge, sway and yaw (eq. 2.6).

    Attributes:
        mass: m, kg (> 0).
        yaw_inertia: I_z about the vertical through O^b (= CG), kg m^2 (> 0).
        added_mass: (a_u [kg], a_v [kg], a_r [kg m^2]) = (-X_udot, -Y_vdot, -N_rdot), >= 0.
        damping: (d_u [N s/m], d_v [N s/m], d_r [N m s/rad]), linear, >= 0.
    """

    mass: float
    yaw_inertia: float
    added_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)
    damping: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("mass", "yaw_inertia"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "added_mass", _nonnegative_triple("added_mass", self.added_mass))
        object.__setattr__(self, "damping", _nonnegative_triple("damping", self.damping))

    @property
    def inertia(self) -> np.ndarray:
        """Diagonal of M_RB + M_A: (m + a_u, m + a_v, I_z + a_r)."""
        a_u, a_v, a_r = self.added_mass
        return np.array([self.mass + a_u, self.mass + a_v, self.yaw_inertia + a_r])

    @staticmethod
    def box_yaw_inertia(mass: float, length: float, beam: float) -> float:
        """I_z = m (L^2 + B^2) / 12 of a homogeneous box (the barge of C-2 Table 1)."""
        return mass * (length ** 2 + beam ** 2) / 12.0


def planar_wrench_to_body(psi: float, wrench_a: np.ndarray) -> np.ndarray:
    """tau = [R(psi)^T [Fx, Fy]; Mz] from a planar wrench [Fx, Fy, Mz] in {a}."""
    c, s = math.cos(psi), math.sin(psi)
    fx, fy, mz = float(wrench_a[0]), float(wrench_a[1]), float(wrench_a[2])
    return np.array([c * fx + s * fy, -s * fx + c * fy, mz])


class PlatformModel:
    """The equations of motion of eq. 2.6 (3-DOF) and their RK4 integration.

    The state is x = (x, y, psi, u, v, r): pose in {a} (psi continuous, not wrapped) and
    body-frame velocity.
    """

    def __init__(self, parameters: PlatformParameters):
        self.parameters = parameters
        self._inertia = parameters.inertia
        self._mass = parameters.mass
        self._added_u, self._added_v, _ = parameters.added_mass
        self._damping_values = tuple(parameters.damping)
        self._inertia_values = tuple(float(value) for value in self._inertia)

    def kinetic_energy(self, velocity: np.ndarray) -> float:
        """0.5 nu^T (M_RB + M_A) nu, J."""
        velocity = np.asarray(velocity, dtype=float)
        return 0.5 * float(np.sum(self._inertia * velocity ** 2))

    def _acceleration(self, u: float, v: float, r: float, tau_u: float, tau_v: float,
                      tau_r: float) -> tuple[float, float, float]:
        """nu_dot = (M_RB + M_A)^-1 (tau - C_RB(nu) nu - C_A(nu) nu - D nu), on floats."""
        m, a_u, a_v = self._mass, self._added_u, self._added_v
        d_u, d_v, d_r = self._damping_values
        i_u, i_v, i_r = self._inertia_values
        # C(nu) nu of C_RB + C_A; the yaw row is the Munk moment (rigid-body terms cancel, x_g = 0)
        return ((tau_u + (m + a_v) * v * r - d_u * u) / i_u,
                (tau_v - (m + a_u) * u * r - d_v * v) / i_v,
                (tau_r - (a_v - a_u) * u * v - d_r * r) / i_r)

    def _derivative(self, time: float, state: Sequence[float], load: LoadFunction
                    ) -> tuple[float, ...]:
        """x_dot = (R(psi) nu, nu_dot) on floats, tau from ``load(time, state)`` in {a}."""
        _, _, psi, u, v, r = state
        wrench = load(time, state)
        fx, fy, mz = float(wrench[0]), float(wrench[1]), float(wrench[2])
        c, s = math.cos(psi), math.sin(psi)
        return (c * u - s * v, s * u + c * v, r,
                *self._acceleration(u, v, r, c * fx + s * fy, -s * fx + c * fy, mz))

    def state_derivative(self, time: float, state: Sequence[float], load: LoadFunction
                         ) -> np.ndarray:
        """x_dot = (R(psi) nu, nu_dot) with tau from ``load(time, state)`` given in {a}."""
        return np.array(self._derivative(time, [float(value) for value in state], load))

    def rk4_step(self, time: float, state: Sequence[float], step: float, load: LoadFunction
                 ) -> np.ndarray:
        """One classic Runge-Kutta 4 step of length ``step`` from ``state`` at ``time``.

        ``load`` is called at the four stage states (as lists of 6 floats); the arithmetic
        runs on floats, which for a 6-state is several times cheaper than numpy per stage.
        """
        derivative = self._derivative
        half = 0.5 * step
        start = [float(value) for value in state]
        k1 = derivative(time, start, load)
        k2 = derivative(time + half, [x + half * k for x, k in zip(start, k1)], load)
        k3 = derivative(time + half, [x + half * k for x, k in zip(start, k2)], load)
        k4 = derivative(time + step, [x + step * k for x, k in zip(start, k3)], load)
        sixth = step / 6.0
        return np.array([x + sixth * (a + 2.0 * b + 2.0 * c + d)
                         for x, a, b, c, d in zip(start, k1, k2, k3, k4)])
