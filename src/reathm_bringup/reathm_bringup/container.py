"""reathm-container: several nodes of the graph in one process.

    reathm-container [--intra-process] --node PACKAGE/EXECUTABLE --ros-args ARGUMENTS...
                     [--node PACKAGE/EXECUTABLE --ros-args ARGUMENTS...]...

Each node is built with its own ROS arguments (``__node``/``__ns`` remaps, parameter files,
``-p`` overrides), exactly those it gets as a process of its own, and ignores any process-wide
ones; all of them spin on one executor (reathm_common.ros.run_nodes). reathm-launch and the
launch file start it for the nodes of a ``graph.<entry>.process`` group (reathm_bringup.graph).
With ``--intra-process`` (the graph's ``graph.intra_process``) the loop's messages between
its nodes are delivered directly, and still go out on DDS for every other reader
(reathm_common.intra_process).

A node is found by its package's ``reathm_nodes`` entry point, named like its executable:
every node package lists its node classes there (its setup.py), as a C++ package registers
its components. This module imports no node package itself.
"""
from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points

from reathm_bringup.graph import INTRA_PROCESS_FLAG

__all__ = ["NODE_ENTRY_POINT_GROUP", "INTRA_PROCESS_FLAG", "ComposedNode", "parse_arguments",
           "node_class", "main"]

#: The entry-point group of the node classes: name = executable, value = module:NodeClass.
NODE_ENTRY_POINT_GROUP = "reathm_nodes"


class UsageError(ValueError):
    """The container's command line is not what it should be."""


@dataclass(frozen=True)
class ComposedNode:
    package: str
    executable: str
    ros_arguments: tuple[str, ...]     # starting with --ros-args

    @property
    def label(self) -> str:
        """The node's name if its arguments remap it, else package/executable."""
        arguments = list(self.ros_arguments)
        for index, argument in enumerate(arguments[:-1]):
            if argument == "-r" and arguments[index + 1].startswith("__node:="):
                return arguments[index + 1].split(":=", 1)[1]
        return f"{self.package}/{self.executable}"


def parse_arguments(argv: Sequence[str]) -> list[ComposedNode]:
    """``--node PACKAGE/EXECUTABLE [--ros-args ...]`` groups, in order."""
    if not argv or argv[0] != "--node":
        raise UsageError("expected --node PACKAGE/EXECUTABLE first")
    nodes: list[ComposedNode] = []
    index = 0
    while index < len(argv):
        if argv[index] != "--node" or index + 1 >= len(argv):
            raise UsageError(f"expected --node PACKAGE/EXECUTABLE at {argv[index]!r}")
        package, slash, executable = argv[index + 1].partition("/")
        if not (package and slash and executable):
            raise UsageError(f"--node takes PACKAGE/EXECUTABLE, got {argv[index + 1]!r}")
        end = index + 2
        while end < len(argv) and argv[end] != "--node":
            end += 1
        arguments = tuple(argv[index + 2:end])
        if INTRA_PROCESS_FLAG in arguments:
            raise UsageError(f"{INTRA_PROCESS_FLAG} comes first, before the first --node")
        if arguments and arguments[0] != "--ros-args":
            raise UsageError(f"the arguments of {argv[index + 1]} must start with --ros-args, "
                             f"got {arguments[0]!r}")
        nodes.append(ComposedNode(package, executable, arguments))
        index = end
    return nodes


def node_class(package: str, executable: str) -> Callable[..., object]:
    """The node class a package registers for ``executable`` (entry-point group
    :data:`NODE_ENTRY_POINT_GROUP`)."""
    candidates = [point for point in entry_points(group=NODE_ENTRY_POINT_GROUP)
                  if point.name == executable and point.module.split(".")[0] == package]
    if not candidates:
        known = sorted(f"{point.module.split('.')[0]}/{point.name}"
                       for point in entry_points(group=NODE_ENTRY_POINT_GROUP))
        raise UsageError(f"no node {package}/{executable} (the installed nodes: "
                         f"{', '.join(known) or 'none'})")
    return candidates[0].load()


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    intra_process = argv[1:2] == [INTRA_PROCESS_FLAG]
    try:
        composed = parse_arguments(argv[2:] if intra_process else argv[1:])
        classes = [node_class(node.package, node.executable) for node in composed]
    except UsageError as error:
        print(f"reathm-container: {error}", file=sys.stderr, flush=True)
        return 2
    from reathm_common.ros import run_nodes   # rclpy: only once the command line is good

    def maker(cls, node: ComposedNode):
        return lambda: cls(cli_args=list(node.ros_arguments), use_global_arguments=False)

    return run_nodes([maker(cls, node) for cls, node in zip(classes, composed)], [argv[0]],
                     names=[node.label for node in composed], intra_process=intra_process)


if __name__ == "__main__":
    sys.exit(main())
