"""The graph layout: which nodes make up a run, with which parameter files, on which role.

ROS-free: reads the layout file (a ROS 2 parameter YAML for the ``reathm_launch`` node, see
``config/graphs/``) into :class:`GraphLayout`, which expands per-cable nodes and builds each
process's command line (for ``reathm-launch``) or launch entry (for ``ros2 launch
reathm_bringup reathm.launch.py``, which only maps :func:`launch_entries` onto launch_ros
``Node`` actions), and the environment every node gets (:func:`node_environment`).

Nodes of one role may share a process (``graph.<entry>.process: <name>``): they run composed in
one ``reathm-container`` (one rclpy context and executor, see reathm_bringup.container), as a
C++ graph composes components. Each keeps its own name, namespace and parameters. What it saves
is the per-process cost: on the 2-core test machine the four winch controllers of the barge took
about 80 % of a core as four processes and 57 % in one. With ``graph.intra_process: true`` the
nodes of a composed process hand their loop messages to each other directly, as rclcpp's
``use_intra_process_comms`` does, and still publish them on DDS for every other reader
(reathm_common.intra_process).

Every node of a graph runs in the graph's namespace ``graph.namespace`` (default
:data:`DEFAULT_NAMESPACE`, ``/reathm``): the nodes name their topics relative to it
(``platform/pose``, ``winch/<name>/state``), so two rigs or experiments with their own
namespaces share a ROS domain without hearing each other; only ``/diagnostics`` is global, as
ROS has it.
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from reathm_common.known_keys import check_known_keys
from reathm_common.paths import relative_file_bases
from reathm_common.params import (
    KeyRecorder,
    ParameterError,
    get_bool,
    get_int,
    get_str,
    get_str_array,
    load_parameter_file,
    load_parameter_files,
)
from reathm_common.realtime import REALTIME_PRIORITY_VARIABLE
from reathm_common.rig import rig_from_params

__all__ = ["NodeSpec", "ProcessSpec", "GraphLayout", "LaunchEntry", "CONTAINER", "load_graph",
           "launch_entries", "node_environment", "namespace_from_params", "DEFAULT_NAMESPACE",
           "INTRA_PROCESS_FLAG",
           "REALTIME_PRIORITY_VARIABLE"]

#: The namespace of a graph's nodes and topics unless ``graph.namespace`` says otherwise.
DEFAULT_NAMESPACE = "/reathm"
#: The executable that runs several nodes in one process: (package, executable).
CONTAINER = ("reathm_bringup", "reathm-container")
#: The container's first argument that turns on intra-process delivery between its nodes.
INTRA_PROCESS_FLAG = "--intra-process"
#: A process group's name: a letter, then letters, digits and _ (it names the log file too).
_PROCESS_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
#: A fully qualified ROS 2 namespace: /token(/token)*, each token a letter then [A-Za-z0-9_].
_NAMESPACE = re.compile(r"/[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*")


def namespace_from_params(params: Mapping[str, Any]) -> str:
    """``graph.namespace``: a fully qualified ROS 2 namespace (default ``/reathm``)."""
    namespace = get_str(params, "graph.namespace", DEFAULT_NAMESPACE)
    if not _NAMESPACE.fullmatch(namespace):
        raise ParameterError("graph.namespace", f"must be a ROS 2 namespace such as /reathm or "
                                                f"/basin_a/rig (/ then tokens of letters, digits "
                                                f"and _, each starting with a letter), got "
                                                f"{namespace!r}")
    return namespace


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph."""

    name: str                     # ROS node name (unique in the graph)
    package: str
    executable: str
    role: str
    extra_parameters: tuple[tuple[str, str], ...] = ()   # -p name:=value pairs
    realtime_priority: int = 0    # SCHED_FIFO priority (1-99) of the process; 0 = normal
    namespace: str = DEFAULT_NAMESPACE
    process: str = ""             # the process group it is composed into; "" = its own process

    def ros_arguments(self, parameter_files: Sequence[Path]) -> list[str]:
        arguments = ["--ros-args", "-r", f"__node:={self.name}", "-r", f"__ns:={self.namespace}"]
        for path in parameter_files:
            arguments += ["--params-file", str(path)]
        for key, value in self.extra_parameters:
            arguments += ["-p", f"{key}:={value}"]
        return arguments


