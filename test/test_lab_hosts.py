"""The lab's computers as network namespaces (reathm_bringup.lab_hosts) and the link relay's
socket loop between them (reathm_bringup.link_relay), with real namespaces, veths and UDP
(no DDS). The namespace tests are skipped with the reason where the kernel or permissions
refuse network namespaces; the reasons themselves and the refusal to touch the machine's own
interfaces are tested everywhere."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from reathm_bringup import lab_hosts
from reathm_bringup.lab_hosts import (
    LAB_INTERFACE, LabHosts, _our_namespaces, counter_difference, sweep_stale,
    tx_checksum_off, unavailable_reason,
)

REASON = unavailable_reason()
needs_namespaces = pytest.mark.skipif(REASON is not None, reason=f"lab hosts: {REASON}")

#: A UDP echo exchange run on a host: the client sends COUNT datagrams to the server one at a
#: time (each awaited, 1 s timeout for a lost one) and prints the round trips (JSON).
ECHO = r"""
import json, socket, sys, time
role, address, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
if role == "server":
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("0.0.0.0", 7777))
    print("listening", flush=True)
    while True:
        data, peer = s.recvfrom(2048)
        s.sendto(data, peer)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(1.0)
trips = []
for index in range(count):
    sent = time.monotonic()
    s.sendto(index.to_bytes(4, "big") * 50, (address, 7777))
    try:
        while int.from_bytes(s.recvfrom(2048)[0][:4], "big") != index:
            pass
        trips.append(time.monotonic() - sent)
    except socket.timeout:
        trips.append(None)
