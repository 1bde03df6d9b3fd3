"""Every package.xml declares what its package's Python files import, and nothing else, so that
``rosdep install --from-paths src`` and a binary release pull in what the code needs.

For each package under src/ (but reathm_msgs, which holds no Python), the top-level modules
imported anywhere in its Python files (modules, nodes, launch files; setup.py is build-time and
left out) are mapped onto rosdep keys (``ROSDEP_KEYS``; a ROS package or a sibling reathm_*
package is its own key, the standard library needs none) and compared with the package's
``<depend>`` / ``<exec_depend>`` entries (catkin_pkg):

* an imported module must be declared;
* a declared key must be imported, unless ``RUNTIME_ONLY`` says why the package needs it
  without importing it (executables it starts, files it reads from another package's share).

Keys rosdep may lack: ``python3-canopen``, ``python3-rosbags``, ``python3-osqp``,
``python3-moordyn`` and ``python3-qtm-rt`` are PyPI-only on some distributions
(requirements.txt pins them; ``rosdep install --skip-keys`` those and ``pip install -r
requirements.txt``). They are declared all the same: the package.xml says what the code needs,
the set-up says where it comes from.
"""
from __future__ import annotations

import ast
import sys

import pytest
from catkin_pkg.package import parse_package

from conftest import REPO, absolute_imports

#: Third-party Python modules -> rosdep keys.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "can": "python3-can",
    "canopen": "python3-canopen",        # may be missing from rosdep: PyPI (requirements.txt)
    "rosbags": "python3-rosbags",        # may be missing from rosdep: PyPI (requirements.txt)
    "osqp": "python3-osqp",              # may be missing from rosdep: PyPI (requirements.txt)
    "moordyn": "python3-moordyn",        # may be missing from rosdep: PyPI (requirements.txt)
    "qtm_rt": "python3-qtm-rt",          # may be missing from rosdep: PyPI (requirements.txt)
}
#: ROS 2 packages imported as Python modules of the same name (their rosdep key).
ROS_PACKAGES = {
    "rclpy", "ament_index_python", "launch", "launch_ros", "builtin_interfaces",
    "rcl_interfaces", "std_msgs", "std_srvs", "geometry_msgs", "diagnostic_msgs",
}
#: Declared without a Python import, and why.
RUNTIME_ONLY = {
    "reathm_bringup": {
        "reathm_msgs": "bagtypes reads its .msg definitions from its share/ folder",
        "ros2launch": "launch/*.launch.py is run by `ros2 launch`",
    },
}
#: Mismatches another change is closing (the package import order and the emulated drives
#: moving to reathm_sim, ARCHITECTURE.md "Packages import downward only"); each entry is
#: (package, rosdep key, "undeclared" | "unused"). The test fails once an entry no longer
#: holds, so the list only shrinks.
KNOWN_GAPS = {
    ("reathm_winch_driver", "rcl_interfaces", "undeclared"),
    ("reathm_winch_driver", "python3-canopen", "undeclared"),
    ("reathm_winch_driver", "diagnostic_msgs", "unused"),
    ("reathm_sim", "python3-canopen", "undeclared"),
    ("reathm_sim", "diagnostic_msgs", "unused"),
}

PACKAGES = sorted(path.name for path in (REPO / "src").iterdir()
                  if (path / "package.xml").is_file() and path.name != "reathm_msgs")


def imported_modules(package: str) -> dict[str, set[str]]:
    """Top-level module -> the files (relative to the package) that import it."""
    root = REPO / "src" / package
    modules: dict[str, set[str]] = {}
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root)
        if relative.parts[0] in ("build", "install") or relative == relative.parent / "setup.py":
            continue
        for _, module in absolute_imports(ast.parse(path.read_text(), str(path))):
            modules.setdefault(module, set()).add(relative.as_posix())
    return modules


def rosdep_key(module: str) -> str | None:
    """The rosdep key of an imported top-level module, None for the standard library."""
    if module in sys.stdlib_module_names or module == "__future__":
        return None
    if module in ROSDEP_KEYS:
        return ROSDEP_KEYS[module]
    if module in ROS_PACKAGES or (module.startswith("reathm_") and module in PACKAGES + [
            "reathm_msgs"]):
        return module
    raise AssertionError(f"no rosdep key known for the imported module {module!r}: add it to "
                         "ROSDEP_KEYS (third party) or ROS_PACKAGES (a ROS 2 package)")


def needed_keys(package: str) -> dict[str, set[str]]:
    """rosdep key -> the files whose imports need it."""
    keys: dict[str, set[str]] = {}
    for module, files in imported_modules(package).items():
        key = rosdep_key(module)
        if key is not None and module != package:
            keys.setdefault(key, set()).update(files)
    return keys


def declared_keys(package: str) -> set[str]:
    """The run-time dependencies of package.xml (<depend> and <exec_depend>)."""
    manifest = parse_package(str(REPO / "src" / package / "package.xml"))
    return {dependency.name for dependency in manifest.exec_depends}


def mismatches(package: str) -> set[tuple[str, str, str]]:
    needed, declared = needed_keys(package), declared_keys(package)
    runtime_only = set(RUNTIME_ONLY.get(package, {}))
    return ({(package, key, "undeclared") for key in set(needed) - declared}
            | {(package, key, "unused") for key in declared - set(needed) - runtime_only})


def test_the_import_scan_sees_every_kind_of_import():
    """The scan is not vacuous: it finds ROS, third-party and sibling imports, in nodes, cores
    and the launch file, and maps each onto its key."""
    common = needed_keys("reathm_common")
    assert {"rclpy", "geometry_msgs", "builtin_interfaces", "python3-numpy",
            "python3-yaml"} <= set(common)
    assert "reathm_common/ros.py" in common["rclpy"]
    bringup = needed_keys("reathm_bringup")
    assert "launch/reathm.launch.py" in bringup["launch_ros"]
    assert "reathm_sim" in bringup and "python3-rosbags" in bringup
    assert "reathm_bringup" not in bringup                     # its own modules are no dependency
    assert rosdep_key("json") is None and rosdep_key("scipy") == "python3-scipy"
    with pytest.raises(AssertionError, match="no rosdep key known"):
        rosdep_key("some_unknown_module")


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_exactly_what_the_package_imports(package):
    found = mismatches(package)
    known = {gap for gap in KNOWN_GAPS if gap[0] == package}
    needed = needed_keys(package)
    problems = [f"{key} is imported by {sorted(needed[key])} but not declared in package.xml"
                if kind == "undeclared" else
                f"{key} is declared in package.xml but imported nowhere in {package}"
                for _, key, kind in sorted(found - known)]
    assert not problems, "\n".join(problems)
    closed = sorted(known - found)
    assert not closed, (f"known gaps {closed} are closed now: remove them from KNOWN_GAPS in "
                        "test/test_package_dependencies.py")


def test_runtime_only_dependencies_are_declared_and_not_imported():
    for package, reasons in RUNTIME_ONLY.items():
        declared, needed = declared_keys(package), needed_keys(package)
        for key in reasons:
            assert key in declared, f"{package}: {key} ({reasons[key]}) is not declared"
            assert key not in needed, f"{package}: {key} is imported: not runtime-only"
