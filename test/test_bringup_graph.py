"""reathm_bringup.graph: the graph layout expands per-cable nodes and validates its keys."""
from dataclasses import replace

import pytest

from reathm_bringup.graph import launch_entries, load_graph
from reathm_common.params import ParameterError

from conftest import write_parameter_file


def test_barge_graph_has_one_controller_per_winch(repo):
    layout = load_graph(repo / "config/graphs/barge_surge_decay.yaml")
    names = [node.name for node in layout.nodes]
    assert names == ["basin_sim", "numerical_substructure", "load_reference", "force_allocation",
                     "winch_controller_winch_1", "winch_controller_winch_2",
                     "winch_controller_winch_3", "winch_controller_winch_4"]
    assert set(layout.roles) == {"simulator", "numerical", "control"}
    assert [n.name for n in layout.nodes_for("numerical")] == ["numerical_substructure"]
    controller = layout.nodes[-1]
    assert controller.process == "control"
    arguments = controller.ros_arguments(layout.parameter_files)
    assert arguments[:3] == ["--ros-args", "-r", "__node:=winch_controller_winch_4"]
    assert arguments[-2:] == ["-p", "winch_name:=winch_4"]
    assert arguments.count("--params-file") == 2


def test_unknown_role_and_bad_layout_are_named(repo, tmp_path):
    layout = load_graph(repo / "config/graphs/barge_surge_decay.yaml")
    with pytest.raises(ParameterError, match="unknown role"):
        layout.nodes_for("wavemaker")
    rig = repo / "config/rigs/barge_configuration_2.yaml"
    graph = {"graph": {"name": "g", "parameter_files": [str(rig)], "nodes": ["a"],
                       "a": {"package": "p", "executable": "e"}}}
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    with pytest.raises(ParameterError, match="graph.a.role"):
        load_graph(path)
    graph["graph"]["a"]["role"] = "r"
    graph["graph"]["parameter_files"] = ["missing.yaml"]
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    with pytest.raises(ParameterError, match="graph.parameter_files"):
        load_graph(path)
    graph["graph"]["parameter_files"] = [str(rig)]
    graph["graph"]["until_exit"] = "b"
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    with pytest.raises(ParameterError, match="graph.until_exit"):
        load_graph(path)


def test_launch_entries_are_the_launchers_processes(repo):
    from reathm_bringup.graph import REALTIME_PRIORITY_VARIABLE, launch_entries
    layout = load_graph(repo / "config/graphs/barge_surge_decay.yaml").without_composition()
    entries = launch_entries(layout)
    assert [entry.name for entry in entries] == [node.name for node in layout.nodes]
    assert not any(entry.composed for entry in entries)
    controller = entries[-1]
    assert (controller.package, controller.executable) == ("reathm_winch_driver",
                                                           "winch_controller")
    assert controller.parameters == {"winch_name": "winch_4"}
    assert controller.parameter_files == tuple(str(p) for p in layout.parameter_files)
    assert controller.environment == {REALTIME_PRIORITY_VARIABLE: "35"}
    assert [entry.name for entry in launch_entries(layout, "numerical")] == [
        "numerical_substructure"]
    with pytest.raises(ParameterError, match="unknown role"):
        launch_entries(layout, "wavemaker")


def test_a_process_group_runs_its_nodes_in_one_container(repo):
    """graph.<entry>.process: the barge's control computer runs one process, a
    reathm-container given every node's own ROS arguments, at the highest priority, with
    intra-process delivery (graph.intra_process)."""
    from reathm_bringup.graph import (CONTAINER, INTRA_PROCESS_FLAG, REALTIME_PRIORITY_VARIABLE,
                                      launch_entries)
    layout = load_graph(repo / "config/graphs/barge_surge_decay.yaml")
    assert layout.intra_process
    processes = layout.processes_for(None)
    assert [p.name for p in processes] == ["basin_sim", "numerical_substructure", "control"]
    assert [p.name for p in layout.processes_for("control")] == ["control"]
    assert layout.process_of("winch_controller_winch_3") == "control"
    assert layout.process_of("basin_sim") == "basin_sim"
    control = processes[-1]
    assert control.composed and control.intra_process and control.realtime_priority == 35
    assert [n.name for n in control.nodes][:2] == ["load_reference", "force_allocation"]
    package, executable, arguments = control.command(layout.parameter_files)
    assert (package, executable) == CONTAINER
    assert arguments[0] == INTRA_PROCESS_FLAG
    groups = " ".join(arguments[1:]).split("--node ")[1:]
    assert len(groups) == 6
    for node, group in zip(control.nodes, groups):
        words = group.split()
        assert words[0] == f"{node.package}/{node.executable}"
        assert words[1:] == node.ros_arguments(layout.parameter_files)
    for cable, group in zip(("winch_1", "winch_2", "winch_3", "winch_4"), groups[2:]):
        assert f"__node:=winch_controller_{cable}" in group and f"winch_name:={cable}" in group
    entry = launch_entries(layout, "control")[0]
    assert entry.composed and (entry.package, entry.executable) == CONTAINER
    assert list(entry.arguments) == arguments and entry.parameters == {}
    assert entry.environment == {REALTIME_PRIORITY_VARIABLE: "35"}
    single = processes[0]
    assert not single.composed
    assert single.command(layout.parameter_files) == (
        "reathm_sim", "basin_sim", single.nodes[0].ros_arguments(layout.parameter_files))
    # Without graph.intra_process a composed process delivers through DDS alone.
    plain = replace(layout, intra_process=False).processes_for("control")[0]
    assert plain.command(layout.parameter_files)[2] == arguments[1:]


