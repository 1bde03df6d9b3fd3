"""The 1-DOF rig of J-3 Fig. 9 (reathm_sim.one_dof_rig.OneDofRig) as the one_dof_sim node runs
it in real time against the DDS graph.

Stepped like the co-simulation (reathm_sim.cosim): the rig is integrated in steps of the
control period T_d, actuator 2 getting theta_c2(t_k) = Delta_0 + Delta_theta_c2 cos(phase)
of the scenario's trajectory (J-3 Table 2a, configuration 2) at the start of each step. The
difference is where theta_c of actuator 1 comes from: the winch_controller process over DDS,
applied when it is received (plus the scenario's artificial delay tau_add, J-3 Tests 5 and 8)
instead of at t_k + T_d. The trajectory starts at :meth:`release` (the loop is closed), so the
scenario's clock is the time since release; before it actuator 2 holds Delta_0.
"""
from __future__ import annotations

import math

from reathm_sim.one_dof_rig import OneDofRig, RigSample
from reathm_sim.scenarios import Scenario

__all__ = ["RealTimeOneDofRig"]

_TIME_TOLERANCE = 1e-9


class RealTimeOneDofRig:
    """One OneDofRig, its scenario trajectory and the commands of actuator 1 (module docstring)."""

    def __init__(self, rig: OneDofRig, scenario: Scenario, step: float):
        if not (math.isfinite(step) and step > 0.0):
            raise ValueError(f"step must be > 0 s, got {step}")
        self.rig = rig
        self.scenario = scenario
        self.step = step
        self.release_time: float | None = None
        self._last_command_time = -math.inf
        self._rest_angle = rig.actuator_2_rest_angle
        self._moving = rig.parameters.configuration == 2

    @property
    def time(self) -> float:
        """s, the rig's time (0 at construction)."""
        return self.rig.time

    def scenario_time(self, time: float) -> float | None:
        """Time since release, or None before it."""
        return None if self.release_time is None else time - self.release_time

    def release(self, time: float) -> None:
        """Start the scenario (the trajectory of actuator 2) at rig time ``time``."""
        if self.release_time is not None:
            raise RuntimeError("the scenario has started already")
        self.release_time = float(time)

    def command(self, time: float, shaft_angle: float) -> float:
        """theta_c of actuator 1 received at rig time ``time``; it reaches the drive then plus
        the scenario's tau_add (J-3 eq. (1) servo delay follows). Returns the arrival time.
        Raises ValueError for a non-finite angle."""
        if not math.isfinite(shaft_angle):
            raise ValueError(f"shaft angle must be finite, got {shaft_angle}")
        received = max(time, self.rig.time)    # the rig cannot receive it in its past
        since = self.scenario_time(received)
        added = self.scenario.added_delay(since) if since is not None else 0.0
        arrival = received + added
        arrival = max(arrival, self._last_command_time)   # commands never overtake each other
        self.rig.command(arrival, shaft_angle)
        self._last_command_time = arrival
        return arrival

    def advance_to(self, time: float) -> list[RigSample]:
        """Integrate in whole steps up to ``time``; the sample of actuator 1 at the end of
        each step (a uniform sample grid k T_d, however late the caller is)."""
        samples = []
        while self.rig.time + self.step <= time + _TIME_TOLERANCE:
            now = self.rig.time
            if self._moving:
                since = self.scenario_time(now)
                offset = 0.0 if since is None else self.scenario.trajectory.offset_from_rest(since)
                self.rig.command_actuator_2(now, self._rest_angle + offset)
            self.rig.advance(self.step)
            samples.append(self.rig.sample())
        return samples

    def sample(self) -> RigSample:
        """Encoders and load cell of actuator 1 now (with the truth)."""
        return self.rig.sample()
