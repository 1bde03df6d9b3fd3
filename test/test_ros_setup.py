"""tools/ros_setup.py: the set-up takes the ROS 2 it can have (a system Jazzy, the wheels,
none), one line says which; a foreign ROS_DISTRO is named and ignored as a whole."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("ros_setup", REPO / "tools" / "ros_setup.py")
ros_setup = importlib.util.module_from_spec(_spec)
sys.modules["ros_setup"] = ros_setup  # dataclasses look their module up
_spec.loader.exec_module(ros_setup)


class Probe:
    """A fake `python3 -c 'import rclpy'` that counts its calls."""

    def __init__(self, importable: bool):
        self.importable, self.calls = importable, 0

    def __call__(self) -> bool:
        self.calls += 1
        return self.importable


def test_a_sourced_jazzy_with_rclpy_is_the_system_set_up():
    probe = Probe(True)
    choice = ros_setup.choose({"ROS_DISTRO": "jazzy"}, "aarch64", "Linux", (3, 12), probe)
    assert choice.mode == "system" and probe.calls == 1
    assert "system ROS 2 Jazzy" in choice.line and "--system-site-packages" in choice.line
    assert not choice.foreign_ros and choice.notes == ()


def test_the_system_wins_over_the_wheels_on_x86_64():
    choice = ros_setup.choose({"ROS_DISTRO": "jazzy"}, "x86_64", "Linux", (3, 12), Probe(True))
    assert choice.mode == "system"


def test_without_ros_on_x86_64_linux_the_wheels_are_taken():
    probe = Probe(True)
    choice = ros_setup.choose({}, "x86_64", "Linux", (3, 11), probe)
    assert choice.mode == "wheels" and "wheels" in choice.line
    assert probe.calls == 0  # no ROS_DISTRO: no python3 is started to look for rclpy


@pytest.mark.parametrize("machine, system, version, named", [
    ("aarch64", "Linux", (3, 11), "Linux aarch64"),
    ("x86_64", "Linux", (3, 9), "CPython 3.9"),
    ("x86_64", "Linux", (3, 15), "CPython 3.15"),
    ("arm64", "Darwin", (3, 11), "Darwin arm64"),
])
def test_elsewhere_the_set_up_is_ros_free_and_says_why_and_how(machine, system, version, named):
    choice = ros_setup.choose({}, machine, system, version, Probe(False))
    assert choice.mode == "none"
    assert named in choice.line                       # what is missing and why
    assert "x86_64" in choice.line and "3.10-3.14" in choice.line
    assert "source /opt/ros/jazzy/setup.bash" in choice.line   # how to get it


def test_jazzy_named_but_rclpy_not_importable_is_not_half_used():
    choice = ros_setup.choose({"ROS_DISTRO": "jazzy"}, "aarch64", "Linux", (3, 11), Probe(False))
    assert choice.mode == "none"
    assert any("cannot import rclpy" in note for note in choice.notes)


@pytest.mark.parametrize("distro", ["humble", "kilted", "rolling"])
@pytest.mark.parametrize("machine, expected", [("x86_64", "wheels"), ("aarch64", "none")])
def test_another_distro_is_named_and_ignored_as_a_whole(distro, machine, expected):
    probe = Probe(True)   # its rclpy imports, but it is not Jazzy
    choice = ros_setup.choose({"ROS_DISTRO": distro}, machine, "Linux", (3, 11), probe)
    assert choice.mode == expected and choice.foreign_ros
    assert probe.calls == 0
    assert any(f"ROS_DISTRO={distro}" in note and "needs ROS 2 Jazzy" in note
               for note in choice.notes)


BASE = ["# numerics", "numpy==2.4.6", "scipy==1.17.1", "PyYAML==6.0.4", "catkin_pkg==1.1.1", ""]
WHEELS = ["ros-jazzy-rclpy[fastrtps]==7.1.6", "empy==3.3.4"]


def test_requirements_per_mode():
    none = ros_setup.requirements("none", BASE, WHEELS, lambda name: None)
    assert none == ["numpy==2.4.6", "scipy==1.17.1", "PyYAML==6.0.4", "catkin_pkg==1.1.1"]
    wheels = ros_setup.requirements("wheels", BASE, WHEELS, lambda name: None)
    assert wheels == none + WHEELS
    system = {"numpy": "1.26.4", "pyyaml": "6.0.1", "scipy": "1.11.4"}
    pins = ros_setup.requirements("system", BASE, WHEELS, system.get)
    # What ROS itself brings stays the system's (its extensions are built against it); the
    # rest keeps our pins, and no ROS wheel is asked for.
    assert pins[0].startswith("numpy==1.26.4") and pins[2].startswith("pyyaml==6.0.1")
    assert pins[1] == "scipy==1.17.1" and pins[3] == "catkin_pkg==1.1.1"
    assert not any(line.startswith("ros-jazzy") for line in pins)
    with pytest.raises(ValueError, match="unknown set-up mode"):
        ros_setup.requirements("humble", BASE, WHEELS, system.get)


def test_every_pin_of_the_shipped_files_is_exact():
    for name in ("requirements.txt", "requirements-ros-wheels.txt"):
        for line in (REPO / name).read_text().splitlines():
            text = line.split("#", 1)[0].strip()
            assert not text or "==" in text, f"{name}: {line!r} is not pinned"
    wheels = (REPO / "requirements-ros-wheels.txt").read_text()
    assert "ros-jazzy-rclpy" in wheels
    assert "ros-jazzy" not in (REPO / "requirements.txt").read_text()


def _cli(*args, env):
    return subprocess.run([sys.executable, str(REPO / "tools" / "ros_setup.py"), *args],
                          capture_output=True, text=True, env=env, timeout=120)


def test_cli_prints_the_mode_and_one_line_and_remakes_a_venv_of_another_mode(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "ROS_DISTRO": "humble"}
    venv = tmp_path / "venv"
    venv.mkdir()
    (venv / ".ros-setup").write_text("system\n")
    completed = _cli("choose", "--venv", str(venv), env=env)
    assert completed.returncode == 0, completed.stderr
    mode, flag = completed.stdout.split()
    assert mode in ("wheels", "none") and flag == "foreign-ros"
    assert "needs ROS 2 Jazzy" in completed.stderr
    assert f"ros-setup: {mode if mode == 'none' else 'ROS 2 Jazzy wheels'}" in completed.stderr
    assert not venv.exists()   # made for 'system': removed so that make builds it anew
    venv.mkdir()
    (venv / ".ros-setup").write_text(mode + "\n")
    assert _cli("choose", "--venv", str(venv), env=env).returncode == 0
    assert venv.exists()       # made for this mode: kept
