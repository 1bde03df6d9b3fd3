"""python-can's socketcand bus, with the frames of one bridge cycle sent in one TCP write.

python-can's ``SocketCanDaemonBus`` (4.6: its ``_tcp_send``, which this builds on, is not a
public API) writes each frame on its own (``sendall`` and, tuned,
``TCP_QUICKACK``): a cycle of four RPDOs, the SYNC and the heartbeat made six writes, six
segments and six wake-ups of the daemon's reader, every 5 ms. Within :meth:`batch` the frames
that the batching thread sends are kept and written together when it ends, in their order,
as one stream of ``< send ... >`` commands (socketcand reads its commands from a stream).
Frames other threads send meanwhile (an SDO of a bring-up, canopen's periodic tasks) go at
once.

A write that fails (the daemon gone: ``BrokenPipeError``) raises ``can.CanOperationError``,
as a bus whose transmission failed does, where python-can's own lets the ``OSError`` out.
"""
from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import can
from can.interfaces.socketcand.socketcand import (
    SocketCanDaemonBus,
    convert_can_message_to_ascii_message,
)

__all__ = ["BatchedSocketcandBus"]


class BatchedSocketcandBus(SocketCanDaemonBus):
    """A ``SocketCanDaemonBus`` (same arguments) with :meth:`batch`."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._batch_thread: int | None = None
        self._batched: list[str] = []
        self._write_lock = threading.Lock()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        text = convert_can_message_to_ascii_message(msg)
        if self._batch_thread == threading.get_ident():
            self._batched.append(text)
        else:
            self._write(text)

    @contextmanager
    def batch(self) -> Iterator[None]:
        """The frames this thread sends inside go out together at the end, in one write (also
        when the block raises, for what was sent before the error). Not reentrant."""
        if self._batch_thread is not None:
            raise RuntimeError("BatchedSocketcandBus.batch() is already open")
        self._batch_thread = threading.get_ident()
        try:
            yield
        finally:
            self._batch_thread = None
            frames, self._batched = self._batched, []
            if frames:
                self._write("".join(frames))

    def _write(self, text: str) -> None:
        """One write at a time: a batch and another thread's frame never interleave."""
        try:
            with self._write_lock:
                self._tcp_send(text)
        except OSError as error:
            raise can.CanOperationError(f"socketcand write failed: {error}") from error
