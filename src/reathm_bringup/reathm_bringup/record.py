"""reathm-record: record every topic of its namespace (the graph's, /reathm by default) and
/diagnostics into a rosbag2 MCAP bag.

rosbag2 is not available from the Jazzy wheels, so this node subscribes with ``raw=True`` and
hands the CDR bytes unchanged to the ``rosbags`` writer (rosbag2 format version 9, MCAP
storage): ``ros2 bag info`` and the ``rosbags`` library read the result. New topics are
picked up as they appear. The node's parameters (the rig and experiment files it was given)
are stored in the bag's metadata, so a bag describes its own run.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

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


class RecorderNode(Node):
    def __init__(self, output: Path, discovery_period: float = 0.2):
        super().__init__("reathm_recorder", allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)
        self._typestore = reathm_typestore()
        self._writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_custom_data(PARAMETERS_KEY, json.dumps(node_parameters(self), sort_keys=True))
        self._writer.set_custom_data(TRANSPORT_KEY, "dds")
        # Every topic of the graph's namespace (the recorder's own, -r __ns:=) and /diagnostics.
        namespace = self.get_namespace()
        self._writer.set_custom_data(NAMESPACE_KEY, namespace)
        self._recorded_prefixes = (namespace.rstrip("/") + "/", "/diagnostics")
        self._estop_topic = self.resolve_topic_name("estop")
        self._writer.open()
        self._connections = {}
        self._recorded_subscriptions = []
        self.message_count = 0
        self._discover()
        self.create_timer(discovery_period, self._discover)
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
            # needs a reliable, transient-local reader to get its last value.
            latched = topic == self._estop_topic
            qos = QoSProfile(depth=1000,
                             reliability=(ReliabilityPolicy.RELIABLE if latched
                                          else ReliabilityPolicy.BEST_EFFORT),
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            connection = self._writer.add_connection(topic, type_name, typestore=self._typestore)
            self._connections[topic] = connection
            self._recorded_subscriptions.append(self.create_subscription(
                message_class, topic, lambda data, c=connection: self._write(c, data), qos, raw=True))

    def _write(self, connection, data: bytes) -> None:
        self._writer.write(connection, self.get_clock().now().nanoseconds, data)
        self.message_count += 1

    def destroy_node(self) -> None:
        self._writer.close()
        # The context may be shut down already (SIGINT): print rather than log to /rosout.
        print(f"reathm-record: recorded {self.message_count} messages", file=sys.stderr, flush=True)
        super().destroy_node()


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
    return run_node(lambda: RecorderNode(args.output), [argv[0]] + argv[split:])


if __name__ == "__main__":
    sys.exit(main())
