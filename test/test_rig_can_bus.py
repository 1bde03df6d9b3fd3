"""The CAN bus between processes of the rig rehearsal (issue 12, item 3), ROS-free, on real TCP
sockets on loopback: python-can's own slcan interface (pyserial's socket:// URL) and socketcand
interface against the project's servers (reathm_sim.slcan_server, .socketcand_server); the
production CanopenBridge brought up over socketcand on the rig emulator's physics-backed drives
(reathm_sim.rig_emulator), forces from the simulated winch plants; a drive's CAN link cut ->
the fault latched and safe pretension; bad channel configuration fails naming the key;
malformed lines are counted and skipped. Every wait is on an event with a timeout."""
from __future__ import annotations

import contextlib
import socket
import threading
import time

import can
import numpy as np
import pytest

from conftest import REPO
from reathm_common.params import ParameterError, load_parameter_files
from reathm_common.rig import rig_from_params
from reathm_numerical.config import substructure_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params
from reathm_sim.experiment import experiment_plan_from_params
from reathm_sim.rig_emulator import RigEmulator, plant_without_servo_delay, \
    rig_endpoints_from_params
from reathm_sim.slcan_server import SlcanServer, decode_frame, SlcanError
from reathm_sim.socketcand_server import SocketcandServer, parse_send, SocketcandError
from reathm_winch_driver.canopen_bridge import CanopenBridge, bridge_config_from_params, open_bus

WAIT = 5.0
FILES = [REPO / "config/rigs/barge_configuration_2.yaml",
         REPO / "config/experiments/barge_surge_decay.yaml",
         REPO / "config/positioning/qtm_client.yaml",
         REPO / "config/can/barge_rig_rehearsal.yaml"]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Collector(can.Listener):
    def __init__(self):
        self.messages: list[can.Message] = []
        self.arrived = threading.Condition()

    def on_message_received(self, message: can.Message) -> None:
        with self.arrived:
            self.messages.append(message)
            self.arrived.notify_all()

    def wait_for(self, count: int) -> bool:
        with self.arrived:
            return self.arrived.wait_for(lambda: len(self.messages) >= count, WAIT)


@pytest.mark.parametrize("kind", ["slcan", "socketcand"])
def test_frames_cross_the_tcp_bus_both_ways_through_python_can(kind):
    server = (SlcanServer() if kind == "slcan" else SocketcandServer()).start()
    try:
        if kind == "slcan":
            client = can.Bus(interface="slcan", channel=server.url, bitrate=1_000_000,
                             sleep_after_open=0)
        else:
            client = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1",
                             port=server.port)
        heard_by_server, heard_by_client = Collector(), Collector()
        notifiers = [can.Notifier(server.bus, [heard_by_server], timeout=0.05),
                     can.Notifier(client, [heard_by_client], timeout=0.05)]
        try:
            sent = [can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
                    can.Message(arbitration_id=0x201, data=bytes(range(8)),
                                is_extended_id=False)]
            for message in sent:
                client.send(message)
            assert heard_by_server.wait_for(2)
            assert [(m.arbitration_id, bytes(m.data)) for m in heard_by_server.messages] == \
                [(0x080, b""), (0x201, bytes(range(8)))]
            assert server.wait_for(lambda: server.clients_on_bus == 1, WAIT)
            server.bus.send(can.Message(arbitration_id=0x181, data=b"\x01\x02\x03",
                                        is_extended_id=False))
            assert heard_by_client.wait_for(1)
            reply = heard_by_client.messages[0]
            assert (reply.arbitration_id, bytes(reply.data)) == (0x181, b"\x01\x02\x03")
        finally:
            for notifier in notifiers:
                notifier.stop()
            client.shutdown()
    finally:
        server.stop()


@pytest.mark.parametrize("line", ["t12", "t1234", "t123911", "t12G1AA", "tFFF2AA",
                                  "t12321", "T1FFFFFFFF0", "X", "r1231FF"])
def test_malformed_slcan_frames_are_refused(line):
    with pytest.raises(SlcanError):
        decode_frame(line, 0.0)


