"""force_profile: plays a J-3 scenario's target force f_c(t) on /reathm/cables/target and its
controller phases on the winch controllers (reathm_sim.scenario_player.ScenarioPlayer).

The stand-in for the outer loop on the 1-DOF rig: where the barge graph's force_allocation
publishes f_c, this node publishes the scenario's f_c = mean + amplitude sin(phase(t)) (J-3
Table 2b; ``cosim.target_force.*`` of the scenario file) for the cables
``force_profile.cables`` (default: ``cosim.winch``, else the rig's first cable). Like the outer
loop, it runs on the rig's sample clock: for every state sample t_k of the first of those
winches it publishes f_c(t_k), stamped t_k, so each control cycle follows a fresh sample as in
J-3 (and reathm-cosim). The run ``experiment.run`` starts at the first sample once every one of
the winches reports a state (the rig is up). At each phase of the run it sets the controller
nodes' (``force_profile.controller_nodes``, default [winch_controller]) run-time parameters
winch_controller.controller / .prediction.adaptive / .spring_estimator.mode /
.model_estimator.mode through their parameter services, exactly as an operator would with
``ros2 param set``; a refused or unanswered switch is an ERROR on /diagnostics. After the run's
duration it exits (``force_profile.exit_after_profile``, default true) or, when another node
ends the run, keeps playing f_c(t).
"""
from __future__ import annotations

import sys

from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter

from reathm_common.params import get_bool, get_str, get_str_array
from reathm_common.rig import rig_from_params
from reathm_common.ros import (
    ERROR, LOOP_QOS, OK, WARN, Diagnostics, recorded_parameters, check_node_parameters,
    now_seconds, run_node, stamp_to_seconds,
)
from reathm_msgs.msg import CableForces, WinchState
from reathm_sim.scenario_player import ScenarioPlayer, SettingChange, run_plan_from_params
from reathm_sim.scenarios import scenario_from_params

_SWITCH_TIMEOUT = 2.0   # s, a controller switch not acknowledged by then is an error
_SERVICE_PERIOD = 0.02  # s, parameter service responses and the end of the run


class _ControllerLink:
    """The parameter service of one winch_controller node and its queue of changes."""

    def __init__(self, node: Node, name: str):
        self.name = name
        self.client = node.create_client(SetParameters, f"{name}/set_parameters")
        self.pending: list[SettingChange] = []
        self.in_flight = None
        self.in_flight_changes: list[SettingChange] = []
        self.sent_at = 0.0
        self.waiting_since: float | None = None


class ForceProfileNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("force_profile", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._rig = rig_from_params(params)
        scenario = scenario_from_params(params)
        plan = run_plan_from_params(params, scenario)
        default_cable = get_str(params, "cosim.winch", self._rig.cable_names[0])
        cables = get_str_array(params, "force_profile.cables", [default_cable], min_length=1)
        self._player = ScenarioPlayer(scenario, plan, self._rig, cables)
        self._exit_after_profile = get_bool(params, "force_profile.exit_after_profile", True)
        self._links = [_ControllerLink(self, name) for name in get_str_array(
            params, "force_profile.controller_nodes", ["winch_controller"], min_length=1)]
        check_node_parameters(self, params, owned=("force_profile",))
        self._start: float | None = None        # stamp of the sample that started the run
        self._started_at = 0.0                  # ROS time then
        self._phase = -1
        self._seen_states: set[str] = set()
        self.finished = False
        self.exit_code = 0
        self._diagnostics = Diagnostics(self, "target force profile")
        self._publisher = self.create_publisher(CableForces, "cables/target", LOOP_QOS)
        for cable in cables:
            self.create_subscription(WinchState, f"winch/{cable}/state",
                                     lambda message, c=cable: self._on_state(c, message), LOOP_QOS)
        self.create_timer(_SERVICE_PERIOD, self._on_timer)
        self._diagnostics.report(WARN, f"scenario {scenario.name} run {plan.name}: waiting for "
                                 f"the state of {', '.join(cables)}",
                                 {"scenario": scenario.name, "run": plan.name,
                                  "cables": " ".join(cables), "duration": plan.duration})

    def _on_state(self, cable: str, message: WinchState) -> None:
        """The rig's sample clock: f_c(t_k) for every sample t_k of the first cable."""
        if self.finished:
            return
        stamp = stamp_to_seconds(message.header.stamp)
        if self._start is None:
            self._seen_states.add(cable)
            if (len(self._seen_states) < len(self._player.cables)
                    or cable != self._player.cables[0]):
                return
            self._start, self._started_at = stamp, now_seconds(self)
        elif cable != self._player.cables[0]:
            return
        time = stamp - self._start
        if time >= self._player.duration and self._exit_after_profile:
            self._finish()
            return
        forces = CableForces(cable_names=list(self._player.cables),
                             forces=self._player.target_forces(max(time, 0.0)))
        forces.header.stamp = message.header.stamp    # the sample that clocked this f_c
        forces.header.frame_id = self._rig.name
        self._publisher.publish(forces)
        phase = self._player.phase_index(time)
        if phase != self._phase:
            self._phase = phase
            self._diagnostics.report(OK, f"phase {phase}: {self._player.controller_at(time)}", {
                "phase": phase, "controller": self._player.controller_at(time),
                "profile_start": f"{self._start:.6f}",
                "phase_start": f"{self._start + time:.6f}"})
        changes = self._player.due_changes(time)
        if changes:
            now = now_seconds(self)
            for link in self._links:
                link.pending.extend(changes)
                self._service(link, now)

    def _on_timer(self) -> None:
        if self.finished or self._start is None:
            return
        now = now_seconds(self)
        if self._exit_after_profile and now - self._started_at > self._player.duration + 1.0:
            self._finish()  # the samples stopped coming: end on the clock
            return
        for link in self._links:
            self._service(link, now)

    def _finish(self) -> None:
        self._diagnostics.report(OK, "profile finished", {"phase": "finished"})
        self.finished = True

    def _service(self, link: _ControllerLink, now: float) -> None:
        """Send the pending changes of one controller node, one request at a time."""
        if link.in_flight is not None:
            if link.in_flight.done():
                self._check_response(link)
            elif now - link.sent_at > _SWITCH_TIMEOUT:
                self._diagnostics.report(ERROR, f"{link.name} did not answer the switch to "
                                         f"{self._describe(link.in_flight_changes)}")
                link.in_flight = None
            return
        if not link.pending:
            return
        if not link.client.service_is_ready():
            if link.waiting_since is None:
                link.waiting_since = now
            elif now - link.waiting_since > _SWITCH_TIMEOUT:
                self._diagnostics.report(ERROR, f"{link.name}: no parameter service to switch "
                                         f"to {self._describe(link.pending)}")
            return
        link.waiting_since = None
        link.in_flight_changes, link.pending = link.pending, []
        request = SetParameters.Request(parameters=[
            Parameter(change.parameter, value=change.value).to_parameter_msg()
            for change in link.in_flight_changes])
        link.in_flight = link.client.call_async(request)
        link.sent_at = now

    def _check_response(self, link: _ControllerLink) -> None:
        response = link.in_flight.result()
        link.in_flight = None
        refused = [f"{change.parameter} = {change.value!r}: {result.reason}"
                   for change, result in zip(link.in_flight_changes, response.results)
                   if not result.successful]
        if refused:
            self._diagnostics.report(ERROR, f"{link.name} refused {'; '.join(refused)}")
        else:
            self._diagnostics.update_values({
                f"{link.name}.{change.parameter.removeprefix('winch_controller.')}": change.value
                for change in link.in_flight_changes})

    @staticmethod
    def _describe(changes: list[SettingChange]) -> str:
        return ", ".join(f"{change.parameter} = {change.value!r}" for change in changes)


def main(args: list[str] | None = None) -> int:
    return run_node(ForceProfileNode, args)


if __name__ == "__main__":
    sys.exit(main())