def test_intra_process_must_be_a_boolean(repo, tmp_path):
    rig = repo / "config/rigs/barge_configuration_2.yaml"
    graph = {"graph": {"name": "g", "parameter_files": [str(rig)], "nodes": ["a"],
                       "intra_process": "yes", "a": {"package": "p", "executable": "e",
                                                     "role": "r"}}}
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    with pytest.raises(ParameterError) as raised:
        load_graph(path)
    assert raised.value.key == "graph.intra_process"


@pytest.mark.parametrize("second, message", [
    ({"process": "shared", "role": "other"}, "two computer roles"),
    ({"process": "a", "role": "r"}, "the name of a node"),
    ({"process": "2nd", "role": "r"}, "letters, digits"),
    ({"process": "", "role": "r"}, "non-empty string"),
])
def test_a_bad_process_group_is_named(repo, tmp_path, second, message):
    rig = repo / "config/rigs/barge_configuration_2.yaml"
    graph = {"graph": {"name": "g", "parameter_files": [str(rig)], "nodes": ["a", "b", "c"],
                       "a": {"package": "p", "executable": "e", "role": "r"},
                       "b": {"package": "p", "executable": "e", "role": "r",
                             "process": "shared"},
                       "c": {"package": "p", "executable": "e", **second}}}
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    with pytest.raises(ParameterError, match=message) as raised:
        load_graph(path)
    assert raised.value.key == "graph.c.process"


def test_node_environment_keeps_discovery_local_unless_told_otherwise():
    from reathm_bringup.graph import node_environment
    assert node_environment({}, 7)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert node_environment({}, 7)["ROS_DOMAIN_ID"] == "7"
    rig = node_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert rig["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and "ROS_DOMAIN_ID" not in rig


def test_the_launch_file_only_maps_the_loaders_entries(repo):
    """ros2 launch needs launch/launch_ros (a full install, not the wheels): check the file's
    shape here; the mapping logic is launch_entries above."""
    import ast
    path = repo / "src/reathm_bringup/launch/reathm.launch.py"
    tree = ast.parse(path.read_text())
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and node.module == "reathm_bringup.graph" for alias in node.names}
    assert {"launch_entries", "load_graph"} <= imported
    assert "for_each_cable" not in path.read_text()   # the expansion lives in the loader


@pytest.mark.parametrize("namespace, valid", [
    (None, True), ("/basin_a", True), ("/basin_a/rig_2", True),
    ("basin_a", False), ("/2basin", False), ("/basin-a", False), ("/", False), ("/a//b", False),
])
def test_every_node_and_entry_runs_in_the_graphs_namespace(repo, tmp_path, namespace, valid):
    rig = repo / "config/rigs/barge_configuration_2.yaml"
    graph = {"graph": {"name": "g", "parameter_files": [str(rig)], "nodes": ["a", "b"],
                       "a": {"package": "p", "executable": "e", "role": "r"},
                       "b": {"package": "p", "executable": "e", "role": "r",
                             "for_each_cable": True}}}
    if namespace is not None:
        graph["graph"]["namespace"] = namespace
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    if not valid:
        with pytest.raises(ParameterError, match="graph.namespace"):
            load_graph(path)
        return
    layout = load_graph(path)
    expected = namespace or "/reathm"
    assert layout.namespace == expected
    for node in layout.nodes:
        arguments = node.ros_arguments(layout.parameter_files)
        assert arguments[arguments.index(f"__ns:={expected}") - 1] == "-r"
    assert {entry.namespace for entry in launch_entries(layout)} == {expected}


def test_a_misspelt_layout_key_names_the_right_one(repo, tmp_path):
    rig = repo / "config/rigs/barge_configuration_2.yaml"
    graph = {"graph": {"name": "g", "parameter_files": [str(rig)], "nodes": ["a"],
                       "namespce": "/basin_a",
                       "a": {"package": "p", "executable": "e", "role": "r"}}}
    path = write_parameter_file(tmp_path / "g.yaml", graph, "reathm_launch")
    with pytest.raises(ParameterError, match="did you mean 'graph.namespace'"):
        load_graph(path)


def test_a_relative_mooring_file_is_relative_to_the_file_that_sets_it(repo, tmp_path):
    """The MoorDyn file of config/experiments/barge_moordyn_surge_decay.yaml is
    ../moorings/...: every node is told that file's directory (it sees flat values only), the
    in-process loop through the layout's parameters; a file that sets the directory itself,
    or an absolute path, is left alone."""
    from reathm_numerical.config import moordyn_file_from_params
    graph = repo / "config/graphs/barge_moordyn.yaml"
    layout = load_graph(graph)
    directory = str((repo / "config/experiments").resolve())
    assert layout.derived_parameters == (("numerical.mooring.moordyn_dir", directory),)
    assert all(("numerical.mooring.moordyn_dir", directory) in node.extra_parameters
               for node in layout.nodes)
    assert moordyn_file_from_params(layout.parameters()).is_file()
    mooring = repo / "config/moorings/barge_three_catenary.dat"
    absolute = write_parameter_file(tmp_path / "absolute.yaml", {"numerical": {"mooring": {
        "moordyn_file": str(mooring)}}})
    assert load_graph(graph, [absolute]).derived_parameters == ()
    here = write_parameter_file(tmp_path / "here.yaml", {"numerical": {"mooring": {
        "moordyn_file": "barge.dat"}}})
    assert load_graph(graph, [here]).derived_parameters == (
        ("numerical.mooring.moordyn_dir", str(tmp_path.resolve())),)
    told = write_parameter_file(tmp_path / "told.yaml", {"numerical": {"mooring": {
        "moordyn_dir": "/somewhere"}}})
    assert load_graph(graph, [told]).derived_parameters == ()
