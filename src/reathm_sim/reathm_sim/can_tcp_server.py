"""A CAN bus between processes on loopback: a TCP server that plays a CAN adapter and the bus
behind it, for a production CANopen master that connects through one of python-can's own
network interfaces while emulated CiA 402 drives sit on the server's side.

:class:`CanTcpServer` is the part every protocol shares: TCP on a loopback address (port 0: the
OS chooses), one reader thread per client, the server side's python-can bus
(:class:`CanServerBus`, on which a ``canopen.Network`` of emulated drives runs as on any bus),
and the bus semantics: every frame a client sends reaches the server's bus and every other
client on the bus; every frame sent on the server's bus reaches every client on the bus. A
subclass speaks the protocol: :class:`reathm_sim.slcan_server.SlcanServer` (Lawicel slcan
ASCII, python-can's ``slcan`` interface over pyserial's ``socket://`` URL) and
:class:`reathm_sim.socketcand_server.SocketcandServer` (socketcand's ASCII protocol in raw
mode, python-can's ``socketcand`` interface).

Malformed input is counted (:attr:`CanTcpServer.malformed_lines`) and skipped, never a crash;
a client that stops reading is disconnected, never waited for: every write is non-blocking,
and one its socket refuses, its buffers full (the send buffer is set to
:data:`MAX_UNSENT_BYTES`), drops it (a blocking write to it held up the thread that wrote: the
drives' reader, answering every SYNC). The bit rate is not emulated: frames are not delayed
(the CANopen timing is the master's SYNC).
"""
from __future__ import annotations

import contextlib
import ipaddress
import queue
import socket
import threading
import time
from collections.abc import Callable

import can

from reathm_common.waiting import wait_until

__all__ = ["CanTcpServer", "CanServerBus", "TcpClient", "MAX_UNSENT_BYTES"]

#: Each client's socket send buffer: a client that leaves it full (and its receive buffer)
#: is not reading, and is disconnected.
MAX_UNSENT_BYTES = 1 << 20


class TcpClient:
    """One TCP connection: whether it is on the bus, its protocol state, its writer."""

    def __init__(self, connection: socket.socket, address):
        self.connection = connection
        self.address = address
        self.on_bus = False          # receives the bus's frames
        self.may_send = False        # its frames are put on the bus
        self.state = ""              # the protocol's own (e.g. the socketcand handshake)
        self.write_lock = threading.Lock()
        self.alive = True

    def send(self, data: bytes) -> None:
        """Write ``data`` without waiting (MSG_DONTWAIT): a write the socket does not take
        whole (its buffers are full: the client does not read) disconnects the client."""
        with self.write_lock:
            if not self.alive:
                return
            try:
                sent = self.connection.send(data, socket.MSG_DONTWAIT)
            except BlockingIOError:
                sent = 0
            except OSError:
                sent = -1
            if sent < len(data):
                self.alive = False
                with contextlib.suppress(OSError):    # the reader thread sees it and ends
                    self.connection.shutdown(socket.SHUT_RDWR)

    def close(self) -> None:
        """The reader's end: not while a write is under way (its descriptor could be reused)."""
        with self.write_lock:
            self.alive = False
            self.connection.close()