@pytest.mark.parametrize("words", [["123"], ["1234", "1"], ["123", "9"], ["123", "2", "11"],
                                   ["123", "1", "GG"], ["800", "0"], ["123", "1", "111"]])
def test_malformed_socketcand_sends_are_refused(words):
    with pytest.raises(SocketcandError):
        parse_send(words, 0.0)


@contextlib.contextmanager
def raw_client_in_raw_mode(server: SocketcandServer):
    """A bare TCP client of ``server`` through socketcand's handshake, in raw mode."""
    with socket.create_connection(("127.0.0.1", server.port)) as raw:
        raw.settimeout(WAIT)
        assert raw.recv(64) == b"< hi >"
        raw.sendall(b"< open can0 >")
        assert raw.recv(64) == b"< ok >"
        raw.sendall(b"< rawmode >")
        assert raw.recv(64) == b"< ok >"
        yield raw


def test_garbage_on_the_socket_is_counted_and_skipped_never_a_crash():
    with SocketcandServer() as server, raw_client_in_raw_mode(server) as raw:
        # a short frame, non-ASCII bytes, an over-long line, an unknown command
        raw.sendall(b"< send 123 2 11 >" + b"\xff\xfe>" + b"x" * 300 + b">< frobnicate >")
        raw.sendall(b"< echo >")
        replies = b""
        while not replies.endswith(b"< echo >"):
            replies += raw.recv(4096)
        assert replies.count(b"< error") == 3, replies     # the long line is dropped silently
        assert server.malformed_lines == 4
        raw.sendall(b"< send 123 1 AA >")
        heard = Collector()
        notifier = can.Notifier(server.bus, [heard], timeout=0.05)
        try:
            assert heard.wait_for(1)
            assert bytes(heard.messages[0].data) == b"\xaa"
        finally:
            notifier.stop()


class Answerer(can.Listener):
    """An emulated node: answers every SYNC with ``count`` frames, from the notifier's thread."""

    def __init__(self, bus: can.BusABC, count: int):
        self.bus, self.count = bus, count

    def on_message_received(self, message: can.Message) -> None:
        if message.arbitration_id == 0x080:
            for number in range(self.count):
                self.bus.send(can.Message(arbitration_id=0x181 + number, data=bytes([number]),
                                          is_extended_id=False))


def test_a_client_that_stops_reading_is_dropped_and_never_waited_for():
    """The bus writes to a client that does not read without blocking: once its buffers
    are full it is disconnected, and the others go on getting every frame."""
    with SocketcandServer() as server, raw_client_in_raw_mode(server) as stuck, \
            raw_client_in_raw_mode(server) as reading:
        for client in (stuck, reading):      # on the bus from its first message after rawmode
            client.sendall(b"< echo >")
            assert client.recv(64) == b"< echo >"
        assert server.wait_for(lambda: server.clients_on_bus == 2, WAIT)
        frames = [can.Message(arbitration_id=0x181 + k % 4, data=bytes(8),
                              is_extended_id=False) for k in range(64)]
        received = bytearray()
        arrived = threading.Condition()

        def drain() -> None:
            while True:
                try:
                    chunk = reading.recv(1 << 16)
                except OSError:
                    return
                if not chunk:
                    return
                with arrived:
                    received.extend(chunk)
                    arrived.notify_all()
        threading.Thread(target=drain, daemon=True).start()
        batches = 0
        # Far more than both of the stuck client's buffers can hold: each write returns at
        # once (a blocking one would hang here), and the stuck client is let go.
        while server.clients_on_bus == 2 and batches < 20_000:
            writer = threading.Thread(target=server.broadcast_frames, args=(frames,))
            writer.start()
            writer.join(WAIT)
            assert not writer.is_alive(), "a write to a client that does not read blocked"
            batches += 1
        assert server.wait_for(lambda: server.clients_on_bus == 1, WAIT), batches
        assert stuck.fileno() >= 0                  # it was the server that let go
        with arrived:
            before = received.count(b"< frame ")
        server.broadcast(can.Message(arbitration_id=0x77F, data=b"\x05",
                                     is_extended_id=False))
        with arrived:
            assert arrived.wait_for(lambda: received.count(b"< frame ") > before, WAIT)


