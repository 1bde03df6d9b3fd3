"""reathm-container: its command line, and the node classes the packages register for it."""
import subprocess
import sys

import pytest

from reathm_bringup.container import (
    NODE_ENTRY_POINT_GROUP, ComposedNode, UsageError, main, node_class, parse_arguments)


def test_each_node_keeps_its_own_ros_arguments():
    argv = ["--node", "reathm_winch_driver/winch_controller", "--ros-args", "-r",
            "__node:=winch_controller_winch_1", "-p", "winch_name:=winch_1",
            "--node", "reathm_numerical/load_reference",
            "--node", "reathm_allocation/force_allocation",
            "--ros-args", "--params-file", "x.yaml"]
    nodes = parse_arguments(argv)
    assert nodes == [
        ComposedNode("reathm_winch_driver", "winch_controller",
                     ("--ros-args", "-r", "__node:=winch_controller_winch_1", "-p",
                      "winch_name:=winch_1")),
        ComposedNode("reathm_numerical", "load_reference", ()),
        ComposedNode("reathm_allocation", "force_allocation",
                     ("--ros-args", "--params-file", "x.yaml"))]
    assert [node.label for node in nodes] == [
        "winch_controller_winch_1", "reathm_numerical/load_reference",
        "reathm_allocation/force_allocation"]


@pytest.mark.parametrize("argv, message", [
    ([], "expected --node"),
    (["--ros-args"], "expected --node"),
    (["--node"], "expected --node PACKAGE/EXECUTABLE at '--node'"),
    (["--node", "winch_controller"], "PACKAGE/EXECUTABLE"),
    (["--node", "reathm_sim/"], "PACKAGE/EXECUTABLE"),
    (["--node", "reathm_sim/basin_sim", "-p", "x:=1"], "must start with --ros-args"),
])
def test_a_bad_command_line_is_named(argv, message):
    with pytest.raises(UsageError, match=message):
        parse_arguments(argv)


def test_every_node_executable_is_registered_for_composition(repo):
    """Each package's node executables (console_scripts into nodes/) have a node class under
    the same name in the reathm_nodes entry points, so any node can be composed."""
    from importlib.metadata import entry_points
    scripts = {point.name: point.module for point in entry_points(group="console_scripts")
               if point.module.startswith("reathm_") and ".nodes." in point.module}
    registered = {point.name: point for point in entry_points(group=NODE_ENTRY_POINT_GROUP)}
    assert set(scripts) == set(registered)
    assert len(scripts) >= 9
    for name, module in scripts.items():
        assert registered[name].module == module
    # The lookup is by package too: a name in another package is not taken.
    with pytest.raises(UsageError, match="no node reathm_sim/winch_controller"):
        node_class("reathm_sim", "winch_controller")


def test_a_bad_command_exits_2_with_one_line(capsys):
    assert main(["reathm-container", "--node", "reathm_sim/no_such_node"]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("reathm-container: no node reathm_sim/no_such_node")
    assert "reathm_sim/basin_sim" in error and "\n" not in error


def test_the_intra_process_flag_comes_first_and_only_there(monkeypatch):
    """--intra-process before the first --node turns it on (reathm_common.ros.run_nodes);
    anywhere else it is a bad command line. ROS-free: the node class and run_nodes are
    stand-ins."""
    import types

    from reathm_bringup import container
    seen = {}

    def run_nodes(makers, args, names=None, intra_process=False):
        seen.update(names=names, intra_process=intra_process)
        return 0
    monkeypatch.setitem(sys.modules, "reathm_common.ros",
                        types.SimpleNamespace(run_nodes=run_nodes))
    monkeypatch.setattr(container, "node_class", lambda package, executable: object)
    node = ["--node", "reathm_numerical/load_reference", "--ros-args", "-r", "__node:=lr"]
    assert container.main(["reathm-container", "--intra-process"] + node) == 0
    assert seen == {"names": ["lr"], "intra_process": True}
    assert container.main(["reathm-container"] + node) == 0
    assert seen["intra_process"] is False
    with pytest.raises(UsageError, match="expected --node"):
        parse_arguments(["--intra-process"] + node)
    with pytest.raises(UsageError, match="comes first"):
        parse_arguments(node + ["--intra-process"])
