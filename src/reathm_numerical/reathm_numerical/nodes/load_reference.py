"""load_reference: delay compensation w_I -> w_ref by polynomial forward prediction
(J-3 III-4 eqs. 14-16 applied to the load, thesis 2.2.3 "Delay and Delay Compensation").

Subscribes /reathm/load/numerical, publishes /reathm/load/reference with the same stamp;
``load_reference.added_delay`` delays w_ref by whole samples for delay tests
(reathm_numerical.added_delay, C-2 section 3.4). With ``load_reference.horizon_from_stamps``
it also subscribes one winch's commands and sets its horizon from their age at arrival plus
the drives' servo delay (reathm_numerical.measured_horizon).
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node

from reathm_common import wire
from reathm_common.rig import rig_from_params
from reathm_common.ros import (
    ERROR, OK, Diagnostics, HopTiming, recorded_parameters, check_node_parameters,
    create_wire_publisher, create_wire_subscription, now_seconds, run_node, stamp_to_seconds,
    wrench_bytes, wrench_from_message,
)
from reathm_msgs.msg import WinchCommand
from reathm_numerical.added_delay import added_delay_from_params
from reathm_numerical.config import load_reference_from_params
from reathm_numerical.measured_horizon import horizon_from_stamps_from_params


class LoadReferenceNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("load_reference", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._predictor = load_reference_from_params(params)
        self._added_delay = added_delay_from_params(params)
        settings = horizon_from_stamps_from_params(params)
        self._measured_horizon = None
        if settings is not None:
            cable = settings.timed_cable(rig_from_params(params).cable_names)
            self._measured_horizon = settings.tracker()
            # Through DDS even when composed with the controller: the age stands for the one
            # at the drive, which a direct hand-over in this process would understate.
            create_wire_subscription(self, WinchCommand, f"winch/{cable}/command",
                                     wire.decode_winch_command, self._on_command,
                                     self._on_malformed_command, intra_process=False)
        check_node_parameters(self, params, owned=("load_reference",))
        self._diagnostics = Diagnostics(self, "delay compensation")
        self._publisher = create_wire_publisher(self, WrenchStamped, "load/reference")
        self._timing = HopTiming()
        self._diagnostics.add_values_source("hop_", self._timing.summary)
        create_wire_subscription(self, WrenchStamped, "load/numerical",
                                 wire.decode_wrench_stamped, self._on_load, self._on_malformed)
        self._rejected = 0
        self._diagnostics.report(OK, "waiting for w_I",
                                 {"horizon_s": self._predictor.horizon,
                                  "added_delay_samples": self._added_delay.samples})

    def _on_malformed_command(self, reason: str) -> None:
        self.get_logger().warning(f"theta_c not timed: {reason}", throttle_duration_sec=1.0)

    def _on_command(self, message: wire.WinchCommand) -> None:
        """The age of a theta_c as it arrives (pose acquisition -> here, as at the drive)."""
        if message.safe_mode:        # a safe-pretension command answers no pose
            return
        age = now_seconds(self) - stamp_to_seconds(message.header.stamp)
        horizon = self._measured_horizon.observe(age)
        if horizon is not None:
            self._predictor.set_horizon(horizon)

    def _on_malformed(self, reason: str) -> None:
        self._rejected += 1
        self._diagnostics.report(ERROR, f"w_I rejected: {reason}", {"rejected": self._rejected})

    def _on_load(self, message: wire.WrenchStamped) -> None:
        stamp = stamp_to_seconds(message.header.stamp)
        self._timing.begin(stamp)
        try:
            reference = self._predictor.push(stamp, wrench_from_message(message))
        except ValueError as error:
            self._rejected += 1
            self._diagnostics.report(ERROR, f"w_I rejected: {error}", {"rejected": self._rejected})
            return
        reference = self._added_delay.push(reference)
        self._timing.core_done()
        self._publisher.publish(wrench_bytes(reference, message.header))
        self._timing.published()
        if self._predictor.warmed_up:
            values = {"horizon_s": self._predictor.horizon,
                      "resets": self._predictor.reset_count, "rejected": self._rejected}
            if self._measured_horizon is not None:
                values["measured_delay_s"] = self._measured_horizon.measured_delay
                values["rejected_command_ages"] = self._measured_horizon.rejected
            self._diagnostics.report(OK, "predicting w_ref", values)
        else:
            self._diagnostics.report(OK, "warming up (w_ref = w_I until the window is full)")


def main(args: list[str] | None = None) -> int:
    return run_node(LoadReferenceNode, args)


if __name__ == "__main__":
    sys.exit(main())
