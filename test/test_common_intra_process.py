"""reathm_common.intra_process: direct delivery between composed nodes, deferred to the end
of the publishing callback, in publication order, each DDS copy dropped once delivered."""
import threading

import pytest

from reathm_common.intra_process import ECHO_MEMORY, IntraProcessTopics

DEPTH = 10          # a loop subscription's (reathm_common.ros.LOOP_QOS)
TARGET = "/reathm/cables/target"
COMMAND = "/reathm/winch/winch_1/command"


class Log:
    def __init__(self):
        self.events = []

    def reader(self, name, then=None):
        def receive(data):
            self.events.append((name, data))
            if then is not None:
                then(data)
        return receive


def test_a_publication_inside_a_callback_reaches_local_readers_when_it_returns():
    topics, log = IntraProcessTopics(), Log()
    for name in ("controller_1", "controller_2"):
        topics.subscribe(TARGET, log.reader(name), DEPTH)

    def allocation_callback(data):
        topics.published(TARGET, b"f_c 1")
        log.events.append(("allocation published status", None))   # still its own turn
    topics.dispatch(allocation_callback, b"w_ref 1")
    assert log.events == [("allocation published status", None),
                          ("controller_1", b"f_c 1"), ("controller_2", b"f_c 1")]
    assert topics.delivered == 2


def test_what_a_delivery_publishes_is_queued_behind_it_not_nested():
    topics, log = IntraProcessTopics(), Log()
    topics.subscribe(TARGET, log.reader(
        "controller_1", then=lambda data: topics.published(COMMAND, b"theta 1")), DEPTH)
    topics.subscribe(TARGET, log.reader("controller_2"), DEPTH)
    topics.subscribe(COMMAND, log.reader("bridge"), DEPTH)
    topics.dispatch(lambda data: topics.published(TARGET, b"f_c"), b"w_ref")
    assert [name for name, _ in log.events] == ["controller_1", "controller_2", "bridge"]


def test_the_dds_copy_of_a_local_publication_is_dropped_and_others_pass():
    topics, log = IntraProcessTopics(), Log()
    from_dds = topics.subscribe(TARGET, log.reader("controller"), DEPTH)
    topics.published(TARGET, b"f_c local")          # outside a callback: delivered now
    assert log.events == [("controller", b"f_c local")]
    from_dds(b"f_c local")                          # its copy through DDS
    from_dds(b"f_c from another computer")
    assert log.events == [("controller", b"f_c local"),
                          ("controller", b"f_c from another computer")]
    assert topics.echoes_dropped == 1


def test_every_local_reader_drops_the_copy_it_gets():
    topics, log = IntraProcessTopics(), Log()
    readers = [topics.subscribe(TARGET, log.reader(f"controller_{i}"), DEPTH) for i in range(4)]
    topics.published(TARGET, b"f_c")
    for from_dds in readers:
        from_dds(b"f_c")
    assert len(log.events) == 4 and topics.echoes_dropped == 4


def test_the_echo_memory_is_bounded():
    topics, log = IntraProcessTopics(echo_memory=4), Log()
    from_dds = topics.subscribe(TARGET, log.reader("controller"), 3)
    for index in range(6):
        topics.published(TARGET, b"f_c %d" % index)
    for index in range(6):
        from_dds(b"f_c %d" % index)
    # the two oldest are forgotten, so their (very late) DDS copies pass
    assert [data for _, data in log.events[6:]] == [b"f_c 0", b"f_c 1"]
    assert ECHO_MEMORY > DEPTH


def test_a_topic_without_local_readers_is_left_to_dds():
    topics, log = IntraProcessTopics(), Log()
    topics.subscribe(TARGET, log.reader("controller"), DEPTH)
    topics.published("/reathm/allocation/status", b"status")
    assert log.events == [] and topics.delivered == 0


def test_a_publication_from_another_thread_goes_through_dds_alone():
    topics, log = IntraProcessTopics(), Log()
    from_dds = topics.subscribe(TARGET, log.reader("controller"), DEPTH)
    thread = threading.Thread(target=topics.published, args=(TARGET, b"f_c device thread"))
    thread.start()
    thread.join()
    assert log.events == []
    from_dds(b"f_c device thread")                 # so its DDS copy is the one delivered
    assert log.events == [("controller", b"f_c device thread")]


