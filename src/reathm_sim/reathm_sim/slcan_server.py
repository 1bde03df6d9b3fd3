"""An emulated slcan (Lawicel) CAN adapter on TCP: python-can's own ``slcan`` interface
connects to it with the channel ``socket://127.0.0.1:PORT`` (python-can opens it with
pyserial's ``serial_for_url``), the server's bus behind it (:mod:`reathm_sim.can_tcp_server`).

The protocol, as the Lawicel CAN232/CANUSB manual defines it and python-can's slcan interface
speaks it (every line ends in CR, 0x0D):

* commands ``O`` open, ``L`` open listen-only, ``C`` close, ``Sn`` bit rate (n = 0..9),
  ``sxxyy`` BTR registers (both only while closed), ``V`` version, ``N`` serial number, ``F``
  status flags, ``Z0`` no time stamps, an empty line: CR on success, BEL (0x07) on error;
  ``V`` -> ``V1013``, ``N`` -> ``NRTHM``, ``F`` -> ``F00``;
* frames ``tiiildd..`` (11-bit id, DLC 0-8, data as hex), ``Tiiiiiiiildd..`` (29-bit),
  ``riiil`` / ``Riiiiiiiil`` (remote). A client's frame is taken only while its channel is
  open (``O``, not listen-only) and is not acknowledged (as CANable's slcan firmware); the
  bus's frames reach a client while its channel is open.

Malformed input (no command or frame, bad hex, DLC above 8, id out of range, a line longer
than 64 characters) is answered with BEL, counted and skipped.

Cost, measured: python-can's slcan interface reads a socket:// channel one byte per call
(pyserial's ``in_waiting`` is 0 or 1 there, and each ``read(1)`` is a select and a recv): a
4-drive bus at 200 Hz took 47 % of a core in the bridge's receive thread on the 2-core test
machine, against 6 % for the bridge's cycle thread, and its frames are stamped when parsed, not
when received. The rig rehearsal therefore uses the socketcand server
(:mod:`reathm_sim.socketcand_server`); slcan is there for a USB slcan adapter and its tests.
"""
from __future__ import annotations

import can

from reathm_sim.can_tcp_server import CanServerBus, CanTcpServer, TcpClient

__all__ = ["SlcanServer", "SlcanError", "encode_frame", "decode_frame", "CanServerBus"]

_OK = b"\r"
_ERROR = b"\a"
_BITRATE_COMMANDS = frozenset(f"S{n}" for n in range(10))
_REPLIES = {"V": b"V1013\r", "N": b"NRTHM\r", "F": b"F00\r"}
_HEX = frozenset("0123456789abcdefABCDEF")


class SlcanError(ValueError):
    """A line that is not a valid slcan frame."""


def encode_frame(message: can.Message) -> bytes:
    """The slcan line of a classic CAN frame (CR included)."""
    if message.is_fd:
        raise SlcanError("CAN FD frames are not served")
    if message.is_remote_frame:
        head = (f"R{message.arbitration_id:08X}" if message.is_extended_id
                else f"r{message.arbitration_id:03X}")
        return f"{head}{message.dlc:d}\r".encode()
    head = (f"T{message.arbitration_id:08X}" if message.is_extended_id
            else f"t{message.arbitration_id:03X}")
    return f"{head}{len(message.data):d}{bytes(message.data).hex().upper()}\r".encode()


def decode_frame(line: str, timestamp: float) -> can.Message:
    """A can.Message from an slcan frame line (without its CR); SlcanError when malformed."""
    kind = line[:1]
    if kind not in ("t", "T", "r", "R"):
        raise SlcanError(f"not a frame: {line[:16]!r}")
    extended = kind in ("T", "R")
    id_digits = 8 if extended else 3
    if len(line) < 2 + id_digits:
        raise SlcanError(f"truncated frame: {line!r}")
    digits = line[1:1 + id_digits]
    if not set(digits) <= _HEX or not line[1 + id_digits].isdigit():
        raise SlcanError(f"bad id or DLC: {line!r}")
    arbitration_id, dlc = int(digits, 16), int(line[1 + id_digits])
    if arbitration_id > (0x1FFFFFFF if extended else 0x7FF) or dlc > 8:
        raise SlcanError(f"id or DLC out of range: {line!r}")
    payload = line[2 + id_digits:]
    remote = kind in ("r", "R")
    if remote:
        if payload:
            raise SlcanError(f"remote frame with data: {line!r}")
        data = b""
    else:
        if len(payload) != 2 * dlc or not set(payload) <= _HEX:
            raise SlcanError(f"DLC {dlc} does not match the data {payload!r}")
        data = bytes.fromhex(payload)
    return can.Message(arbitration_id=arbitration_id, is_extended_id=extended,
                       is_remote_frame=remote, dlc=dlc, data=data, timestamp=timestamp)


class SlcanServer(CanTcpServer):
    """An slcan adapter and its bus on TCP (module docstring); :attr:`url` is the channel
    python-can's slcan interface opens."""

    TERMINATOR = b"\r"
    MAX_LINE = 64

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    def _encode(self, message: can.Message, timestamp: float) -> bytes:
        return encode_frame(message)

    def _line(self, client: TcpClient, raw: bytes, received: float) -> None:
        try:
            line = raw.decode("ascii").lstrip("\n")
        except UnicodeDecodeError:
            self._malformed(client, _ERROR)
            return
        if line[:1] in ("t", "T", "r", "R"):
            if not client.may_send:
                client.send(_ERROR)
                return
            try:
                message = decode_frame(line, received)
            except SlcanError:
                self._malformed(client, _ERROR)
                return
            self._from_client(client, message)
        elif line == "":
            client.send(_OK)
        elif line in ("O", "L", "C"):
            self._set_on_bus(client, on_bus=line != "C", may_send=line == "O")
            client.send(_OK)
        elif line in _BITRATE_COMMANDS or (line[:1] == "s" and len(line) == 5
                                           and set(line[1:]) <= _HEX):
            client.send(_ERROR if client.on_bus else _OK)   # set while the channel is closed
        elif line in _REPLIES:
            client.send(_REPLIES[line])
        elif line == "Z0":
            client.send(_OK)
        else:
            self._malformed(client, _ERROR)