print(json.dumps(trips))
"""


def _echo(hosts: LabHosts, client: str, server: str, count: int) -> list:
    process = hosts.popen(server, [sys.executable, "-c", ECHO, "server", "-", "0"], {},
                          stdout=subprocess.PIPE)
    assert process.stdout.readline().strip() == b"listening"
    out = subprocess.run(hosts.wrap(client, [sys.executable, "-c", ECHO, "client",
                                             hosts.hosts[server].address, str(count)]),
                         capture_output=True, text=True, timeout=120, check=True)
    process.terminate()
    process.wait(10)
    return json.loads(out.stdout)


def _start_relay(hosts: LabHosts, policies, tmp_path):
    relay = hosts.popen("switch", hosts.relay_command(policies, 1, tmp_path / "stats.json"),
                        os.environ, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert json.loads(relay.stdout.readline())["event"] == "ready"
    return relay


def _stop_relay(relay, tmp_path) -> dict:
    relay.stdin.close()
    relay.terminate()
    relay.wait(10)
    return json.loads((tmp_path / "stats.json").read_text())


def test_without_root_the_reason_says_so(monkeypatch):
    monkeypatch.setattr(lab_hosts.shutil, "which", lambda name: "/usr/sbin/ip")
    monkeypatch.setattr(lab_hosts.os, "geteuid", lambda: 1000)
    reason = unavailable_reason.__wrapped__()
    assert reason is not None and "root" in reason and "1000" in reason


def test_a_kernel_that_refuses_namespaces_gives_its_reason(monkeypatch):
    def refuse(*command, **_):
        raise OSError(f"{' '.join(command)} failed (1): Operation not permitted")
    monkeypatch.setattr(lab_hosts.shutil, "which", lambda name: "/usr/sbin/ip")
    monkeypatch.setattr(lab_hosts.os, "geteuid", lambda: 0)
    monkeypatch.setattr(lab_hosts, "_run", refuse)
    reason = unavailable_reason.__wrapped__()
    assert reason is not None and "Operation not permitted" in reason


def test_the_machines_own_interfaces_are_never_changed():
    assert not lab_hosts.in_harness_namespace()
    with pytest.raises(PermissionError):
        tx_checksum_off("lo")
    assert lab_hosts.main(["tx-checksum-off", "eth0"]) == 2     # a host's lab0 only


@needs_namespaces
def test_hosts_are_namespaces_of_their_own_and_are_removed():
    with LabHosts(roles=("simulator", "numerical")) as hosts:
        names = set(_our_namespaces())
        assert {host.namespace for host in hosts.hosts.values()} | {hosts.switch_namespace} \
            <= names
        for role in hosts.hosts:   # lo and lab0 only: no way to the machine's interfaces
            assert hosts.interfaces(role) == [LAB_INTERFACE, "lo"]
            assert hosts.hosts[role].address.startswith("198.18.15.")
        routes = hosts.exec_checked("numerical", ["ip", "-j", "route", "show"])
        assert all(not route["dst"].startswith("default") for route in json.loads(routes))
        env = hosts.host_environment("numerical", {"ROS_LOCALHOST_ONLY": "1"}, 93)
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
        assert env["ROS_STATIC_PEERS"] == hosts.hosts["simulator"].address
        assert env["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4" and "ROS_LOCALHOST_ONLY" not in env
        created = {host.namespace for host in hosts.hosts.values()}
    assert not created & set(_our_namespaces())


@needs_namespaces
def test_a_failure_inside_the_context_still_removes_everything():
    with pytest.raises(RuntimeError), LabHosts(roles=("simulator", "control")) as hosts:
        created = {host.namespace for host in hosts.hosts.values()} | {hosts.switch_namespace}
        raise RuntimeError("the test failed")
    assert not created & set(_our_namespaces())


@needs_namespaces
def test_a_failure_while_creating_removes_what_was_made(monkeypatch):
    made = []

    def fail(self, timeout=10.0):
        made.extend(self._created)
        raise OSError("links not up (injected)")
    monkeypatch.setattr(LabHosts, "_await_links", fail)
    with pytest.raises(OSError, match="injected"):
        LabHosts(roles=("simulator", "control")).create()
    assert len(made) == 3 and not set(made) & set(_our_namespaces())


@needs_namespaces
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_removes_the_hosts(sig):
    # A harness process holding hosts, waiting on its stdin; the signal ends it, and its
    # namespaces are gone when it has ended (no sweep).
    code = ("import signal, sys; from reathm_bringup.lab_hosts import LabHosts\n"
            "signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal\n"
            "with LabHosts(roles=('simulator', 'control')) as h:\n"
            "    print(' '.join([h.switch_namespace, *(x.namespace for x in "
            "h.hosts.values())]), flush=True)\n"
            "    sys.stdin.read()\n")
    harness = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        made = harness.stdout.readline().decode().split()
        assert len(made) == 3 and set(made) <= set(_our_namespaces())
        harness.send_signal(sig)
        harness.wait(60)                 # stdin stays open: only the signal ends it
        errors = harness.stderr.read()
    finally:
        if harness.poll() is None:
            harness.kill()
            harness.wait()
            sweep_stale()
        harness.stdin.close()
    assert b"KeyboardInterrupt" in errors
    assert not set(made) & set(_our_namespaces())


@needs_namespaces
def test_leftovers_of_a_killed_run_are_swept():
    # A process that makes a namespace of the harness's prefix and dies without cleaning up.
    code = ("import os; from reathm_bringup.lab_hosts import LabHosts; "
            "h = LabHosts(roles=('simulator', 'control')); h.create(); "
            "print(h.switch_namespace, flush=True); os._exit(0)")
    left = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, timeout=60).stdout.split()[-1]
    assert left in _our_namespaces()
    assert left in sweep_stale()
    assert left not in _our_namespaces()


@needs_namespaces
def test_udp_crosses_the_kernel_bridge_and_the_counters_show_it():
    with LabHosts(roles=("simulator", "numerical")) as hosts:
        before = hosts.counters()
        trips = _echo(hosts, "simulator", "numerical", 50)
        moved = counter_difference(before, hosts.counters())
    assert all(trip is not None for trip in trips)
    assert moved["numerical"]["rx_packets"] >= 50 and moved["numerical"]["tx_packets"] >= 50
    assert moved["simulator"]["tx_packets"] >= 50


@needs_namespaces
def test_the_relay_delays_one_hosts_sent_frames(tmp_path):
    with LabHosts(roles=("simulator", "numerical", "control"), switch="relay") as hosts:
        relay = _start_relay(hosts, ["numerical:delay=0.010"], tmp_path)
        plain = _echo(hosts, "simulator", "control", 40)       # not through numerical
        delayed = _echo(hosts, "simulator", "numerical", 40)   # its answers delayed once
        stats = _stop_relay(relay, tmp_path)
    plain_ms = sorted(t * 1e3 for t in plain)[20]
    delayed_ms = sorted(t * 1e3 for t in delayed)[20]
    print(f"relay round trips (median): {plain_ms:.3f} ms plain, {delayed_ms:.3f} ms with "
          f"10 ms on the numerical host's link; relay's own latency "
          f"{stats['relay_latency']}")
    # The delay is a lower bound the relay keeps (it never writes a frame before its due
    # time); how much later a loaded machine delivers is no property of the relay, so no
    # assertion on speed: which frames were held is the relay's own account.
    assert all(trip is not None and trip >= 0.010 for trip in delayed)
    assert all(trip is not None for trip in plain)
    links = stats["links"]
    assert links["numerical"]["sent_by_host"] >= 40
    assert links["numerical"]["delayed"] == links["numerical"]["sent_by_host"]
    assert links["simulator"]["delayed"] == links["control"]["delayed"] == 0
    assert stats["relay_latency"]["count"] == sum(link["delivered_to_host"]
                                                  for link in links.values())


@needs_namespaces
def test_the_relay_loses_a_seeded_share_and_cuts_a_link(tmp_path):
    with LabHosts(roles=("simulator", "numerical"), switch="relay") as hosts:
        relay = _start_relay(hosts, ["numerical:loss=0.3"], tmp_path)
        trips = _echo(hosts, "simulator", "numerical", 100)
        relay.stdin.write(b'{"cut": "numerical", "seconds": 30}\n')
        relay.stdin.flush()
        event = json.loads(relay.stdout.readline())
        cut = _echo(hosts, "simulator", "numerical", 3)
        stats = _stop_relay(relay, tmp_path)
    lost = sum(trip is None for trip in trips)
    assert 15 <= lost <= 45                      # 30 % of the answers, seeded
    assert stats["links"]["numerical"]["lost"] >= lost
    assert event["event"] == "cut"
    assert event["end_wall"] - event["start_wall"] == pytest.approx(30.0)
    assert cut == [None, None, None]
    assert stats["links"]["numerical"]["cut_dropped_to"] >= 3