def test_a_failing_reader_costs_the_others_nothing():
    topics, log = IntraProcessTopics(), Log()

    def broken(data):
        raise RuntimeError("reader failed")
    topics.subscribe(TARGET, broken, DEPTH)
    topics.subscribe(TARGET, log.reader("controller_2"), DEPTH)
    with pytest.raises(RuntimeError, match="reader failed"):
        topics.published(TARGET, b"f_c 1")
    assert log.events == [("controller_2", b"f_c 1")]
    topics.subscribe(COMMAND, log.reader("bridge"), DEPTH)
    topics.dispatch(lambda data: topics.published(COMMAND, b"theta"), b"x")
    assert log.events[-1] == ("bridge", b"theta")       # nothing left over from before


def test_what_a_failing_callback_published_still_reaches_its_readers():
    """It went out on DDS, and its DDS copy will be dropped as an echo: handed over it is."""
    topics, log = IntraProcessTopics(), Log()
    topics.subscribe(TARGET, log.reader("controller"), DEPTH)

    def allocation(data):
        topics.published(TARGET, b"f_c")
        raise RuntimeError("allocation failed after publishing")
    with pytest.raises(RuntimeError, match="after publishing"):
        topics.dispatch(allocation, b"w_ref")
    assert log.events == [("controller", b"f_c")]


@pytest.mark.parametrize("depth", [0, ECHO_MEMORY, 100])
def test_a_reader_keeping_too_many_samples_is_refused(depth):
    """Its DDS copies could come after the echo memory forgot them: duplicates."""
    with pytest.raises(ValueError, match=f"{TARGET}.*fewer than {ECHO_MEMORY}"):
        IntraProcessTopics().subscribe(TARGET, print, depth)


@pytest.mark.parametrize("memory", [0, -1, 2.5, True])
def test_a_bad_echo_memory_is_refused(memory):
    with pytest.raises(ValueError, match="echo_memory"):
        IntraProcessTopics(echo_memory=memory)


def test_a_deferred_publication_waits_for_every_hand_over_of_its_callback():
    """The allocation's status and each controller's state are logs: they go out after the
    controllers have all had f_c (and after what those handed over), in the order deferred."""
    topics, log = IntraProcessTopics(), Log()

    def controller(name):
        def receive(data):
            log.events.append((name, data))
            topics.published(COMMAND, b"theta " + name.encode())
            topics.defer(lambda: log.events.append((name + " state", None)))
        return receive
    topics.subscribe(TARGET, controller("c1"), DEPTH)
    topics.subscribe(TARGET, controller("c2"), DEPTH)
    topics.subscribe(COMMAND, log.reader("bridge"), DEPTH)

    def allocation(data):
        topics.published(TARGET, b"f_c")
        topics.defer(lambda: log.events.append(("status", None)))
    topics.dispatch(allocation, b"w_ref")
    assert [name for name, _ in log.events] == [
        "c1", "c2", "bridge", "bridge", "status", "c1 state", "c2 state"]


def test_outside_a_callback_or_on_another_thread_a_deferred_publication_goes_at_once():
    topics, log = IntraProcessTopics(), Log()
    topics.defer(lambda: log.events.append(("timer", None)))
    thread = threading.Thread(target=topics.defer,
                              args=(lambda: log.events.append(("device", None)),))
    thread.start()
    thread.join()
    assert log.events == [("timer", None), ("device", None)]


def test_a_handed_over_publication_is_written_to_dds_after_its_hand_overs():
    """w_ref's and f_c's next hops are in the process: their DDS copies (for the recorder)
    wait for the local chain; a topic nobody here reads (theta_c) is written at once."""
    topics, log = IntraProcessTopics(), Log()

    def write(name):
        return lambda data: log.events.append(("dds " + name, data))

    def controller(data):
        log.events.append(("controller", data))
        topics.publish(COMMAND, b"theta", write("theta"))
    topics.subscribe(TARGET, controller, DEPTH)
    topics.dispatch(lambda data: topics.publish(TARGET, b"f_c", write("f_c")), b"w_ref")
    assert log.events == [("controller", b"f_c"), ("dds theta", b"theta"),
                          ("dds f_c", b"f_c")]


def test_outside_a_callback_or_without_local_readers_a_publication_is_written_at_once():
    topics, log = IntraProcessTopics(), Log()
    topics.subscribe(TARGET, log.reader("controller"), DEPTH)
    topics.publish(TARGET, b"f_c", lambda data: log.events.append(("dds", data)))   # a timer's
    assert log.events == [("dds", b"f_c"), ("controller", b"f_c")]
    log.events.clear()
    topics.dispatch(lambda data: topics.publish(
        COMMAND, b"theta", lambda sent: log.events.append(("dds", sent))), b"f_c")
    assert log.events == [("dds", b"theta")]
