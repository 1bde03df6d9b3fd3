"""link_relay: the network between the lab's computers, as an Ethernet relay of our own.

``tc netem`` is not available on the project's machines (``Error: Specified qdisc kind is
unknown.``, no iptables/nft either), so the link conditions of a multi-computer test (issue
15: added delay, jitter, loss, a cut link) are made here, in user space: the middle network
namespace of :mod:`reathm_bringup.lab_hosts` holds the switch-side end of every host's veth,
and instead of a kernel bridge this relay reads each of them through an AF_PACKET raw socket
and forwards every frame by its destination MAC address (learnt from source addresses;
broadcast, multicast and unknown destinations flooded to every other link), as a switch does.

Each host's link has a :class:`LinkPolicy`, applied to the frames that host SENDS (the egress
of its interface, where netem on that computer would act), so "10 ms on the numerical host's
link" delays w_I once on its way to the control host, as a slow network card there would:

- ``delay`` (s) added to every frame, and ``jitter`` (s): a seeded uniform draw in
  [-jitter, +jitter] on top (never below zero), frames of one link kept in their order (a
  frame is never sent before the one the host sent before it, as on a wire);
- ``loss``: a seeded Bernoulli draw per frame (a frame flooded to several links is one frame
  on the sender's wire: lost for all or none);
- a cut: :meth:`RelayCore.cut` takes a link down for a window [start, end): a frame the host
  sends is dropped when the window overlaps the time it spends in the host's egress (from
  its arrival to its due time: it was still queued when the link went down, as a qdisc is
  flushed when the carrier goes), and a frame for the host is dropped when its due time
  falls in the window (the link was down when it would have crossed it).

Memory is bounded: at most ``limit`` frames are held per sending link (netem's ``limit``;
more are dropped and counted as ``overflow``), at most :data:`MAX_ADDRESSES` MAC addresses
learnt (beyond them unknown destinations are flooded), at most :data:`LATENCY_SAMPLES`
latency samples kept (count and maximum over all frames).

:class:`RelayCore` is the policy and the forwarding, free of sockets and of any clock of its
own (the caller passes ``now``, so the tests drive it with a fake clock); :func:`run_relay`
is the thin socket loop: select(2) over the raw sockets and a control stream (JSON lines: ``{"cut":
"numerical", "seconds": 2.0}``), sending each held frame when it is due, never before. A
frame's arrival is the kernel's receive timestamp (SO_TIMESTAMPNS), not the moment the loop
got round to reading it, so the delay is counted from when the frame reached the relay and
the loop's own wait is part of what it measures: its added latency per frame is the time the
write returned minus the due time its policy gave it (arrival + delay; ``relay_latency`` of
:meth:`RelayCore.stats`). Errors of the sockets are counted per link, never silent.

Run: ``python -m reathm_bringup.link_relay --link numerical=IFNAME ... --policy
numerical:delay=0.010 --stats FILE`` inside the namespace that holds the interfaces.
"""
from __future__ import annotations

import argparse
import array
import heapq
import json
import math
import os
import random
import select
import signal
import socket
import struct
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import IO

import numpy as np

__all__ = ["LinkPolicy", "LinkCounters", "RelayCore", "parse_policy", "run_relay", "main",
           "DEFAULT_LIMIT", "MAX_ADDRESSES", "LATENCY_SAMPLES"]

#: Frames held at most per sending link (netem's default limit is 1000; a 200 Hz graph's
#: few thousand frames a second under a 1 s delay stay below this).
DEFAULT_LIMIT = 10_000
#: MAC addresses learnt at most (a switch's table is bounded too).
MAX_ADDRESSES = 1024
#: Latency samples kept for the median and p99 (8 MB); count and maximum cover every frame.
LATENCY_SAMPLES = 1_000_000
#: Frames read from one link per wake-up before the others are served and due frames sent.
READ_BATCH = 64
#: SO_TIMESTAMPNS / SCM_TIMESTAMPNS (asm-generic/socket.h; Python does not name them).
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@ll")
#: Largest frame read (a veth's MTU is 1500; headroom for a jumbo frame).
MAX_FRAME = 65536
#: AF_PACKET packet type of a frame this host sent itself (linux/if_packet.h).
PACKET_OUTGOING = 4
#: ETH_P_ALL: every protocol.
ETH_P_ALL = 0x0003


