"""The J-3 test scenarios (J-3 Tables 1 and 2) as data: trajectories, target forces, runs.

A scenario file (``config/scenarios/*.yaml``, ROS 2 parameter form) holds ``cosim.*`` keys::

    cosim:
      name: test_09
      rig_file: ../rigs/one_dof_rig.yaml     # loaded first, relative to the scenario file
      seed: 9
      trajectory:                            # theta_c2 = Delta_0 + Delta_theta_c2 cos(phase)
        amplitude: 2.0944                    # rad, Delta_theta_c2 (Table 2: 2 pi / 3)
        periods: [4.0]                       # s, T_2 values, in order
        cycles_per_period: 10                # periods of each T_2 before the next (sweeps)
        steps: 1                             # number of T_2 values (from first to last)
        spacing: linear                      # linear | geometric steps between first and last
        ramp_time: 4.0                       # s, amplitude ramp at start
        start_time: 0.0                      # s
        repeat: false                        # restart the sweep after the last step
      target_force:
        mean: 8.0                            # N
        amplitude: 0.0                       # N, f_c = mean + amplitude sin(phase)
        periods: [10.0]                      # s, T_c values (Table 2 sweeping: decreasing)
        cycles_per_period: 1
        steps: 1
        start_time: 0.0                      # s, f_c = mean before
        repeat: false
      added_delay_times: [0.0]               # s, when each artificial control delay starts
      added_delay_values: [0.0]              # s, J-3 Test 5/8 artificial delay tau_add
      warmup: 2.0                            # s excluded from the metrics at the start
      runs: [main]                           # one simulation per run name
      main:
        phase_controllers: [feedforward, predictive, model_correcting]
        phase_durations: [120.0, 120.0, 120.0]  # s (omitted: one phase over the trajectory)
        phase_adaptive: [false, true, true]     # eq. (20) on or off in each phase (optional)
        spring_estimator_mode: offline          # optional, overrides winch_controller
        model_estimator_mode: adapt             # optional

A trajectory with ``steps`` > 1 sweeps T from periods[0] to periods[-1] in linear or geometric
steps (two values given) or through the listed values (``steps`` equal to their number),
``cycles_per_period`` periods each; the phase is accumulated so the signal stays continuous
across a change of period.

Limits (a value outside makes the run meaningless or endless; each raises ParameterError
naming the key):

* every period of a sweep in [``MIN_SIGNAL_PERIOD``, ``MAX_RUN_DURATION``] = [0.2 s, 12 h]
  (a faster signal is what the 10 Hz low-pass of MAE*, J-3 eq. (6), removes); at most
  ``MAX_SWEEP_STEPS`` = 10,000 steps and ``MAX_CYCLES_PER_PERIOD`` = 100,000 cycles a step;
* ``trajectory.amplitude`` <= ``MAX_TRAJECTORY_AMPLITUDE`` = 100 rad (J-3 Table 2: 2 pi / 3);
* start and ramp times, ``warmup`` and every run (the sum of its ``phase_durations``, or the
  trajectory sweep when omitted) at most ``MAX_RUN_DURATION`` = 12 h (the J-3 sweep of
  Tests 6/10/11 runs 69 min); at most ``MAX_PHASES`` = 1,000 phases a run, ``MAX_RUNS`` = 100
  runs and ``MAX_DELAY_STEPS`` = 10,000 added-delay steps;
* ``added_delay_values`` in [0, ``MAX_ADDED_DELAY``] = [0, 1] s (J-3 Test 5 adds 5-10 ms);
* f_c = mean +- amplitude within [f_min, f_max] of every force-controlled cable
  (:func:`check_target_force`, run by reathm-cosim and the force_profile node's
  :class:`~reathm_sim.scenario_player.ScenarioPlayer` once the rig is known): the supervisor
  would clamp a target outside and MAE* would measure the clamp, not the controller.

What the MAE* analysis of reathm-cosim needs on top (a warm-up shorter than the run, every
phase long enough after warm-up and settling) is :func:`check_metric_windows`.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from reathm_common.params import (
    ParameterError,
    get_bool,
    get_choice,
    get_float,
    get_float_array,
    get_int,
    get_str,
    get_str_array,
)
from reathm_common.rig import Rig, check_force_in_bounds
from reathm_winch_driver.config import ESTIMATOR_MODES
from reathm_winch_driver.control_laws import control_law_names

__all__ = ["PeriodicSweep", "Trajectory", "TargetForce", "RunPlan", "Scenario",
           "scenario_from_params", "check_target_force", "check_metric_windows",
           "MAX_RUN_DURATION", "MIN_SIGNAL_PERIOD", "MIN_METRIC_WINDOW", "DEFAULT_WARMUP",
           "DEFAULT_SETTLE_TIME"]

#: Longest run, start time, ramp or warm-up, s (12 h; the J-3 sweep runs 69 min).
MAX_RUN_DURATION = 12 * 3600.0
#: Shortest period of a trajectory or target-force sweep, s: twice the period of the 10 Hz
#: MAE* low-pass (J-3 eq. (6)); a faster signal would be filtered out of the metric.
MIN_SIGNAL_PERIOD = 0.2
#: Most steps of a sweep, cycles per step, phases per run, runs, added-delay steps.
MAX_SWEEP_STEPS = 10_000
MAX_CYCLES_PER_PERIOD = 100_000
MAX_PHASES = 1_000
MAX_RUNS = 100
MAX_DELAY_STEPS = 10_000
#: Largest artificial control delay tau_add, s (J-3 Test 5 adds 5 and 10 ms).
MAX_ADDED_DELAY = 1.0
#: Largest trajectory amplitude Delta_theta_c2, rad (J-3 Table 2: 2 pi / 3).
MAX_TRAJECTORY_AMPLITUDE = 100.0
#: Shortest stretch of a phase that MAE* is computed over, s, after the warm-up and the
#: settling time: ten periods of the 10 Hz low-pass of J-3 eq. (6).
MIN_METRIC_WINDOW = 1.0
#: Defaults of ``cosim.warmup`` (s left out of MAE* at the start of a run) and
#: ``cosim.settle_time`` (s left out after the start of each controller phase); the
#: co-simulation and the bag analysis of a scenario run both read them from here.
DEFAULT_WARMUP = 2.0
DEFAULT_SETTLE_TIME = 10.0


@dataclass(frozen=True)
class PeriodicSweep:
    """A harmonic signal whose period steps through ``periods`` (J-3 Table 2).

    ``periods`` lists every period used, ``cycles_per_period`` cycles each; with ``repeat``
    the list restarts after the last step.
    """

    periods: tuple[float, ...]
    cycles_per_period: int = 1
    start_time: float = 0.0
    repeat: bool = False

    def __post_init__(self) -> None:
        if not self.periods or not all(math.isfinite(p) and p > 0.0 for p in self.periods):
            raise ValueError(f"periods must be positive, got {self.periods}")
        if self.cycles_per_period < 1:
            raise ValueError(f"cycles_per_period must be >= 1, got {self.cycles_per_period}")
        step_lengths = np.array(self.periods) * self.cycles_per_period
        object.__setattr__(self, "_boundaries", np.concatenate(([0.0], np.cumsum(step_lengths))))
        # Phase at each boundary: cycles_per_period full cycles per step.
        object.__setattr__(self, "_phases", 2.0 * math.pi * self.cycles_per_period
                           * np.arange(len(self.periods) + 1))

    @property
    def duration(self) -> float:
        """Time to run through every step once, s."""
        return float(self._boundaries[-1])

    def _locate(self, time: float) -> tuple[int, float, float]:
        """(step index, time into the sweep, phase offset from repeats)."""
        local = time - self.start_time
        offset = 0.0
        if self.repeat and local >= self.duration:
            laps = math.floor(local / self.duration)
            local -= laps * self.duration
            offset = laps * float(self._phases[-1])
        index = int(np.searchsorted(self._boundaries, local, side="right")) - 1
        index = min(max(index, 0), len(self.periods) - 1)
        return index, local, offset

    def phase(self, time: float) -> float:
        """Accumulated phase, rad (0 at ``start_time``, continuous)."""
        if time <= self.start_time:
            return 0.0
        index, local, offset = self._locate(time)
        return (offset + float(self._phases[index])
                + 2.0 * math.pi * (local - self._boundaries[index]) / self.periods[index])

    def period_at(self, time: float) -> float:
        """The period in force at ``time``, s."""
        return self.periods[self._locate(max(time, self.start_time))[0]]

    def step_index(self, time: float) -> int:
        return self._locate(max(time, self.start_time))[0]

    def cycle_index(self, time: float) -> int:
        """Number of whole cycles completed since start_time."""
        return int(math.floor(self.phase(time) / (2.0 * math.pi)))


@dataclass(frozen=True)
class Trajectory:
    """theta_c2(t) = Delta_0 + ramp(t) Delta_theta_c2 cos(phase(t)) (J-3 Table 2a)."""

    amplitude: float
    sweep: PeriodicSweep
    ramp_time: float = 0.0

    def offset_from_rest(self, time: float) -> float:
        """theta_c2 - Delta_0, rad; the amplitude ramps up over ``ramp_time`` from start_time."""
        if not self.amplitude or time <= self.sweep.start_time:
            return 0.0
        ramp = (1.0 if self.ramp_time <= 0.0
                else min((time - self.sweep.start_time) / self.ramp_time, 1.0))
        return ramp * self.amplitude * math.cos(self.sweep.phase(time))


@dataclass(frozen=True)
class TargetForce:
    """f_c(t) = mean + amplitude sin(phase(t)) (J-3 Table 2b)."""

    mean: float
    amplitude: float
    sweep: PeriodicSweep

    def __call__(self, time: float) -> float:
        if not self.amplitude or time < self.sweep.start_time:
            return self.mean
        return self.mean + self.amplitude * math.sin(self.sweep.phase(time))


@dataclass(frozen=True)
class RunPlan:
    """One simulation of the scenario: phases of controllers and estimator modes."""

    name: str
    phase_controllers: tuple[str, ...]
    phase_durations: tuple[float, ...]
    phase_adaptive: tuple[bool | None, ...]
    spring_estimator_mode: str | None
    model_estimator_mode: str | None

    @property
    def duration(self) -> float:
        return float(sum(self.phase_durations))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    seed: int
    trajectory: Trajectory
    target_force: TargetForce
    added_delay_times: tuple[float, ...]
    added_delay_values: tuple[float, ...]
    warmup: float
    runs: tuple[RunPlan, ...]

    def added_delay(self, time: float) -> float:
        """The artificial control delay tau_add in force at ``time``, s."""
        index = int(np.searchsorted(self.added_delay_times, time, side="right")) - 1
        return 0.0 if index < 0 else self.added_delay_values[index]


def _sweep(params: Mapping[str, Any], prefix: str, default_period: float) -> PeriodicSweep:
    periods = get_float_array(params, f"{prefix}.periods", [default_period], min_length=1)
    if len(periods) > MAX_SWEEP_STEPS:
        raise ParameterError(f"{prefix}.periods", f"at most {MAX_SWEEP_STEPS} values, "
                                                  f"got {len(periods)}")
    if any(not MIN_SIGNAL_PERIOD <= period <= MAX_RUN_DURATION for period in periods):
        raise ParameterError(f"{prefix}.periods",
                             f"every period must lie in [{MIN_SIGNAL_PERIOD}, "
                             f"{MAX_RUN_DURATION:g}] s (a faster signal is removed by the "
                             f"10 Hz MAE* low-pass), got {periods}")
    steps = get_int(params, f"{prefix}.steps", len(periods), minimum=1, maximum=MAX_SWEEP_STEPS)
    spacing = get_choice(params, f"{prefix}.spacing", ("linear", "geometric"), "linear")
    if steps != len(periods):
        if len(periods) != 2:
            raise ParameterError(f"{prefix}.steps",
                                 "give either every period or [first, last] to sweep")
        space = np.linspace if spacing == "linear" else np.geomspace
        periods = list(space(periods[0], periods[1], steps)) if steps > 1 else [periods[0]]
    return PeriodicSweep(periods=tuple(float(p) for p in periods),
                         cycles_per_period=get_int(params, f"{prefix}.cycles_per_period", 1,
                                                   minimum=1, maximum=MAX_CYCLES_PER_PERIOD),
                         start_time=get_float(params, f"{prefix}.start_time", 0.0, minimum=0.0,
                                              maximum=MAX_RUN_DURATION),
                         repeat=get_bool(params, f"{prefix}.repeat", False))


def check_target_force(scenario: Scenario, rig: Rig, cables: Sequence[str]) -> None:
    """Refuse a target force f_c = mean +- amplitude (J-3 Table 2b) that leaves [f_min, f_max]
    of any of ``cables``, naming the key (ParameterError)."""
    target = scenario.target_force
    check_force_in_bounds(rig, "cosim.target_force.mean", target.mean, list(cables))
    check_force_in_bounds(rig, "cosim.target_force.amplitude",
                          (target.mean - target.amplitude, target.mean + target.amplitude),
                          list(cables))


def check_metric_windows(scenario: Scenario, plans: Sequence[RunPlan], settle_time: float) -> None:
    """Refuse runs whose MAE* (J-3 eq. (6)) would be computed over nothing: a warm-up
    (``cosim.warmup``) not shorter than the run, or a phase that leaves less than
    ``MIN_METRIC_WINDOW`` s after the warm-up and ``settle_time`` (``cosim.settle_time``, from
    the phase's start). Raises ParameterError naming the key."""
    for plan in plans:
        if scenario.warmup >= plan.duration:
            raise ParameterError("cosim.warmup",
                                 f"{scenario.warmup:g} s must be shorter than run "
                                 f"'{plan.name}' ({plan.duration:g} s)")
        start = 0.0
        for index, (controller, duration) in enumerate(zip(plan.phase_controllers,
                                                           plan.phase_durations)):
            begin = max(start + settle_time, scenario.warmup)
            window = start + duration - begin
            if window < MIN_METRIC_WINDOW:
                raise ParameterError(
                    f"cosim.{plan.name}.phase_durations[{index}]",
                    f"phase {index} ({controller}, {duration:g} s from {start:g} s) leaves "
                    f"{max(window, 0.0):g} s for MAE* after cosim.warmup = {scenario.warmup:g} s "
                    f"and cosim.settle_time = {settle_time:g} s; the 10 Hz low-pass of J-3 "
                    f"eq. (6) needs at least {MIN_METRIC_WINDOW:g} s")
            start += duration


def scenario_from_params(params: Mapping[str, Any]) -> Scenario:
    """Build the scenario from flat ``cosim.*`` keys (errors name the key)."""
    trajectory_sweep = _sweep(params, "cosim.trajectory", 4.0)
    trajectory = Trajectory(
        amplitude=get_float(params, "cosim.trajectory.amplitude", 0.0, minimum=0.0,
                            maximum=MAX_TRAJECTORY_AMPLITUDE),
        sweep=trajectory_sweep,
        ramp_time=get_float(params, "cosim.trajectory.ramp_time", 0.0, minimum=0.0,
                            maximum=MAX_RUN_DURATION))
    target = TargetForce(
        mean=get_float(params, "cosim.target_force.mean", 8.0),
        amplitude=get_float(params, "cosim.target_force.amplitude", 0.0, minimum=0.0),
        sweep=_sweep(params, "cosim.target_force", 10.0))
    delay_times = get_float_array(params, "cosim.added_delay_times", [0.0], min_length=1)
    if len(delay_times) > MAX_DELAY_STEPS:
        raise ParameterError("cosim.added_delay_times", f"at most {MAX_DELAY_STEPS} values, "
                                                        f"got {len(delay_times)}")
    delay_values = get_float_array(params, "cosim.added_delay_values", [0.0],
                                   length=len(delay_times))
    if any(b < a for a, b in zip(delay_times, delay_times[1:])):
        raise ParameterError("cosim.added_delay_times", "must be non-decreasing")
    if any(b < a for a, b in zip(delay_values, delay_values[1:])) or min(delay_values) < 0.0:
        raise ParameterError("cosim.added_delay_values",
                             "must be >= 0 and non-decreasing (a command cannot overtake another)")
    if max(delay_values) > MAX_ADDED_DELAY:
        raise ParameterError("cosim.added_delay_values",
                             f"must be <= {MAX_ADDED_DELAY} s, got {max(delay_values):g}")
    runs = []
    run_names = get_str_array(params, "cosim.runs", ["main"], min_length=1)
    if len(run_names) > MAX_RUNS:
        raise ParameterError("cosim.runs", f"at most {MAX_RUNS} runs, got {len(run_names)}")
    for run_name in run_names:
        prefix = f"cosim.{run_name}"
        controllers = get_str_array(params, f"{prefix}.phase_controllers", min_length=1,
                                    unique=False)
        if len(controllers) > MAX_PHASES:
            raise ParameterError(f"{prefix}.phase_controllers",
                                 f"at most {MAX_PHASES} phases, got {len(controllers)}")
        known_laws = control_law_names()   # the registry now: laws registered since import too
        for index, controller in enumerate(controllers):
            if controller not in known_laws:
                raise ParameterError(f"{prefix}.phase_controllers[{index}]",
                                     f"must be one of {list(known_laws)}, "
                                     f"got {controller!r}")
        durations_key = f"{prefix}.phase_durations"
        if durations_key not in params and len(controllers) > 1:
            raise ParameterError(durations_key, "missing (required with several phases)")
        durations = get_float_array(params, durations_key,
                                    [trajectory_sweep.start_time + trajectory_sweep.duration],
                                    length=len(controllers))
        if any(duration <= 0.0 for duration in durations):
            raise ParameterError(f"{prefix}.phase_durations", f"must be > 0, got {durations}")
        if sum(durations) > MAX_RUN_DURATION:
            raise ParameterError(durations_key if durations_key in params else
                                 "cosim.trajectory.periods",
                                 f"the run '{run_name}' would last {sum(durations):g} s, more "
                                 f"than {MAX_RUN_DURATION:g} s (12 h)")
        adaptive_key = f"{prefix}.phase_adaptive"
        if adaptive_key in params:
            value = params[adaptive_key]
            if not isinstance(value, (list, tuple)) or len(value) != len(controllers) \
                    or not all(isinstance(item, bool) for item in value):
                raise ParameterError(adaptive_key,
                                     f"expected {len(controllers)} booleans, got {value!r}")
            adaptive = tuple(value)
        else:
            adaptive = (None,) * len(controllers)
        modes = []
        for which in ("spring_estimator_mode", "model_estimator_mode"):
            key = f"{prefix}.{which}"
            mode = get_str(params, key) if key in params else None
            if mode is not None and mode not in ESTIMATOR_MODES:
                raise ParameterError(key, f"must be one of {list(ESTIMATOR_MODES)}, got {mode!r}")
            modes.append(mode)
        runs.append(RunPlan(name=run_name, phase_controllers=tuple(controllers),
                            phase_durations=tuple(durations), phase_adaptive=adaptive,
                            spring_estimator_mode=modes[0], model_estimator_mode=modes[1]))
    return Scenario(
        name=get_str(params, "cosim.name"),
        description=params.get("cosim.description", "") if isinstance(
            params.get("cosim.description", ""), str) else "",
        seed=get_int(params, "cosim.seed", 0, minimum=0),
        trajectory=trajectory,
        target_force=target,
        added_delay_times=tuple(delay_times),
        added_delay_values=tuple(delay_values),
        warmup=get_float(params, "cosim.warmup", DEFAULT_WARMUP, minimum=0.0,
                         maximum=MAX_RUN_DURATION),
        runs=tuple(runs),
    )

