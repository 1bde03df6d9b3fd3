"""The experiment sequence the simulator runs: hold the platform until the loop is closed,
release it, run for the planned duration, finish.

The loop counts as closed when every winch has been receiving normal (not safe-mode)
commands, none older than ``command_timeout``, for ``settle_time`` without a break. This is
an event the simulator observes, not a guessed start-up delay.

Limits: ``duration`` at most ``MAX_DURATION`` = 12 h; ``start_timeout`` at most
``MAX_START_TIMEOUT`` = 1 h; ``settle_time`` shorter than ``start_timeout`` (else the loop can
never count as closed in time and every run fails); ``command_timeout`` at most
``settle_time`` (a command older than the settling time cannot show a closed loop).
"""
from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from reathm_common.params import ParameterError, get_float, get_str

__all__ = ["Phase", "ExperimentPlan", "ExperimentSequencer", "experiment_plan_from_params",
           "MAX_DURATION", "MAX_START_TIMEOUT", "DEFAULT_SETTLE_TIME", "DEFAULT_START_TIMEOUT",
           "DEFAULT_COMMAND_TIMEOUT"]

#: Longest run after release, s.
MAX_DURATION = 12 * 3600.0
#: Longest wait for the loop to close, s.
MAX_START_TIMEOUT = 3600.0


class Phase(enum.Enum):
    HOLDING = "holding"        # platform held at the initial offset, waiting for the loop
    RUNNING = "running"        # released
    FINISHED = "finished"      # ran for the planned duration after release
    FAILED = "failed"          # the loop never closed within start_timeout


#: Defaults of the optional ``experiment.*`` keys, s: every reader takes them from here.
DEFAULT_SETTLE_TIME = 2.0
DEFAULT_START_TIMEOUT = 60.0
DEFAULT_COMMAND_TIMEOUT = 0.1


@dataclass(frozen=True)
class ExperimentPlan:
    duration: float                                   # s, run time after release
    settle_time: float = DEFAULT_SETTLE_TIME          # s, closed loop before release
    start_timeout: float = DEFAULT_START_TIMEOUT      # s, to close the loop after start
    command_timeout: float = DEFAULT_COMMAND_TIMEOUT  # s, a winch whose last command is older
                                                      # is not in the loop
    name: str = "experiment"                          # a label for logs and reports

    def __post_init__(self) -> None:
        for name in ("duration", "settle_time", "start_timeout", "command_timeout"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be a positive number of seconds, got {value}")
        problem = _plan_problem(self.duration, self.settle_time, self.start_timeout,
                                self.command_timeout)
        if problem is not None:
            raise ValueError(f"{problem[0]} {problem[1]}")


def _plan_problem(duration: float, settle_time: float, start_timeout: float,
                  command_timeout: float) -> tuple[str, str] | None:
    """(name, problem) of the first value out of its limit (module docstring), or None."""
    if duration > MAX_DURATION:
        return "duration", f"must be <= {MAX_DURATION:g} s (12 h), got {duration:g}"
    if start_timeout > MAX_START_TIMEOUT:
        return "start_timeout", f"must be <= {MAX_START_TIMEOUT:g} s, got {start_timeout:g}"
    if settle_time >= start_timeout:
        return "settle_time", (f"must be shorter than start_timeout ({start_timeout:g} s), "
                               f"got {settle_time:g}: the loop could never close in time")
    if command_timeout > settle_time:
        return "command_timeout", (f"must be <= settle_time ({settle_time:g} s), "
                                   f"got {command_timeout:g}")
    return None


def experiment_plan_from_params(params: Mapping[str, Any], *, duration: float | None = None,
                                command_period: float = 0.0) -> ExperimentPlan:
    """``experiment.duration`` (required unless ``duration`` is given: a simulator that takes
    it from a scenario's run), ``.settle_time``, ``.start_timeout``, ``.command_timeout``
    (seconds, defaults ``DEFAULT_*``). ``command_period``: the period at which commands
    arrive (e.g. the winch controllers' control period); ``command_timeout`` must be at least
    that, else a winch drops out of the loop between two commands."""
    values = {"duration": (get_float(params, "experiment.duration") if duration is None
                           else float(duration)),
              "settle_time": get_float(params, "experiment.settle_time", DEFAULT_SETTLE_TIME),
              "start_timeout": get_float(params, "experiment.start_timeout",
                                         DEFAULT_START_TIMEOUT),
              "command_timeout": get_float(params, "experiment.command_timeout",
                                           DEFAULT_COMMAND_TIMEOUT)}
    for name, value in values.items():
        if value <= 0.0:
            raise ParameterError(f"experiment.{name}", f"must be > 0 s, got {value}")
    if values["command_timeout"] < command_period:
        raise ParameterError("experiment.command_timeout",
                             f"must be >= the command period {command_period:g} s, "
                             f"got {values['command_timeout']:g}")
    problem = _plan_problem(**values)
    if problem is not None:
        raise ParameterError(f"experiment.{problem[0]}", problem[1])
    return ExperimentPlan(**values, name=get_str(params, "experiment.name", "experiment"))


class ExperimentSequencer:
    """Decides, from the commands the winches receive, when to release and when to stop."""

    def __init__(self, plan: ExperimentPlan, cable_count: int):
        self.plan = plan
        self._last_normal_command = [-math.inf] * cable_count
        self._closed_since: float | None = None
        self.phase = Phase.HOLDING
        self.release_time: float | None = None

    def on_command(self, cable_index: int, time: float, safe_mode: bool) -> None:
        if safe_mode:
            self._last_normal_command[cable_index] = -math.inf
        else:
            self._last_normal_command[cable_index] = time

    def loop_closed(self, time: float) -> bool:
        return all(time - last <= self.plan.command_timeout for last in self._last_normal_command)

    def update(self, time: float) -> Phase:
        """Advance the sequence to ``time``; a change to RUNNING means: release now."""
        if self.phase is Phase.HOLDING:
            if self.loop_closed(time):
                if self._closed_since is None:
                    self._closed_since = time
                if time - self._closed_since >= self.plan.settle_time:
                    self.phase, self.release_time = Phase.RUNNING, time
            else:
                self._closed_since = None
                if time >= self.plan.start_timeout:
                    self.phase = Phase.FAILED
        elif self.phase is Phase.RUNNING and time - self.release_time >= self.plan.duration:
            self.phase = Phase.FINISHED
        return self.phase
