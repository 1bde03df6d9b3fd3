"""reathm_common.ros.create_grid_timer on a real rclpy node and the executor the nodes run
(EventsExecutor): a timer whose process was held up while it was made (here: 1.5 ms more
after the wait for its phase) is made again, on its grid, from its first ticks
(reathm_common.grid_phase), from inside its own callback."""
from __future__ import annotations

import time

from conftest import require_ros

require_ros()

from graph_support import DdsProbe  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402

from reathm_common.ros import GridTimer, now_seconds  # noqa: E402

PERIOD, LEAD, SLIP = 5e-3, 0.5e-3, 1.5e-3


class SlippedOnce(GridTimer):
    """Its first timer made 1.5 ms after its phase, as a preempted start-up's was."""

    made = 0

    def _make(self):
        made_late = self.made == 0
        self.made += 1
        if made_late:
            time.sleep((self._epoch + self._margin - now_seconds(self._node)) % self._period
                       + SLIP)
            return self._node.create_timer(self._period, self._tick)
        return super()._make()


def test_a_timer_made_off_its_grid_is_made_again_on_it(domain_id):
    probe = DdsProbe(domain_id)
    try:
        ticks = []
        timer = SlippedOnce(probe.node, PERIOD, now_seconds(probe.node),
                            lambda: ticks.append(now_seconds(probe.node)), -LEAD, LEAD)
        executor = EventsExecutor(context=probe.context)
        executor.add_node(probe.node)
        deadline = time.monotonic() + 30.0
        while not (timer.phase.done or len(ticks) > 400):
            assert time.monotonic() < deadline, "timed out waiting for the phase judgements"
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        first, *later = timer.phase.judged
        assert first > SLIP - 0.1e-3, timer.phase.judged        # the slip was seen
        assert timer.made >= 2                                  # and the timer made again
        assert later and min(later) < first - 1.0e-3, timer.phase.judged   # on its grid
    finally:
        probe.close()
