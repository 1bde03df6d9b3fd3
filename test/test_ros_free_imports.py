"""Nothing ROS-free imports rclpy or generated messages when imported: every core, the graph
loader, the report, the co-simulation, the placement and the launcher's argument handling load
in a process where no ROS 2 module can be imported (on any set-up, ROS or not)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: The modules that are ROS glue by design: nodes and the rclpy helpers they share.
ROS_MODULES = {"reathm_common.ros", "reathm_bringup.record"}

#: A meta-path finder that refuses every ROS 2 Python package, as on a machine without ROS.
BLOCK_ROS = '''
import sys
class _NoRos:
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if (top in {"rclpy", "rpyutils", "ament_index_python", "builtin_interfaces",
                    "rcl_interfaces", "rosgraph_msgs", "rmw", "launch", "launch_ros"}
                or top.endswith(("_msgs", "_srvs")) or top.startswith(("rosidl", "rcl"))):
            raise ModuleNotFoundError(f"No module named {name!r} (ROS blocked by the test)")
        return None
sys.meta_path.insert(0, _NoRos())
'''


def ros_free_modules() -> list[str]:
    modules = []
    for path in sorted(REPO.glob("src/reathm_*/reathm_*/**/*.py")):
        package_root = path.parents[len(path.relative_to(REPO / "src").parts) - 2]
        parts = list(path.relative_to(package_root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        name = ".".join(parts)
        if "nodes" in parts or name in ROS_MODULES:
            continue
        modules.append(name)
    return modules


def _run_blocked(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCK_ROS + code], capture_output=True,
                          text=True, timeout=300, cwd=REPO)


def test_the_blocker_really_blocks_ros():
    completed = _run_blocked("import rclpy")
    assert completed.returncode != 0 and "ROS blocked by the test" in completed.stderr
    completed = _run_blocked("import reathm_common.ros")
    assert completed.returncode != 0 and "ROS blocked by the test" in completed.stderr


def test_every_ros_free_module_imports_without_ros():
    modules = ros_free_modules()
    # The cores of every package and the bring-up tools are among them.
    for expected in ("reathm_allocation.allocation", "reathm_winch_driver.controllers",
                     "reathm_winch_driver.canopen_bridge.bridge", "reathm_sim.hybrid_loop",
                     "reathm_sim.cosim", "reathm_bringup.graph", "reathm_bringup.launch",
                     "reathm_bringup.report", "reathm_bringup.demo",
                     "reathm_allocation.placement.cli", "reathm_numerical.prediction"):
        assert expected in modules
    code = ("import importlib\nfailed = []\n"
            f"for name in {modules!r}:\n"
            "    try:\n        importlib.import_module(name)\n"
            "    except Exception as error:\n        failed.append(f'{name}: {error!r}')\n"
            "print('\\n'.join(failed))\nraise SystemExit(1 if failed else 0)\n")
    completed = _run_blocked(code)
    assert completed.returncode == 0, completed.stdout + completed.stderr


@pytest.mark.parametrize("module", ["reathm_bringup.launch", "reathm_bringup.report",
                                    "reathm_bringup.demo", "reathm_sim.cosim",
                                    "reathm_allocation.placement.cli"])
def test_command_line_argument_handling_needs_no_ros(module):
    completed = _run_blocked(f"import {module} as m\nm.main(['--help'])")
    assert completed.returncode == 0, completed.stderr
    assert "usage:" in completed.stdout