@pytest.mark.parametrize("handed_over", [False, True], ids=["notifier", "attach_receiver"])
def test_the_answers_to_one_frame_go_out_in_one_write_and_in_order(handed_over):
    """The frames sent while the server's bus handles one received frame (a SYNC's TPDOs)
    reach the client in one segment, in the order sent, stamped just after that frame was on
    the bus (when real drives answer), not when they were computed; a frame sent from another
    thread (a heartbeat) goes out on its own at once, stamped then. The same whether a
    Notifier takes the frames from the bus or the bus hands them over in its reader thread
    (CanServerBus.attach_receiver, as the rig emulator's drives take them)."""
    with SocketcandServer() as server, raw_client_in_raw_mode(server) as raw:
        answerer = Answerer(server.bus, 8)
        if handed_over:
            server.bus.attach_receiver(answerer.on_message_received)
            notifier = None
        else:
            notifier = can.Notifier(server.bus, [answerer], timeout=0.05)
        try:
            before = time.time()
            raw.sendall(b"< send 080 0 >")
            segment = raw.recv(4096)
            frames = segment.split(b">")[:-1]
            assert len(frames) == 8, segment
            assert [frame.split()[2] for frame in frames] == \
                [f"{0x181 + number:03X}".encode() for number in range(8)]
            stamps = {float(frame.split()[3]) for frame in frames}
            assert len(stamps) == 1, stamps
            answered = stamps.pop() - server.bus.ANSWER_BUS_TIME      # the SYNC's reception
            assert before - 1e-6 <= answered <= time.time(), (before, answered)
            server.bus.send(can.Message(arbitration_id=0x701, data=b"\x05",
                                        is_extended_id=False))
            assert raw.recv(4096).startswith(b"< frame 701 ")
        finally:
            if notifier is not None:
                notifier.stop()


def test_a_receiver_that_fails_is_kept_and_no_frame_is_handed_over_after_it():
    """As a python-can Notifier stops on a listener's exception: the exception is kept in
    ``receiver_failure`` (the rig emulator reports it), what the receiver sent before it goes
    out, and no later frame reaches the receiver."""
    handed = []

    def receiver(message: can.Message) -> None:
        handed.append(message.arbitration_id)
        server.bus.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
        if message.arbitration_id == 0x080:
            raise RuntimeError("a drive failed")

    with SocketcandServer() as server, raw_client_in_raw_mode(server) as raw:
        server.bus.attach_receiver(receiver)
        # The reader takes the lines one after the other: once the tap sees 0x082, the
        # bus is done with 0x081.
        after_the_second = threading.Event()
        server.frame_taps.append(lambda message: message.arbitration_id == 0x082
                                 and after_the_second.set())
        raw.sendall(b"< send 080 0 >")
        assert raw.recv(4096).startswith(b"< frame 181 ")         # sent before the failure
        assert isinstance(server.bus.receiver_failure, RuntimeError)
        raw.sendall(b"< send 081 0 >< send 082 0 >")
        assert after_the_second.wait(WAIT)
        assert handed == [0x080]


def test_bridge_channel_configuration_fails_at_start_up_naming_the_key():
    base = dict(load_parameter_files([FILES[0], REPO / "config/can/winch_drives.yaml"]))
    config = bridge_config_from_params({**base, "can.interface": "slcan",
                                        "can.channel": "socket://127.0.0.1:29999"})
    assert config.channel == "socket://127.0.0.1:29999" and config.sleep_after_open == 0.0
    for channel in ("socket://127.0.0.1", "socket://:5", "socket://host:99999",
                    "socket://host:12/path", "tty0"):
        with pytest.raises(ParameterError, match="can.channel"):
            bridge_config_from_params({**base, "can.interface": "slcan", "can.channel": channel})
    with pytest.raises(ParameterError, match="can.bitrate"):
        bridge_config_from_params({**base, "can.interface": "slcan", "can.bitrate": 300_000,
                                   "can.channel": "/dev/ttyACM0"})
    with pytest.raises(ParameterError, match="can.channel"):
        bridge_config_from_params({**base, "can.channel": "socket://127.0.0.1:5"})
    with pytest.raises(ParameterError, match="can.socketcand.host"):
        bridge_config_from_params({**base, "can.interface": "socketcand"})
    with pytest.raises(ParameterError, match="can.socketcand.port"):
        bridge_config_from_params({**base, "can.interface": "socketcand",
                                   "can.socketcand.host": "127.0.0.1",
                                   "can.socketcand.port": 0})


