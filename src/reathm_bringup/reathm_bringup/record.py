"""reathm-record: record every topic of its namespace (the graph's, /reathm by default) and
/diagnostics into a rosbag2 MCAP bag.

rosbag2 is not available from the Jazzy wheels, so this node subscribes with ``raw=True`` and
hands the CDR bytes unchanged to the ``rosbags`` writer (rosbag2 format version 9, MCAP
storage): ``ros2 bag info`` and the ``rosbags`` library read the result. New topics are
picked up as they appear. The node's parameters (the rig and experiment files it was given)
are stored in the bag's metadata, so a bag describes its own run.

The recorder takes what its readers hold every ``poll_period`` (20 ms) instead of waking for
each of the ~4000 messages a second of a 200 Hz graph: on a 2-core computer the executor's
wake-up per message cost the recorder a fifth of a core, and when the real-time nodes left it
no CPU it lagged seconds behind. Each message is logged at its DDS reception time (the
reader's ``received_timestamp``), not at the time the recorder got round to it, so the bag's
log times stay true when the recorder is late; a reader holds 1000 messages (5 s at 200 Hz).
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer

from reathm_bringup.bagdata import NAMESPACE_KEY, PARAMETERS_KEY, TRANSPORT_KEY
from reathm_bringup.bagtypes import reathm_typestore
from reathm_common.ros import node_parameters, run_node

__all__ = ["RecorderNode", "main"]

def _message_class(type_name: str):
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


#: Messages each reader holds between two polls (5 s of a 200 Hz topic).
READER_DEPTH = 1000
#: The name prefix of Fast DDS's own threads (reception, events, shared-memory watchdog).
DDS_THREAD_PREFIX = "dds."


class RecorderNode(Node):
    """The recorder. Its readers live on a second node, ``<name>_reader``, that no executor
    spins: only :meth:`_poll` takes from them (rclpy's ``take_message``, as its executors do)."""

    def __init__(self, output: Path, discovery_period: float = 0.2, poll_period: float = 0.02):
        super().__init__("reathm_recorder", allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)
        self._reader = Node(f"{self.get_name()}_reader", namespace=self.get_namespace(),
                            context=self.context, start_parameter_services=False,
                            enable_rosout=False)
        self._typestore = reathm_typestore()
        self._writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_custom_data(PARAMETERS_KEY,
                                     json.dumps(node_parameters(self), sort_keys=True))
        self._writer.set_custom_data(TRANSPORT_KEY, "dds")
        # Every topic of the graph's namespace (the recorder's own, -r __ns:=) and /diagnostics.
        namespace = self.get_namespace()
        self._writer.set_custom_data(NAMESPACE_KEY, namespace)
        self._recorded_prefixes = (namespace.rstrip("/") + "/", "/diagnostics")
        self._estop_topic = self.resolve_topic_name("estop")
        self._writer.open()
        self._connections = {}
        self._recorded = []     # (subscription, connection) per recorded topic
        self.message_count = 0
        self._discover()
        self.create_timer(discovery_period, self._discover)
        self.create_timer(poll_period, self._poll)
        self.get_logger().info(f"recording into {output}")

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._connections or not topic.startswith(self._recorded_prefixes):
                continue
            type_name = types[0]
            try:
                message_class = _message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"not recording {topic}: unknown type {type_name}")
                self._connections[topic] = None
                continue
            # Best effort takes both best-effort and reliable publishers; the latched e-stop
            # needs a reliable, transient-local reader to get its last value, and
            # /diagnostics (every node's reliable Diagnostics) a reliable one, so that a node
            # that ends the run can wait for its last status to be here before it goes
            # (reathm_common.ros.run_nodes).
            latched = topic == self._estop_topic
            reliable = latched or topic == "/diagnostics"
            qos = QoSProfile(depth=READER_DEPTH,
                             reliability=(ReliabilityPolicy.RELIABLE if reliable
                                          else ReliabilityPolicy.BEST_EFFORT),
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            connection = self._writer.add_connection(topic, type_name, typestore=self._typestore)
            self._connections[topic] = connection
            subscription = self._reader.create_subscription(
                message_class, topic, _taken_by_poll, qos, raw=True)
            self._recorded.append((subscription, connection))

    def _poll(self) -> None:
        """Write what every reader holds, in order of DDS reception."""
        taken = []
        for subscription, connection in self._recorded:
            handle = subscription.handle
            with handle:
                while (message := handle.take_message(subscription.msg_type, True)) is not None:
                    data, info = message
                    taken.append((info["received_timestamp"], connection, data))
        taken.sort(key=lambda entry: entry[0])
        for received, connection, data in taken:
            self._writer.write(connection, received, data)
        self.message_count += len(taken)

    def destroy_node(self) -> None:
        try:
            self._poll()        # what arrived since the last poll
        except RCLError as error:
            print(f"reathm-record: could not take the last messages: {error}", file=sys.stderr,
                  flush=True)
        self._writer.close()
        # The context may be shut down already (SIGINT): print rather than log to /rosout.
        print(f"reathm-record: recorded {self.message_count} messages", file=sys.stderr,
              flush=True)
        self._reader.destroy_node()
        super().destroy_node()


def _taken_by_poll(_message) -> None:
    """The readers' callback, never called: no executor spins their node."""
    raise AssertionError("the recorder's readers are taken by RecorderNode._poll")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    parser = argparse.ArgumentParser(prog="reathm-record", description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, required=True, help="new bag folder to create")
    args = parser.parse_args(argv[1:split])
    if args.output.exists():
        print(f"reathm-record: {args.output} exists already; not overwriting", file=sys.stderr)
        return 2
    args.output.parent.mkdir(parents=True, exist_ok=True)
    # The graph's recorder_realtime_priority goes to the DDS threads only (Fast DDS names
    # them dds.*): they move each arriving message from the transport into its reader, which
    # holds 5 s; the Python writer stays at normal priority and catches up when the loop
    # leaves it CPU.
    return run_node(lambda: RecorderNode(args.output), [argv[0]] + argv[split:],
                    realtime_threads=DDS_THREAD_PREFIX)


if __name__ == "__main__":
    sys.exit(main())
