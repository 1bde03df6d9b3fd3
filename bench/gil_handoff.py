"""Benchmark: how long a thread with a frame in its socket waits for the GIL while another
thread of its process computes, at CPython's default switch interval (5 ms, the baseline) and
at reathm_common.realtime.REALTIME_SWITCH_INTERVAL, in the same run.

The rig emulator's shape, ROS-free: a "physics" thread computes in bursts of ``--burst`` ms of
pure Python, a "reader" thread blocks on a UDP socket on loopback; another process sends it a
datagram every 5 ms (the SYNC period), stamped with its send time. The reader's latency is
its wake-up (the datagram's kernel receive time stamp, SO_TIMESTAMPNS, to its first Python
line) and the whole send-to-Python time. Run with ``--realtime`` (root) to put the process
under SCHED_FIFO as the nodes are.

    .venv/bin/python bench/gil_handoff.py [--seconds 5] [--burst 3] [--realtime 40]
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np

from reathm_common.realtime import REALTIME_SWITCH_INTERVAL

CPYTHON_DEFAULT = 0.005
#: SO_TIMESTAMPNS / SCM_TIMESTAMPNS (asm-generic/socket.h; Python does not name them).
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_SENDER = """
import socket, struct, sys, time
port, seconds = int(sys.argv[1]), float(sys.argv[2])
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
deadline = time.monotonic() + seconds
next_send = time.monotonic()
while next_send < deadline:
    time.sleep(max(0.0, next_send - time.monotonic()))
    sock.sendto(struct.pack("<d", time.time()), ("127.0.0.1", port))
    next_send += 0.005
sock.sendto(b"end", ("127.0.0.1", port))
"""


def _burn(seconds: float) -> None:
    end = time.perf_counter() + seconds
    value = 0.0
    while time.perf_counter() < end:
        for index in range(200):
            value += index * 1e-9


def measure(switch_interval: float, seconds: float, burst: float) -> dict:
    sys.setswitchinterval(switch_interval)
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    receiver.bind(("127.0.0.1", 0))
    port = receiver.getsockname()[1]
    stop = threading.Event()
    wake_ups, totals = [], []

    def physics():
        while not stop.is_set():
            _burn(burst)
            time.sleep(0.0002)      # the thread's own wait for its next step

    def reader():
        while True:
            data, ancillary, _, _ = receiver.recvmsg(64, 64)
            now = time.time()
            if data == b"end":
                return
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("qq", payload[:16])
                    wake_ups.append(now - (sec + nsec * 1e-9))
            totals.append(now - struct.unpack("<d", data)[0])
    threads = [threading.Thread(target=physics), threading.Thread(target=reader)]
    for thread in threads:
        thread.start()
    sender = subprocess.Popen([sys.executable, "-c", _SENDER, str(port), str(seconds)])
    sender.wait()
    threads[1].join(10.0)
    stop.set()
    threads[0].join(10.0)
    receiver.close()
    wake = np.array(wake_ups) * 1e3
    total = np.array(totals) * 1e3
    return {"switch_interval_ms": switch_interval * 1e3, "frames": int(total.size),
            "wake_up_median_ms": float(np.median(wake)), "wake_up_p99_ms":
            float(np.percentile(wake, 99)), "wake_up_max_ms": float(wake.max()),
            "send_to_python_median_ms": float(np.median(total)),
            "send_to_python_p99_ms": float(np.percentile(total, 99))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--burst", type=float, default=3.0, help="ms of Python per burst")
    parser.add_argument("--realtime", type=int, default=0, help="SCHED_FIFO priority")
    arguments = parser.parse_args()
    if arguments.realtime:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(arguments.realtime))
    results = [measure(interval, arguments.seconds, arguments.burst * 1e-3)
               for interval in (CPYTHON_DEFAULT, REALTIME_SWITCH_INTERVAL)]
    for result in results:
        print(f"switch interval {result['switch_interval_ms']:.1f} ms: a frame's reader runs "
              f"{result['wake_up_median_ms']:.2f} ms (median), {result['wake_up_p99_ms']:.2f} ms "
              f"(p99), {result['wake_up_max_ms']:.2f} ms (max) after its arrival "
              f"({result['frames']} frames, {arguments.burst:.1f} ms bursts beside it)")
    baseline, realtime = results
    print(f"p99 wait: {baseline['wake_up_p99_ms'] / realtime['wake_up_p99_ms']:.1f}x shorter "
          f"at {realtime['switch_interval_ms']:.1f} ms than at CPython's 5 ms")
    print(json.dumps({"benchmark": "gil_handoff", "burst_ms": arguments.burst,
                      "realtime_priority": arguments.realtime, "baseline": baseline,
                      "realtime_switch_interval": realtime}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