class CanTcpServer:
    """The TCP side of an emulated CAN adapter (module docstring); subclasses implement
    :meth:`_greet`, :meth:`_line` and :meth:`_encode`, and set :attr:`TERMINATOR`."""

    #: The byte that ends a line of the protocol.
    TERMINATOR = b"\r"
    #: The longest line taken.
    MAX_LINE = 64

    def __init__(self, host: str = "127.0.0.1", port: int = 0):
        if not ipaddress.ip_address(host).is_loopback:
            raise ValueError(f"the CAN server serves a loopback address only, got {host!r}")
        if not 0 <= int(port) <= 65535:
            raise ValueError(f"port must be in 0..65535, got {port}")
        self.host = host
        self._requested_port = int(port)
        self.port = 0
        self._listener: socket.socket | None = None
        self._clients: set[TcpClient] = set()
        self._lock = threading.RLock()     # re-entrant: predicates of wait_for take it
        self._changed = threading.Condition(self._lock)
        self._threads: list[threading.Thread] = []
        self._stopping = threading.Event()
        self.malformed_lines = 0
        self.frames_from_clients = 0
        self.frames_to_clients = 0
        self.connections_accepted = 0
        self.bus = CanServerBus(self)
        #: Called with every frame a client sent, before the bus sees it (a tap for tests and
        #: measurements); runs in that client's reader thread: keep it short.
        self.frame_taps: list[Callable[[can.Message], None]] = []

    # ------------------------------------------------------------------ life cycle
    def start(self) -> CanTcpServer:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.host, self._requested_port))
            listener.listen(4)
        except OSError:
            listener.close()
            raise
        self._listener = listener
        self.port = listener.getsockname()[1]
        self._spawn(self._accept_loop, f"{type(self).__name__}-accept")
        return self

    def stop(self) -> None:
        self._stopping.set()
        if self._listener is not None:
            try:
                self._listener.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass    # not connected / already shut: closing it below is all that is left
            self._listener.close()
        self.disconnect_all()
        for thread in self._threads:
            thread.join(2.0)
        self.bus.shutdown()

    def __enter__(self):
        return self.start()

    def __exit__(self, *_) -> None:
        self.stop()

    def disconnect_all(self) -> int:
        """Close every client connection (a pulled adapter cable); how many were open."""
        with self._lock:
            clients = list(self._clients)
        for client in clients:
            with client.write_lock:
                client.alive = False
                try:
                    client.connection.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass    # the client hung up first: it is gone either way
        return len(clients)

    @property
    def clients_on_bus(self) -> int:
        with self._lock:
            return sum(client.on_bus and client.alive for client in self._clients)

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``predicate()`` holds, re-checked whenever a client connects, joins or
        leaves the bus, or disconnects; False after ``timeout`` s."""
        return wait_until(self._changed, predicate, timeout)

    # ------------------------------------------------------------------ bus side
    def broadcast(self, message: can.Message, exclude: TcpClient | None = None) -> None:
        """A frame on the bus at this instant: to every client on the bus but ``exclude``."""
        self.broadcast_frames([message], exclude)

    def broadcast_frames(self, messages: list[can.Message],
                         exclude: TcpClient | None = None,
                         on_bus_at: float | None = None) -> None:
        """Frames on the bus, in order, in one write to each client on the bus but ``exclude``
        (a CAN adapter hands the host what it has in one USB or TCP packet), stamped with the
        instant they were on the bus: ``on_bus_at`` (s, ``time.time()``'s clock), else now."""
        with self._lock:
            clients = [client for client in self._clients
                       if client.on_bus and client.alive and client is not exclude]
        if not clients or not messages:
            return
        stamp = time.time() if on_bus_at is None else on_bus_at
        data = b"".join(self._encode(message, stamp) for message in messages)
        for client in clients:
            client.send(data)
            self.frames_to_clients += len(messages)

    def _from_client(self, client: TcpClient, message: can.Message) -> None:
        """A frame a client sent: to the other clients (stamped with its reception), then onto
        the server's bus, whose answers (handed over at once, CanServerBus.attach_receiver)
        so follow it on every client, as on a bus."""
        self.frames_from_clients += 1
        for tap in self.frame_taps:
            tap(message)
        self.broadcast_frames([message], exclude=client, on_bus_at=message.timestamp or None)
        self.bus.deliver(message)

    def _set_on_bus(self, client: TcpClient, on_bus: bool, may_send: bool) -> None:
        with self._changed:
            client.on_bus, client.may_send = on_bus, may_send
            self._changed.notify_all()

    def _malformed(self, client: TcpClient, reply: bytes | None = None) -> None:
        self.malformed_lines += 1
        if reply:
            client.send(reply)

    # ------------------------------------------------------------------ protocol (subclass)
    def _greet(self, client: TcpClient) -> None:
        """What the server says when a client connects."""

    def _line(self, client: TcpClient, line: bytes, received: float) -> None:
        """One protocol line from ``client`` (each protocol subclass parses its own)."""
        raise NotImplementedError

    def _encode(self, message: can.Message, timestamp: float) -> bytes:
        """A bus frame in the subclass's protocol, to send to every client."""
        raise NotImplementedError

    # ------------------------------------------------------------------ threads
    def _spawn(self, target, name: str, *args) -> None:
        thread = threading.Thread(target=target, args=args, name=name, daemon=True)
        self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        thread.start()

    def _accept_loop(self) -> None:
        while not self._stopping.is_set():
            try:
                connection, address = self._listener.accept()
            except OSError:
                return
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, MAX_UNSENT_BYTES)
            client = TcpClient(connection, address)
            with self._changed:
                self._clients.add(client)
                self.connections_accepted += 1
                self._changed.notify_all()
            self._spawn(self._serve, f"{type(self).__name__}-client-{address[1]}", client)

    def _serve(self, client: TcpClient) -> None:
        buffer = bytearray()
        try:
            self._greet(client)
            while client.alive and not self._stopping.is_set():
                try:
                    chunk = client.connection.recv(4096)
                except OSError:
                    break
                if not chunk:
                    break
                received = time.time()
                buffer.extend(chunk)
                while True:
                    end = buffer.find(self.TERMINATOR)
                    if end < 0:
                        if len(buffer) > self.MAX_LINE:      # no terminator in sight: drop it
                            buffer.clear()
                            self._malformed(client)
                        break
                    line = bytes(buffer[:end])
                    del buffer[:end + len(self.TERMINATOR)]
                    if len(line) > self.MAX_LINE:
                        self._malformed(client)
                        continue
                    self._line(client, line, received)
        finally:
            with self._changed:
                client.alive = False
                self._clients.discard(client)
                self._changed.notify_all()
            client.close()


