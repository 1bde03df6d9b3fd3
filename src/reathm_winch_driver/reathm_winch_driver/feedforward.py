"""The clockspring's static map between shaft angle and cable force (J-3 eqs. (5) and (7)).

J-3 eq. (7), the simple feedforward law, gives the shaft angle that asks for a cable force f
at the drum angle theta_w: theta = theta_w + f / k_theta_r + theta_0. Its inverse is the static
term of J-3 eq. (5), f = k_theta_r (theta_s - theta_w - theta_0). Every layer that bounds or
holds a command with these maps (the supervisor of the winch controller, the CAN bridge) uses
these two functions, so that they agree to the last bit.
"""
from __future__ import annotations

__all__ = ["shaft_angle_for_force", "spring_force"]


def shaft_angle_for_force(force: float, drum_angle: float, spring_stiffness: float,
                          spring_offset: float) -> float:
    """J-3 eq. (7): theta = theta_w + f / k_theta_r + theta_0, rad.

    ``force`` f in N, ``drum_angle`` theta_w in rad, ``spring_stiffness`` k_theta_r in N/rad
    (> 0), ``spring_offset`` theta_0 in rad. With f the safe pretension this is the safe shaft
    angle; with f = f_min and f_max, the ends of the force window at that drum angle.
    """
    return drum_angle + force / spring_stiffness + spring_offset


def spring_force(shaft_angle: float, drum_angle: float, spring_stiffness: float,
                 spring_offset: float) -> float:
    """Static clockspring term of J-3 eq. (5): k_theta_r (theta_s - theta_w - theta_0), N."""
    return spring_stiffness * (shaft_angle - drum_angle - spring_offset)
