"""The lab's computers as hosts of their own: one Linux network namespace per computer role.

A ReaTHM lab runs one computer per role (thesis 2.2: positioning, numerical, control, and in
rehearsal the simulator), each its own ``reathm-launch --role R``, over a real network. This
harness makes that on one machine (issue 15): a network namespace per role, each with one
interface ``lab0`` at an address of :data:`SUBNET` (198.18.15.0/24, of the benchmark range
RFC 2544 reserves, which exists only inside these namespaces), joined by a veth pair to a
switch in a middle namespace of the harness's own. Nothing connects the namespaces to the
machine's own: no traffic can reach its real interfaces.

The switch is either a kernel bridge (``switch="bridge"``: the plain network) or the
project's own Ethernet relay, :mod:`reathm_bringup.link_relay`, bound to the switch side of
every veth (``switch="relay"``: per-link delay, jitter, loss and cut, which ``tc netem`` would
make where the kernel has it; on the project's machines it has not).

DDS across the hosts (:meth:`LabHosts.host_environment`): discovery on the hosts' own subnet
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``: the namespace has no other interface) with every
other host listed in ``ROS_STATIC_PEERS`` (unicast discovery, should multicast be filtered;
rmw_fastrtps ignores static peers when the range is OFF, which in Jazzy switches discovery
off altogether), and ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: Fast DDS's default shared-memory
transport would otherwise carry the messages between processes of one machine through
/dev/shm, namespaces or not, and no packet would cross a veth. :meth:`LabHosts.counters`
reads the interfaces' packet counters (``/sys/class/net/lab0/statistics``) so a test proves
the traffic went over the links.

Two settings make the veths carry what a cable would: IPv6 off (no router solicitations or
duplicate address detection among the frames), and transmit checksum offload off on each
host's ``lab0`` (a veth leaves UDP checksums to the receiver's kernel, which a frame relayed
through a raw socket no longer gets: the receiver counted them as InCsumErrors).

Clean-up: every namespace carries a per-run prefix ``rlh<pid:06x><n:x>`` (:data:`PREFIX`),
the veths and the bridge live inside them, so deleting the namespaces removes everything.
:class:`LabHosts` is a context manager; while hosts exist, SIGTERM and SIGHUP (whose default
would end the process without any clean-up) raise KeyboardInterrupt as Ctrl-C does, so the
context removes them in every case but SIGKILL; a finalizer (atexit) removes what an
exception left, and :func:`sweep_stale` removes namespaces of this prefix whose creating
process is gone (a SIGKILL), with every process still inside them.
:func:`unavailable_reason` says why network namespaces cannot be made here (not root, no
``ip``, a kernel that refuses), for tests to skip with that reason.
"""
from __future__ import annotations

import ctypes
import fcntl
import functools
import itertools
import json
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

__all__ = ["HOST_ROLES", "ROLE_CODES", "SUBNET", "PREFIX", "HostSpec", "LabHosts",
           "unavailable_reason", "sweep_stale", "tx_checksum_off", "in_harness_namespace",
           "counter_difference", "LAB_INTERFACE"]

#: The lab's computer roles (thesis 2.2) in the order their hosts are numbered.
HOST_ROLES = ("simulator", "positioning", "numerical", "control")
#: A short code per role for interface names (15 characters at most in Linux).
ROLE_CODES = {"simulator": "sim", "positioning": "pos", "numerical": "num", "control": "ctl"}
#: The hosts' subnet: 198.18.0.0/15 is reserved for benchmarks (RFC 2544); it exists only
#: inside the namespaces. Host n of HOST_ROLES has address .(11 + n).
SUBNET = "198.18.15.0/24"
_ADDRESS_BASE = "198.18.15."
_FIRST_HOST = 11
#: Every host's one interface.
LAB_INTERFACE = "lab0"
#: The start of every name this harness gives: rlh, the creating process's pid (6 hex
#: digits), a sequence digit; namespaces are <prefix>-<role>, <prefix>-switch.
PREFIX = "rlh"
_NAME = re.compile(PREFIX + r"([0-9a-f]{6})([0-9a-f])-[a-z]+")
#: Where iproute2 keeps the named namespaces (bind mounts of their nsfs inodes).
_NETNS_DIR = "/run/netns"
_sequence = itertools.count()