class CanServerBus(can.BusABC):
    """The server side of the bus as a python-can bus: ``send`` puts a frame on the bus (to
    every client on it), ``recv`` gives every frame the clients sent. Made by
    :class:`CanTcpServer` (``server.bus``).

    The frames that the receiving thread (a python-can Notifier's, or the client's reader
    with :meth:`attach_receiver`: it runs the emulated drives' callbacks) sends while it
    handles one received frame go out together, in one write, when it comes back for the next
    frame (or, handed over, when the handling returns): a SYNC's answers, the TPDOs of every
    drive, leave as one TCP segment, as a CAN adapter batches what it received in one USB or TCP
    packet, instead of one write (and one wake-up of the master's reader) per frame. They are
    stamped :data:`ANSWER_BUS_TIME` after the frame they answer was on the bus (its reception
    by the server): when real drives put a SYNC's TPDOs on the bus (they sample at the SYNC
    and answer within a fraction of a millisecond), however long this process took to compute
    them on a loaded host; their late arrival stays late. Stamped when computed instead, the
    answers of a SYNC held up in this process (the physics, the QTM server and four drives
    share one interpreter) carried the next SYNC's time, and the master took a drive that
    moved one rate-limited step per SYNC for one that moved two in one interval: a feedback
    fault, from the emulator, that a real bus would never show. Frames sent from any other
    thread (heartbeat producers, EMCY of a supervisor) go out at once, stamped then."""

    #: s, a SYNC's answers on the bus after it: 8 frames of 8 bytes at 1 Mbit/s take ~1 ms.
    ANSWER_BUS_TIME = 2e-4

    def __init__(self, server: CanTcpServer, **kwargs):
        self._server = server
        self._received: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._receiving_thread: int | None = None
        self._answers: list[can.Message] = []
        self._answering: float | None = None     # when the frame being handled was received
        self._receiver: Callable[[can.Message], None] | None = None
        self._dispatch_lock = threading.Lock()
        #: The exception a receiver raised (:meth:`attach_receiver`); no frame is handed on
        #: after it, as a python-can Notifier stops on a listener's exception.
        self.receiver_failure: BaseException | None = None
        self._closed = False
        super().__init__(channel=f"{type(server).__name__} {server.host}", **kwargs)
        self.channel_info = f"{type(server).__name__} (emulated bus)"

    def attach_receiver(self, receiver: Callable[[can.Message], None]) -> None:
        """Hand every frame a client sends to ``receiver`` at once, in that client's reader
        thread, one frame at a time (a lock serialises the clients), instead of queueing it
        for :meth:`recv`: the thread that handles a frame is then the one that read it, as
        in a device's own CAN interrupt. What ``receiver`` sends while it handles a frame
        goes out in one write when it returns, stamped as the answers of a receiving thread
        are (class docstring). Through a queue and a Notifier, every frame cost two thread
        wake-ups and a hand-over of the interpreter's lock (1000 frames a second for a
        200 Hz SYNC and four drives)."""
        self._receiver = receiver

    def deliver(self, message: can.Message) -> None:
        if self._closed:
            return
        receiver = self._receiver
        if receiver is None:
            self._received.put(message)
            return
        with self._dispatch_lock:
            if self.receiver_failure is not None or self._closed:
                return
            self._receiving_thread = threading.get_ident()
            self._answering = message.timestamp or None
            try:
                receiver(message)
            except Exception as error:          # noqa: BLE001 - kept, reported by the owner
                self.receiver_failure = error
            finally:
                self.flush()
                self._receiving_thread = None
                self._answering = None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._closed:
            raise can.CanOperationError("the CAN server's bus is shut down")
        if threading.get_ident() == self._receiving_thread:
            self._answers.append(msg)        # with the others of this frame's handling
        else:
            self._server.broadcast(msg)

    def flush(self) -> None:
        """Send the receiving thread's answers held so far (in that thread)."""
        if self._answers:
            answers, self._answers = self._answers, []
            on_bus_at = (None if self._answering is None
                         else self._answering + self.ANSWER_BUS_TIME)
            self._server.broadcast_frames(answers, on_bus_at=on_bus_at)

    def _recv_internal(self, timeout: float | None):
        self._receiving_thread = threading.get_ident()
        self.flush()                         # the previous frame is handled: its answers out
        try:
            message = self._received.get(timeout=timeout)
        except queue.Empty:
            self._answering = None
            return None, False
        self._answering = message.timestamp or None
        return message, False

    def shutdown(self) -> None:
        if not self._closed:
            self._closed = True
            # A frame being handed over is let finish (its answers sent), so that the drives
            # are not closed under it; no later one is handed over.
            if self._dispatch_lock.acquire(timeout=1.0):
                self._dispatch_lock.release()
            super().shutdown()
