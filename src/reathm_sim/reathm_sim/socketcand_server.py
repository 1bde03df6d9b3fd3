"""An emulated socketcand daemon on TCP: python-can's own ``socketcand`` interface connects to
it (``can.Bus(interface="socketcand", host="127.0.0.1", port=PORT, channel="can0")``), the
server's bus behind it (:mod:`reathm_sim.can_tcp_server`).

The protocol, as socketcand (linux-can) documents it, raw mode only; every message is
``< ... >``:

* on connect the server says ``< hi >``; ``< open BUS >`` (BUS: the served bus name, default
  ``can0``) -> ``< ok >``, another name -> ``< error unknown bus BUS >``; ``< rawmode >`` ->
  ``< ok >``; ``< echo >`` -> ``< echo >``;
* in raw mode the client sends ``< send ID DLC B0 B1 ... >`` (ID 3 hex digits: 11-bit, 8:
  29-bit; DLC 0-8; each byte in hex) and receives every bus frame as ``< frame ID
  SECONDS.MICROSECONDS DATA >``, DATA the bytes as one hex string (socketcand's own format,
  the one python-can parses), the time stamp the instant the frame was on the bus
  (``time.time()``), which the bridge labels its TPDOs by (canopen_bridge/policy.py).

python-can reads each handshake reply with a single ``recv`` and compares it whole, so bus
frames must not follow ``< ok >`` of rawmode in the same segment: a client receives the bus's
frames from its first message after rawmode on (the CANopen master's first frame; before it,
the master is not listening yet, as a CAN adapter that has just come on line).

Malformed input (not ``< ... >``, an unknown command, a frame before raw mode, a bad id, DLC
or byte count, a line longer than 200 characters) is answered with ``< error ... >``, counted
and skipped, never a crash. TCP on a loopback address only.

Why not slcan for the rig rehearsal: :mod:`reathm_sim.slcan_server` (measured there).
"""
from __future__ import annotations

import can

from reathm_sim.can_tcp_server import CanServerBus, CanTcpServer, TcpClient

__all__ = ["SocketcandServer", "SocketcandError", "parse_send", "format_frame", "CanServerBus",
           "DEFAULT_PORT"]

#: socketcand's default TCP port.
DEFAULT_PORT = 29536
_HEX = frozenset("0123456789abcdefABCDEF")

_GREETING, _OPENED, _RAW, _LISTENING = "greeting", "opened", "raw", "listening"


class SocketcandError(ValueError):
    """A message that is not a valid socketcand raw-mode frame."""


def format_frame(message: can.Message, timestamp: float) -> bytes:
    """``< frame ID SECONDS.MICROSECONDS DATA >`` of a classic CAN frame."""
    if message.is_fd or message.is_remote_frame or message.is_error_frame:
        raise SocketcandError("only classic data frames are served")
    can_id = (f"{message.arbitration_id:08X}" if message.is_extended_id
              else f"{message.arbitration_id:03X}")
    seconds = int(timestamp)
    micros = min(int(round((timestamp - seconds) * 1e6)), 999_999)
    return (f"< frame {can_id} {seconds}.{micros:06d} "
            f"{bytes(message.data).hex().upper()} >").encode()


def parse_send(words: list[str], timestamp: float) -> can.Message:
    """The frame of ``< send ID DLC B0 ... >`` (``words`` after 'send'); SocketcandError."""
    if len(words) < 2:
        raise SocketcandError(f"send needs an id and a DLC, got {words!r}")
    can_id, dlc_text, data_words = words[0], words[1], words[2:]
    if len(can_id) not in (3, 8) or not set(can_id) <= _HEX:
        raise SocketcandError(f"bad CAN id {can_id!r}")
    if len(dlc_text) != 1 or not set(dlc_text) <= _HEX:
        raise SocketcandError(f"bad DLC {dlc_text!r}")
    extended = len(can_id) == 8
    arbitration_id, dlc = int(can_id, 16), int(dlc_text, 16)
    if arbitration_id > (0x1FFFFFFF if extended else 0x7FF) or dlc > 8:
        raise SocketcandError(f"id or DLC out of range: {can_id} {dlc_text}")
    if len(data_words) != dlc or any(len(word) > 2 or not set(word) <= _HEX
                                     for word in data_words):
        raise SocketcandError(f"DLC {dlc} does not match the data {data_words!r}")
    return can.Message(arbitration_id=arbitration_id, is_extended_id=extended, dlc=dlc,
                       data=bytes(int(word, 16) for word in data_words), timestamp=timestamp)


class SocketcandServer(CanTcpServer):
    """A socketcand daemon and its bus on TCP (module docstring), serving the bus ``bus_name``."""

    TERMINATOR = b">"
    MAX_LINE = 200

    def __init__(self, host: str = "127.0.0.1", port: int = 0, bus_name: str = "can0"):
        if not bus_name or any(c.isspace() or c in "<>" for c in bus_name):
            raise ValueError(f"bus_name must be one word, got {bus_name!r}")
        self.bus_name = bus_name
        super().__init__(host, port)

    def _greet(self, client: TcpClient) -> None:
        client.state = _GREETING
        client.send(b"< hi >")

    def _encode(self, message: can.Message, timestamp: float) -> bytes:
        return format_frame(message, timestamp)

    def _error(self, client: TcpClient, why: str) -> None:
        self._malformed(client, f"< error {why} >".encode())

    def _line(self, client: TcpClient, raw: bytes, received: float) -> None:
        try:
            text = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            self._error(client, "not ascii")
            return
        if not text.startswith("<"):
            self._error(client, "expected < ... >")
            return
        words = text[1:].split()
        command = words[0] if words else ""
        if command == "send":
            if client.state not in (_RAW, _LISTENING):
                self._error(client, "send needs rawmode")
                return
            try:
                message = parse_send(words[1:], received)
            except SocketcandError as error:
                self._error(client, str(error).replace(">", ")").replace("<", "("))
                return
            if client.state == _RAW:
                client.state = _LISTENING
                self._set_on_bus(client, on_bus=True, may_send=True)
            self._from_client(client, message)
        elif command == "open" and len(words) == 2 and client.state == _GREETING:
            if words[1] != self.bus_name:
                self._error(client, f"unknown bus {words[1]}")
                return
            client.state = _OPENED
            client.send(b"< ok >")
        elif command == "rawmode" and len(words) == 1 and client.state == _OPENED:
            client.state = _RAW
            client.send(b"< ok >")
        elif command == "echo" and len(words) == 1:
            if client.state == _RAW:       # the client reads: it may hear the bus from now on
                client.state = _LISTENING
                self._set_on_bus(client, on_bus=True, may_send=True)
            client.send(b"< echo >")
        else:
            self._error(client, f"unexpected {command or 'empty message'} in state "
                                f"{client.state}")
