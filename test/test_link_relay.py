"""The link relay's core (reathm_bringup.link_relay.RelayCore) on a fake clock: forwarding by
learnt MAC address, delay in order, seeded jitter and loss, a cut in both directions and of
what it held, the bounds on its memory, the counters; the policy texts and the control
commands. ROS-free, no sockets."""
from __future__ import annotations

import io
import json
import math

import pytest

from reathm_bringup.link_relay import (
    MAX_ADDRESSES, LinkPolicy, RelayCore, _arrival, _Control, parse_policy,
)

BROADCAST = b"\xff" * 6


def mac(n: int) -> bytes:
    return bytes([0x02, 0, 0, 0, 0, n])


def frame(destination: bytes, source: bytes, payload: bytes = b"x" * 46) -> bytes:
    return destination + source + b"\x08\x00" + payload


def test_broadcast_floods_and_unicast_follows_the_learnt_address():
    core = RelayCore(["a", "b", "c"])
    core.receive("a", frame(BROADCAST, mac(1)), 0.0)
    assert sorted(link for link, _, _ in core.pop_due(0.0)) == ["b", "c"]
    core.receive("b", frame(mac(1), mac(2)), 0.001)          # b answers a: a is known
    assert [link for link, _, _ in core.pop_due(0.001)] == ["a"]
    core.receive("a", frame(mac(2), mac(1)), 0.002)
    assert [link for link, _, _ in core.pop_due(0.002)] == ["b"]
    core.receive("c", frame(mac(9), mac(3)), 0.003)          # unknown: flooded
    assert sorted(link for link, _, _ in core.pop_due(0.003)) == ["a", "b"]


def test_a_frame_for_its_own_link_is_not_sent_back():
    core = RelayCore(["a", "b"])
    core.receive("a", frame(BROADCAST, mac(1)), 0.0)
    core.pop_due(0.0)
    core.receive("a", frame(mac(1), mac(4)), 0.0)            # mac 1 lives on a
    assert core.pop_due(1.0) == []


def test_delay_applies_once_to_the_frames_the_host_sends():
    core = RelayCore(["numerical", "control"], {"numerical": LinkPolicy(delay=0.010)})
    core.receive("numerical", frame(BROADCAST, mac(1)), 1.000)
    core.receive("control", frame(BROADCAST, mac(2)), 1.000)
    assert [link for link, _, _ in core.pop_due(1.000)] == ["numerical"]   # control: at once
    assert core.next_due() == pytest.approx(1.010)
    assert core.pop_due(1.0099) == []
    sent = core.pop_due(1.010)
    assert [(link, due) for link, _, due in sent] == [("control", pytest.approx(1.010))]


def test_jitter_is_seeded_keeps_the_order_and_stays_within_its_band():
    def run(seed):
        core = RelayCore(["a", "b"], {"a": LinkPolicy(delay=0.005, jitter=0.002)}, seed)
        for index in range(2000):
            core.receive("a", frame(BROADCAST, mac(1), index.to_bytes(46, "big")),
                         index * 0.001)
        return core.pop_due(10.0)

    first, again, other = run(1), run(1), run(2)
    assert [due for _, _, due in first] == [due for _, _, due in again]
    assert [due for _, _, due in first] != [due for _, _, due in other]
    payloads = [int.from_bytes(data[14:], "big") for _, data, _ in first]
    assert payloads == sorted(payloads)                       # in the order sent
    added = [due - index * 0.001 for index, (_, _, due) in enumerate(first)]
    assert min(added) >= 0.003 - 1e-12 and max(added) <= 0.007 + 1e-12
    dues = [due for _, _, due in first]
    assert all(later >= earlier for earlier, later in zip(dues, dues[1:]))


def test_loss_is_a_seeded_bernoulli_draw_per_frame():
    # Popped once at the end: every frame held until then (limit raised to hold them all).
    core = RelayCore(["a", "b", "c"], {"a": LinkPolicy(loss=0.10)}, seed=3, limit=40000)
    for index in range(20000):
        core.receive("a", frame(BROADCAST, mac(1)), index * 1e-4)
    delivered = core.pop_due(10.0)
    counters = core.stats()["links"]["a"]
    assert counters["sent_by_host"] == 20000
    assert 0.09 * 20000 < counters["lost"] < 0.11 * 20000
    # A flooded frame is one frame on the sender's wire: lost for all or none.
    assert len(delivered) == 2 * (20000 - counters["lost"])
    again = RelayCore(["a", "b", "c"], {"a": LinkPolicy(loss=0.10)}, seed=3)
    for index in range(20000):
        again.receive("a", frame(BROADCAST, mac(1)), index * 1e-4)
    assert again.stats()["links"]["a"]["lost"] == counters["lost"]


