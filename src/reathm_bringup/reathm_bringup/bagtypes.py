"""Message types for rosbag2 files: the Jazzy standard types plus reathm_msgs, registered from
their .msg definitions so that bags written here are readable by ``rosbags`` and ``ros2 bag``."""
from __future__ import annotations

import contextlib
from functools import lru_cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

__all__ = ["interface_directory", "reathm_typestore"]

_PACKAGE = "reathm_msgs"


def interface_directory() -> Path:
    """Where reathm_msgs' .msg files are: the installed share folder, else the source tree."""
    # No ament index (a plain venv): fall back to the source tree.
    with contextlib.suppress(ImportError, LookupError, OSError, ValueError):
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(_PACKAGE)) / "msg"
        if share.is_dir():
            return share
    source = Path(__file__).resolve().parents[2] / _PACKAGE / "msg"
    if source.is_dir():
        return source
    raise FileNotFoundError("reathm_msgs message definitions not found (is the package built?)")


@lru_cache(maxsize=1)
def reathm_typestore() -> Typestore:
    """A ROS 2 Jazzy typestore that also knows every reathm_msgs message."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(interface_directory().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{_PACKAGE}/msg/{path.stem}"))
    typestore.register(types)
    return typestore
