"""winch_controller: one process per winch, the J-3 force controller (eqs. 7, 17, 21) with its
estimators and safety supervisor (reathm_winch_driver.controllers.WinchForceController).

Parameter ``winch_name`` picks the winch. Subscribes /reathm/cables/target (its entry of f_c),
/reathm/winch/<name>/state and /reathm/estop; publishes /reathm/winch/<name>/command (theta_c,
stamped with the stamp of the f_c behind it) and /reathm/winch/<name>/controller every cycle.
A cycle runs on every f_c (the outer loop's 5 ms cycle, so theta_c follows the pose that
started the chain with the least delay); while no f_c arrives it runs on every winch state
sample (the drive's clock), and a watchdog runs it when the state stops too, so a lost input
still ends in a reported safe pretension. The controller, the horizon adaptation of eq. (20)
and the estimator modes switch at run time through the parameters
``winch_controller.controller``, ``winch_controller.prediction.adaptive``,
``winch_controller.spring_estimator.mode`` and ``winch_controller.model_estimator.mode`` (or
their ``winch_controller.<winch_name>.`` forms); a change of any other parameter is refused as
read-only (reathm_winch_driver.config.apply_runtime_parameters). The most specific key wins at
run time as at start-up (reathm_winch_driver.config.winch_controller_key): while the node holds
the per-winch key, a change of the common key is accepted but leaves this winch as the
per-winch key says (logged).
"""
from __future__ import annotations

import math
import re
import sys

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Bool

from reathm_common import wire
from reathm_common.params import get_str
from reathm_common.ros import (
    ERROR, LATCHED_QOS, LATEST_QOS, OK, WARN, Diagnostics, HopTiming, recorded_parameters,
    check_node_parameters, create_wire_publisher, create_wire_subscription, now_seconds, run_node,
    stamp_to_seconds,
)
from reathm_msgs.msg import CableForces, WinchCommand, WinchControllerState, WinchState
from reathm_common.rig import rig_from_params
from reathm_winch_driver.config import (
    RUNTIME_PARAMETERS, apply_runtime_parameters, controller_config_from_params, other_winch_keys,
    runtime_parameter_names,
)
from reathm_winch_driver.controllers import WinchForceController
from reathm_winch_driver.cycle_clock import ControlCycleClock

_WATCHDOG_PERIOD = 0.02  # s
_MEASURED = re.compile(r"\s*\([^)]*\)")  # parenthesised figures in a reason


class WinchControllerNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("winch_controller", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._winch = get_str(params, "winch_name")
        config = controller_config_from_params(params, self._winch)
        check_node_parameters(self, params, owned=("rig", "winch_controller", "winch_name"),
                              runtime=runtime_parameter_names(self._winch),
                              known=other_winch_keys(params, rig_from_params(params),
                                                     self._winch))
        self._controller = WinchForceController(config)
        self._cable_index: int | None = None
        self._target_force = math.nan
        self._target_stamp = wire.Stamp(0, 0)
        self._timing = HopTiming()
        self._malformed = 0
        self._cycle_clock = ControlCycleClock(config.control_period)
        self._diagnostics = Diagnostics(self, f"winch {self._winch} force control")
        prefix = f"winch/{self._winch}"
        self._command_publisher = create_wire_publisher(self, WinchCommand,
                                                        f"{prefix}/command")
        self._state_publisher = create_wire_publisher(self, WinchControllerState,
                                                      f"{prefix}/controller", deferred=True)
        self._diagnostics.add_values_source("hop_", self._timing.summary)
        # The newest winch state only (depth 1): in a process that fell behind, a queue of
        # states would hand the controller states a queue's depth old (ten periods, 50 ms:
        # "winch state stale" at state_timeout, seen in the rig rehearsal) while fresh ones
        # wait behind them; the drum history fills a skipped sample by interpolation.
        create_wire_subscription(self, WinchState, f"{prefix}/state", wire.decode_winch_state,
                                 self._on_state, self._on_malformed, LATEST_QOS)
        create_wire_subscription(self, CableForces, "cables/target", wire.decode_cable_forces,
                                 self._on_target, self._on_malformed)
        self.create_subscription(Bool, "estop", self._on_estop, LATCHED_QOS)
        self.create_timer(_WATCHDOG_PERIOD, self._on_watchdog)
        # The run-time switches exist even where the files leave them at their defaults, so
        # that `ros2 param set` finds them (undeclared names are refused).
        for key, setting in RUNTIME_PARAMETERS.items():
            name = f"winch_controller.{key}"
            if not self.has_parameter(name):
                self.declare_parameter(name, setting.initial(config),
                                       ParameterDescriptor(description=setting.description))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diagnostics.report(WARN, "safe pretension until winch state and f_c arrive",
                                 {"controller": self._controller.controller})

    def _on_malformed(self, reason: str) -> None:
        """Dropped: the input it replaced goes stale and the supervisor holds the safe
        pretension (the fault matrix's stale rows); counted on /diagnostics."""
        self._malformed += 1
        self._diagnostics.report(ERROR, reason, {"malformed_messages": self._malformed})

    def _on_target(self, message: wire.CableForces) -> None:
        names = message.cable_names
        index = self._cable_index
        if index is None or index >= len(names) or names[index] != self._winch:
            if self._winch not in names:
                self._diagnostics.report(ERROR, f"f_c names no cable '{self._winch}' "
                                         f"(has {list(names)})")
                return
            index = self._cable_index = names.index(self._winch)
        if len(message.forces) != len(names):
            self._diagnostics.report(ERROR, f"f_c has {len(message.forces)} forces for "
                                     f"{len(names)} cables")
            return
        self._target_force = float(message.forces[index])
        self._target_stamp = message.header.stamp
        self._timing.begin(stamp_to_seconds(self._target_stamp))
        self._cycle(timed=True)

    def _on_state(self, message: wire.WinchState) -> None:
        self._controller.observe(stamp_to_seconds(message.header.stamp), message.drum_angle,
                                 message.shaft_angle, message.force, now_seconds(self))
        if self._cycle_clock.due_on_state(now_seconds(self)):
            self._cycle()  # no f_c is driving the cycle: keep commanding on the drive's clock

    def _on_estop(self, message: Bool) -> None:
        self._controller.set_estop(bool(message.data))
        self._diagnostics.report(ERROR if message.data else OK,
                                 "e-stop engaged: holding safe pretension" if message.data
                                 else "e-stop released")
        self._cycle()

    def _on_watchdog(self) -> None:
        if self._cycle_clock.due_on_watchdog(now_seconds(self)):
            self._cycle()

    def _cycle(self, timed: bool = False) -> None:
        """One command; ``timed``: on an f_c, whose hop :class:`HopTiming` measures."""
        now = now_seconds(self)
        self._cycle_clock.started(now)
        output = self._controller.command(now, self._target_force,
                                          stamp_to_seconds(self._target_stamp))
        reason = output.reason
        # A normal command carries the stamp of the f_c behind it (the pose acquisition time);
        # a safe-pretension command answers no f_c and carries the time it was computed.
        header = (wire.header(now, self._winch) if output.safe_mode
                  else wire.Header(self._target_stamp, self._winch))
        if timed:
            self._timing.core_done()
        if math.isfinite(output.shaft_angle_command):
            self._command_publisher.publish(wire.encode_winch_command(
                header, float(output.shaft_angle_command), float(output.target_force),
                bool(output.safe_mode)))
            if timed:
                self._timing.published()
        self._state_publisher.publish_encoded(lambda: wire.encode_winch_controller_state(
            header, output.controller, float(output.target_force),
            float(output.measured_force), float(output.force_error),
            float(output.shaft_angle_command), float(output.spring_stiffness),
            float(output.spring_offset), float(output.prediction_horizon),
            [float(value) for value in output.model_coefficients], bool(output.safe_mode),
            reason))
        # report() logs and republishes when the message changes: keep the measured ages
        # ("stale (0.060 s old)") out of it, so that a safe-pretension episode is one line;
        # the full reason goes with the values, published every second.
        if output.safe_mode:
            self._diagnostics.report(WARN, f"safe pretension: {_MEASURED.sub('', reason)}",
                                     {"reason": reason})
        else:
            self._diagnostics.report(OK, f"force control ({output.controller})")

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        held = [name for name in runtime_parameter_names(self._winch)
                if self.has_parameter(name)]
        result = apply_runtime_parameters(self._controller, self._winch,
                                          [(parameter.name, parameter.value)
                                           for parameter in parameters], present=held)
        for key in result.overridden:
            self.get_logger().info(
                f"'{key}' changed, but this winch keeps its own "
                f"'winch_controller.{self._winch}.{key[len('winch_controller.'):]}' "
                "(the most specific key wins)")
        return SetParametersResult(successful=result.successful, reason=result.reason)


def main(args: list[str] | None = None) -> int:
    return run_node(WinchControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
