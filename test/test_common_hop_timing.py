"""reathm_common.hop_timing: the three figures per message, their medians and tails, the ring
of the last messages."""
from __future__ import annotations

import time

import pytest

from reathm_common.hop_timing import HopTiming


def test_the_age_core_and_publish_of_each_message_are_summarised():
    timing = HopTiming(capacity=100)
    assert timing.summary() == {}
    for _ in range(20):
        timing.begin(time.time() - 0.004)       # an input 4 ms old at the callback's start
        timing.core_done()
        timing.published()
    summary = timing.summary()
    assert summary["samples"] == 20
    assert 4.0 - 1e-3 <= summary["age_at_start_median_ms"] < 40.0   # time.time() resolves 0.2 us
    assert 0.0 <= summary["core_median_ms"] <= summary["core_p99_ms"]
    assert 0.0 <= summary["publish_median_ms"] <= summary["publish_p99_ms"]


def test_only_the_last_capacity_messages_count():
    timing = HopTiming(capacity=10)
    for age in [1.0] * 50 + [0.002] * 10:
        timing.begin(time.time() - age)
        timing.core_done()
        timing.published()
    summary = timing.summary()
    assert summary["samples"] == 60
    assert summary["age_at_start_p99_ms"] < 100.0          # the 1 s ages are gone
    with pytest.raises(ValueError, match="capacity"):
        HopTiming(capacity=0)