def test_a_cut_drops_both_directions_and_what_it_held_then_the_link_returns():
    core = RelayCore(["numerical", "control"], {"numerical": LinkPolicy(delay=0.010)})
    core.receive("numerical", frame(BROADCAST, mac(1)), 0.995)   # held until 1.005
    core.cut("numerical", 1.000, 3.000)
    core.receive("numerical", frame(BROADCAST, mac(1)), 1.5)
    core.receive("control", frame(BROADCAST, mac(2)), 1.5)
    assert core.pop_due(1.6) == []
    links = core.stats()["links"]
    assert links["numerical"]["cut_dropped_from"] == 1          # read during the cut
    assert links["control"]["cut_dropped_to"] == 1              # held when the cut began
    assert links["numerical"]["cut_dropped_to"] == 1            # control's frame to it
    core.receive("control", frame(BROADCAST, mac(2)), 3.0)       # the link is back
    core.receive("numerical", frame(BROADCAST, mac(1)), 3.0)
    assert [link for link, _, _ in core.pop_due(3.0)] == ["numerical"]
    assert [link for link, _, _ in core.pop_due(3.010)] == ["control"]
    assert core.stats()["links"]["numerical"]["cuts"] == [[1.0, 3.0]]


def test_a_short_cut_still_drops_what_the_host_had_queued_then():
    # Held from 0.995 to 1.005: the link went down at 1.000 while it was queued, and came
    # back at 1.002, before it was due; it is gone (a qdisc is flushed when the carrier goes).
    core = RelayCore(["numerical", "control"], {"numerical": LinkPolicy(delay=0.010)})
    core.receive("numerical", frame(BROADCAST, mac(1)), 0.995)
    core.receive("numerical", frame(BROADCAST, mac(1)), 1.003)   # after the cut: kept
    core.cut("numerical", 1.000, 1.002)
    assert [due for _, _, due in core.pop_due(2.0)] == [pytest.approx(1.013)]
    assert core.stats()["links"]["control"]["cut_dropped_to"] == 1


def test_a_frame_for_a_cut_host_is_judged_at_its_due_time():
    # Control's frames for numerical are delayed 10 ms; numerical's link is down [1.0, 1.1).
    core = RelayCore(["numerical", "control"], {"control": LinkPolicy(delay=0.010)})
    core.cut("numerical", 1.000, 1.100)
    core.receive("control", frame(BROADCAST, mac(2)), 0.985)     # due 0.995: delivered
    core.receive("control", frame(BROADCAST, mac(2)), 0.995)     # due 1.005: link down
    core.receive("control", frame(BROADCAST, mac(2)), 1.095)     # due 1.105: link back
    assert [due for _, _, due in core.pop_due(2.0)] == [pytest.approx(0.995),
                                                        pytest.approx(1.105)]
    assert core.stats()["links"]["numerical"]["cut_dropped_to"] == 1


def test_a_lowered_delay_never_overtakes_what_is_held():
    core = RelayCore(["a", "b"], {"a": LinkPolicy(delay=0.010)})
    core.receive("a", frame(BROADCAST, mac(1), b"1" * 46), 0.000)
    core.set_policy("a", LinkPolicy())
    core.receive("a", frame(BROADCAST, mac(1), b"2" * 46), 0.001)
    assert core.pop_due(0.005) == []                             # held behind the first
    assert [data[14:15] for _, data, _ in core.pop_due(0.010)] == [b"1", b"2"]


