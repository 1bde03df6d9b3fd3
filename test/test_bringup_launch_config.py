"""reathm-launch's argument and layout handling, ROS-free: a bad layout stops it with exit code 2
and the key named, before any node starts."""
import subprocess

from reathm_bringup.launch import resolve_executable

from conftest import write_parameter_file


def test_bad_layout_names_the_key(repo, tmp_path):
    layout = {"graph": {"name": "g",
                        "parameter_files": [str(repo / "config/rigs/barge_configuration_2.yaml")],
                        "nodes": ["a"], "a": {"package": "reathm_sim", "executable": "basin_sim",
                                              "role": "sim", "realtime_priority": 120}}}
    path = write_parameter_file(tmp_path / "g.yaml", layout, "reathm_launch")
    completed = subprocess.run([resolve_executable("reathm_bringup", "reathm-launch"),
                                str(path), "--all"],
                               capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2
    assert "graph.a.realtime_priority" in completed.stderr
