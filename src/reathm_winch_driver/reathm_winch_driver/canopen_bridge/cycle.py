"""The bridge's cycle thread (part of :class:`~.bridge.CanopenBridge`).

One thread at ``can.sync_period``: supervision (heartbeat consumer, stale TPDO feedback), the
policy's decision and targets (:mod:`.policy`), RPDO 1 of every drive, then SYNC, and every
``can.master_heartbeat_period`` the bridge's heartbeat. The cycle never dies: an error is
reported once and the next cycle runs.
"""
from __future__ import annotations

import contextlib
import logging
import math
import threading
import time

import can

from .diagnostics import DiagnosticLevel
from .drive import NMT_OPERATIONAL
from .status import BridgePhase

__all__ = ["Cycle"]

logger = logging.getLogger("reathm_winch_driver.canopen_bridge.bridge")


class Cycle:
    """The cycle of :class:`~.bridge.CanopenBridge` (a part of it)."""

    def _start_cycle_thread(self) -> None:
        self._stop_cycle.clear()
        self._last_cycle_start = math.inf      # a new run: the first cycle is due at its slot
        self._cycle_thread = threading.Thread(target=self._run_cycles, daemon=True,
                                              name="canopen-bridge-cycle")
        self._cycle_thread.start()

    def _run_cycles(self) -> None:
        """A cycle every ``sync_period``, on the slots of the first one. A cycle that ends
        past the next one's slot (held up: GIL, scheduler, GC) does not catch up: the next
        cycle runs at once and the slots are re-anchored to it, the missed ones skipped, so
        that no two cycles start closer than about a period apart. A cycle held up between
        computing its targets and sending its SYNC (waiting for the lock or the GIL) sends
        its SYNC late: the next slot is re-anchored one period after that SYNC's send time
        (``_sync_sent_time``, taken where it is sent), so that no two SYNCs go out closer
        than about a period apart either (within a tenth of a period: the time a cycle
        takes to its SYNC, which is not re-anchored, so the slots do not drift). Each SYNC
        carries targets moved by up to a full rate-limited step: SYNCs sent back to back
        would move the shafts several times ``max_speed`` in real time. The SYNC sent late
        still credits the drive the time it had (policy.SentSyncs: a late SYNC's credit is
        its elapsed time, not the count); the cycle callbacks run once per cycle, delayed by
        the skipped slots. The bridge's heartbeat keeps time, not the count of cycles: it
        goes out with the first cycle at least ``master_heartbeat_period`` after the last
        one (counted in cycles, 20 slow cycles at bring-up once stretched it past the drives'
        consumer time, and all four drives faulted with EMCY 0x8130). A cycle
        starting, or sending its SYNC, more than a period after its slot (a whole slot
        missed) is counted in ``overruns``."""
        period = self.config.sync_period
        # Due a tenth of a period early: the cycle that lands on the heartbeat's slot sends it.
        heartbeat_period = self.config.master_heartbeat_period - 0.1 * period
        last_heartbeat = -math.inf
        sync_slack = 0.1 * period        # s, a SYNC this late after its slot is on time
        next_time = time.monotonic()
        while not self._stop_cycle.is_set():
            slot = next_time
            self._sync_sent_time = None  # set by _cycle_once once its SYNC is transmitted
            heartbeat_due = (self.config.master_heartbeat_period > 0.0
                             and slot - last_heartbeat >= heartbeat_period)
            if heartbeat_due:
                last_heartbeat = slot
            try:
                index = self._cycle_once(heartbeat_due, slot)
            except Exception as error:   # never let the cycle die: report and go on
                index = self._cycle_count
                self._internal_error(error)
            for callback in list(self._cycle_callbacks):
                try:
                    callback(index)
                except Exception as error:
                    self._internal_error(error)
            next_time = slot + period
            sync_sent = self._sync_sent_time
            sync_late = sync_sent is not None and sync_sent - slot > sync_slack
            if sync_late:                       # the next SYNC one period after this one
                next_time = sync_sent + period
            now = time.monotonic()
            if (sync_late and sync_sent - slot > period) or now - next_time > period:
                with self._lock:
                    self._overruns += 1
            if now >= next_time:                # late: skip the missed slots, no catching up
                next_time = now
            else:
                self._stop_cycle.wait(next_time - now)

    def _cycle_once(self, heartbeat_due: bool, slot: float) -> int:
        with self._lock:
            # Read once the lock is held: a cycle kept waiting for it was held up as well.
            now = time.monotonic()
            self._note_hold_up(now, slot)
            if self._supervising:
                self._supervise(now)
            following = self._policy.update(self._phase is BridgePhase.RUNNING)
            self._policy.update_targets(following)
            sending: list[tuple[int, bytes]] = []
            for drive in self._drives.values():
                try:
                    frame = drive.output_frame()
                except RuntimeError as error:
                    self._internal_error(error)
                    continue
                if frame is not None:
                    sending.append(frame)
            self._log.flush_repeats(now)
            index = self._cycle_count
            # Counted before it is sent: a TPDO answering this SYNC is in the new interval.
            self._syncs_sent += 1
            sync_number = self._syncs_sent
        try:
            # A bus that can (socketcand) writes the cycle's frames at once, at the block's end.
            batch = self._bus_batch
            with batch() if batch is not None else contextlib.nullcontext():
                for cob_id, data in sending:
                    self._network.send_message(cob_id, data)
                with self._lock:
                    # Its send time, before it goes out: a TPDO received later answers it (or
                    # a later one), one received before answers an earlier SYNC.
                    self._policy.sync_sent(sync_number)
                self._network.sync.transmit()
                if heartbeat_due:
                    self._network.send_message(0x700 + self.config.master_node_id,
                                               [NMT_OPERATIONAL])
            # When it went out (handed to the bus): the next SYNC a period later (_run_cycles).
            self._sync_sent_time = time.monotonic()
        except (can.CanError, RuntimeError) as error:
            self._bus_failure("transmit failed", error)
        else:
            if self._bus_error.startswith("transmit"):
                with self._lock:
                    self._bus_error = ""
                    self._log.report(DiagnosticLevel.WARN, None,
                                 "bus transmit works again; faults stay latched until recover()")
        with self._lock:
            self._cycle_count += 1
            self._changed.notify_all()
        return index


    def _note_hold_up(self, now: float, slot: float) -> None:
        """This cycle starts at ``now``, due at its slot or a period after the last cycle's
        start, whichever is earlier (a stall in the last cycle's body counts too). Late by
        more than a quarter of the smaller timeout, the bridge was held up itself (its process
        or host stalled: no SYNC went out, frames may have waited unread): that time is left
        out of the silences judged below, up to a timeout each
        (:class:`~reathm_common.watched_time.WatchedTime`), and reported."""
        previous, self._last_cycle_start = self._last_cycle_start, now
        due = min(slot, previous + self.config.sync_period)
        held_up = self._watched.ran(now, due)
        if held_up > 0.0 and self._supervising:
            self._log.report(DiagnosticLevel.WARN, None,
                             f"CAN cycle held up {held_up * 1e3:.0f} ms (its process or host "
                             "stalled): the drives' silence in it is not counted against "
                             "them, up to a timeout")

    def _supervise(self, now: float) -> None:
        """Heartbeat consumer and stale feedback, on the silence the cycle watched: the time
        since the last reception less the cycle's own hold-ups since (``_note_hold_up``),
        less one timeout at most."""
        config = self.config
        silence = self._watched.silence
        for link in self._links.values():
            if link.started and not link.heartbeat_lost and link.heartbeat_time is not None:
                watched = silence(link.heartbeat_time, now, config.heartbeat_timeout)
                if watched > config.heartbeat_timeout:
                    link.heartbeat_lost = True
                    for name in self._winches_of_node[link.node_id]:
                        self._fault(name, f"heartbeat {link.node_id}",
                                    f"lost heartbeat of {link.label}: none for {watched:.3f} s"
                                    f"{_held_up_part(now - link.heartbeat_time, watched)} "
                                    f"(timeout {config.heartbeat_timeout} s)")
        for drive in self._drives.values():
            timeout = config.feedback_timeout
            stale = [(age, received, what) for age, received, what in (
                (silence(received, now, timeout), received, what) for received, what in (
                    (drive.feedback_received(),
                     f"statusword/position of node {drive.link.node_id}"),
                    (drive.drum_received(), f"drum angle {drive.config.drum_angle.label}"),
                    (drive.force_received(), f"force {drive.config.force.label}")))
                if timeout < age < math.inf]
            if stale:
                oldest, received, _ = max(stale, key=lambda item: item[0])
                names = ", ".join(what for _, _, what in stale)
                self._fault(drive.name, f"stale {names}",
                            f"stale feedback: no TPDO with {names} for {oldest:.3f} s"
                            f"{_held_up_part(now - received, oldest)} "
                            f"(timeout {config.feedback_timeout} s)")


    def _internal_error(self, error: Exception) -> None:
        text = f"{type(error).__name__}: {error}"
        with self._lock:
            if text in self._internal_errors:
                return
            self._internal_errors.add(text)
            logger.exception("canopen bridge cycle error")
            self._log.report(DiagnosticLevel.ERROR, None,
                             f"internal error in the CAN cycle: {text}")


def _held_up_part(elapsed: float, watched: float) -> str:
    """The part of a reported silence the bridge did not watch, when there is one."""
    if elapsed - watched < 1e-3:
        return ""
    return f" watched, {elapsed:.3f} s since the last, the rest the bridge held up"
