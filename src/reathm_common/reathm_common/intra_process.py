"""Intra-process delivery between the nodes composed in one process: what rclcpp's component
containers do with ``use_intra_process_comms``, for the loop's CDR-bytes topics in rclpy
(which has no intra-process transport: a message from one composed node to another went out
through DDS and back, an executor wake-up and a take for each reader).

ROS-free; ``reathm_common.ros`` wires it to the publishers and subscriptions of a composed
process (``run_nodes(..., intra_process=True)``). The rules:

* A publication still goes out on DDS, unchanged, for every reader outside the process (the
  recorder, the other computers, ``ros2 topic echo``). Its readers in this process get the
  same bytes handed to them directly as well.
* The direct delivery is deferred to the end of the subscription callback that published (so
  a node's own timing and the order of its publications are as they were), then runs in
  publication order; what those deliveries publish in turn is queued behind them, never
  nested. A publication outside a subscription callback (a timer's) is delivered before
  its ``publish`` returns, in the same order and just as unnested.
* The DDS copy of a publication that was delivered directly reaches the local readers too;
  each recognises it by its bytes among the last ``echo_memory`` local publications of the
  topic and drops it. This takes equal bytes for the same sample: every loop message
  carries the stamp of its sample, so another publisher's message with the same bytes is a
  repeat of that sample. A reader's DDS queue must be shallower than ``echo_memory``, or a
  copy could come after it was forgotten (checked at :meth:`subscribe`).
* Only publications on the thread that runs the executor are delivered directly; one from
  another thread (a device thread) goes through DDS alone and reaches the local readers
  through DDS, as before.
* A publication no reader in the loop waits for (a log topic: the allocation's status, a
  controller's state) can be deferred (:meth:`defer`): it goes out once the running callback
  and every hand-over it led to are done, so that the loop's next hop does not wait for it.
* :meth:`publish` does both for a loop topic: a publication handed over to local readers
  (w_ref to the allocation, f_c to the controllers) has its next hop here, so its DDS copy,
  for the readers outside (the recorder), is written once the hand-overs are done, as a
  deferred one; without local readers, or outside a callback, it is written at once.

Typical use (what the glue does)::

    topics = IntraProcessTopics()
    # the reader: its DDS subscription (depth 10) runs on_dds
    on_dds = topics.subscribe("/reathm/cables/target", receive, queue_depth=10)
    # the publisher, in a callback that on_dds (or topics.dispatch) runs: receive(data) when
    # the callback ends, then dds_publisher.publish(data)
    topics.publish("/reathm/cables/target", data, dds_publisher.publish)
"""
from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable

__all__ = ["IntraProcessTopics", "ECHO_MEMORY"]

#: Local publications per topic whose DDS copies are recognised (more than any loop QoS
#: depth: a reader's DDS queue cannot hold an older copy than that).
ECHO_MEMORY = 32

Receive = Callable[[bytes], None]


class IntraProcessTopics:
    """The topics of one process: who reads them here, what was published here lately.

    Args:
        echo_memory: local publications remembered per topic to drop their DDS copies.
        thread: the ident of the thread that runs the executor (default: the caller's).
    """

    def __init__(self, echo_memory: int = ECHO_MEMORY, thread: int | None = None):
        if isinstance(echo_memory, bool) or not isinstance(echo_memory, int) or echo_memory < 1:
            raise ValueError(f"echo_memory must be an integer >= 1, got {echo_memory!r}")
        self._echo_memory = echo_memory
        self._thread = threading.get_ident() if thread is None else thread
        self._readers: dict[str, list[Receive]] = {}
        self._echoes: dict[str, dict[bytes, None]] = {}
        self._pending: deque[tuple[Receive, bytes]] = deque()
        self._deferred: deque[Callable[[], None]] = deque()
        self._depth = 0
        #: Counts: direct deliveries, DDS copies dropped.
        self.delivered = 0
        self.echoes_dropped = 0

    def subscribe(self, topic: str, receive: Receive, queue_depth: int) -> Receive:
        """Register ``receive`` as a reader of ``topic`` (fully qualified name) in this
        process whose DDS subscription keeps the last ``queue_depth`` samples; returns the
        callback that subscription must run: it drops the DDS copies of local publications
        and runs the rest through :meth:`dispatch`. Raises ValueError for a queue as deep as
        the echo memory (or unbounded: ``queue_depth`` 0)."""
        if not 0 < queue_depth < self._echo_memory:
            raise ValueError(f"a reader of {topic} keeping {queue_depth or 'every'} sample(s) "
                             f"cannot be told the DDS copies of local publications: it must "
                             f"keep fewer than {self._echo_memory}")
        self._readers.setdefault(topic, []).append(receive)
        echoes = self._echoes.setdefault(topic, {})

        def from_dds(data: bytes) -> None:
            if data in echoes:
                self.echoes_dropped += 1
                return
            self.dispatch(receive, data)
        return from_dds

    def dispatch(self, callback: Callable[..., None], *arguments) -> None:
        """Run an executor callback; what it publishes to local readers is delivered when it
        returns (and what those publish, after them)."""
        self._depth += 1
        try:
            callback(*arguments)
        finally:               # what it published went out on DDS: its local readers get it
            self._depth -= 1
            if self._depth == 0:
                self._drain()

    def published(self, topic: str, data: bytes) -> None:
        """``data`` went out on DDS on ``topic``: hand it to the local readers (at the end of
        the running callback, or now outside one), and remember it to drop its DDS copy."""
        readers = self._readers.get(topic)
        if not readers or threading.get_ident() != self._thread:
            return
        echoes = self._echoes[topic]
        echoes[data] = None
        if len(echoes) > self._echo_memory:
            del echoes[next(iter(echoes))]
        self._pending.extend((receive, data) for receive in readers)
        if self._depth == 0:
            self._drain()

    def publish(self, topic: str, data: bytes, write: Receive) -> None:
        """Publish ``data`` on ``topic`` (module docstring): hand it to the local readers, and
        ``write`` it to DDS (the rclpy publisher) after those hand-overs when there are any
        and a callback runs on this thread, else at once."""
        if self._readers.get(topic) and self._depth > 0 \
                and threading.get_ident() == self._thread:
            self.published(topic, data)
            self._deferred.append(lambda: write(data))
            return
        write(data)
        self.published(topic, data)

    def defer(self, action: Callable[[], None]) -> None:
        """Run ``action`` (a deferred publication, module docstring) once the running callback
        and the hand-overs it led to are done, after those deferred before it; at once outside
        a callback or on another thread."""
        if self._depth == 0 or threading.get_ident() != self._thread:
            action()
            return
        self._deferred.append(action)

    def _drain(self) -> None:
        """Every queued hand-over, then every deferred publication (and what they queue).
        A reader that raises does not cost the others theirs: the first error is raised
        once the queues are empty."""
        pending, deferred = self._pending, self._deferred
        error: BaseException | None = None
        while pending or deferred:
            if pending:
                receive, data = pending.popleft()
                self.delivered += 1
                call = receive, (data,)
            else:
                call = deferred.popleft(), ()
            self._depth += 1
            try:
                call[0](*call[1])
            except Exception as raised:     # noqa: BLE001 - raised below, after the rest
                error = error or raised
            finally:
                self._depth -= 1
        if error is not None:
            raise error