@dataclass(frozen=True)
class HostSpec:
    role: str
    namespace: str          # the host's network namespace
    address: str            # of its lab0
    switch_port: str        # the switch-side end of its veth, in the switch namespace


def _run(*command: str, check: bool = True, input: str | None = None
         ) -> subprocess.CompletedProcess:
    completed = subprocess.run(list(command), capture_output=True, text=True, input=input)
    if check and completed.returncode != 0:
        raise OSError(f"{' '.join(command)} failed ({completed.returncode}): "
                      f"{(completed.stderr or completed.stdout).strip()}")
    return completed


@functools.lru_cache(maxsize=1)
def unavailable_reason() -> str | None:
    """Why this machine cannot host the lab's namespaces (None when it can): checked once
    per process by making a namespace with a veth pair and a bridge in it and removing it
    again."""
    if not sys.platform.startswith("linux"):
        return f"network namespaces are Linux only (this is {sys.platform})"
    if shutil.which("ip") is None:
        return "iproute2's ip is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_SYS_ADMIN, CAP_NET_ADMIN); running as uid " \
               f"{os.geteuid()}"
    probe = f"{PREFIX}{os.getpid() % 0x1000000:06x}{next(_sequence) % 16:x}-probe"
    try:
        _run("ip", "netns", "add", probe)
    except OSError as error:
        return f"the kernel or permissions refuse network namespaces: {error}"
    try:
        _run("ip", "-n", probe, "link", "add", "rlhpa", "type", "veth", "peer", "name", "rlhpb")
        _run("ip", "-n", probe, "link", "add", "rlhpbr", "type", "bridge")
    except OSError as error:
        return f"the kernel refuses veth pairs or bridges in a namespace: {error}"
    finally:
        _run("ip", "netns", "del", probe, check=False)
    return None


def _our_namespaces() -> list[str]:
    listed = _run("ip", "-j", "netns", "list", check=False).stdout.strip()
    names = [entry["name"] for entry in json.loads(listed)] if listed else []
    return [name for name in names if _NAME.fullmatch(name)]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_namespace(namespace: str) -> None:
    """End every process in the namespace (they are ours: the namespace is), then delete it
    (its veths and bridge go with it)."""
    pids = _run("ip", "netns", "pids", namespace, check=False).stdout.split()
    for sig in (signal.SIGTERM, signal.SIGKILL):
        alive = []
        for pid in map(int, pids):
            try:
                os.kill(pid, sig)
                alive.append(pid)
            except ProcessLookupError:
                pass        # it ended by itself: nothing left to stop
        if not alive:
            break
        deadline = time.monotonic() + 5.0
        while alive and time.monotonic() < deadline:
            alive = [pid for pid in alive if _alive(pid) and not _zombie(pid)]
            if alive:
                time.sleep(0.05)
        pids = [str(pid) for pid in alive]
    _run("ip", "netns", "del", namespace, check=False)


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return True


def sweep_stale() -> list[str]:
    """Remove the namespaces of this harness whose creating process has ended (a run that was
    killed before it could clean up); returns their names."""
    removed = []
    for name in _our_namespaces():
        pid = int(_NAME.fullmatch(name).group(1), 16)
        if pid != os.getpid() % 0x1000000 and not _alive(pid):
            _remove_namespace(name)
            removed.append(name)
    return removed


def _remove_all(namespaces: Sequence[str]) -> None:
    for namespace in namespaces:
        _remove_namespace(namespace)


#: SIOCETHTOOL and the legacy transmit-checksum commands (linux/sockios.h, ethtool.h).
_SIOCETHTOOL = 0x8946
_ETHTOOL_GTXCSUM, _ETHTOOL_STXCSUM = 0x16, 0x17


def _ethtool_value(interface: str, command: int, data: int = 0) -> int:
    value = ctypes.create_string_buffer(struct.pack("II", command, data), 8)
    request = struct.pack("16sP", interface.encode(), ctypes.addressof(value)).ljust(40, b"\0")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as handle:
        fcntl.ioctl(handle.fileno(), _SIOCETHTOOL, request)
    return struct.unpack("II", value.raw)[1]


