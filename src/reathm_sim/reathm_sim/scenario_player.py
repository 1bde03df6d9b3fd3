"""A J-3 scenario (reathm_sim.scenarios) played in real time by the DDS graph's force_profile
node: the target force f_c(t) of J-3 Table 2(b) and the run-time switches of the winch
controllers of one run (J-3 Table 1: e.g. Test 9, controller (7) -> (17) -> (21)).

The switches are the winch_controller node's own run-time parameters, set the way an operator
would set them (``winch_controller.controller``, ``winch_controller.prediction.adaptive``,
``winch_controller.spring_estimator.mode``, ``winch_controller.model_estimator.mode``), so the
controller node stays free of any experiment schedule. Which run of the scenario file is
played: ``experiment.run`` (default the first of ``cosim.runs``), shared with one_dof_sim.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from reathm_common.params import ParameterError, get_str
from reathm_common.rig import Rig

from reathm_sim.scenarios import RunPlan, Scenario

__all__ = ["SettingChange", "run_plan_from_params", "force_controlled_winch",
           "controller_schedule", "ScenarioPlayer",
           "CONTROLLER_PARAMETER", "ADAPTIVE_PARAMETER", "SPRING_MODE_PARAMETER",
           "MODEL_MODE_PARAMETER"]

CONTROLLER_PARAMETER = "winch_controller.controller"
ADAPTIVE_PARAMETER = "winch_controller.prediction.adaptive"
SPRING_MODE_PARAMETER = "winch_controller.spring_estimator.mode"
MODEL_MODE_PARAMETER = "winch_controller.model_estimator.mode"


@dataclass(frozen=True)
class SettingChange:
    """Set ``parameter`` of every winch controller to ``value`` at scenario time ``time``."""

    time: float            # s, since the start of the run
    phase: int             # index into the run's phases
    parameter: str
    value: str | bool


def run_plan_from_params(params: Mapping[str, Any], scenario: Scenario) -> RunPlan:
    """The run named by ``experiment.run`` (default: the scenario's first run)."""
    name = get_str(params, "experiment.run", scenario.runs[0].name)
    for plan in scenario.runs:
        if plan.name == name:
            return plan
    raise ParameterError("experiment.run", f"the scenario '{scenario.name}' has no run {name!r} "
                                           f"(has {[plan.name for plan in scenario.runs]})")


def force_controlled_winch(params: Mapping[str, Any], rig: Rig) -> str:
    """``cosim.winch``, the cable under force control (actuator 1 of J-3 Fig. 9); default the
    rig's first cable. reathm-cosim and one_dof_sim read it here."""
    winch = get_str(params, "cosim.winch", rig.cable_names[0])
    if winch not in rig.cable_names:
        raise ParameterError("cosim.winch", f"{winch!r} is not a cable of rig '{rig.name}' "
                                            f"(has {list(rig.cable_names)})")
    return winch


def controller_schedule(plan: RunPlan) -> tuple[SettingChange, ...]:
    """Every controller setting of the run, in time order: at t = 0 the estimator modes (when
    the run sets them) and the first phase's controller and horizon adaptation, then at each
    phase boundary what changes."""
    changes: list[SettingChange] = []
    for parameter, mode in ((SPRING_MODE_PARAMETER, plan.spring_estimator_mode),
                            (MODEL_MODE_PARAMETER, plan.model_estimator_mode)):
        if mode is not None:
            changes.append(SettingChange(0.0, 0, parameter, mode))
    start = 0.0
    controller: str | None = None
    adaptive: bool | None = None
    for phase, (name, duration, phase_adaptive) in enumerate(
            zip(plan.phase_controllers, plan.phase_durations, plan.phase_adaptive)):
        if name != controller:
            changes.append(SettingChange(start, phase, CONTROLLER_PARAMETER, name))
            controller = name
        if phase_adaptive is not None and phase_adaptive != adaptive:
            changes.append(SettingChange(start, phase, ADAPTIVE_PARAMETER, bool(phase_adaptive)))
            adaptive = phase_adaptive
        start += duration
    return tuple(changes)


class ScenarioPlayer:
    """f_c(t) for the cables under force control and the controller settings due by t.

    Raises ParameterError when the scenario's target force can leave the rig's
    [f_min, f_max] of any of ``cables``.
    """

    def __init__(self, scenario: Scenario, plan: RunPlan, rig: Rig, cables: Sequence[str]):
        if not cables:
            raise ParameterError("force_profile.cables", "names no cable")
        unknown = [cable for cable in cables if cable not in rig.cable_names]
        if unknown:
            raise ParameterError("force_profile.cables",
                                 f"{unknown} are not cables of rig '{rig.name}' "
                                 f"(has {list(rig.cable_names)})")
        target = scenario.target_force
        lowest, highest = target.mean - target.amplitude, target.mean + target.amplitude
        for cable in cables:
            index = rig.cable_names.index(cable)
            f_min, f_max = float(rig.force_min[index]), float(rig.force_max[index])
            if lowest < f_min or highest > f_max:
                raise ParameterError("cosim.target_force.mean",
                                     f"f_c spans [{lowest:g}, {highest:g}] N, outside [{f_min:g}, "
                                     f"{f_max:g}] N of {cable} (rig.force_min / rig.force_max)")
        self.scenario = scenario
        self.plan = plan
        self.cables = tuple(cables)
        self.schedule = controller_schedule(plan)
        self._boundaries = np.cumsum(plan.phase_durations)
        self._next_change = 0

    @property
    def duration(self) -> float:
        """s, the length of the run."""
        return self.plan.duration

    def target_forces(self, time: float) -> list[float]:
        """f_c of every cable at scenario time ``time`` (J-3 Table 2b), N."""
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time}")
        force = self.scenario.target_force(time)
        return [force] * len(self.cables)

    def phase_index(self, time: float) -> int:
        """The phase the run is in at ``time`` (the last one after the end)."""
        index = int(np.searchsorted(self._boundaries, time, side="right"))
        return min(index, len(self._boundaries) - 1)

    def controller_at(self, time: float) -> str:
        return self.plan.phase_controllers[self.phase_index(time)]

    def due_changes(self, time: float) -> list[SettingChange]:
        """The settings that fall due up to ``time`` and were not returned before."""
        due = []
        while (self._next_change < len(self.schedule)
               and self.schedule[self._next_change].time <= time):
            due.append(self.schedule[self._next_change])
            self._next_change += 1
        return due
