"""Shared test set-up: DDS stays on loopback for every test, each DDS test uses its own domain."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

# Before anything imports rclpy: never let discovery leave this machine.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo() -> Path:
    return REPO


def write_parameter_file(path: Path, parameters: dict, section: str = "/**") -> Path:
    """A ROS 2 parameter YAML file holding ``parameters`` (nested dict) under ``section``;
    strings that rcl would read as booleans (y, n, on, ...) are quoted."""
    import yaml

    class Dumper(yaml.SafeDumper):
        pass

    def represent_text(dumper, text):
        quoted = text.lower() in {"y", "n", "yes", "no", "on", "off", "true", "false"}
        return dumper.represent_scalar("tag:yaml.org,2002:str", text, style='"' if quoted else None)

    Dumper.add_representer(str, represent_text)
    path.write_text(yaml.dump({section: {"ros__parameters": parameters}}, Dumper=Dumper,
                              sort_keys=False))
    return path
