"""become_realtime's thread filter (reathm_common.realtime): the recorder gives its priority to
its DDS threads only, so a thread whose name does not match keeps its normal scheduling."""
import os
import threading

import pytest

from reathm_common.realtime import become_realtime


def _policy(thread_id: int) -> int:
    return os.sched_getscheduler(thread_id)


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="needs Linux scheduling calls")
def test_only_threads_whose_name_matches_are_made_real_time():
    started, release = threading.Event(), threading.Event()
    ids = {}

    def worker():
        ids["worker"] = threading.get_native_id()
        started.set()
        release.wait(10.0)

    thread = threading.Thread(target=worker, name="rtprobe.worker")
    thread.start()
    started.wait(10.0)
    main = threading.get_native_id()
    try:
        with open(f"/proc/self/task/{ids['worker']}/comm", "w", encoding="utf-8") as comm:
            comm.write("rtprobe.worker")
        granted = become_realtime(1, "rtprobe.")
        if not granted:
            pytest.skip("SCHED_FIFO not granted here (no CAP_SYS_NICE)")
        assert _policy(ids["worker"]) == os.SCHED_FIFO
        assert _policy(main) == os.SCHED_OTHER      # not named rtprobe.*: left alone
    finally:
        for thread_id in (main, ids["worker"]):     # whatever happened, back to normal
            try:
                os.sched_setscheduler(thread_id, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        release.set()
        thread.join(10.0)