def test_an_unreachable_adapter_fails_naming_the_key_after_the_connect_timeout():
    base = dict(load_parameter_files([FILES[0], REPO / "config/can/barge_rig_rehearsal.yaml"]))
    config = bridge_config_from_params({**base, "can.socketcand.port": free_port(),
                                        "can.connect_timeout": 0.3})
    with pytest.raises(can.CanInitializationError, match="can.socketcand.port"):
        open_bus(config)


@pytest.fixture
def rig_and_bridge():
    """The rig emulator's core on free loopback ports, and the production bridge core on it
    over socketcand, brought up."""
    params = dict(load_parameter_files(FILES))
    params.update({"qtm.port": free_port(), "can.socketcand.port": free_port()})
    rig = rig_from_params(params)
    config, servo_delay = plant_without_servo_delay(basin_config_from_params(params))
    bridge_config = bridge_config_from_params(params)
    endpoints = rig_endpoints_from_params(params, bridge_config.interface, bridge_config.channel,
                                          bridge_config.socketcand_host,
                                          bridge_config.socketcand_port)
    sim = BasinSimulation(config, rig, substructure_from_params(params))
    emulator = RigEmulator(sim, experiment_plan_from_params(params), rig, bridge_config,
                           config.mocap, endpoints, servo_delay=servo_delay).start()
    bus = open_bus(bridge_config)
    bridge = CanopenBridge(bus, bridge_config)
    try:
        bridge.start()
        yield emulator, bridge, rig
    finally:
        bridge.stop()
        bus.shutdown()
        emulator.stop()


def test_the_bridge_brings_up_the_emulated_drives_and_reads_the_physics(rig_and_bridge):
    emulator, bridge, rig = rig_and_bridge
    assert bridge.wait_until(lambda: all(np.isfinite(s.force) and s.stamp > 0
                                         for s in bridge.states().values()), WAIT)
    states = bridge.states()
    assert set(states) == set(rig.cable_names)
    true = emulator.physics.sim.cable_forces
    for index, name in enumerate(rig.cable_names):
        state = states[name]
        assert state.cia402_state == "OPERATION ENABLED"
        # the load cell reads the winch plant's tension (initial pretension 10 N, 0.02 N noise)
        assert state.force == pytest.approx(true[index], abs=0.15)
        plant = emulator.physics.sim.plants[index]
        assert state.shaft_angle == pytest.approx(plant.shaft_angle, abs=1e-4)
    # a command reaches the plant: the shaft follows after the drives' servo delay
    target = {name: states[name].shaft_angle + 0.01 for name in rig.cable_names}
    assert bridge.wait_until(lambda: bridge.command(target) or True, WAIT)
    plant = emulator.physics.sim.plants[0]

    def shaft_moved() -> bool:
        bridge.command(target)     # fresh every wait: the bridge's command timeout is 0.1 s
        return abs(plant.shaft_angle - target[rig.cable_names[0]]) < 1e-4
    assert bridge.wait_until(shaft_moved, WAIT)
    assert not bridge.status().latched_faults


def test_a_cut_drive_link_latches_a_fault_and_holds_safe_pretension(rig_and_bridge):
    emulator, bridge, rig = rig_and_bridge
    name = rig.cable_names[2]
    assert bridge.wait_until(lambda: bridge.states()[name].stamp > 0, WAIT)
    emulator.drives[name].cut_link()
    assert bridge.wait_until(lambda: bool(bridge.status().latched_faults), WAIT)
    status = bridge.status()
    assert any(name in fault or "node 3" in fault for fault in status.latched_faults), status
    assert not status.following_commands
    assert all(state.safe_pretension for state in bridge.states().values())
    # every other drive holds the safe pretension's force, within the rig's bounds
    forces = emulator.physics.sim.cable_forces
    assert np.all(forces >= rig.force_min) and np.all(forces <= rig.force_max)