def in_harness_namespace() -> bool:
    """Whether this process runs in a network namespace of the harness's own (one of
    /run/netns/rlh...: its namespace's inode is theirs), never the machine's."""
    try:
        own = os.stat("/proc/self/ns/net").st_ino
    except OSError:
        return False
    try:
        names = [name for name in os.listdir(_NETNS_DIR) if _NAME.fullmatch(name)]
    except OSError:
        return False
    for name in names:
        try:
            if os.stat(os.path.join(_NETNS_DIR, name)).st_ino == own:
                return True
        except OSError:
            continue
    return False


def tx_checksum_off(interface: str) -> bool:
    """Switch transmit checksum offload off on ``interface`` (this process's namespace), as
    ``ethtool -K IF tx off`` does (no ethtool here); True when it is off afterwards. Refused
    (PermissionError) outside a namespace of the harness's own: the machine's interfaces are
    never changed."""
    if not in_harness_namespace():
        raise PermissionError("tx_checksum_off runs only inside a lab host's namespace, "
                              "never on the machine's own interfaces")
    _ethtool_value(interface, _ETHTOOL_STXCSUM, 0)
    return _ethtool_value(interface, _ETHTOOL_GTXCSUM) == 0


def _interrupt(signum, _frame) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


class _TerminationAsInterrupt:
    """While held (counted: several LabHosts may exist), SIGTERM and SIGHUP left at their
    default raise KeyboardInterrupt in the main thread, so that the ``with`` blocks and
    ``finally`` clauses run and remove the hosts; the previous handlers come back after."""

    SIGNALS = (signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self._holders = 0
        self._previous: dict[int, object] = {}

    def acquire(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        if self._holders == 0:
            for sig in self.SIGNALS:
                if signal.getsignal(sig) is signal.SIG_DFL:
                    self._previous[sig] = signal.signal(sig, _interrupt)
        self._holders += 1

    def release(self) -> None:
        if threading.current_thread() is not threading.main_thread() or not self._holders:
            return
        self._holders -= 1
        if self._holders == 0:
            for sig, previous in self._previous.items():
                signal.signal(sig, previous)
            self._previous.clear()


_termination = _TerminationAsInterrupt()


class LabHosts:
    """The lab's computers as network namespaces (module docstring); a context manager.

    ``switch``: ``"bridge"`` (kernel bridge) or ``"relay"`` (the caller starts the relay on
    :meth:`relay_command`'s command line in :attr:`switch_namespace`)."""

    def __init__(self, roles: Sequence[str] = HOST_ROLES, switch: str = "bridge"):
        if switch not in ("bridge", "relay"):
            raise ValueError(f"switch is 'bridge' or 'relay', got {switch!r}")
        unknown = [role for role in roles if role not in ROLE_CODES]
        if unknown or len(set(roles)) != len(roles) or not roles:
            raise ValueError(f"roles must be distinct, of {HOST_ROLES}; got {list(roles)}")
        self.switch = switch
        self.prefix = f"{PREFIX}{os.getpid() % 0x1000000:06x}{next(_sequence) % 16:x}"
        self.switch_namespace = f"{self.prefix}-switch"
        self.hosts = {role: HostSpec(role, f"{self.prefix}-{role}",
                                     _ADDRESS_BASE + str(_FIRST_HOST + HOST_ROLES.index(role)),
                                     f"{self.prefix}{ROLE_CODES[role]}")
                      for role in roles}
        self._created: list[str] = []
        self._processes: list[subprocess.Popen] = []
        self._finalizer = weakref.finalize(self, _remove_all, self._created)
        self._guarded = False
        self.removed_stale: list[str] = []

    # -- life cycle
    def __enter__(self) -> LabHosts:
        self.create()
        return self

    def __exit__(self, *exc) -> None:
        self.remove()

    def create(self) -> None:
        """Make the namespaces, links and switch (a leftover of a killed run is swept first).
        On any failure everything made so far is removed before the error propagates."""
        _termination.acquire()
        self._guarded = True
        try:
            self.removed_stale = sweep_stale()
            self._create()
        except BaseException:
            self.remove()
            raise

    def _namespace(self, name: str) -> None:
        _run("ip", "netns", "add", name)
        self._created.append(name)
        self._sysctl(name, "net.ipv6.conf.all.disable_ipv6=1",
                     "net.ipv6.conf.default.disable_ipv6=1")
        _run("ip", "-n", name, "link", "set", "lo", "up")

    def _sysctl(self, namespace: str, *settings: str) -> None:
        _run("ip", "netns", "exec", namespace, "sysctl", "-q", "-w", *settings)

    def _create(self) -> None:
        switch = self.switch_namespace
        self._namespace(switch)
        for host in self.hosts.values():
            self._namespace(host.namespace)
            _run("ip", "-n", switch, "link", "add", host.switch_port, "type", "veth", "peer",
                 "name", LAB_INTERFACE, "netns", host.namespace)
            _run("ip", "-n", host.namespace, "addr", "add", f"{host.address}/24", "dev",
                 LAB_INTERFACE)
            self.exec_checked(host.role, [sys.executable, "-m", "reathm_bringup.lab_hosts",
                                          "tx-checksum-off", LAB_INTERFACE])
            _run("ip", "-n", host.namespace, "link", "set", LAB_INTERFACE, "up")
            # Multicast (SPDP discovery) goes out lab0: the namespace has no default route.
            _run("ip", "-n", host.namespace, "route", "add", "224.0.0.0/4", "dev",
                 LAB_INTERFACE)
        if self.switch == "bridge":
            bridge = f"{self.prefix}br"
            _run("ip", "-n", switch, "link", "add", bridge, "type", "bridge", "stp_state", "0",
                 "forward_delay", "0", "mcast_snooping", "0")
            for host in self.hosts.values():
                _run("ip", "-n", switch, "link", "set", host.switch_port, "master", bridge)
            _run("ip", "-n", switch, "link", "set", bridge, "up")
        for host in self.hosts.values():
            _run("ip", "-n", switch, "link", "set", host.switch_port, "up")
        self._await_links()

    def _await_links(self, timeout: float = 10.0) -> None:
        """Wait until every host's lab0 is up and, with the bridge, every bridge port
        forwards (a frame sent before was lost: seen as the first datagram of a new bridge
        going missing)."""
        deadline = time.monotonic() + timeout
        while True:
            pending = [role for role, host in self.hosts.items() if json.loads(_run(
                "ip", "-j", "-n", host.namespace, "link", "show", LAB_INTERFACE).stdout
            )[0].get("operstate") != "UP"]
            if self.switch == "bridge":
                ports = json.loads(_run("bridge", "-j", "-n", self.switch_namespace, "link",
                                        "show").stdout or "[]")
                pending += [port["ifname"] for port in ports
                            if port.get("state") != "forwarding"]
                if len(ports) < len(self.hosts):
                    pending.append("bridge ports")
            if not pending:
                return
            if time.monotonic() > deadline:
                raise OSError(f"links not up after {timeout} s: {pending}")
            time.sleep(0.02)

    def remove(self) -> None:
        """End every process started in the namespaces and delete them (idempotent)."""
        for process in self._processes:
            if process.poll() is None:
                process.terminate()
        for process in self._processes:
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self._processes.clear()
        _remove_all(list(reversed(self._created)))
        self._created.clear()
        if self._guarded:
            self._guarded = False
            _termination.release()

    # -- running things on the hosts
    def namespace_of(self, role: str) -> str:
        return self.switch_namespace if role == "switch" else self.hosts[role].namespace

    def wrap(self, role: str, command: Sequence[str]) -> list[str]:
        """``command`` run on host ``role`` (or ``"switch"``)."""
        return ["ip", "netns", "exec", self.namespace_of(role), *command]

    def exec_checked(self, role: str, command: Sequence[str]) -> str:
        return _run(*self.wrap(role, command)).stdout

    def popen(self, role: str, command: Sequence[str], environment: Mapping[str, str],
              log: IO[bytes] | None = None, **options) -> subprocess.Popen:
        """Start ``command`` on host ``role`` (ended by :meth:`remove` if still running)."""
        process = subprocess.Popen(self.wrap(role, command), env=dict(environment),
                                   stdout=log if log is not None else options.pop("stdout", None),
                                   stderr=subprocess.STDOUT if log is not None
                                   else options.pop("stderr", None),
                                   start_new_session=True, **options)
        self._processes.append(process)
        return process

    def host_environment(self, role: str, environ: Mapping[str, str], domain_id: int
                         ) -> dict[str, str]:
        """The environment of a host's processes: DDS on the hosts' subnet only, the other
        hosts as static peers, UDP only (module docstring), the run's own domain."""
        environment = {key: value for key, value in environ.items()
                       if key not in ("ROS_LOCALHOST_ONLY", "FASTRTPS_DEFAULT_PROFILES_FILE",
                                      "FASTDDS_DEFAULT_PROFILES_FILE", "ROS_DISCOVERY_SERVER")}
        environment["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        environment["ROS_STATIC_PEERS"] = ";".join(
            host.address for other, host in self.hosts.items() if other != role)
        environment["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
        environment["ROS_DOMAIN_ID"] = str(domain_id)
        return environment

    def relay_command(self, policies: Iterable[str] = (), seed: int = 1,
                      stats: Path | None = None, realtime_priority: int = 0) -> list[str]:
        """The relay's command line (run it with :meth:`popen` on ``"switch"``): one link
        per host, named by its role, on its switch-side port."""
        command = [sys.executable, "-m", "reathm_bringup.link_relay", "--seed", str(seed)]
        for host in self.hosts.values():
            command += ["--link", f"{host.role}={host.switch_port}"]
        for policy in policies:
            command += ["--policy", policy]
        if stats is not None:
            command += ["--stats", str(stats)]
        if realtime_priority:
            command += ["--realtime-priority", str(realtime_priority)]
        return command

    # -- evidence
    def interfaces(self, role: str) -> list[str]:
        """The interfaces of a host's namespace (lo and lab0 only, by construction)."""
        listed = json.loads(_run("ip", "-j", "-n", self.namespace_of(role), "link",
                                 "show").stdout)
        return sorted(entry["ifname"] for entry in listed)

    def counters(self) -> dict[str, dict[str, int]]:
        """Each host's lab0 packet and byte counters, read from /sys/class/net inside its
        namespace (``ip netns exec`` mounts the namespace's own /sys)."""
        fields = ("rx_packets", "tx_packets", "rx_bytes", "tx_bytes", "rx_dropped",
                  "tx_dropped")
        result = {}
        for role in self.hosts:
            paths = [f"/sys/class/net/{LAB_INTERFACE}/statistics/{name}" for name in fields]
            values = self.exec_checked(role, ["cat", *paths]).split()
            result[role] = {name: int(value) for name, value in zip(fields, values)}
        return result


def counter_difference(before: Mapping[str, Mapping[str, int]],
                       after: Mapping[str, Mapping[str, int]]) -> dict[str, dict[str, int]]:
    """after - before, per host and counter."""
    return {role: {key: after[role][key] - before[role].get(key, 0) for key in after[role]}
            for role in after}


def main(argv: Sequence[str] | None = None) -> int:
    """Helpers run inside a namespace: ``tx-checksum-off IFNAME``; ``sweep`` (leftovers of
    killed runs, from the root namespace)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["tx-checksum-off"] and len(args) == 2:
        if args[1] != LAB_INTERFACE:
            print(f"tx-checksum-off is for a host's {LAB_INTERFACE} only, not {args[1]}",
                  file=sys.stderr)
            return 2
        try:
            off = tx_checksum_off(args[1])
        except PermissionError as error:
            print(error, file=sys.stderr)
            return 2
        if not off:
            print(f"transmit checksum offload still on for {args[1]}", file=sys.stderr)
            return 1
        return 0
    if args == ["sweep"]:
        for name in sweep_stale():
            print(f"removed {name}")
        return 0
    print("usage: python -m reathm_bringup.lab_hosts tx-checksum-off IFNAME | sweep",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