@dataclass(frozen=True)
class ProcessSpec:
    """One process of the graph: a node of its own, or the nodes of one ``process`` group
    composed in a ``reathm-container``."""

    name: str                     # the node's name, or the group's
    nodes: tuple[NodeSpec, ...]
    intra_process: bool = False   # composed: deliver between its nodes directly

    @property
    def composed(self) -> bool:
        return bool(self.nodes[0].process)

    @property
    def role(self) -> str:
        return self.nodes[0].role

    @property
    def realtime_priority(self) -> int:
        """The highest of its nodes' (one process has one scheduling priority)."""
        return max(node.realtime_priority for node in self.nodes)

    def command(self, parameter_files: Sequence[Path]) -> tuple[str, str, list[str]]:
        """(package, executable, arguments) that start this process: the node's executable
        with its ROS arguments, or the container with ``--node package/executable`` and the
        node's own ROS arguments for each of its nodes."""
        if not self.composed:
            node = self.nodes[0]
            return node.package, node.executable, node.ros_arguments(parameter_files)
        arguments: list[str] = [INTRA_PROCESS_FLAG] if self.intra_process else []
        for node in self.nodes:
            arguments += ["--node", f"{node.package}/{node.executable}"]
            arguments += node.ros_arguments(parameter_files)
        return CONTAINER[0], CONTAINER[1], arguments


@dataclass(frozen=True)
class GraphLayout:
    name: str
    parameter_files: tuple[Path, ...]
    nodes: tuple[NodeSpec, ...]
    until_exit: str | None
    recorder_priority: int = 0    # SCHED_FIFO priority of the recorder; 0 = normal
    namespace: str = DEFAULT_NAMESPACE   # of every node, the recorder's too
    #: Parameters the loader adds for every node: the directories of relative file parameters
    #: (reathm_common.paths.relative_file_bases), also given to each node as -p overrides.
    derived_parameters: tuple[tuple[str, str], ...] = ()
    #: ``graph.intra_process``: the nodes of each composed process deliver to each other
    #: directly (their messages still go out on DDS).
    intra_process: bool = False

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(node.role for node in self.nodes))

    def nodes_for(self, role: str | None) -> tuple[NodeSpec, ...]:
        """The nodes of one computer role, or all of them for ``role=None``."""
        if role is None:
            return self.nodes
        if role not in self.roles:
            raise ParameterError("--role",
                                 f"unknown role {role!r}; the graph has {list(self.roles)}")
        return tuple(node for node in self.nodes if node.role == role)

    def processes_for(self, role: str | None) -> tuple[ProcessSpec, ...]:
        """The processes of one computer role (all for ``role=None``), in the order of their
        first node: a node of its own, or a composed group."""
        groups: dict[str, list[NodeSpec]] = {}
        for node in self.nodes_for(role):
            groups.setdefault(node.process or node.name, []).append(node)
        return tuple(ProcessSpec(name, tuple(nodes), self.intra_process)
                     for name, nodes in groups.items())

    def process_of(self, node_name: str) -> str:
        """The name of the process a node runs in."""
        for node in self.nodes:
            if node.name == node_name:
                return node.process or node.name
        raise KeyError(node_name)

    def without_composition(self) -> GraphLayout:
        """The same graph with every node in a process of its own (for comparisons)."""
        return replace(self, nodes=tuple(replace(node, process="") for node in self.nodes))

    def parameters(self) -> dict[str, Any]:
        """The merged parameters every node of the graph receives."""
        merged = load_parameter_files(self.parameter_files)
        merged.update(self.derived_parameters)
        return merged