@dataclass(frozen=True)
class LinkPolicy:
    """The condition of one host's link, on the frames the host sends (module docstring)."""

    delay: float = 0.0      # s, added to every frame
    jitter: float = 0.0     # s, half-width of the uniform draw added to the delay
    loss: float = 0.0       # probability that a frame is lost

    def __post_init__(self) -> None:
        for name in ("delay", "jitter"):
            value = getattr(self, name)
            if not math.isfinite(value) or not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be within [0, 1] s, got {value}")
        if not math.isfinite(self.loss) or not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss must be a probability within [0, 1], got {self.loss}")

    @property
    def ideal(self) -> bool:
        return self.delay == 0.0 and self.jitter == 0.0 and self.loss == 0.0

    def describe(self) -> str:
        parts = []
        if self.delay:
            parts.append(f"delay {self.delay * 1e3:g} ms")
        if self.jitter:
            parts.append(f"jitter +-{self.jitter * 1e3:g} ms")
        if self.loss:
            parts.append(f"loss {self.loss * 100:g} %")
        return ", ".join(parts) or "none"


def parse_policy(text: str) -> tuple[str, LinkPolicy]:
    """``link:key=value,...`` (keys delay, jitter in s, loss a probability) -> (link, policy).
    """
    link, _, settings = text.partition(":")
    if not link or not settings:
        raise ValueError(f"a policy is LINK:key=value[,key=value], got {text!r}")
    values: dict[str, float] = {}
    for item in settings.split(","):
        key, _, value = item.partition("=")
        if key not in ("delay", "jitter", "loss") or not value:
            raise ValueError(f"unknown or empty policy setting {item!r} (delay, jitter, loss)")
        values[key] = float(value)
    return link, LinkPolicy(**values)


@dataclass
class LinkCounters:
    """What one host's link did with the frames it sent and the frames sent to it."""

    sent_by_host: int = 0         # frames the host sent (read from its link)
    lost: int = 0                 # of those, dropped by the loss draw
    cut_dropped_from: int = 0     # of those, dropped because its link was cut
    overflow: int = 0             # of those, dropped because ``limit`` frames were held
    delayed: int = 0              # of those, given a delay above zero by the policy
    delivered_to_host: int = 0    # frames written onto its link
    cut_dropped_to: int = 0       # frames for it dropped because a link was cut
    send_dropped: int = 0         # frames for it its full socket queue refused
    send_errors: int = 0          # frames for it whose write failed otherwise
    receive_errors: int = 0       # reads of its link that failed (other than "no frame")


@dataclass
class _Link:
    name: str
    policy: LinkPolicy
    rng: random.Random
    counters: LinkCounters = field(default_factory=LinkCounters)
    last_due: float = -math.inf
    held: int = 0                 # its frames held now (one per destination)
    cuts: list[tuple[float, float]] = field(default_factory=list)

    def cut_at(self, now: float) -> bool:
        return any(start <= now < end for start, end in self.cuts)

    def cut_during(self, first: float, last: float) -> bool:
        """Down at any moment of [first, last]."""
        return any(start <= last and first < end for start, end in self.cuts)


def _is_group(mac: bytes) -> bool:
    """Broadcast or multicast destination: the I/G bit of the first octet."""
    return bool(mac[0] & 1)


