"""basin_sim: everything physical in the loop, in real time (reathm_sim.basin.BasinSimulation).

Publishes at the configured rate (200 Hz): /reathm/platform/pose (motion capture: delayed,
noisy, stamped with its acquisition time), /reathm/winch/<name>/state (encoders, load cell),
/reathm/sim/pose (the true pose of the hybrid platform), /reathm/sim/ideal_pose (the ideal
unpartitioned twin) and /reathm/sim/cable_forces (the true tensions), the last three for
logging, stamped with the sample instant like the winch states. Subscribes
/reathm/winch/<name>/command: each theta_c reaches its drive when it is received; with ideal
actuators (``sim.actuators: ideal``, the force delay alone) it subscribes /reathm/cables/target
instead, and each f_c pulls from its receipt.
Sim time 0 is the node's start; stamps are ROS time.
Holds the barge at the initial offset until the loop is closed, releases it, runs for
experiment.duration and exits. Service ~/tare zeroes the load cells of the cables it names,
all when it names none (reathm_msgs/srv/Tare).
"""
from __future__ import annotations

import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from reathm_common import wire
from reathm_common.rig import rig_from_params
from reathm_common.ros import (
    ERROR, OK, Diagnostics, recorded_parameters, check_node_parameters, create_grid_timer,
    create_wire_publisher, create_wire_subscription, now_seconds, pose_bytes, run_node,
    stamp_to_seconds,
)
from reathm_msgs.msg import CableForces, WinchCommand, WinchState
from reathm_msgs.srv import Tare
from reathm_numerical.config import substructure_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params
from reathm_sim.experiment import ExperimentSequencer, Phase, experiment_plan_from_params
from reathm_sim.nodes.sequence import follow_sequence
from reathm_sim.sample_grid import SampleGrid

#: How long before each sample instant the simulator's timer ticks, s (a quarter of the
#: period at most): above the timer's usual latency (about 0.3 ms on the test VM), and
#: short, since a command that arrives while the tick waits for its instant is taken after it.
TICK_LEAD = 5e-4


class _RecentTimes:
    """The last ``size`` durations (s), for their median and 99th percentile on /diagnostics."""

    def __init__(self, size: int):
        self._values = np.zeros(size)
        self.count = 0          # added so far

    @property
    def kept(self) -> int:
        return min(self.count, self._values.size)

    def add(self, seconds: float) -> None:
        self._values[self.count % self._values.size] = seconds
        self.count += 1

    def values(self, prefix: str) -> dict[str, str]:
        """``<prefix>_median_ms`` and ``<prefix>_p99_ms`` (at least one added)."""
        kept = self._values[:self.kept] * 1e3
        return {f"{prefix}_median_ms": f"{np.median(kept):.3f}",
                f"{prefix}_p99_ms": f"{np.percentile(kept, 99):.3f}"}


class BasinSimNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("basin_sim", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._rig = rig_from_params(params)
        config = basin_config_from_params(params)
        plan = experiment_plan_from_params(params)
        substructure = substructure_from_params(params)
        check_node_parameters(self, params, owned=("rig", "sim", "experiment", "numerical"))
        # ROS time of sim time 0: now, before the twin's model is started at it (a stateful
        # model solves its initial conditions here, at start-up; MoorDyn's Init can take a
        # few hundred ms, which the first tick then catches up while the platform is held).
        self._epoch = now_seconds(self)
        # The twin has its own model, given ROS time like the numerical_substructure node's.
        self._sim = BasinSimulation(config, self._rig, substructure,
                                    model_clock=lambda time: self._epoch + time)
        self._sequencer = ExperimentSequencer(plan, self._rig.cable_count)
        self.finished = False
        self.exit_code = 0
        self._rejected_commands = 0
        self._diagnostics = Diagnostics(self, "basin simulator")
        self._pose_publisher = create_wire_publisher(self, PoseStamped, "platform/pose")
        self._true_pose_publisher = create_wire_publisher(self, PoseStamped, "sim/pose")
        self._ideal_publisher = create_wire_publisher(self, PoseStamped, "sim/ideal_pose")
        self._forces_publisher = create_wire_publisher(self, CableForces, "sim/cable_forces")
        self._state_publishers = []
        self._cable_names = tuple(self._rig.cable_names)
        ideal_actuators = config.actuators == "ideal"
        for index, name in enumerate(self._rig.cable_names):
            self._state_publishers.append(
                create_wire_publisher(self, WinchState, f"winch/{name}/state"))
            if not ideal_actuators:
                create_wire_subscription(
                    self, WinchCommand, f"winch/{name}/command", wire.decode_winch_command,
                    lambda message, i=index: self._on_command(i, message), self._on_malformed)
        if ideal_actuators:
            create_wire_subscription(self, CableForces, "cables/target",
                                     wire.decode_cable_forces, self._on_target_forces,
                                     self._on_malformed)
        self.create_service(Tare, "~/tare", self._on_tare)
        period = 1.0 / config.publish_rate
        self._grid = SampleGrid(period, min(TICK_LEAD, period / 4.0), self._sim_time,
                                time.sleep)
        self._timer = create_grid_timer(self, period, self._epoch, self._on_tick,
                                        margin=-self._grid.lead, tolerance=self._grid.lead)
        # The last minute: the commands' ages at the drive, each pose's publication after its
        # instant (since release)
        self._command_ages = _RecentTimes(60 * int(config.publish_rate) * self._rig.cable_count)
        self._pose_lateness = _RecentTimes(60 * int(config.publish_rate))
        self.create_timer(1.0, self._report_timing)
        self._diagnostics.report(OK, "holding the platform until the loop is closed",
                                 {"phase": Phase.HOLDING.value})

    def _sim_time(self) -> float:
        return now_seconds(self) - self._epoch

    def _on_malformed(self, reason: str) -> None:
        self._rejected_commands += 1
        self._diagnostics.report(ERROR, reason, {"rejected_commands": self._rejected_commands})

    def _on_command(self, index: int, message: wire.WinchCommand) -> None:
        now = now_seconds(self)
        time = now - self._epoch
        if not message.safe_mode:  # the age at the drive: pose acquisition -> theta_c here
            self._command_ages.add(now - stamp_to_seconds(message.header.stamp))
        try:
            self._sim.command(index, max(time, self._sim.time), message.shaft_angle)
        except ValueError as error:
            self._rejected_commands += 1
            self._diagnostics.report(ERROR, f"drive {self._rig.cable_names[index]} rejected a "
                                     f"command: {error}",
                                     {"rejected_commands": self._rejected_commands})
            return
        self._sequencer.on_command(index, time, message.safe_mode)

    def _on_target_forces(self, message: wire.CableForces) -> None:
        """Ideal actuators: f_c pulls from now on (its cables in rig order)."""
        time = self._sim_time()
        try:
            if list(message.cable_names) != list(self._rig.cable_names):
                raise ValueError(f"f_c names cables {list(message.cable_names)}, the rig "
                                 f"{list(self._rig.cable_names)}")
            self._sim.apply_target_forces(time, message.forces)
        except ValueError as error:
            self._rejected_commands += 1
            self._diagnostics.report(ERROR, f"ideal actuators rejected f_c: {error}",
                                     {"rejected_commands": self._rejected_commands})
            return
        for index in range(self._rig.cable_count):
            self._sequencer.on_command(index, time, False)

    def _report_timing(self) -> None:
        """Once a second, over the last minute: the commands' ages at the drive (pose
        acquisition -> theta_c here) and how late each pose went out after its instant."""
        if self._command_ages.count:
            self._diagnostics.update_values({
                **self._command_ages.values("command_age_at_drive"),
                "command_age_samples": self._command_ages.kept})
        if self._pose_lateness.count:
            self._diagnostics.update_values({
                **self._pose_lateness.values("pose_lateness"),
                # the timer's first ticks, median lateness of each judgement (the timer
                # was made again after each one off phase)
                "tick_phase_lateness_ms": " ".join(f"{value * 1e3:.3f}"
                                                   for value in self._timer.phase.judged)})

    def _on_tare(self, request: Tare.Request, response: Tare.Response) -> Tare.Response:
        try:
            offsets = self._sim.tare_load_cells(list(request.cable_names))
        except ValueError as error:
            response.success, response.message = False, str(error)
            return response
        response.success, response.message = True, "load cells tared"
        response.bias = [float(value) for value in offsets]
        return response

    def _on_tick(self) -> None:
        """Send the samples of every instant of the 200 Hz grid due by the next tick's lead,
        each at its instant (reathm_sim.sample_grid): the motion capture's pose first (it was
        acquired a delay ago), then the physics of the last period and the winch states of
        the instant."""
        for instant in self._grid.due_instants():
            if self.finished:
                return
            self._publish_poses(self._sim.pop_pose_samples(until=instant))
            if self._sim.released:      # the loop's, not the start-up's catching up
                self._pose_lateness.add(self._sim_time() - instant)
            self._publish_sample(self._sim.advance_to(instant))
        # the physics up to now, never past the next instant (its pose goes out first)
        self._sim.advance_to(min(self._sim_time(), self._grid.next_instant))

    def _publish_poses(self, samples) -> None:
        for sample in samples:
            self._pose_publisher.publish(
                pose_bytes(sample.pose, self._epoch + sample.acquisition_time))

    def _publish_sample(self, sim_time: float) -> None:
        stamp = wire.header(self._epoch + sim_time, "").stamp
        self._publish_poses(self._sim.pop_pose_samples())
        self._true_pose_publisher.publish(pose_bytes(self._sim.pose, self._epoch + sim_time))
        self._ideal_publisher.publish(pose_bytes(self._sim.twin_pose, self._epoch + sim_time))
        readings = self._sim.winch_readings()
        for publisher, reading in zip(self._state_publishers, readings):
            publisher.publish(wire.encode_winch_state(
                wire.Header(stamp, reading.name), float(reading.shaft_angle),
                float(reading.drum_angle), float(reading.drum_velocity),
                float(reading.measured_force), False, "SIMULATED"))
        self._forces_publisher.publish(wire.encode_cable_forces(
            wire.Header(stamp, self._rig.name), self._cable_names,
            [float(reading.true_force) for reading in readings]))
        self._advance_sequence(sim_time)

    def _advance_sequence(self, sim_time: float) -> None:
        follow_sequence(self, self._sequencer, self._diagnostics, sim_time, self._epoch,
                        self._sim.release, "platform released")


def main(args: list[str] | None = None) -> int:
    return run_node(BasinSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
