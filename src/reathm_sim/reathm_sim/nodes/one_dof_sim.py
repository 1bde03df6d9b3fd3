"""one_dof_sim: the J-3 1-DOF rig (Fig. 9, full actuator model) in real time
(reathm_sim.one_dof_realtime.RealTimeOneDofRig over reathm_sim.one_dof_rig.OneDofRig).

Reads the rig file (``rig.*``, ``one_dof_rig.*``) and a J-3 scenario file (``cosim.*``, the
files reathm-cosim runs); ``cosim.winch`` (default the rig's first cable) is actuator 1, under
force control, the other cable actuator 2. Every control period (winch_controller.control_period,
5 ms) publishes /reathm/winch/<actuator 1>/state (encoders, load cell; stamp = sample time) and
/reathm/sim/cable_forces (true tensions of both actuators, for logging); subscribes
/reathm/winch/<actuator 1>/command: each theta_c reaches the drive when it is received (plus
the scenario's tau_add). Actuator 2 follows the scenario's trajectory theta_c2(t) (J-3 Table
2a, configuration 2) from the moment the loop is closed (experiment.settle_time of normal
commands; experiment.start_timeout to get there), for the duration of the run
``experiment.run`` (default the scenario's first), then the node exits. Sim time 0 is the
node's start; stamps are ROS time.
"""
from __future__ import annotations

import sys

import numpy as np
from rclpy.node import Node

from reathm_common.params import get_positive_float
from reathm_common.rig import rig_from_params
from reathm_common.ros import (
    ERROR, LOOP_QOS, OK, Diagnostics, recorded_parameters, check_node_parameters, now_seconds,
    run_node, seconds_to_stamp,
)
from reathm_msgs.msg import CableForces, WinchCommand, WinchState
from reathm_sim.experiment import ExperimentSequencer, Phase, experiment_plan_from_params
from reathm_sim.nodes.sequence import follow_sequence
from reathm_sim.one_dof_realtime import RealTimeOneDofRig
from reathm_sim.one_dof_rig import OneDofRig, one_dof_rig_parameters_from_params
from reathm_sim.scenario_player import force_controlled_winch, run_plan_from_params
from reathm_sim.scenarios import scenario_from_params


class OneDofSimNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("one_dof_sim", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._rig = rig_from_params(params)
        rig_parameters = one_dof_rig_parameters_from_params(params)
        scenario = scenario_from_params(params)
        plan = run_plan_from_params(params, scenario)
        self._winch = force_controlled_winch(params, self._rig)
        second = next((name for name in self._rig.cable_names if name != self._winch), self._winch)
        step = get_positive_float(params, "winch_controller.control_period", 0.005)
        self._plan = experiment_plan_from_params(params, duration=plan.duration,
                                                 command_period=step)
        check_node_parameters(self, params, owned=("rig", "one_dof_rig", "experiment"))
        rig_model = OneDofRig(rig_parameters, self._rig, np.random.default_rng(scenario.seed),
                              winch_names=(self._winch, second))
        self._sim = RealTimeOneDofRig(rig_model, scenario, step)
        self._sequencer = ExperimentSequencer(self._plan, 1)
        self._second = second
        self.finished = False
        self.exit_code = 0
        self._rejected_commands = 0
        self._diagnostics = Diagnostics(self, "1-DOF rig simulator")
        self._state_publisher = self.create_publisher(
            WinchState, f"winch/{self._winch}/state", LOOP_QOS)
        self._forces_publisher = self.create_publisher(CableForces, "sim/cable_forces",
                                                       LOOP_QOS)
        self.create_subscription(WinchCommand, f"winch/{self._winch}/command",
                                 self._on_command, LOOP_QOS)
        # Sim time 0 is now, so the timer fires just after each sample instant k T_d.
        self._epoch = now_seconds(self)
        self.create_timer(step, self._on_tick)
        self._diagnostics.report(OK, f"scenario {scenario.name} run {plan.name}: holding "
                                 f"actuator 2 until the loop is closed",
                                 {"phase": Phase.HOLDING.value, "scenario": scenario.name,
                                  "run": plan.name, "configuration": rig_parameters.configuration})

    def _sim_time(self) -> float:
        return now_seconds(self) - self._epoch

    def _on_command(self, message: WinchCommand) -> None:
        time = self._sim_time()
        try:
            self._sim.command(time, message.shaft_angle)
        except ValueError as error:
            self._rejected_commands += 1
            self._diagnostics.report(ERROR, f"drive {self._winch} rejected a command: {error}",
                                     {"rejected_commands": self._rejected_commands})
            return
        self._sequencer.on_command(0, time, message.safe_mode)

    def _on_tick(self) -> None:
        """Integrate up to now and publish every sample of the 5 ms grid passed since the
        last tick (a late tick publishes its samples in a burst, each with its own stamp)."""
        for sample in self._sim.advance_to(self._sim_time()):
            if self.finished:
                return
            self._publish(sample)
            self._advance_sequence(sample.time)

    def _publish(self, sample) -> None:
        stamp = seconds_to_stamp(self._epoch + sample.time)
        state = WinchState(shaft_angle=sample.shaft_angle, drum_angle=sample.drum_angle,
                           drum_velocity=sample.drum_velocity, force=sample.measured_force,
                           fault=False, drive_state="SIMULATED")
        state.header.stamp = stamp
        state.header.frame_id = self._winch
        self._state_publisher.publish(state)
        true_forces = {self._winch: sample.true_force, self._second: sample.actuator_2_force}
        forces = CableForces(cable_names=list(self._rig.cable_names),
                             forces=[float(true_forces.get(name, 0.0))
                                     for name in self._rig.cable_names])
        forces.header.stamp = stamp
        forces.header.frame_id = self._rig.name
        self._forces_publisher.publish(forces)

    def _advance_sequence(self, sim_time: float) -> None:
        follow_sequence(self, self._sequencer, self._diagnostics, sim_time, self._epoch,
                        lambda: self._sim.release(sim_time), "loop closed: trajectory started")


def main(args: list[str] | None = None) -> int:
    return run_node(OneDofSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