def test_the_drives_report_the_physics_at_the_sync_instants_however_late_they_answer():
    """A drive samples at the SYNC (CiA 301 synchronous TPDO): the drum angle series the
    emulated drives report is the physics at the SYNC instants, with answers delayed by 0 to
    30 ms (the physics thread running ahead meanwhile), equal to a twin simulation advanced to
    each SYNC instant. Answered at the instant of answering instead, one 30 ms late answer put
    30 ms of drum motion into one SYNC interval (the rehearsal's feedback fault)."""
    from reathm_sim.experiment import ExperimentSequencer
    from reathm_sim.rig_emulator import RigPhysics
    from reathm_sim.sensors import Encoder

    params = dict(load_parameter_files(FILES))
    rig = rig_from_params(params)
    config, _ = plant_without_servo_delay(basin_config_from_params(params))
    plan = experiment_plan_from_params(params)
    sims = [BasinSimulation(config, rig, substructure_from_params(params)) for _ in range(2)]
    for sim in sims:
        sim.release()                      # the platform decays: the drums turn
    clock = [0.0]                          # the physics' monotonic clock, set by the test
    physics = RigPhysics(sims[0], ExperimentSequencer(plan, rig.cable_count),
                         clock=lambda: clock[0], encoder_counts=config.encoder_counts)
    twin, encoder = sims[1], Encoder(config.encoder_counts)
    delays = [0.0, 0.030, 0.0005, 0.012, 0.0, 0.025, 0.003, 0.0]   # s, answer after its SYNC
    reported, expected = [], []
    for k in range(200):
        sync = 0.2 + 0.005 * k + 0.0003 * (k % 3)        # a jittered 200 Hz SYNC
        clock[0] = max(clock[0], sync + delays[k % len(delays)])
        physics.advance(physics.now())     # the physics thread has run up to the answer
        _, drum, _ = physics.drive_io(0, None, sync)
        reported.append(drum)
        twin.advance_to(sync)
        expected.append(encoder.read(twin.plants[0].drum_angle))
    steps = np.abs(np.diff(reported))
    assert steps.max() > 0.0                            # the drum turns
    assert reported == pytest.approx(expected, abs=1e-12)


def test_frame_to_drive_latency_pairs_each_target_with_its_frame():
    """A QTM frame -> the pose it became -> the command its stamp went into -> the target a
    drive latched: the age is latch time minus frame time, per pairing; unmatched poses are
    counted; the median and p99 come to the histogram's resolution."""
    from reathm_sim.rig_emulator import FrameToDriveLatency
    scale = 1e-5
    latency = FrameToDriveLatency(scale)
    assert latency.summary_ms() is None
    rng = np.random.default_rng(7)
    ages = rng.uniform(0.010, 0.020, 400)
    for k, age in enumerate(ages):
        frame_time, x = 100.0 + 0.005 * k, 0.001 * k
        latency.frame_sent(frame_time, x, 0.25)
        latency.pose_published(frame_time + 0.001, x, 0.25)      # the client's stamp
        latency.command_published(1, frame_time + 0.001, 0.5 + k * 1e-3)
        latency.target_latched(1, frame_time + age, 0.5 + k * 1e-3)
    latency.pose_published(1.0, 9.9, 9.9)                          # no such frame
    summary = latency.summary_ms()
    assert summary["count"] == 400 and latency.unmatched_poses == 1
    assert summary["median_ms"] == pytest.approx(np.median(ages) * 1e3, abs=0.15)
    assert summary["p99_ms"] == pytest.approx(np.percentile(ages, 99) * 1e3, abs=0.15)
    latency.frame_sent(200.0, 5.0, 5.0)
    latency.pose_published(200.0, 5.0, 5.0)
    latency.command_published(2, 200.0, 1.0)
    latency.target_latched(2, 205.0, 1.0)                          # beyond the last bin
    assert latency.summary_ms()["count"] == 401
