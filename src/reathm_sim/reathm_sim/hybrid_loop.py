"""In-process co-simulation of the whole ReaTHM loop: the very cores the real-time graph runs,
composed with no DDS in between, deterministic and faster than real time.

    numerical substructure -> load reference -> force allocation -> winch controllers -> basin

Every control cycle (5 ms) at t_k:

1. the basin is integrated to t_k; motion-capture samples delivered by t_k go through the
   numerical substructure (w_I), the delay compensation (w_ref) and the allocation (f_c); each
   f_c reaches the controllers ``pipeline_delay`` after the pose's delivery (the DDS hops of the
   graph, measured from its bags);
2. each winch controller observes its winch state of t_k and commands theta_c for the latest
   f_c it has; theta_c reaches the drive ``command_delay`` later, then the servo delay tau_cs.

Used for design studies and for regression tests of the loop's physics (the graph test checks
the real processes); the report's decay analysis applies to its records unchanged.
"""
from __future__ import annotations

import heapq
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reathm_allocation.config import allocator_from_params
from reathm_allocation.kinematics import structure_matrix
from reathm_common.params import get_float
from reathm_common.rig import rig_from_params
from reathm_numerical.config import load_reference_from_params, substructure_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params
from reathm_winch_driver.config import controller_config_from_params
from reathm_winch_driver.controllers import WinchForceController

__all__ = ["HybridLoopRecord", "run_hybrid_loop"]


@dataclass
class HybridLoopRecord:
    """Time series of one run, sampled every control cycle (times in s from start)."""

    release_time: float
    times: list[float] = field(default_factory=list)
    pose: list[np.ndarray] = field(default_factory=list)          # measured (latest mocap)
    twin_pose: list[np.ndarray] = field(default_factory=list)
    target_forces: list[np.ndarray] = field(default_factory=list)
    true_forces: list[np.ndarray] = field(default_factory=list)
    safe_mode: list[bool] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"times": np.array(self.times), "pose": np.array(self.pose),
                "twin_pose": np.array(self.twin_pose),
                "target_forces": np.array(self.target_forces),
                "true_forces": np.array(self.true_forces), "safe_mode": np.array(self.safe_mode)}


def run_hybrid_loop(params: Mapping[str, Any], *, hold: float = 1.0,
                    pipeline_delay: float | None = None,
                    command_delay: float | None = None) -> HybridLoopRecord:
    """Run the experiment of ``params`` (rig + experiment parameter files, merged): hold the
    platform for ``hold`` seconds of closed loop, release it, run ``experiment.duration``."""
    rig = rig_from_params(params)
    substructure = substructure_from_params(params)
    reference = load_reference_from_params(params)
    allocator = allocator_from_params(params, rig)
    controllers = [WinchForceController(controller_config_from_params(params, name))
                   for name in rig.cable_names]
    period = controllers[0].config.control_period
    duration = get_float(params, "experiment.duration")
    pipeline_delay = get_float(params, "cosim.pipeline_delay", 0.003) if pipeline_delay is None else pipeline_delay
    command_delay = get_float(params, "cosim.command_delay", 0.0005) if command_delay is None else command_delay
    sim = BasinSimulation(basin_config_from_params(params), rig, substructure.load)
    dofs = list(rig.controlled_dofs)
    exit_points, anchors = rig.exit_points, rig.anchors

    pending_targets: list[tuple[float, int, np.ndarray, float]] = []   # (arrival, seq, f_c, stamp)
    pending_commands: list[tuple[float, int, int, float]] = []         # (arrival, seq, cable, theta_c)
    sequence = 0
    target = np.full(rig.cable_count, rig.safe_pretension)
    target_stamp = -np.inf
    warm_start = None
    latest_pose = sim.pose
    record = HybridLoopRecord(release_time=hold)
    steps = int(round((hold + duration) / period))
    for step in range(steps + 1):
        time = step * period
        while pending_commands and pending_commands[0][0] <= time:
            arrival, _, cable, angle = heapq.heappop(pending_commands)
            sim.advance_to(arrival)
            sim.command(cable, max(arrival, sim.time), angle)
        sim.advance_to(time)
        if step * period >= hold and not sim.released:
            sim.release()
        for sample in sim.pop_pose_samples():
            latest_pose = sample.pose
            load = substructure.load(sample.acquisition_time, sample.pose)
            w_ref = reference.push(sample.acquisition_time, load)
            W = structure_matrix(sample.pose, exit_points, anchors, dofs)
            solution = allocator.solve(W, w_ref[dofs], warm_start=warm_start)
            if solution.converged:
                warm_start = solution
            delivered = sample.acquisition_time + sim.config.mocap.delay
            heapq.heappush(pending_targets, (delivered + pipeline_delay, sequence,
                                             solution.forces.copy(), sample.acquisition_time))
            sequence += 1
        while pending_targets and pending_targets[0][0] <= time:
            _, _, target, target_stamp = heapq.heappop(pending_targets)
        safe = False
        for index, (controller, reading) in enumerate(zip(controllers, sim.winch_readings())):
            controller.observe(time, reading.drum_angle, reading.shaft_angle, reading.measured_force)
            output = controller.command(time, float(target[index]), target_stamp)
            safe = safe or output.safe_mode
            heapq.heappush(pending_commands, (time + command_delay, sequence, index,
                                              output.shaft_angle_command))
            sequence += 1
        record.times.append(time)
        record.pose.append(latest_pose.copy())
        record.twin_pose.append(sim.twin_pose.copy())
        record.target_forces.append(np.array(target, dtype=float))
        record.true_forces.append(sim.cable_forces.copy())
        record.safe_mode.append(safe)
    return record
