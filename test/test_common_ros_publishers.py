"""reathm_common.ros's wire publishers: a deferred (log) publisher encodes its message only
when it goes out, after the hand-overs of the running callback; without intra-process
delivery it publishes at once, through rclpy's publisher."""
from __future__ import annotations

from conftest import require_ros

require_ros()

from reathm_common.intra_process import IntraProcessTopics  # noqa: E402
from reathm_common.ros import _IntraProcessPublisher, _LogPublisher  # noqa: E402

TARGET = "/reathm/cables/target"


class FakeRclpyPublisher:
    def __init__(self, topic, log):
        self.topic_name = topic
        self._log = log

    def publish(self, data):
        self._log.append(("dds " + self.topic_name, data))


def test_a_deferred_publication_is_encoded_after_the_hand_overs_of_its_callback():
    log, topics = [], IntraProcessTopics()
    status = _IntraProcessPublisher(FakeRclpyPublisher("status", log), topics, deferred=True)
    target = _IntraProcessPublisher(FakeRclpyPublisher(TARGET, log), topics, deferred=False)
    topics.subscribe(TARGET, lambda data: log.append(("controller", data)), 10)

    def encode():
        log.append(("encoded", None))
        return b"status"

    def allocation(data):
        target.publish(b"f_c")
        status.publish_encoded(encode)
        log.append(("allocation done", None))
    topics.dispatch(allocation, b"w_ref")
    assert log == [("allocation done", None), ("controller", b"f_c"), ("dds " + TARGET, b"f_c"),
                   ("encoded", None), ("dds status", b"status")]


def test_without_intra_process_a_log_publisher_publishes_at_once():
    log = []
    publisher = _LogPublisher(FakeRclpyPublisher("status", log))
    publisher.publish_encoded(lambda: b"encoded")
    publisher.publish(b"plain")
    assert log == [("dds status", b"encoded"), ("dds status", b"plain")]
    assert publisher.topic_name == "status"
