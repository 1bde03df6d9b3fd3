"""BatchedSocketcandBus: the frames of one bridge cycle leave in one write, in order, at the end
of the batch; frames outside a batch, or from another thread, go at once; a failed write is a
CAN error, not an OSError out of the cycle."""
from __future__ import annotations

import socket
import threading

import can
import pytest

from reathm_winch_driver.canopen_bridge.socketcand_batch import BatchedSocketcandBus

WAIT = 3.0   # s, upper bound of every wait on an event


@pytest.fixture()
def daemon_and_bus():
    """A bare socketcand daemon (the handshake by hand) and the bus connected to it."""
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(WAIT)
    accepted: list[socket.socket] = []

    def handshake() -> None:
        connection, _ = listener.accept()
        connection.settimeout(WAIT)
        connection.sendall(b"< hi >")
        assert connection.recv(64) == b"< open can0 >"
        connection.sendall(b"< ok >")
        assert connection.recv(64) == b"< rawmode >"
        connection.sendall(b"< ok >")
        accepted.append(connection)

    thread = threading.Thread(target=handshake)
    thread.start()
    bus = BatchedSocketcandBus(channel="can0", host="127.0.0.1",
                               port=listener.getsockname()[1], tcp_tune=True)
    thread.join(WAIT)
    yield accepted[0], bus
    bus.shutdown()
    accepted[0].close()
    listener.close()


def _frame(cob_id: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)


def _read(connection: socket.socket, frames: int) -> bytes:
    received = b""
    while received.count(b"< send ") < frames:
        received += connection.recv(4096)
    return received


def _cob_ids(text: bytes) -> list[str]:
    return [chunk.split()[0] for chunk in text.decode().split("< send ")[1:]]


def test_the_frames_of_a_batch_leave_together_in_order_at_its_end(daemon_and_bus):
    daemon, bus = daemon_and_bus
    with bus.batch():
        for cob_id in (0x201, 0x202, 0x203, 0x204):
            bus.send(_frame(cob_id, b"\x0f\x00\x10\x27\x00\x00"))
        bus.send(_frame(0x080))
        daemon.settimeout(0.1)
        with pytest.raises(TimeoutError):       # nothing has gone out yet
            daemon.recv(4096)
        daemon.settimeout(WAIT)
    assert _cob_ids(_read(daemon, 5)) == ["201", "202", "203", "204", "080"]


def test_outside_a_batch_and_from_other_threads_frames_go_at_once(daemon_and_bus):
    daemon, bus = daemon_and_bus
    bus.send(_frame(0x77F, b"\x05"))
    assert _cob_ids(_read(daemon, 1)) == ["77F"]
    with bus.batch():
        other = threading.Thread(target=bus.send, args=(_frame(0x605, bytes(8)),))
        other.start()
        other.join(WAIT)
        assert _cob_ids(_read(daemon, 1)) == ["605"]   # while the batch is still open
        bus.send(_frame(0x080))
    assert _cob_ids(_read(daemon, 1)) == ["080"]


def test_a_batch_is_not_reentrant(daemon_and_bus):
    _, bus = daemon_and_bus
    with bus.batch():
        with pytest.raises(RuntimeError, match="already open"):
            with bus.batch():
                pass


def test_a_write_to_a_daemon_gone_is_a_can_error(daemon_and_bus):
    daemon, bus = daemon_and_bus
    daemon.close()
    with pytest.raises(can.CanOperationError, match="socketcand write failed"):
        for _ in range(100):       # the first writes may still be taken by the kernel
            with bus.batch():
                bus.send(_frame(0x080))
