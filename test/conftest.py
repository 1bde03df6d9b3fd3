"""Shared test set-up: DDS stays on loopback for every test, each DDS test gets its own domain,
and the DDS tier (``ros`` marker) runs where ROS 2 is set up and is skipped, with the reason,
where the set-up is ROS-free (tools/ros_setup.py)."""
from __future__ import annotations

import ast
import contextlib
import fcntl
import functools
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

# Before anything imports rclpy: never let discovery leave this machine.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)

REPO = Path(__file__).resolve().parents[1]
#: ROS_DOMAIN_IDs the tests draw from (ROS 2 allows 0-101 on Linux; the demos use 42/43, the
#: loop benchmark 44/45).
TEST_DOMAIN_IDS = tuple(range(50, 102))
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "reathm-test-domains"


def ros_setup_mode() -> str:
    """The set-up mode this interpreter's venv was made for (make exports it; the venv records
    it), 'unknown' outside such a venv."""
    mode = os.environ.get("REATHM_ROS_SETUP", "").strip()
    if mode:
        return mode
    record = Path(sys.prefix) / ".ros-setup"
    return record.read_text().strip() if record.is_file() else "unknown"


@functools.lru_cache(maxsize=1)
def ros_import_error() -> str | None:
    """Why rclpy and the project's interfaces cannot be imported here, None if they can."""
    try:
        import rclpy  # noqa: F401
        import reathm_msgs.msg  # noqa: F401
    except ImportError as error:
        return f"{type(error).__name__}: {error}"
    return None


def require_ros() -> None:
    """Call at the top of a DDS-tier test module, before it imports rclpy: on a ROS-free set-up
    the module is skipped with the reason; where ROS should be there but does not import, the
    module fails (a broken ROS set-up is never a silent skip)."""
    error = ros_import_error()
    if error is None:
        return
    module = sys._getframe(1).f_globals.get("__name__", "?")
    mode = ros_setup_mode()
    if mode in ("none", "unknown"):
        pytest.skip(f"{module}: DDS graph tier, ROS-free set-up ({mode}; tools/ros_setup.py): "
                    f"{error}", allow_module_level=True)
    pytest.fail(f"{module}: set-up '{mode}' should provide ROS 2 Jazzy, but {error}",
                pytrace=False)


def ros_available() -> bool:
    return ros_import_error() is None


@pytest.fixture
def repo() -> Path:
    return REPO


def _lock_free_domain():
    """Lock a ROS_DOMAIN_ID that no other test of this or a concurrent run on this machine
    holds (an flock per id, released when the handle closes or the process ends)."""
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    for domain_id in TEST_DOMAIN_IDS:
        handle = open(DOMAIN_LOCK_DIR / f"{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain_id, handle
    raise RuntimeError(f"every test ROS_DOMAIN_ID {TEST_DOMAIN_IDS[0]}-{TEST_DOMAIN_IDS[-1]} "
                       f"is held by other test runs on this machine")


@contextlib.contextmanager
def _domain_lease() -> Iterator[int]:
    domain_id, handle = _lock_free_domain()
    try:
        yield domain_id
    finally:
        handle.close()


_MODULE_LEASES = []


def lease_domain() -> int:
    """A ROS_DOMAIN_ID for a whole test module (e.g. for a module-scoped graph run), held
    until this test process ends."""
    domain_id, handle = _lock_free_domain()
    _MODULE_LEASES.append(handle)
    return domain_id


@pytest.fixture
def domain_id() -> Iterator[int]:
    """This test's own ROS_DOMAIN_ID, unique on this machine while the test runs."""
    with _domain_lease() as leased:
        yield leased


@pytest.fixture
def domain_ids() -> Iterator[callable]:
    """Further own domains for a test that needs several: ``domain_ids()`` leases one more."""
    with contextlib.ExitStack() as stack:
        yield lambda: stack.enter_context(_domain_lease())


def write_parameter_file(path: Path, parameters: dict, section: str = "/**") -> Path:
    """A ROS 2 parameter YAML file holding ``parameters`` (nested dict) under ``section``;
    strings that rcl would read as booleans (y, n, on, ...) are quoted."""
    import yaml

    class Dumper(yaml.SafeDumper):
        pass

    def represent_text(dumper, text):
        quoted = text.lower() in {"y", "n", "yes", "no", "on", "off", "true", "false"}
        return dumper.represent_scalar("tag:yaml.org,2002:str", text,
                                       style='"' if quoted else None)

    Dumper.add_representer(str, represent_text)
    path.write_text(yaml.dump({section: {"ros__parameters": parameters}}, Dumper=Dumper,
                              sort_keys=False))
    return path


def absolute_imports(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, top-level module) of every absolute import in a parsed Python file."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found.extend((node.lineno, name.split(".")[0]) for name in names)
    return found
