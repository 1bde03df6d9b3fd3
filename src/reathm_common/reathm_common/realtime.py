"""Real-time scheduling of a node process, ROS-free: the launcher sets the priority in the
environment, the node takes it once it is built (reathm_common.ros.run_node)."""
from __future__ import annotations

import os
import sys

__all__ = ["REALTIME_PRIORITY_VARIABLE", "REALTIME_SWITCH_INTERVAL", "become_realtime"]

#: Set by reathm-launch: the SCHED_FIFO priority a node takes once it is built.
REALTIME_PRIORITY_VARIABLE = "REATHM_REALTIME_PRIORITY"
#: s, the interpreter's thread switch interval in a real-time process: a thread that waits for
#: the GIL (a CAN reader with a SYNC in its socket) asks the running one to let go after this
#: long. CPython's default, 5 ms, is the loop's whole period: bench/gil_handoff.py measured a
#: reader beside 3 ms bursts of Python waiting 3.1 ms (p99) at 5 ms and 0.4 ms at this value.
#: The rig emulator (physics, QTM server and drives in one interpreter) is such a process; its
#: bridge's "sampled twice in one SYNC interval" warnings fell from 74 to 18-22 per run with
#: it, a noisy figure of three runs.
REALTIME_SWITCH_INTERVAL = 2e-4


def become_realtime(priority: int, thread_prefix: str = "") -> bool:
    """Put the threads of this process whose name starts with ``thread_prefix`` (default: every
    thread, the node's and the DDS stack's) under SCHED_FIFO at ``priority``; threads started
    later by one of them inherit it. False (and a message) where the OS refuses, e.g. without
    CAP_SYS_NICE: those threads then run at normal priority.

    A thread that ends between the listing and its turn (a process whose threads come and go,
    e.g. a server's per-connection threads) is passed over: it has nothing left to schedule.
    Taken as a refusal, it once left the rig emulator wholly at normal priority under a loop
    at SCHED_FIFO, starved for 0.4 s: every drive's heartbeat lost.

    For the whole process (``thread_prefix`` empty) the interpreter's switch interval becomes
    :data:`REALTIME_SWITCH_INTERVAL` as well, granted or not: the GIL's hand-over matters at
    any priority."""
    if not thread_prefix:
        sys.setswitchinterval(REALTIME_SWITCH_INTERVAL)
    try:
        for thread in os.listdir("/proc/self/task"):
            if thread_prefix and not _thread_name(thread).startswith(thread_prefix):
                continue
            try:
                os.sched_setscheduler(int(thread), os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:      # the thread has ended since the listing
                continue
    except (OSError, ValueError) as error:
        print(f"real-time priority {priority} not granted ({error}); running at normal priority",
              file=sys.stderr, flush=True)
        return False
    return True


def _thread_name(thread: str) -> str:
    try:
        with open(f"/proc/self/task/{thread}/comm", encoding="utf-8") as comm:
            return comm.read().strip()
    except OSError:     # the thread has ended
        return ""
