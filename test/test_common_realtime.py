"""become_realtime's thread filter (reathm_common.realtime): the recorder gives its priority to
its DDS threads only, so a thread whose name does not match keeps its normal scheduling; a
process made real-time takes the short thread switch interval."""
import os
import sys
import threading

import pytest

from reathm_common.realtime import REALTIME_SWITCH_INTERVAL, become_realtime


@pytest.fixture(autouse=True)
def keep_switch_interval():
    """become_realtime sets the interpreter's switch interval: the test process keeps its own."""
    interval = sys.getswitchinterval()
    yield
    sys.setswitchinterval(interval)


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


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="needs Linux scheduling calls")
def test_a_thread_that_ended_since_the_listing_is_passed_over(monkeypatch):
    """A thread listed in /proc/self/task that is gone by its turn (ESRCH) is no refusal: the
    others still get the priority (a vanished connection thread once left a whole process at
    normal priority)."""
    ended = {}
    thread = threading.Thread(target=lambda: ended.setdefault("id", threading.get_native_id()))
    thread.start()
    thread.join(10.0)
    main = threading.get_native_id()
    listing = [str(ended["id"]), str(main)]
    monkeypatch.setattr("reathm_common.realtime.os.listdir", lambda path: listing)
    with pytest.raises(ProcessLookupError):      # the premise: that thread is gone
        os.sched_getscheduler(ended["id"])
    try:
        granted = become_realtime(1)
        if not granted and os.geteuid() != 0:
            pytest.skip("SCHED_FIFO not granted here (no CAP_SYS_NICE)")
        assert granted
        assert _policy(main) == os.SCHED_FIFO
    finally:
        os.sched_setscheduler(main, os.SCHED_OTHER, os.sched_param(0))


def test_the_switch_interval_is_the_process_s_granted_or_not(monkeypatch):
    """The GIL's hand-over matters at any priority: a whole process asking for one takes the
    short interval even where SCHED_FIFO is refused; a thread filter (the recorder's DDS
    threads) leaves the interpreter's alone."""
    def refuse(*_):
        raise PermissionError("Operation not permitted")
    monkeypatch.setattr("reathm_common.realtime.os.sched_setscheduler", refuse)
    sys.setswitchinterval(0.005)
    become_realtime(1, "dds.")
    assert sys.getswitchinterval() == pytest.approx(0.005)
    assert not become_realtime(1)
    assert sys.getswitchinterval() == pytest.approx(REALTIME_SWITCH_INTERVAL)
    assert REALTIME_SWITCH_INTERVAL < 0.001     # well inside one 5 ms loop period