def test_memory_is_bounded_held_frames_and_learnt_addresses():
    core = RelayCore(["a", "b", "c"], {"a": LinkPolicy(delay=1.0)}, limit=100)
    for index in range(500):                  # flooded to b and c: two held per frame
        core.receive("a", frame(BROADCAST, mac(1)), index * 1e-3)
    assert core.held == 100
    counters = core.stats()["links"]["a"]
    assert counters["overflow"] == 450 and counters["delayed"] == 50
    assert len(core.pop_due(10.0)) == 100 and core.held == 0
    core.receive("a", frame(BROADCAST, mac(1)), 20.0)            # room again
    assert core.held == 2
    learning = RelayCore(["a", "b"])
    for index in range(MAX_ADDRESSES + 50):
        source = bytes([0x02, 1]) + index.to_bytes(4, "big")
        learning.receive("a", frame(BROADCAST, source), 0.0)
    assert learning.stats()["addresses_learnt"] == MAX_ADDRESSES


def test_counters_and_the_relays_own_latency():
    core = RelayCore(["a", "b"])
    core.receive("a", frame(BROADCAST, mac(1)), 0.0)
    core.receive("a", b"short", 0.0)
    core.receive("a", frame(BROADCAST, mac(1)), 0.0)
    core.receive("a", frame(BROADCAST, mac(1)), 0.0)
    (first, _, _), (second, _, _), (third, _, _) = core.pop_due(0.0)
    core.record_delivery(first, 0.0001)
    core.record_send_failure(second, queue_full=True)
    core.record_send_failure(third, queue_full=False)
    stats = core.stats()
    assert stats["malformed_frames"] == 1
    assert stats["links"]["a"]["sent_by_host"] == 3
    assert stats["links"]["b"]["delivered_to_host"] == 1      # written, not just due
    assert (stats["links"]["b"]["send_dropped"], stats["links"]["b"]["send_errors"]) == (1, 1)
    assert stats["relay_latency"]["median_ms"] == pytest.approx(0.1)
    assert stats["relay_latency"]["count"] == 1


def test_arrival_is_the_kernels_receive_timestamp():
    import socket
    import struct
    from reathm_bringup.link_relay import SO_TIMESTAMPNS
    stamp = [(socket.SOL_SOCKET, SO_TIMESTAMPNS, struct.pack("@ll", 1000, 250_000_000))]
    # Read at monotonic 50.0 when the wall clock said 1000.253: it waited 3 ms in the socket.
    assert _arrival(stamp, 50.0, 1000.253) == pytest.approx(49.997)
    assert _arrival([], 50.0, 1000.253) == 50.0                   # no stamp: read time
    assert _arrival(stamp, 50.0, 1000.2495) == pytest.approx(50.0005)  # came in after 50.0
    assert _arrival(stamp, 50.0, 1999.0) == 50.0                  # implausible: read time


def test_control_commands_and_malformed_ones():
    core = RelayCore(["numerical", "control"])
    events = io.StringIO()
    control = _Control(core, events)
    control.feed(b'{"cut": "numerical", "seconds": 2}\n[1]\n{"cut": "nowhere", "seconds": 1}'
                 b'\n{"cut": "control", "seconds": -1}\nnot json\n{"stats": true}\n', 5.0)
    answers = [json.loads(line) for line in events.getvalue().splitlines()]
    assert [answer["event"] for answer in answers] == ["cut", "error", "error", "error",
                                                       "error", "stats"]
    assert (answers[0]["start_monotonic"], answers[0]["end_monotonic"]) == (5.0, 7.0)
    assert answers[-1]["links"]["numerical"]["cuts"] == [[5.0, 7.0]]
    assert answers[-1]["links"]["control"]["cuts"] == []


@pytest.mark.parametrize("text, link, policy", [
    ("numerical:delay=0.010", "numerical", LinkPolicy(delay=0.010)),
    ("simulator:loss=0.1,jitter=0.002", "simulator", LinkPolicy(jitter=0.002, loss=0.1)),
])
def test_policy_texts(text, link, policy):
    assert parse_policy(text) == (link, policy)


@pytest.mark.parametrize("text", ["numerical", "numerical:", "numerical:speed=1",
                                  "numerical:loss=2", "numerical:delay=-1",
                                  "numerical:delay=nan"])
def test_bad_policy_texts_are_refused(text):
    with pytest.raises(ValueError):
        parse_policy(text)


def test_bad_relays_are_refused():
    with pytest.raises(ValueError):
        RelayCore(["a"])
    with pytest.raises(ValueError):
        RelayCore(["a", "b"], {"c": LinkPolicy()})
    with pytest.raises(ValueError):
        RelayCore(["a", "b"]).cut("a", 1.0, 1.0)
    assert not math.isnan(LinkPolicy().delay)
