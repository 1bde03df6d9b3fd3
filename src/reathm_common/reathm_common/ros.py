"""The thin rclpy glue every ReaTHM node shares: parameters as a flat dict, stamps, QoS,
diagnostics, and a main() wrapper that turns a configuration error into one clear line.

Only node modules import this; the cores never do.
"""
from __future__ import annotations

import array
import gc
import os
import sys
import time
import weakref
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from geometry_msgs.msg import PoseStamped, WrenchStamped
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from reathm_common import wire
from reathm_common.hop_timing import HopTiming
from reathm_common.intra_process import IntraProcessTopics
from reathm_common.known_keys import check_known_keys
from reathm_common.params import KeyRecorder, ParameterError, ParameterSpec
from reathm_common.grid_phase import GridPhaseCheck
from reathm_common.realtime import REALTIME_PRIORITY_VARIABLE, become_realtime
from reathm_common.rotations import euler_from_quaternion, quaternion_from_euler

__all__ = [
    "LOOP_QOS", "LATEST_QOS", "LATCHED_QOS", "OK", "WARN", "ERROR", "STALE",
    "node_parameters", "recorded_parameters", "check_node_parameters",
    "describe_node_parameters", "parameter_descriptor", "stamp_to_seconds", "seconds_to_stamp",
    "now_seconds", "Diagnostics", "run_node", "run_nodes", "become_realtime",
    "REALTIME_PRIORITY_VARIABLE",
    "quaternion_from_euler", "euler_from_quaternion",
    "pose_from_message", "pose_message", "pose_bytes", "wrench_from_message", "wrench_bytes",
    "create_grid_timer", "create_wire_subscription", "create_wire_publisher", "HopTiming",
]

#: Every loop topic: best effort, shallow, as for sensor data: a lost sample is replaced by the
#: next one 5 ms later, a retransmitted one would come too late to matter. Measured with
#: bench/loop.py: the graph's CPU falls from ~80 % to ~70 % of this machine against RELIABLE
#: at the same end-to-end latency.
LOOP_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
#: A subscription of which only the newest message counts: a command that a newer one
#: supersedes before it is used (the CANopen bridge sends each winch's latest theta_c at the
#: next SYNC). Depth 1: a backlog in a busy process never queues stale commands in front of
#: the fresh one (depth 10 delayed theta_c by up to ten loop periods, 45 ms seen).
LATEST_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: The e-stop: the last value reaches late joiners (transient local, DESIGN.md).
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

# diagnostic_msgs levels as plain ints (the message field is a byte).
OK, WARN, ERROR, STALE = (int.from_bytes(level, "little") for level in (
    DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR, DiagnosticStatus.STALE))


def _plain(value: Any) -> Any:
    if isinstance(value, array.array):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    return value


def node_parameters(node: Node) -> dict[str, Any]:
    """All parameters of ``node`` (declared from the parameter files and ``-p``) as a flat
    ``{dotted.name: python value}`` dict, the input of every core's ``*_from_params``."""
    names = node.list_parameters([], 0).names
    return {parameter.name: _plain(parameter.value)
            for parameter in node.get_parameters(names) if parameter.name not in _ROS_OWN}


#: Parameters every rclpy node has of its own; no core reads them.
_ROS_OWN = ("use_sim_time", "start_type_description_service")

def parameter_descriptor(spec: ParameterSpec, read_only: bool) -> ParameterDescriptor:
    """The ROS 2 descriptor of a key read through a typed getter: its range (numbers; an open
    end is the largest value of the type, as a ROS range needs both), a description of type,
    choices, range and default, and ``read_only`` for a key that takes effect only at
    start-up."""
    descriptor = ParameterDescriptor(description=spec.describe(), read_only=read_only)
    if spec.minimum is None and spec.maximum is None:
        return descriptor
    if spec.kind == "double":
        largest = sys.float_info.max
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-largest if spec.minimum is None else float(spec.minimum),
            to_value=largest if spec.maximum is None else float(spec.maximum))]
    elif spec.kind == "integer":
        largest = 2 ** 63 - 1
        descriptor.integer_range = [IntegerRange(
            from_value=-largest if spec.minimum is None else int(spec.minimum),
            to_value=largest if spec.maximum is None else int(spec.maximum), step=1)]
    return descriptor


def recorded_parameters(node: Node) -> KeyRecorder:
    """:func:`node_parameters` in a :class:`~reathm_common.params.KeyRecorder`: pass it to the
    loaders, then to :func:`check_node_parameters`."""
    return KeyRecorder(node_parameters(node))