class RelayCore:
    """Forwarding by MAC address with a :class:`LinkPolicy` per link, on a caller's clock.

    ``receive(link, frame, now)`` takes a frame that arrived from a host's link at ``now``;
    ``pop_due(now)`` returns the (link, frame, due) triples to write out now, in the order
    they became due; ``next_due()`` is when the next one does; ``record_delivery`` and
    ``record_send_failure`` count what the writes did. Seeds: link ``i`` (in the order
    given) draws from ``random.Random(seed * 1000 + i)``, so a run is reproducible frame by
    frame. ``limit``: frames held at most per sending link (module docstring)."""

    def __init__(self, links: Sequence[str], policies: Mapping[str, LinkPolicy] | None = None,
                 seed: int = 0, limit: int = DEFAULT_LIMIT):
        if limit < 1:
            raise ValueError(f"limit must be at least one frame, got {limit}")
        if len(set(links)) != len(links) or len(links) < 2:
            raise ValueError(f"a relay joins two or more distinct links, got {list(links)}")
        policies = dict(policies or {})
        unknown = set(policies) - set(links)
        if unknown:
            raise ValueError(f"policies for unknown links {sorted(unknown)}; links {list(links)}")
        self._links = {name: _Link(name, policies.get(name, LinkPolicy()),
                                   random.Random(seed * 1000 + index))
                       for index, name in enumerate(links)}
        self.limit = int(limit)
        self._table: dict[bytes, str] = {}          # MAC -> link it was last seen on
        # (due, sequence, destination, origin, arrival, frame): a heap on due, then sequence.
        self._held: list[tuple[float, int, str, str, float, bytes]] = []
        self._sequence = 0
        self._latency = array.array("d")             # s, the relay's own, per frame written
        self._latency_count = 0
        self._latency_max = -math.inf
        self.malformed = 0

    @property
    def links(self) -> tuple[str, ...]:
        return tuple(self._links)

    def policy(self, link: str) -> LinkPolicy:
        return self._links[link].policy

    def set_policy(self, link: str, policy: LinkPolicy) -> None:
        self._links[link].policy = policy

    def cut(self, link: str, start: float, end: float) -> None:
        """Take ``link`` down over [start, end) (the relay's clock; module docstring: what it
        sends and what is held of it then is dropped, and what would reach it then)."""
        if link not in self._links:
            raise KeyError(f"no link {link!r}; links {list(self._links)}")
        if not end > start:
            raise ValueError(f"a cut ends after it starts, got [{start}, {end})")
        self._links[link].cuts.append((float(start), float(end)))

    def destinations(self, link: str, frame: bytes) -> tuple[str, ...]:
        """The links a frame from ``link`` goes to (learning its source address)."""
        destination, source = frame[0:6], frame[6:12]
        if not _is_group(source) and (source in self._table
                                      or len(self._table) < MAX_ADDRESSES):
            self._table[source] = link
        if not _is_group(destination):
            known = self._table.get(destination)
            if known is not None:
                return () if known == link else (known,)
        return tuple(name for name in self._links if name != link)

    def receive(self, link: str, frame: bytes, now: float) -> None:
        """A frame the host on ``link`` sent, arrived at ``now``."""
        if len(frame) < 14:
            self.malformed += 1
            return
        source = self._links[link]
        source.counters.sent_by_host += 1
        if source.cut_at(now):
            source.counters.cut_dropped_from += 1
            return
        policy = source.policy
        if policy.loss and source.rng.random() < policy.loss:
            source.counters.lost += 1
            return
        delay = policy.delay
        if policy.jitter:
            delay = max(0.0, delay + source.rng.uniform(-policy.jitter, policy.jitter))
        destinations = self.destinations(link, frame)
        if source.held + len(destinations) > self.limit:
            source.counters.overflow += 1
            return
        due = max(now + delay, source.last_due)      # in the order the host sent them
        source.last_due = due
        if delay > 0.0:
            source.counters.delayed += 1
        for destination in destinations:
            self._sequence += 1
            source.held += 1
            heapq.heappush(self._held, (due, self._sequence, destination, link, now, frame))

    def next_due(self) -> float | None:
        return self._held[0][0] if self._held else None

    def pop_due(self, now: float) -> list[tuple[str, bytes, float]]:
        """The frames due by ``now``, to write onto their links now, as (link, frame, due:
        the send time its policy gave it, arrival + delay, no earlier than the frame the host
        sent before it); a frame whose sender's link was cut while it was held, or whose
        destination's link is cut at its due time, is dropped instead (module docstring)."""
        out = []
        while self._held and self._held[0][0] <= now:
            due, _, destination, origin, arrival, frame = heapq.heappop(self._held)
            source, target = self._links[origin], self._links[destination]
            source.held -= 1
            if source.cut_during(arrival, due) or target.cut_at(due):
                target.counters.cut_dropped_to += 1
                continue
            out.append((destination, frame, due))
        return out

    def record_delivery(self, link: str, added: float) -> None:
        """A frame written onto ``link``, ``added`` s after its due time (the relay's own
        latency; the socket loop measures it)."""
        self._links[link].counters.delivered_to_host += 1
        self._latency_count += 1
        self._latency_max = max(self._latency_max, added)
        if len(self._latency) < LATENCY_SAMPLES:
            self._latency.append(added)

    def record_send_failure(self, link: str, queue_full: bool) -> None:
        """A frame for ``link`` its socket refused: a full queue (lost, as a full transmit
        ring loses it) or another error (e.g. the interface went away at tear-down)."""
        counters = self._links[link].counters
        if queue_full:
            counters.send_dropped += 1
        else:
            counters.send_errors += 1

    def record_receive_error(self, link: str) -> None:
        self._links[link].counters.receive_errors += 1

    @property
    def held(self) -> int:
        return len(self._held)

    def stats(self) -> dict:
        """Per link its policy and counters, and the relay's own added latency (ms)."""
        latency = np.frombuffer(self._latency, dtype=float) * 1e3
        own = ({"count": self._latency_count, "sampled": int(latency.size),
                "median_ms": float(np.median(latency)),
                "p99_ms": float(np.percentile(latency, 99)),
                "max_ms": self._latency_max * 1e3}
               if latency.size else {"count": 0})
        return {"links": {name: {"policy": asdict(link.policy),
                                 "policy_text": link.policy.describe(),
                                 "cuts": [list(window) for window in link.cuts],
                                 **asdict(link.counters)}
                          for name, link in self._links.items()},
                "relay_latency": own, "malformed_frames": self.malformed,
                "addresses_learnt": len(self._table), "limit": self.limit}


