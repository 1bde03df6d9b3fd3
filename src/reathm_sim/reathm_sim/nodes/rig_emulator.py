"""rig_emulator: the basin's physics behind an emulated QTM RT server and emulated CiA 402
drives on a socketcand CAN bus, for rehearsing the real rig (reathm_sim.rig_emulator). Role
``simulator``.

It publishes no platform pose and no winch state (the production qtm_client and
canopen_bridge do, from the emulated devices), only /reathm/sim/pose (the true hybrid pose),
/reathm/sim/ideal_pose (the ideal twin) and /reathm/sim/cable_forces (the true tensions), on
the 200 Hz grid, stamped with the sample instant. As measurement only, it listens to
platform/pose and the first drive's winch/<name>/command to pair each target that drive
latches with the QTM frame that started it: diagnostics ``command_age_at_drive_*`` (the age of
theta_c at the drive from QTM's frame time, as basin_sim reports it from the acquisition time)
and ``qtm_frames_sent``. One drive stands for all: every winch's theta_c comes from the same
pose through the same hops, and this process, which holds the physics and every device, saves
the other drives' 600 messages a second.

Fault injection, for rehearsing the lab's failures (std_srvs/SetBool, ``data`` true = link
up): ``~/qtm_link`` (the positioning computer's link: connections aborted and refused while
down) and ``~/drive_link/<winch>`` (a drive's CAN link: deaf and mute while down).

Parameters: the rig, ``sim.*`` and ``experiment.*`` and ``numerical.*`` (the twin) as
basin_sim; the bus file's ``can.*`` (the drives the bridge expects; ``can.interface:
socketcand``) and the QTM client's ``qtm.host`` / ``qtm.port`` / ``qtm.body`` (where the
emulated devices listen: loopback only). Ends when the experiment has run (exit 1 when the loop
never closed).
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_srvs.srv import SetBool

from reathm_common.rig import rig_from_params
from reathm_common import wire
from reathm_common.ros import (
    ERROR, OK, Diagnostics, check_node_parameters, create_wire_publisher, create_wire_subscription,
    now_seconds, pose_bytes, recorded_parameters, run_node, stamp_to_seconds,
)
from reathm_msgs.msg import CableForces, WinchCommand
from reathm_numerical.config import substructure_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params
from reathm_sim.experiment import Phase, experiment_plan_from_params
from reathm_sim.rig_emulator import (
    RigEmulator, plant_without_servo_delay, rig_endpoints_from_params,
)
from reathm_winch_driver.canopen_bridge import bridge_config_from_params


class RigEmulatorNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("rig_emulator", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        rig = rig_from_params(params)
        config, servo_delay = plant_without_servo_delay(basin_config_from_params(params))
        plan = experiment_plan_from_params(params)
        bridge = bridge_config_from_params(params)
        endpoints = rig_endpoints_from_params(params, bridge.interface, bridge.channel,
                                              bridge.socketcand_host, bridge.socketcand_port)
        substructure = substructure_from_params(params)
        check_node_parameters(self, params, owned=("rig", "sim", "experiment", "numerical"))
        epoch = now_seconds(self)
        sim = BasinSimulation(config, rig, substructure, model_clock=lambda t: epoch + t)
        self._rig = rig
        self._emulator = RigEmulator(sim, plan, rig, bridge, config.mocap, endpoints,
                                     servo_delay=servo_delay, seed=config.seed + 1000,
                                     encoder_counts=config.encoder_counts)
        self.finished = False
        self.exit_code = 0
        self._diagnostics = Diagnostics(self, "rig emulator")
        self._true_pose = create_wire_publisher(self, PoseStamped, "sim/pose")
        self._ideal_pose = create_wire_publisher(self, PoseStamped, "sim/ideal_pose")
        self._forces = create_wire_publisher(self, CableForces, "sim/cable_forces")
        # The loop's own messages, read as CDR bytes (reathm_common.wire): this process holds
        # the physics and every emulated device, so it spends no time building messages.
        latency = self._emulator.latency
        self._malformed = 0
        create_wire_subscription(
            self, PoseStamped, "platform/pose", wire.decode_pose_stamped,
            lambda m: latency.pose_published(stamp_to_seconds(m.header.stamp),
                                             m.pose.position.x, m.pose.position.y),
            self._on_malformed)
        name, cable = next(iter(self._emulator.cables.items()))     # the bus's first drive
        create_wire_subscription(
            self, WinchCommand, f"winch/{name}/command", wire.decode_winch_command,
            lambda m: None if m.safe_mode else latency.command_published(
                cable, stamp_to_seconds(m.header.stamp), m.shaft_angle),
            self._on_malformed)
        self._emulator.start()
        self.create_service(SetBool, "~/qtm_link", self._on_qtm_link)
        for name in self._emulator.drives:
            self.create_service(SetBool, f"~/drive_link/{name}",
                                lambda request, response, n=name: self._on_drive_link(
                                    n, request, response))
        self.create_timer(0.005, self._publish)
        self.create_timer(1.0, self._report)
        self._diagnostics.report(
            OK, f"holding the platform until the loop is closed; QTM RT on "
                f"{endpoints.qtm_host}:{endpoints.qtm_port}, socketcand {endpoints.can_bus_name} "
                f"on {endpoints.can_host}:{endpoints.can_port}", {"phase": Phase.HOLDING.value})

    def _publish(self) -> None:
        if self.finished:
            return
        emulator = self._emulator
        if emulator.physics.failure is not None:
            self._diagnostics.report(ERROR, f"physics failed: {emulator.physics.failure!r}")
            self.finished, self.exit_code = True, 1
            return
        if emulator.can_server.bus.receiver_failure is not None:
            self._diagnostics.report(ERROR, f"emulated drives failed: "
                                            f"{emulator.can_server.bus.receiver_failure!r}")
            self.finished, self.exit_code = True, 1
            return
        for sample in emulator.physics.pop_samples():
            stamp = emulator.ros_time(sample.time)
            self._true_pose.publish(pose_bytes(sample.pose, stamp))
            self._ideal_pose.publish(pose_bytes(sample.twin_pose, stamp))
            self._forces.publish(wire.encode_cable_forces(
                wire.header(stamp, self._rig.name), self._rig.cable_names, sample.forces))
        while emulator.physics.phase_changes:
            phase, instant = emulator.physics.phase_changes.popleft()
            if phase is Phase.RUNNING:
                self._diagnostics.report(OK, "platform released", {
                    "phase": phase.value, "release_time": f"{emulator.ros_time(instant):.6f}"})
            elif phase is Phase.FINISHED:
                self._diagnostics.report(OK, "experiment finished", {"phase": phase.value})
                self.finished = True
            elif phase is Phase.FAILED:
                self._diagnostics.report(ERROR, "the loop never closed: every drive must "
                                         "follow targets", {"phase": phase.value})
                self.finished, self.exit_code = True, 1

    def _on_qtm_link(self, request: SetBool.Request, response: SetBool.Response
                     ) -> SetBool.Response:
        self._emulator.set_qtm_link(request.data)
        state = "up" if request.data else "down"
        self._diagnostics.report(OK if request.data else ERROR, f"QTM link {state} (injected)",
                                 {"qtm_link": state})
        response.success, response.message = True, f"QTM link {state}"
        return response

    def _on_drive_link(self, name: str, request: SetBool.Request,
                       response: SetBool.Response) -> SetBool.Response:
        self._emulator.set_drive_link(name, request.data)
        state = "up" if request.data else "down"
        self._diagnostics.report(OK if request.data else ERROR,
                                 f"CAN link of the {name} drive {state} (injected)",
                                 {f"drive_link_{name}": state})
        response.success, response.message = True, f"CAN link of {name} {state}"
        return response

    def _on_malformed(self, reason: str) -> None:
        """A measurement tap's message that is not what its topic carries: counted."""
        self._malformed += 1
        self._diagnostics.report(ERROR, reason, {"malformed_messages": self._malformed})

    def _report(self) -> None:
        emulator = self._emulator
        values = {"malformed_messages": self._malformed,
                  "qtm_frames_sent": emulator.qtm.frames_sent,
                  "qtm_connections": emulator.qtm.connections_accepted,
                  "can_frames_from_bridge": emulator.can_server.frames_from_clients,
                  "can_malformed": emulator.can_server.malformed_lines,
                  "unmatched_poses": emulator.latency.unmatched_poses}
        ages = emulator.latency.summary_ms()
        if ages is not None:
            values.update({"command_age_at_drive_median_ms": f"{ages['median_ms']:.3f}",
                           "command_age_at_drive_p99_ms": f"{ages['p99_ms']:.3f}",
                           "command_age_samples": ages["count"]})
        self._diagnostics.update_values(values)

    def destroy_node(self) -> None:
        self._emulator.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RigEmulatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