def check_node_parameters(node: Node, params: KeyRecorder, owned: Iterable[str],
                          runtime: Collection[str] = (), known: Iterable[str] = ()) -> None:
    """After the loaders read ``params``: the unknown-key check of
    :func:`reathm_common.known_keys.check_known_keys` over the sections the node ``owned``
    (``known``: more keys to count as known, e.g. those another node of the graph reads),
    then a descriptor for every parameter a typed getter read (:func:`parameter_descriptor`),
    read-only unless its name is in ``runtime``: rclpy refuses a ``ros2 param set`` of a
    read-only parameter with the reason, and one of an undeclared name (nodes are built with
    ``allow_undeclared_parameters=False``). Raises ParameterError (run_node: exit code 2, the
    key named and the closest known key suggested)."""
    check_known_keys(params, params.asked | set(known), owned)
    describe_node_parameters(node, params, runtime)


def describe_node_parameters(node: Node, params: KeyRecorder,
                             runtime: Collection[str] = ()) -> None:
    """The descriptor part of :func:`check_node_parameters` alone (for a node that must check
    its keys before it starts something and describe them once that runs)."""
    for name in params:
        spec = params.specs.get(name)
        if spec is not None:
            descriptor = parameter_descriptor(spec, read_only=name not in runtime)
            descriptor.type = node.get_parameter(name).type_.value   # as the file gave it
            node.set_descriptor(name, descriptor)