# ----------------------------------------------------------------------------- socket loop

def _open_link(interface: str) -> socket.socket:
    raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
    raw.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    raw.bind((interface, 0))
    raw.setblocking(False)
    return raw


def _arrival(ancillary, now: float, wall: float) -> float:
    """A frame's arrival on the loop's clock: ``now`` (read with the wall clock ``wall``)
    less the time it waited in the socket since the kernel's receive timestamp (wall clock,
    SO_TIMESTAMPNS; a frame that came in after ``now``, while its batch was read, has a
    little less than nothing); ``now`` itself where no plausible timestamp came (none, or
    more than 1 s off, e.g. a wall clock step)."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            seconds, nanoseconds = _TIMESPEC.unpack_from(data)
            waited = wall - (seconds + nanoseconds * 1e-9)
            if -1.0 <= waited <= 1.0:
                return now - waited
    return now


def _emit(stream: IO[str], event: Mapping) -> None:
    stream.write(json.dumps(event) + "\n")
    stream.flush()


class _Control:
    """The relay's control commands, JSON lines on a stream (stdin): ``{"cut": LINK,
    "seconds": S}`` takes LINK down for S s from now; ``{"stats": true}`` prints the
    counters. Each answer is a JSON line on ``events`` (stdout), times in wall-clock
    seconds (the clock of the ROS stamps) and the relay's monotonic clock; a malformed
    command is answered ``{"event": "error", ...}`` and changes nothing."""

    def __init__(self, core: RelayCore, events: IO[str]):
        self.core, self.events, self._buffer = core, events, b""

    def feed(self, data: bytes, now: float) -> None:
        self._buffer += data
        while b"\n" in self._buffer:
            line, self._buffer = self._buffer.split(b"\n", 1)
            if line.strip():
                self.command(line, now)

    def command(self, line: bytes, now: float) -> None:
        try:
            request = json.loads(line)
            if not isinstance(request, dict):
                raise ValueError(f"a command is a JSON object, got {request!r}")
            if "cut" in request:
                seconds = float(request["seconds"])
                if not math.isfinite(seconds) or seconds <= 0.0:
                    raise ValueError(f"a cut lasts a finite time > 0 s, got {seconds}")
                self.core.cut(request["cut"], now, now + seconds)
                wall = time.time()
                _emit(self.events, {"event": "cut", "link": request["cut"],
                                    "start_wall": wall, "end_wall": wall + seconds,
                                    "start_monotonic": now, "end_monotonic": now + seconds})
            elif request.get("stats"):
                _emit(self.events, {"event": "stats", **self.core.stats()})
            else:
                raise ValueError(f"unknown command {request}")
        except (ValueError, KeyError, TypeError) as error:
            _emit(self.events, {"event": "error", "error": str(error)})


def _read_link(core: RelayCore, link: str, raw: socket.socket, view: memoryview,
               clock) -> None:
    """Read up to :data:`READ_BATCH` frames the host on ``link`` sent into ``core``, each
    at its kernel receive time on ``clock`` (one clock offset for the batch, so that their
    order is the kernel's)."""
    now = clock()
    wall = time.time()
    for _ in range(READ_BATCH):
        try:
            size, ancillary, _, address = raw.recvmsg_into([view], socket.CMSG_SPACE(16))
        except BlockingIOError:
            return
        except OSError:               # e.g. ENETDOWN while the namespaces are torn down
            core.record_receive_error(link)
            return
        if address[2] == PACKET_OUTGOING:   # what the relay itself wrote
            continue
        core.receive(link, bytes(view[:size]), _arrival(ancillary, now, wall))


def run_relay(core: RelayCore, interfaces: Mapping[str, str], control: IO[bytes] | None,
              events: IO[str], should_stop, clock=time.monotonic) -> None:
    """Forward frames between ``interfaces`` (link name -> interface) through ``core`` until
    ``should_stop()``; ``control`` (a binary stream, may be None) carries the commands of
    :class:`_Control`. Announces ``{"event": "ready"}`` on ``events`` once the sockets are
    bound (the harness waits for it before starting the hosts' graph). The wait for frames
    is select(2), whose timeout has microseconds (epoll's has whole milliseconds): it ends at
    the next frame's due time, or at once when a frame comes in, so no frame is written
    before its due time and none waits behind another's."""
    sockets = {link: _open_link(name) for link, name in interfaces.items()}
    by_fd = {raw.fileno(): (link, raw) for link, raw in sockets.items()}
    commands = _Control(core, events)
    control_fd = None
    if control is not None:
        control_fd = control.fileno()
        os.set_blocking(control_fd, False)
    view = memoryview(bytearray(MAX_FRAME))
    _emit(events, {"event": "ready", "links": dict(interfaces), "pid": os.getpid()})
    try:
        while not should_stop():
            due = core.next_due()
            timeout = 0.2 if due is None else min(0.2, max(0.0, due - clock()))
            watched = [*by_fd, *([] if control_fd is None else [control_fd])]
            ready, _, _ = select.select(watched, [], [], timeout)
            for fd in ready:
                if fd == control_fd:
                    try:
                        data = os.read(control_fd, 4096)
                    except BlockingIOError:
                        continue
                    if data:
                        commands.feed(data, clock())
                    else:                       # closed by the harness (or /dev/null)
                        control_fd = None
                    continue
                link, raw = by_fd[fd]
                _read_link(core, link, raw, view, clock)
            _send_due(core, sockets, clock)
    finally:
        for raw in sockets.values():
            raw.close()


def _send_due(core: RelayCore, sockets: Mapping[str, socket.socket], clock) -> None:
    """Write every held frame that is due; count each write and measure the relay's own
    latency on it (written minus due)."""
    for link, frame, due in core.pop_due(clock()):
        try:
            sockets[link].send(frame)
        except BlockingIOError:
            core.record_send_failure(link, queue_full=True)
        except OSError:
            core.record_send_failure(link, queue_full=False)
        else:
            core.record_delivery(link, clock() - due)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="link_relay", description=__doc__.splitlines()[0])
    parser.add_argument("--link", action="append", required=True, metavar="NAME=INTERFACE",
                        help="a host's link and the interface of its switch side (repeat)")
    parser.add_argument("--policy", action="append", default=[], metavar="NAME:k=v,...",
                        help="delay=s, jitter=s, loss=probability for a link's sent frames")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--limit", type=int, default=DEFAULT_LIMIT,
                        help="frames held at most per sending link (more are dropped)")
    parser.add_argument("--stats", help="write the final counters (JSON) here on exit")
    parser.add_argument("--realtime-priority", type=int, default=0,
                        help="SCHED_FIFO priority of the relay (0: normal)")
    args = parser.parse_args(argv)
    interfaces: dict[str, str] = {}
    try:
        for item in args.link:
            name, _, interface = item.partition("=")
            if not name or not interface or name in interfaces:
                raise ValueError(f"--link NAME=INTERFACE, a name once each, got {item!r}")
            interfaces[name] = interface
        policies: dict[str, LinkPolicy] = {}
        for text in args.policy:
            link, policy = parse_policy(text)
            if link in policies:
                raise ValueError(f"one --policy per link, {link!r} has two")
            policies[link] = policy
        core = RelayCore(list(interfaces), policies, args.seed, args.limit)
    except ValueError as error:
        print(f"link_relay: {error}", file=sys.stderr)
        return 2
    if args.realtime_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
        except OSError as error:
            print(f"link_relay: real-time priority not granted ({error})", file=sys.stderr)
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    signal.signal(signal.SIGINT, lambda *_: stopping.append(True))
    try:
        run_relay(core, interfaces, sys.stdin.buffer, sys.stdout, lambda: bool(stopping))
    finally:
        if args.stats:
            with open(args.stats + ".tmp", "w", encoding="utf-8") as out:
                json.dump(core.stats(), out, indent=2)
            os.replace(args.stats + ".tmp", args.stats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
