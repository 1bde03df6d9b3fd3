"""The graph layout: which nodes make up a run, with which parameter files, on which role.

ROS-free: reads the layout file (a ROS 2 parameter YAML for the ``reathm_launch`` node, see
``config/graphs/``) into :class:`GraphLayout`, which expands per-cable nodes and builds each
process's command line (for ``reathm-launch``) or launch entry (for ``ros2 launch
reathm_bringup reathm.launch.py``, which only maps :func:`launch_entries` onto launch_ros
``Node`` actions), and the environment every node gets (:func:`node_environment`).

Every node of a graph runs in the graph's namespace ``graph.namespace`` (default
:data:`DEFAULT_NAMESPACE`, ``/reathm``): the nodes name their topics relative to it
(``platform/pose``, ``winch/<name>/state``), so two rigs or experiments with their own
namespaces share a ROS domain without hearing each other; only ``/diagnostics`` is global, as
ROS has it.
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reathm_common.known_keys import check_known_keys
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

__all__ = ["NodeSpec", "GraphLayout", "LaunchEntry", "load_graph", "launch_entries",
           "node_environment", "namespace_from_params", "DEFAULT_NAMESPACE",
           "REALTIME_PRIORITY_VARIABLE"]

#: The namespace of a graph's nodes and topics unless ``graph.namespace`` says otherwise.
DEFAULT_NAMESPACE = "/reathm"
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
    """One process of the graph."""

    name: str                     # ROS node name (unique in the graph)
    package: str
    executable: str
    role: str
    extra_parameters: tuple[tuple[str, str], ...] = ()   # -p name:=value pairs
    realtime_priority: int = 0    # SCHED_FIFO priority (1-99) of the process; 0 = normal
    namespace: str = DEFAULT_NAMESPACE

    def ros_arguments(self, parameter_files: Sequence[Path]) -> list[str]:
        arguments = ["--ros-args", "-r", f"__node:={self.name}", "-r", f"__ns:={self.namespace}"]
        for path in parameter_files:
            arguments += ["--params-file", str(path)]
        for key, value in self.extra_parameters:
            arguments += ["-p", f"{key}:={value}"]
        return arguments


@dataclass(frozen=True)
class GraphLayout:
    name: str
    parameter_files: tuple[Path, ...]
    nodes: tuple[NodeSpec, ...]
    until_exit: str | None
    recorder_priority: int = 0    # SCHED_FIFO priority of the recorder; 0 = normal
    namespace: str = DEFAULT_NAMESPACE   # of every node, the recorder's too

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(node.role for node in self.nodes))

    def nodes_for(self, role: str | None) -> tuple[NodeSpec, ...]:
        """The nodes of one computer role, or all of them for ``role=None``."""
        if role is None:
            return self.nodes
        if role not in self.roles:
            raise ParameterError("--role", f"unknown role {role!r}; the graph has {list(self.roles)}")
        return tuple(node for node in self.nodes if node.role == role)

    def parameters(self) -> dict[str, Any]:
        """The merged parameters every node of the graph receives."""
        return load_parameter_files(self.parameter_files)


def load_graph(path: str | Path, extra_parameter_files: Sequence[str | Path] = ()) -> GraphLayout:
    """Read and validate a graph layout file; per-cable nodes are expanded from the rig.

    ``extra_parameter_files`` come after the layout's own (so they override them), e.g. a
    shortened experiment for a test run."""
    path = Path(path)
    given = load_parameter_file(path, "reathm_launch")
    params = KeyRecorder(given)
    name = get_str(params, "graph.name")
    parameter_files = tuple((path.parent / file).resolve()
                            for file in get_str_array(params, "graph.parameter_files", min_length=1))
    parameter_files += tuple(Path(file).resolve() for file in extra_parameter_files)
    for file in parameter_files:
        if not file.is_file():
            raise ParameterError("graph.parameter_files", f"no such file: {file}")
    shared = load_parameter_files(parameter_files)
    namespace = namespace_from_params(params)
    nodes: list[NodeSpec] = []
    for entry in get_str_array(params, "graph.nodes", min_length=1):
        prefix = f"graph.{entry}."
        package = get_str(params, prefix + "package")
        executable = get_str(params, prefix + "executable")
        role = get_str(params, prefix + "role")
        priority = get_int(params, prefix + "realtime_priority", 0, minimum=0, maximum=99)
        if get_bool(params, prefix + "for_each_cable", False):
            for cable in rig_from_params(shared).cable_names:
                nodes.append(NodeSpec(f"{entry}_{cable}", package, executable, role,
                                      (("winch_name", cable),), priority, namespace))
        else:
            nodes.append(NodeSpec(entry, package, executable, role, (), priority, namespace))
    until_exit = params.get("graph.until_exit")
    if until_exit is not None and until_exit not in {node.name for node in nodes}:
        raise ParameterError("graph.until_exit", f"{until_exit!r} is not a node of the graph")
    recorder_priority = get_int(params, "graph.recorder_realtime_priority", 0, minimum=0,
                                maximum=99)
    check_known_keys(given, params.asked, ("graph",))   # a misspelt key names the right one
    return GraphLayout(name, parameter_files, tuple(nodes), until_exit, recorder_priority,
                       namespace)


@dataclass(frozen=True)
class LaunchEntry:
    """One node of the graph as a launch file starts it (launch_ros ``Node``)."""

    package: str
    executable: str
    name: str
    parameter_files: tuple[str, ...]     # in order: later files override earlier ones
    parameters: dict[str, str]           # -p name:=value overrides (e.g. winch_name)
    environment: dict[str, str]          # additional environment (real-time priority)
    namespace: str = DEFAULT_NAMESPACE


def launch_entries(layout: GraphLayout, role: str | None = None) -> list[LaunchEntry]:
    """The nodes of one computer role (all for ``role=None``), as a launch file starts them:
    the same nodes, names, parameter files and priorities as ``reathm-launch``."""
    entries = []
    for spec in layout.nodes_for(role):
        environment = ({REALTIME_PRIORITY_VARIABLE: str(spec.realtime_priority)}
                       if spec.realtime_priority else {})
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