def stamp_to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(seconds: float) -> Time:
    whole = int(seconds // 1)
    nanoseconds = int(round((seconds - whole) * 1e9))
    if nanoseconds >= 1_000_000_000:
        whole, nanoseconds = whole + 1, nanoseconds - 1_000_000_000
    return Time(sec=whole, nanosec=nanoseconds)


def now_seconds(node: Node) -> float:
    """The node's ROS time in s. Without simulated time ROS time is the system clock, read
    directly (rclpy's ``Clock.now()`` builds two Python objects per call: 7.5 us against
    0.1 us, and the loop reads the clock several times per message)."""
    clock = node.get_clock()
    if clock.clock_type == ClockType.ROS_TIME and not clock.ros_time_is_active:
        return time.time()
    return clock.now().nanoseconds * 1e-9


class GridTimer:
    """The rclpy timer of :func:`create_grid_timer` and the check of its phase."""

    def __init__(self, node: Node, period: float, epoch: float, callback: Callable[[], None],
                 margin: float, tolerance: float):
        self._node = node
        self._period = period
        self._epoch = epoch
        self._margin = margin
        self._callback = callback
        #: The first ticks' judgement (reathm_common.grid_phase).
        self.phase = GridPhaseCheck(period, epoch, margin, tolerance)
        self.timer = self._make()

    def _make(self):
        time.sleep((self._epoch + self._margin - now_seconds(self._node)) % self._period)
        return self._node.create_timer(self._period, self._tick)

    def _tick(self) -> None:
        if not self.phase.done and self.phase.tick(now_seconds(self._node)):
            self.timer.cancel()             # off its grid: made again, on it (then ticking)
            self.timer = self._make()
        self._callback()


def create_grid_timer(node: Node, period: float, epoch: float, callback: Callable[[], None],
                      margin: float = 2e-4, tolerance: float | None = None) -> GridTimer:
    """A timer of ``period`` whose ticks come ``margin`` after the instants epoch + k period
    (ROS time; a negative margin: before them, for a callback that prepares the instant's
    sample and sends it at the instant itself): it waits at start-up for that phase, since an
    rclpy timer ticks a whole period after it is made. A simulator that publishes the samples
    of that grid at its ticks holds each back by the phase otherwise: 0 to 5 ms more pose
    delay at 200 Hz, different in every run (seen: 4 ms). Its first ticks are judged
    (:class:`reathm_common.grid_phase.GridPhaseCheck`): a timer whose median tick comes more
    than ``tolerance`` (default a tenth of the period) after epoch + margin + k period, or
    before it, its process preempted while it was made, is made again at the phase, up to
    three times: its callback then waits for the phase once (up to a period), and the old
    timer stays cancelled (an rclpy timer is not destroyed from its own callback)."""
    tolerance = period / 10.0 if tolerance is None else tolerance
    return GridTimer(node, period, epoch, callback, margin, tolerance)


def create_wire_subscription(node: Node, message_type: type, topic: str,
                             decode: Callable[[bytes], Any], callback: Callable[[Any], None],
                             on_malformed: Callable[[str], None], qos: QoSProfile = LOOP_QOS,
                             intra_process: bool = True):
    """A loop subscription that takes the CDR bytes (``raw=True``) and hands ``callback`` the
    message as ``decode`` (a :mod:`reathm_common.wire` decoder) reads it: the fields of the
    ROS message without rclpy's per-field Python object construction. Bytes that do not hold
    the message go to ``on_malformed`` with the reason (the node reports and drops them).

    In a process run with intra-process delivery (:func:`run_nodes`), the publications of
    the nodes composed with this one reach it directly (:mod:`reathm_common.intra_process`)
    and their DDS copies are dropped; ``intra_process=False`` keeps this reader on DDS alone
    (one that times the transport, as a remote reader would see it)."""
    def receive(data: bytes) -> None:
        try:
            message = decode(data)
        except wire.WireError as error:
            on_malformed(f"malformed message on {topic}: {error}")
            return
        callback(message)
    local = _intra_process_topics
    if local is not None and intra_process:
        depth = qos.depth if qos.history == HistoryPolicy.KEEP_LAST else 0
        receive = local.subscribe(node.resolve_topic_name(topic), receive, depth)
    return node.create_subscription(message_type, topic, receive, qos, raw=True)


class _IntraProcessPublisher:
    """An rclpy publisher of CDR bytes whose publications also reach the readers composed in
    its process directly (:mod:`reathm_common.intra_process`); ``deferred``: they go out
    once the running callback's hand-overs are done (a log topic)."""

    def __init__(self, publisher, topics: IntraProcessTopics, deferred: bool):
        self._publisher = publisher
        self._topics = topics
        self._topic = publisher.topic_name
        self._deferred = deferred

    def publish(self, data: bytes) -> None:
        if self._deferred:
            self._topics.defer(lambda: self._publish_now(data))
        else:
            self._publish_now(data)

    def publish_encoded(self, encode: Callable[[], bytes]) -> None:
        """Publish what ``encode()`` returns; a deferred publisher encodes it when it goes
        out too, so the loop's next hop waits for neither."""
        if self._deferred:
            self._topics.defer(lambda: self._publish_now(encode()))
        else:
            self._publish_now(encode())

    def _publish_now(self, data: bytes) -> None:
        self._topics.publish(self._topic, data, self._publisher.publish)

    def __getattr__(self, name: str):   # topic_name, get_subscription_count, ...
        return getattr(self._publisher, name)


class _LogPublisher:
    """A deferred publisher in a process without intra-process delivery: rclpy's, which
    publishes at once, with :meth:`_IntraProcessPublisher.publish_encoded` too."""

    def __init__(self, publisher):
        self._publisher = publisher
        self.publish = publisher.publish

    def publish_encoded(self, encode: Callable[[], bytes]) -> None:
        self._publisher.publish(encode())

    def __getattr__(self, name: str):
        return getattr(self._publisher, name)


def create_wire_publisher(node: Node, message_type: type, topic: str,
                          qos: QoSProfile = LOOP_QOS, deferred: bool = False):
    """A loop publisher of CDR bytes (:mod:`reathm_common.wire`): rclpy's own, or, in a
    process run with intra-process delivery (:func:`run_nodes`), one whose publications
    also go directly to the readers of :func:`create_wire_subscription` composed with it.
    ``deferred``: a topic no reader in the loop waits for (a log: a status, a controller's
    state), whose publications there wait until the hand-overs of the running callback are
    done, so that the next hop of the loop does not wait for them; its ``publish_encoded(
    encode)`` defers the encoding too."""
    publisher = node.create_publisher(message_type, topic, qos)
    local = _intra_process_topics
    if local is not None:
        return _IntraProcessPublisher(publisher, local, deferred)
    return _LogPublisher(publisher) if deferred else publisher


#: The intra-process topics of this process while :func:`run_nodes` runs nodes with
#: ``intra_process=True``; None otherwise (every message goes through DDS).
_intra_process_topics: IntraProcessTopics | None = None

#: s, how long a process whose run is over waits, in all, for the readers of its nodes' last
#: /diagnostics to acknowledge them before the nodes are destroyed (:func:`run_nodes`).
DIAGNOSTICS_FLUSH_TIMEOUT = 1.0
#: The Diagnostics of this process's nodes (flushed when a run ends, run_nodes); weak, so
#: that a node built outside run_nodes (a test's) is not kept alive by it.
_process_diagnostics: "weakref.WeakSet[Diagnostics]" = weakref.WeakSet()


class Diagnostics:
    """Publishes one DiagnosticStatus of this node on /diagnostics: at ``period`` seconds and at
    once whenever the level or message changes, so a fault is never only in a log. When the
    node ends the run (``finished``, :func:`run_nodes`), its last status is waited for to
    reach the readers (the recorder) before the node goes."""

    def __init__(self, node: Node, name: str, period: float = 1.0):
        self._node = node
        self._name = name
        self._publisher = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._level = OK
        self._message = "starting"
        self._values: dict[str, str] = {}
        self._sources: list[tuple[str, Callable[[], Mapping[str, Any]]]] = []
        node.create_timer(period, self._publish)
        _process_diagnostics.add(self)

    def flush(self, timeout: float = DIAGNOSTICS_FLUSH_TIMEOUT) -> bool:
        """Wait until every reader acknowledged what was published (reliable /diagnostics),
        at most ``timeout`` s; True if they did."""
        return self._publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout * 1e9)))

    def add_values_source(self, prefix: str, source: Callable[[], Mapping[str, Any]]) -> None:
        """Values read from ``source`` at every periodic publish, their keys prefixed (e.g. a
        :class:`~reathm_common.hop_timing.HopTiming` summary: ``hop_core_median_ms``)."""
        self._sources.append((prefix, source))

    @property
    def level(self) -> int:
        return self._level

    def report(self, level: int, message: str, values: Mapping[str, Any] | None = None) -> None:
        changed = (level != self._level) or (message != self._message)
        self._level, self._message = level, message
        if values is not None:
            self._values.update({key: str(value) for key, value in values.items()})
        if changed:
            logger = self._node.get_logger()  # one call site per severity (rclpy requires it)
            if level == OK:
                logger.info(message)
            elif level == WARN:
                logger.warning(message)
            else:
                logger.error(message)
            self._publish()

    def update_values(self, values: Mapping[str, Any]) -> None:
        self._values.update({key: str(value) for key, value in values.items()})

    def _publish(self) -> None:
        for prefix, source in self._sources:
            self._values.update({f"{prefix}{key}": str(value)
                                 for key, value in source().items()})
        local = _intra_process_topics
        if local is not None:   # the process's own counts: deliveries, DDS copies dropped
            self._values["intra_process_delivered"] = str(local.delivered)
            self._values["intra_process_echoes_dropped"] = str(local.echoes_dropped)
        status = DiagnosticStatus(
            level=bytes([self._level]), name=f"{self._node.get_name()}: {self._name}",
            message=self._message, hardware_id=self._node.get_fully_qualified_name(),
            values=[KeyValue(key=key, value=value) for key, value in self._values.items()])
        array_msg = DiagnosticArray(status=[status])
        array_msg.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array_msg)


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             realtime_threads: str = "") -> int:
    """Init rclpy, build the node, spin until shutdown (SIGINT or SIGTERM) or until the node
    sets ``finished`` (its ``exit_code``, default 0, is then the process's).

    Spins rclpy's EventsExecutor: measured here (200 Hz ping-pong between two processes) it
    halves the CPU per message and cuts the round-trip p99 from 3.6 ms to 0.6 ms against the
    SingleThreadedExecutor; the graph tests run every node on it.

    With REATHM_REALTIME_PRIORITY set (by reathm-launch), the threads whose name starts with
    ``realtime_threads`` (default: all) take that SCHED_FIFO priority once the node is built.

    A configuration error ends the process at start-up with exit code 2 and one line naming
    the offending key."""
    return run_nodes([make_node], args, realtime_threads)


