"""Read a ReaTHM run back from its rosbag2 bag into numpy arrays (ROS-free, ``rosbags``).

Every series keeps both clocks: ``log_time`` (when the recorder received the message) and
``stamp`` (the header stamp: acquisition time of the pose sample that started the chain), so
latencies are differences of the two.
"""
from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader

from reathm_bringup.bagtypes import reathm_typestore
from reathm_common.rotations import euler_from_quaternion

__all__ = ["Series", "DiagnosticRecord", "RunRecord", "read_run", "release_time", "last_values",
           "yaw_from_quaternion", "PARAMETERS_KEY", "TRANSPORT_KEY", "NAMESPACE_KEY",
           "ANALYSIS_NAMESPACE"]

PARAMETERS_KEY = "reathm.parameters"
#: How the run's messages travelled: "dds" (the node graph, reathm-record) or "in-process"
#: (reathm_bringup.inprocess); a bag without the key was recorded from the DDS graph.
TRANSPORT_KEY = "reathm.transport"
#: The namespace the run's nodes and topics had (graph.namespace); a bag without the key was
#: recorded under the default, /reathm.
NAMESPACE_KEY = "reathm.namespace"
#: The analysis (report, tracking) names topics as under this namespace: :func:`read_run`
#: maps the topics of a run recorded under another one onto it (RunRecord.namespace keeps
#: the recorded one), so one report reads every run.
ANALYSIS_NAMESPACE = "/reathm"


@dataclass
class Series:
    """One topic: times (s) and named value columns."""

    log_time: np.ndarray
    stamp: np.ndarray
    values: dict[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.log_time.size)

    @property
    def age(self) -> np.ndarray:
        """log_time - stamp: how old each message was when the recorder got it (s)."""
        return self.log_time - self.stamp


@dataclass(frozen=True)
class DiagnosticRecord:
    log_time: float
    name: str
    level: int
    message: str
    values: dict[str, str]


@dataclass
class RunRecord:
    parameters: dict[str, Any]
    transport: str = "dds"
    namespace: str = ANALYSIS_NAMESPACE     # of the recorded graph
    topics: dict[str, Series] = field(default_factory=dict)
    diagnostics: list[DiagnosticRecord] = field(default_factory=list)
    message_counts: dict[str, int] = field(default_factory=dict)

    def series(self, topic: str) -> Series:
        if topic not in self.topics:
            raise KeyError(f"the bag has no messages on {topic} (has {sorted(self.topics)})")
        return self.topics[topic]


def _analysis_topic(topic: str, namespace: str) -> str:
    """``topic`` of a graph under ``namespace`` as the analysis names it
    (:data:`ANALYSIS_NAMESPACE`); global topics (/diagnostics) stay as they are."""
    prefix = namespace.rstrip("/") + "/"
    if namespace != ANALYSIS_NAMESPACE and topic.startswith(prefix):
        return ANALYSIS_NAMESPACE + "/" + topic[len(prefix):]
    return topic


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def _row(message, msgtype: str) -> dict[str, Any]:
    if msgtype == "geometry_msgs/msg/PoseStamped":
        position, orientation = message.pose.position, message.pose.orientation
        roll, pitch, _ = euler_from_quaternion(orientation.x, orientation.y, orientation.z,
                                               orientation.w)
        return {"x": position.x, "y": position.y, "z": position.z, "roll": roll,
                "pitch": pitch,
                "yaw": yaw_from_quaternion(orientation.x, orientation.y, orientation.z,
                                           orientation.w)}
    if msgtype == "geometry_msgs/msg/WrenchStamped":
        force, torque = message.wrench.force, message.wrench.torque
        return {"fx": force.x, "fy": force.y, "fz": force.z,
                "mx": torque.x, "my": torque.y, "mz": torque.z}
    if msgtype == "reathm_msgs/msg/CableForces":
        return {"forces": np.asarray(message.forces, dtype=float),
                "cable_names": np.asarray(message.cable_names, dtype=str)}
    if msgtype == "reathm_msgs/msg/AllocationStatus":
        load_error = np.asarray(message.load_error, dtype=float)
        if load_error.size != len(message.dof_names):   # a rejected input: no solve, no f_c
            load_error = np.full(len(message.dof_names), math.nan)
        return {"feasible": message.feasible, "slack_active": message.slack_active,
                "converged": message.converged, "fallback": message.fallback,
                "iterations": message.iterations, "solve_time": message.solve_time,
                "cost": message.cost,
                # W_hat f_c - w_ref per controlled DOF (the allocation's own residual)
                "load_error": load_error,
                "load_error_norm": float(np.linalg.norm(np.asarray(message.load_error,
                                                                   dtype=float)))}
    if msgtype == "reathm_msgs/msg/WinchCommand":
        return {"shaft_angle": message.shaft_angle, "target_force": message.target_force,
                "safe_mode": message.safe_mode}
    if msgtype == "reathm_msgs/msg/WinchState":
        return {"shaft_angle": message.shaft_angle, "drum_angle": message.drum_angle,
                "drum_velocity": message.drum_velocity, "force": message.force,
                "fault": message.fault}
    if msgtype == "reathm_msgs/msg/WinchControllerState":
        return {"target_force": message.target_force, "measured_force": message.measured_force,
                "force_error": message.force_error,
                "prediction_horizon": message.prediction_horizon,
                "spring_stiffness": message.spring_stiffness, "safe_mode": message.safe_mode,
                "controller": message.controller}
    if msgtype == "std_msgs/msg/Bool":
        return {"data": message.data}
    return {}