def load_graph(path: str | Path, extra_parameter_files: Sequence[str | Path] = ()) -> GraphLayout:
    """Read and validate a graph layout file; per-cable nodes are expanded from the rig.

    ``extra_parameter_files`` come after the layout's own (so they override them), e.g. a
    shortened experiment for a test run."""
    path = Path(path)
    given = load_parameter_file(path, "reathm_launch")
    params = KeyRecorder(given)
    name = get_str(params, "graph.name")
    parameter_files = tuple((path.parent / file).resolve()
                            for file in get_str_array(params, "graph.parameter_files",
                                                      min_length=1))
    parameter_files += tuple(Path(file).resolve() for file in extra_parameter_files)
    for file in parameter_files:
        if not file.is_file():
            raise ParameterError("graph.parameter_files", f"no such file: {file}")
    shared = load_parameter_files(parameter_files)
    # A relative file parameter is relative to the file that sets it: its directory, added
    # to every node (a node sees flat values and cannot know which file set them).
    derived = tuple(sorted(relative_file_bases(
        [(file, load_parameter_file(file)) for file in parameter_files]).items()))
    namespace = namespace_from_params(params)
    nodes: list[NodeSpec] = []
    process_groups: dict[str, tuple[str, str]] = {}     # process -> (role, key that named it)
    for entry in get_str_array(params, "graph.nodes", min_length=1):
        prefix = f"graph.{entry}."
        package = get_str(params, prefix + "package")
        executable = get_str(params, prefix + "executable")
        role = get_str(params, prefix + "role")
        priority = get_int(params, prefix + "realtime_priority", 0, minimum=0, maximum=99)
        process = ""
        if prefix + "process" in params:   # a process runs on one computer: one role
            process = get_str(params, prefix + "process")
            if not _PROCESS_NAME.fullmatch(process):
                raise ParameterError(prefix + "process", f"must be a name of letters, digits "
                                                         f"and _ starting with a letter, got "
                                                         f"{process!r}")
            group_role, _ = process_groups.setdefault(process, (role, prefix + "process"))
            if group_role != role:
                raise ParameterError(prefix + "process", f"process {process!r} would run on two "
                                                         f"computer roles ({group_role!r} and "
                                                         f"{role!r}); a process has one")
        if get_bool(params, prefix + "for_each_cable", False):
            for cable in rig_from_params(shared).cable_names:
                nodes.append(NodeSpec(f"{entry}_{cable}", package, executable, role,
                                      (("winch_name", cable),) + derived, priority, namespace,
                                      process))
        else:
            nodes.append(NodeSpec(entry, package, executable, role, derived, priority,
                                  namespace, process))
    node_names = {node.name for node in nodes}
    for process, (_, key) in process_groups.items():
        if process in node_names:   # each process names its log file
            raise ParameterError(key, f"process {process!r} has the name of a node")
    until_exit = params.get("graph.until_exit")
    if until_exit is not None and until_exit not in {node.name for node in nodes}:
        raise ParameterError("graph.until_exit", f"{until_exit!r} is not a node of the graph")
    recorder_priority = get_int(params, "graph.recorder_realtime_priority", 0, minimum=0,
                                maximum=99)
    intra_process = get_bool(params, "graph.intra_process", False)
    check_known_keys(given, params.asked, ("graph",))   # a misspelt key names the right one
    return GraphLayout(name, parameter_files, tuple(nodes), until_exit, recorder_priority,
                       namespace, derived, intra_process)


@dataclass(frozen=True)
class LaunchEntry:
    """One process of the graph as a launch file starts it (launch_ros ``Node``): a node, or a
    container whose nodes' own ROS arguments are in ``arguments``."""

    package: str
    executable: str
    name: str                            # the node's, or the process group's
    parameter_files: tuple[str, ...]     # in order: later files override earlier ones
    parameters: dict[str, str]           # -p name:=value overrides (e.g. winch_name)
    environment: dict[str, str]          # additional environment (real-time priority)
    namespace: str = DEFAULT_NAMESPACE
    composed: bool = False               # a reathm-container: no name, namespace or parameters
    arguments: tuple[str, ...] = ()      # of its own (each node's are in ``arguments``)


def launch_entries(layout: GraphLayout, role: str | None = None) -> list[LaunchEntry]:
    """The processes of one computer role (all for ``role=None``), as a launch file starts
    them: the same nodes, names, parameter files and priorities as ``reathm-launch``."""
    entries = []
    for process in layout.processes_for(role):
        environment = ({REALTIME_PRIORITY_VARIABLE: str(process.realtime_priority)}
                       if process.realtime_priority else {})
        if process.composed:
            package, executable, arguments = process.command(layout.parameter_files)
            entries.append(LaunchEntry(package, executable, process.name, (), {}, environment,
                                       layout.namespace, True, tuple(arguments)))
            continue
        spec = process.nodes[0]
        entries.append(LaunchEntry(spec.package, spec.executable, spec.name,
                                   tuple(str(path) for path in layout.parameter_files),
                                   dict(spec.extra_parameters), environment,
                                   spec.namespace))
    return entries


def node_environment(environ: Mapping[str, str], domain_id: int | None = None) -> dict[str, str]:
    """The environment of every node: DDS discovery on this machine only
    (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the environment already says otherwise, as
    it must on a multi-computer rig; the graph's own ROS_DOMAIN_ID when given."""
    environment = dict(environ)
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain_id is not None:
        environment["ROS_DOMAIN_ID"] = str(domain_id)
    environment.setdefault("PYTHONUNBUFFERED", "1")
    return environment