def run_nodes(makers: Sequence[Callable[[], Node]], args: list[str] | None = None,
              realtime_threads: str = "", names: Sequence[str] | None = None,
              intra_process: bool = False) -> int:
    """:func:`run_node` for several nodes composed in one process: one rclpy context, one
    executor, no process boundary between them. Built in order; the process ends when any
    node sets ``finished`` (the run is over) or on shutdown, with the largest ``exit_code`` of
    its nodes. ``names`` (one per maker) name the node a configuration error came from.

    Their messages go through DDS; with ``intra_process`` the loop's byte topics published by
    one of them also reach the others directly, at the end of the publishing subscription
    callback (:mod:`reathm_common.intra_process`, rclcpp's ``use_intra_process_comms``), and
    still go out on DDS for every reader elsewhere."""
    global _intra_process_topics
    try:
        rclpy.init(args=args if args is not None else sys.argv)
    except RCLError as error:  # rcl could not parse a --params-file or a -p argument
        print(f"configuration error: {str(error).split(', at /')[0]}", file=sys.stderr,
              flush=True)
        return 2
    nodes: list[Node] = []
    _process_diagnostics.clear()
    executor = EventsExecutor()
    building = None
    # What the imports allocated is collected now, before any node starts a thread with a
    # deadline (the CAN bridge's cycle, the rig emulator's physics and drives): a full
    # collection holds the GIL throughout (300 ms after a bridge's imports, a scratch
    # timing). Run after the nodes were built, it froze the bridge's cycle thread at bring-up
    # long enough for every drive to miss the bridge's heartbeat (EMCY 0x8130).
    gc.collect()
    if intra_process:
        _intra_process_topics = IntraProcessTopics()
    try:
        for index, make_node in enumerate(makers):
            building = names[index] if names is not None else None
            nodes.append(make_node())
            executor.add_node(nodes[-1])
        building = None
        # What start-up allocated lives as long as the nodes: keep it out of the collector's
        # sweeps, so that a garbage collection in the loop stays short (freezing takes
        # microseconds; the nodes' own start-up garbage, small, stays with it).
        gc.freeze()
        priority = int(os.environ.get(REALTIME_PRIORITY_VARIABLE, "0") or 0)
        if priority > 0:
            become_realtime(priority, realtime_threads)
        while rclpy.ok() and not any(getattr(node, "finished", False) for node in nodes):
            executor.spin_once(timeout_sec=0.1)
    except ParameterError as error:
        where = f" in node {building}" if building else ""
        print(f"configuration error{where}: {error}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        names_down = ", ".join(node.get_name() for node in nodes) or "node"
        print(f"{names_down}: shutting down", file=sys.stderr, flush=True)
    except RCLError:
        if rclpy.ok(context=nodes[0].context if nodes else None):
            raise
        # A callback was still running when SIGTERM/SIGINT shut the context down.
    finally:
        _intra_process_topics = None
        if rclpy.ok() and any(getattr(node, "finished", False) for node in nodes):
            # The run is over: its last status ("experiment finished", a failure) reaches the
            # recorder before the node goes (destroyed at once, the rig emulator's end of
            # experiment was missing from the bags of the rehearsal).
            deadline = time.monotonic() + DIAGNOSTICS_FLUSH_TIMEOUT
            for diagnostics in list(_process_diagnostics):
                try:
                    diagnostics.flush(max(deadline - time.monotonic(), 0.0))
                except Exception as error:   # noqa: BLE001 - the shutdown below must run
                    print(f"diagnostics not flushed: {error}", file=sys.stderr, flush=True)
        _process_diagnostics.clear()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return max((int(getattr(node, "exit_code", 0)) for node in nodes), default=0)


# --- wire formats: pose and wrench vectors <-> geometry_msgs -----------------------------------

def pose_from_message(message: PoseStamped) -> np.ndarray:
    """eta = (x, y, z, roll, pitch, yaw) of a PoseStamped (NaN passes through for the cores to
    reject)."""
    position, orientation = message.pose.position, message.pose.orientation
    roll, pitch, yaw = euler_from_quaternion(orientation.x, orientation.y, orientation.z,
                                             orientation.w)
    return np.array([position.x, position.y, position.z, roll, pitch, yaw])


def pose_message(pose: np.ndarray, stamp_seconds: float, frame_id: str = "basin") -> PoseStamped:
    message = PoseStamped()
    message.header.stamp = seconds_to_stamp(stamp_seconds)
    message.header.frame_id = frame_id
    (message.pose.position.x, message.pose.position.y,
     message.pose.position.z) = (float(v) for v in pose[:3])
    q = quaternion_from_euler(float(pose[3]), float(pose[4]), float(pose[5]))
    (message.pose.orientation.x, message.pose.orientation.y,
     message.pose.orientation.z, message.pose.orientation.w) = q
    return message


def pose_bytes(pose: Sequence[float], stamp_seconds: float, frame_id: str = "basin") -> bytes:
    """:func:`pose_message` as the CDR bytes a publisher sends as they are
    (:mod:`reathm_common.wire`)."""
    return wire.encode_pose_stamped(
        wire.header(stamp_seconds, frame_id), (float(pose[0]), float(pose[1]), float(pose[2])),
        quaternion_from_euler(float(pose[3]), float(pose[4]), float(pose[5])))


def wrench_from_message(message: WrenchStamped) -> np.ndarray:
    """w = (Fx, Fy, Fz, Mx, My, Mz) of a WrenchStamped."""
    force, torque = message.wrench.force, message.wrench.torque
    return np.array([force.x, force.y, force.z, torque.x, torque.y, torque.z])


def wrench_bytes(wrench: Sequence[float], header) -> bytes:
    """A WrenchStamped carrying ``header`` on (the stamp of the pose behind it), as CDR bytes
    (:mod:`reathm_common.wire`)."""
    return wire.encode_wrench_stamped(header, [float(v) for v in wrench])