def _custom_data(bag: Path) -> dict[str, str]:
    """The recorder's metadata.yaml custom_data (rosbag2 format >= 6): parameters, transport."""
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())
    return metadata["rosbag2_bagfile_information"].get("custom_data") or {}


def last_values(record: RunRecord, prefix: str, key: str) -> list[Mapping[str, str]]:
    """The last /diagnostics values holding ``key`` of every status whose name starts with
    ``prefix`` (one per node, in the order they first reported it)."""
    last: dict[str, Mapping[str, str]] = {}
    for entry in record.diagnostics:
        if entry.name.startswith(prefix) and key in entry.values:
            last[entry.name] = entry.values
    return list(last.values())


def release_time(record: RunRecord) -> float | None:
    """When the simulator released the platform (the ``release_time`` value it reports on
    /diagnostics, in stamp seconds), or None for a run without a release."""
    for entry in record.diagnostics:
        if "release_time" in entry.values:
            try:
                return float(entry.values["release_time"])
            except ValueError:
                continue
    return None


def read_run(bag: str | Path) -> RunRecord:
    """All topics of a run bag, column-wise, plus its diagnostics and stored parameters."""
    bag = Path(bag)
    typestore = reathm_typestore()
    rows: dict[str, list[tuple[float, float, dict]]] = defaultdict(list)
    record = RunRecord(parameters={})
    with AnyReader([bag], default_typestore=typestore) as reader:
        custom_data = _custom_data(bag)
        if PARAMETERS_KEY in custom_data:
            record.parameters = json.loads(custom_data[PARAMETERS_KEY])
        record.transport = custom_data.get(TRANSPORT_KEY, "dds")
        record.namespace = custom_data.get(NAMESPACE_KEY, ANALYSIS_NAMESPACE)
        for connection in reader.connections:
            record.message_counts[_analysis_topic(connection.topic, record.namespace)] = \
                connection.msgcount
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            log_time = timestamp * 1e-9
            if connection.msgtype == "diagnostic_msgs/msg/DiagnosticArray":
                for status in message.status:
                    level = status.level
                    level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
                    record.diagnostics.append(DiagnosticRecord(
                        log_time, status.name, level, status.message,
                        {pair.key: pair.value for pair in status.values}))
                continue
            topic = _analysis_topic(connection.topic, record.namespace)
            if not hasattr(message, "header"):
                rows[topic].append((log_time, math.nan, _row(message, connection.msgtype)))
                continue
            rows[topic].append((log_time, _stamp(message), _row(message, connection.msgtype)))
    for topic, entries in rows.items():
        entries.sort(key=lambda entry: entry[0])
        columns: dict[str, np.ndarray] = {}
        if entries and entries[0][2]:
            for key in entries[0][2]:
                columns[key] = np.array([entry[2][key] for entry in entries])
        record.topics[topic] = Series(np.array([entry[0] for entry in entries]),
                                      np.array([entry[1] for entry in entries]), columns)
    return record
