"""Real-time scheduling of a node process, ROS-free: the launcher sets the priority in the
environment, the node takes it once it is built (reathm_common.ros.run_node)."""
from __future__ import annotations

import os
import sys

__all__ = ["REALTIME_PRIORITY_VARIABLE", "become_realtime"]

#: Set by reathm-launch: the SCHED_FIFO priority a node takes once it is built.
REALTIME_PRIORITY_VARIABLE = "REATHM_REALTIME_PRIORITY"


def become_realtime(priority: int) -> bool:
    """Put every thread of this process (the node's and the DDS stack's) under SCHED_FIFO at
    ``priority``; threads started later inherit it. False (and a message) where the OS
    refuses, e.g. without CAP_SYS_NICE: the node then runs at normal priority."""
    try:
        for thread in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(thread), os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as error:
        print(f"real-time priority {priority} not granted ({error}); running at normal priority",
              file=sys.stderr, flush=True)
        return False
    return True
