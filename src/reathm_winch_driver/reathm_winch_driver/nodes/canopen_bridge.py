"""canopen_bridge: the CANopen edge of the winches of one bus (reathm_winch_driver.canopen_bridge).

One process per CAN bus (``can.*`` parameters, config/can/*.yaml, with the rig file for the
safe pretension and the nominal clockspring). Brings every CiA 402 drive of the bus up at
start (``can.init_on_start``, default true) and then:

* subscribes /reathm/winch/<name>/command (WinchCommand) of every winch of the bus: each
  theta_c goes to its drive with the next SYNC;
* publishes /reathm/winch/<name>/state (WinchState) once per SYNC cycle: the feedback the
  drives sampled at the previous SYNC (theta_s, theta_w, f, CiA 402 state, fault), the drum
  speed estimated from the drum encoder, header stamp = TPDO reception time on the ROS clock;
* publishes /diagnostics: every event of the bridge (faults, EMCY, lost heartbeat, bring-up
  steps, safe pretension) as it happens, on a status per winch drive and one for the bus,
  with the bus status (phase, SYNC cycles, overruns, why safe pretension is held) as values;
* services ~/init, ~/halt, ~/recover (std_srvs/srv/Trigger, the names of ros2_canopen's CiA 402
  driver): bring-up, quick stop, fault reset and re-enable; on failure the response's message
  names the drive and the step that failed.

Node keys besides the bridge's (canopen_bridge/config.py): ``can.init_on_start`` [true],
``can.drum_velocity_window`` [5] drum encoder samples behind d theta_w / dt.

This node drives real hardware only (``can.emulate_drives: true`` is refused): emulated drives
start from the simulator's side, ``reathm_sim``'s ``emulated_canopen_bridge`` (this node with
the drives emulated in its process, for ``make demo-can``), through :meth:`_start_drives`. On
shutdown every drive is shut down (CiA 402 shutdown, NMT pre-operational) and SYNC stops.
"""
from __future__ import annotations

import contextlib
import sys
import threading
import time

from rclpy.node import Node
from std_srvs.srv import Trigger

from reathm_common import wire
from reathm_common.known_keys import check_known_keys
from reathm_common.params import ParameterError, get_bool, get_int
from reathm_common.ros import (
    ERROR, LATEST_QOS, OK, WARN, Diagnostics, create_wire_publisher, create_wire_subscription,
    describe_node_parameters, now_seconds, recorded_parameters, run_node,
)
from reathm_msgs.msg import WinchCommand, WinchState
from reathm_winch_driver.canopen_bridge import (
    BridgeError, BridgePhase, BridgeStateError, CanopenBridge, CommandError,
    bridge_config_from_params, open_bus,
)
from reathm_winch_driver.canopen_bridge.monitoring import StampMapper, WinchStateMonitor

_EVENT_PERIOD = 0.05    # s, how often bridge events are moved to /diagnostics
_STATUS_PERIOD = 1.0    # s, bus and drive status values


class CanopenBridgeNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("canopen_bridge", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        config = bridge_config_from_params(params)
        init_on_start = get_bool(params, "can.init_on_start", True)
        velocity_window = get_int(params, "can.drum_velocity_window", 5, minimum=2, maximum=100)
        self._closing = threading.Event()
        self._rack = self._start_drives(params, config)
        emulate = self._rack is not None
        try:
            # Every key read (the emulation's too): unknown keys stop the node before the bus
            # (the descriptors follow once the bridge runs: declaring them takes a while).
            check_known_keys(params, params.asked, ("rig", "can"))
            self._bus = open_bus(config)
            self._bridge = CanopenBridge(self._bus, config)
        except Exception:
            if self._rack is not None:
                self._rack.close()
            raise
        self._names = config.winch_names
        self._sync_period = config.sync_period
        stamps = StampMapper()
        self._monitors = {name: WinchStateMonitor(name, velocity_window,
                                                  max_gap=max(10 * config.sync_period, 0.05),
                                                  stamps=stamps)
                          for name in self._names}
        self._rejected_commands = {name: 0 for name in self._names}
        where = f"{config.interface} {config.channel}" + (" (emulated drives)" if emulate else "")
        self._bus_diagnostics = Diagnostics(self, f"CAN bus {where}")
        self._drive_diagnostics = {name: Diagnostics(self, f"winch {name} drive")
                                   for name in self._names}
        self._state_publishers = {}
        for name in self._names:
            self._state_publishers[name] = create_wire_publisher(
                self, WinchState, f"winch/{name}/state")
            # Commands in and states out as CDR bytes (reathm_common.wire): 200 Hz per winch.
            create_wire_subscription(self, WinchCommand, f"winch/{name}/command",
                                     wire.decode_winch_command,
                                     lambda message, n=name: self._on_command(n, message),
                                     lambda reason, n=name: self._on_malformed(n, reason),
                                     LATEST_QOS)
        self.create_service(Trigger, "~/init", self._on_init)
        self.create_service(Trigger, "~/halt", self._on_halt)
        self.create_service(Trigger, "~/recover", self._on_recover)
        self.create_timer(_EVENT_PERIOD, self._forward_events)
        self.create_timer(_STATUS_PERIOD, self._update_status)
        self._bridge.add_cycle_callback(self._on_cycle)
        if init_on_start:
            self._bus_diagnostics.report(WARN, f"bringing up {len(self._names)} drive(s)")
            with contextlib.suppress(BridgeError):   # on /diagnostics; ~/init retries
                self._bring_up()
        else:
            self._bus_diagnostics.report(WARN, "drives not brought up: call ~/init")
        self._forward_events()
        self._update_status()
        describe_node_parameters(self, params)

    def _start_drives(self, params, config):
        """What answers on the bus besides real drives, started before the bus opens (closed
        on shutdown: ``.close()``); None here, the drives are real. reathm_sim's
        emulated_canopen_bridge starts emulated drives."""
        if get_bool(params, "can.emulate_drives", False):
            raise ParameterError("can.emulate_drives", "this node drives real hardware; "
                                 "emulated drives run in reathm_sim's emulated_canopen_bridge "
                                 "(ros2 run reathm_sim emulated_canopen_bridge)")
        return None

    def _bring_up(self) -> None:
        """bridge.start(); a failure stays the bus's standing ERROR (naming drive and step)
        until the next bring-up, after the bridge's own events."""
        try:
            self._bridge.start()
        except BridgeStateError:   # e.g. already running: nothing changed
            raise
        except BridgeError as error:
            self._forward_events()
            self._bus_diagnostics.report(ERROR, f"bring-up failed: {error}; call ~/init to retry")
            raise

    # ------------------------------------------------------------ CAN cycle thread
    def _on_cycle(self, _index: int) -> None:
        """After every SYNC (bridge cycle thread): publish what is new of every winch."""
        if self._closing.is_set() or not self.context.ok():
            return
        clock_now = now_seconds(self)
        wall_now = time.time()
        for name, state in self._bridge.states().items():
            sample = self._monitors[name].update(state, clock_now, wall_now)
            if sample is None:
                continue
            message = wire.encode_winch_state(
                wire.header(sample.stamp, name), float(sample.shaft_angle),
                float(sample.drum_angle), float(sample.drum_velocity), float(sample.force),
                bool(sample.fault), sample.drive_state)
            try:
                self._state_publishers[name].publish(message)
            except Exception:
                if self.context.ok() and not self._closing.is_set():
                    raise
                return   # shutting down (SIGTERM shuts the context before destroy_node)

    # ------------------------------------------------------------ executor callbacks
    def _on_malformed(self, name: str, reason: str) -> None:
        """Bytes on a command topic that are not a WinchCommand: counted and reported,
        as a refused command is; no target changes (the command timeout holds safe pretension
        when no good command follows)."""
        self._rejected_commands[name] += 1
        self._drive_diagnostics[name].report(ERROR, reason)

    def _on_command(self, name: str, message: wire.WinchCommand) -> None:
        try:
            self._bridge.command({name: message.shaft_angle})
        except CommandError:   # the bridge reports it and holds safe pretension
            self._rejected_commands[name] += 1

    def _forward_events(self) -> None:
        for event in self._bridge.drain_diagnostics():
            target = self._drive_diagnostics.get(event.winch, self._bus_diagnostics)
            values = {"last_event_code": f"0x{event.code:X}"} if event.code is not None else {}
            if event.count > 1:
                values["repeat_count"] = event.count
            target.report(int(event.level), event.message, values or None)

    def _update_status(self) -> None:
        status = self._bridge.status()
        self._bus_diagnostics.update_values({
            "phase": status.phase.value,
            "following_commands": status.following_commands,
            "accepting_commands": status.accepting_commands,
            "safe_pretension_reason": status.safe_pretension_reason,
            "bus_error": status.bus_error,
            "sync_period_ms": f"{self._sync_period * 1e3:.3f}",
            "sync_cycles": status.cycles,
            "sync_overruns": status.overruns,
            "rejected_frames": status.rejected_frames,
            "implausible_samples": status.implausible_samples,
            "limited_commands": status.limited_commands,
            # TPDOs labelled by their CAN frame timestamp / by the interval they were processed in
            "stamped_samples": status.stamped_samples,
            "unstamped_samples": status.unstamped_samples,
            "latched_faults": " | ".join(status.latched_faults),
            "feedback_fault": status.feedback_fault,
            "winches": " ".join(self._names)})
        # The drives' own status once the bridge has them (else the bring-up's events stand).
        drives_known = status.phase in (BridgePhase.RUNNING, BridgePhase.HALTED)
        for name, state in self._bridge.states().items():
            monitor = self._monitors[name]
            statusword = (f"0x{state.statusword & 0xFFFF:04X}" if state.statusword >= 0
                          else "none")
            values = {"cia402_state": state.cia402_state, "statusword": statusword,
                      "nmt_state": state.nmt_state,
                      "fault": state.fault, "safe_pretension": state.safe_pretension,
                      "target_shaft_angle": f"{state.target_shaft_angle:.6f}",
                      "states_published": monitor.published,
                      "rejected_commands": self._rejected_commands[name]}
            values.update({f"state_age_{key}": f"{value:.3f}"
                           for key, value in monitor.ages.summary_ms().items()})
            if not drives_known:
                self._drive_diagnostics[name].update_values(values)
                continue
            if state.faulted:
                level, message = ERROR, f"fault: {state.fault}"
            elif state.cia402_state != "OPERATION ENABLED":
                level, message = WARN, state.cia402_state
            else:
                level, message = OK, ("OPERATION ENABLED, holding safe pretension"
                                      if state.safe_pretension
                                      else "OPERATION ENABLED, following commands")
            self._drive_diagnostics[name].report(level, message, values)

    def _service(self, response: Trigger.Response, action, done: str) -> Trigger.Response:
        try:
            action()
        except (BridgeError, RuntimeError, ValueError) as error:
            response.success, response.message = False, str(error)
        else:
            response.success, response.message = True, done
        self._forward_events()
        self._update_status()
        return response

    def _on_init(self, _request, response: Trigger.Response) -> Trigger.Response:
        return self._service(response, self._bring_up,
                             "every drive OPERATION ENABLED; safe pretension until commands "
                             "arrive")

    def _on_halt(self, _request, response: Trigger.Response) -> Trigger.Response:
        return self._service(response, self._bridge.halt,
                             "every drive QUICK STOP ACTIVE; ~/recover to resume")

    def _on_recover(self, _request, response: Trigger.Response) -> Trigger.Response:
        return self._service(response, self._bridge.recover,
                             "every drive OPERATION ENABLED; safe pretension until fresh commands")

    def destroy_node(self) -> None:
        self._closing.set()
        try:
            self._bridge.stop()
        finally:
            self._bus.shutdown()
            if self._rack is not None:
                self._rack.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(CanopenBridgeNode, args)


if __name__ == "__main__":
    sys.exit(main())
