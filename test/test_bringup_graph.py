"""reathm_bringup.graph: the graph layout expands per-cable nodes and validates its keys."""
import pytest

from reathm_bringup.graph import load_graph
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
