"""The QTM client's ROS-free core (reathm_positioning): QTM's 6D parameters, its rotation
matrices, the platform pose from a 6D body, rejections, drop counting, the clock offset and
the screening of malformed packets. The client against the emulated QTM over TCP:
test_positioning_stream.py; the node over DDS: test_positioning_graph.py."""
from __future__ import annotations

import itertools
import math
import random
import struct

import numpy as np
import pytest

from reathm_common.known_keys import check_known_keys
from reathm_common.params import KeyRecorder, ParameterError, load_parameter_file
from reathm_common.rotations import quaternion_from_euler, rotation_matrix
from reathm_positioning.body_parameters import (
    BodyParameterError, UnknownBodyError, body_index, rigid_bodies,
)
from reathm_positioning.clock_offset import ClockOffsetEstimator
from reathm_positioning.config import ReconnectPolicy, qtm_settings_from_params
from reathm_positioning.packet_screen import MAX_PACKET_BYTES, PacketScreen
from reathm_positioning.platform_frame import (
    PlatformFrame, PlatformPose, Rejection, RigidTransform, SixDofSample,
)
from reathm_positioning.pose_stream import PoseStream
from reathm_positioning.qtm_link import MalformedFrame, ScreenedProtocol, six_dof_sample
from reathm_positioning.rotation import (
    is_rotation_matrix, matrix_from_qtm, qtm_from_matrix,
    quaternion_from_matrix,
)
from reathm_sim.qtm_emulator import BodyPose, WireFormat, six_d_parameters_xml

from conftest import REPO

#: A 6D settings reply as QTM 2023 sends it (protocol 1.25), abridged to two bodies.
QTM_6D_XML = b"""<?xml version="1.0" encoding="UTF-8"?>
<QTM_Parameters_Ver_1.25>
  <The_6D>
    <Body>
      <Name>wand</Name>
      <Enabled>true</Enabled>
      <Color R="255" G="0" B="0"/>
      <MaximumResidual>10</MaximumResidual>
      <MinimumMarkersInBody>3</MinimumMarkersInBody>
      <Points><Point X="0" Y="0" Z="0" Virtual="0" PhysicalId="0" Name="wand - 1"/></Points>
    </Body>
    <Body>
      <Name> barge </Name>
      <Enabled>true</Enabled>
      <Points><Point X="10" Y="0" Z="0" Virtual="0" PhysicalId="0" Name="barge - 1"/></Points>
    </Body>
    <Body><Name>spare</Name><Enabled>false</Enabled></Body>
    <Euler><First>X</First><Second>Y</Second><Third>Z</Third></Euler>
  </The_6D>
</QTM_Parameters_Ver_1.25>\0"""

WIRE = WireFormat("little")


def sample(frame_number=1, position_mm=(0.0, 0.0, 0.0), rotation=None, residual_mm=0.5,
           timestamp_us=None) -> SixDofSample:
    elements = qtm_from_matrix(np.eye(3) if rotation is None else rotation)
    return SixDofSample(frame_number, 5000 * frame_number if timestamp_us is None
                        else timestamp_us, tuple(position_mm), elements, residual_mm)


# --- QTM's 6D parameters --------------------------------------------------------------------

def test_the_bodies_come_in_frame_order_by_their_names():
    bodies = rigid_bodies(QTM_6D_XML)
    assert [(body.name, body.index, body.enabled) for body in bodies] == [
        ("wand", 0, True), ("barge", 1, True), ("spare", 2, False)]
    assert body_index(QTM_6D_XML, "barge") == 1
    assert body_index(QTM_6D_XML.decode().rstrip("\0"), "wand") == 0
    emulated = six_d_parameters_xml(["a & b", "platform"])
    assert [body.name for body in rigid_bodies(emulated)] == ["a & b", "platform"]
    assert body_index(emulated, "platform") == 1


def test_a_body_qtm_does_not_have_lists_the_bodies_it_has():
    with pytest.raises(UnknownBodyError) as error:
        body_index(QTM_6D_XML, "bargee")
    message = str(error.value)
    assert "'bargee' is not a rigid body of QTM" in message
    assert "QTM has: 'wand', 'barge', 'spare' (disabled)" in message
    assert "did you mean 'barge'?" in message
    assert [body.name for body in error.value.bodies] == ["wand", "barge", "spare"]
    with pytest.raises(UnknownBodyError, match="'spare' is disabled in QTM"):
        body_index(QTM_6D_XML, "spare")
    with pytest.raises(UnknownBodyError, match="QTM has: none"):
        body_index("<QTM_Parameters_Ver_1.25><The_6D/></QTM_Parameters_Ver_1.25>", "barge")


@pytest.mark.parametrize("xml, problem", [
    (b"<QTM_Parameters_Ver_1.25><The_3D/></QTM_Parameters_Ver_1.25>", "no 6D section"),
    (b"<QTM_Parameters_Ver_1.25><The_6D><Body>", "not valid XML"),
    (b'<!DOCTYPE x [<!ENTITY a "aaaa">]><The_6D/>', "DOCTYPE or ENTITY"),
])
def test_parameters_a_6d_client_cannot_use_are_named(xml, problem):
    with pytest.raises(BodyParameterError, match=problem):
        rigid_bodies(xml)


# --- rotations ------------------------------------------------------------------------------

def test_qtm_sends_the_rotation_column_by_column():
    # A body yawed +90 deg: its x axis is global y, its y axis global -x (rotation docstring).
    elements = (0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(matrix_from_qtm(elements), rotation_matrix(0, 0, math.pi / 2),
                               atol=1e-15)
    rotation = rotation_matrix(0.3, -0.2, 1.1)
    assert qtm_from_matrix(rotation)[:3] == tuple(rotation[:, 0])
    np.testing.assert_array_equal(matrix_from_qtm(qtm_from_matrix(rotation)), rotation)
    with pytest.raises(ValueError, match="9 elements"):
        matrix_from_qtm((1.0, 0.0, 0.0))


ANGLES = (-math.pi + 1e-9, -2.0, -math.pi / 2 + 1e-6, -0.4, 0.0, 0.7, math.pi / 2 - 1e-6, 3.0)


def test_rotation_matrix_to_quaternion_agrees_with_the_euler_quaternion():
    """Every branch of Shepperd's method (trace, or the largest diagonal element), against
    reathm_common.rotations (thesis eq. 2.1, REP-103), over a grid of zyx angles."""
    for roll, pitch, yaw in itertools.product(ANGLES, repeat=3):
        if abs(pitch) >= math.pi / 2:
            continue
        expected = np.array(quaternion_from_euler(roll, pitch, yaw))
        found = np.array(quaternion_from_matrix(rotation_matrix(roll, pitch, yaw)))
        assert found[3] >= 0.0 and abs(np.linalg.norm(found) - 1.0) < 1e-12
        sign = 1.0 if np.dot(found, expected) >= 0.0 else -1.0
        np.testing.assert_allclose(found, sign * expected, atol=1e-9,
                                   err_msg=f"roll {roll}, pitch {pitch}, yaw {yaw}")


def test_a_matrix_that_is_no_rotation_is_recognised():
    rotation = rotation_matrix(0.2, 0.1, -0.3)
    assert is_rotation_matrix(rotation)
    assert is_rotation_matrix(rotation.astype(np.float32))       # QTM's float32 rounding
    assert not is_rotation_matrix(1.01 * rotation)                # scaled
    assert not is_rotation_matrix(rotation @ np.diag([1.0, 1.0, -1.0]))   # reflected
    assert not is_rotation_matrix(np.full((3, 3), np.nan))


# --- from the body to the platform ----------------------------------------------------------

def test_millimetres_become_metres():
    pose = PlatformFrame().pose(sample(position_mm=(1000.0, -250.0, 12.5)))
    assert pose == ((1.0, -0.25, 0.0125), (0.0, 0.0, 0.0, 1.0))


def test_the_body_to_platform_and_global_to_basin_transforms_are_composed():
    body_rotation = rotation_matrix(0.0, 0.0, math.pi / 2)
    body_to_platform = RigidTransform.from_euler([0.1, 0.0, -0.05], [0.2, 0.0, 0.0])
    global_to_basin = RigidTransform.from_euler([-1.0, 2.0, 0.0], [0.0, 0.0, -math.pi / 2])
    frame = PlatformFrame(body_to_platform, global_to_basin)
    position, quaternion = frame.pose(sample(position_mm=(500.0, 0.0, 300.0),
                                             rotation=body_rotation))
    # By hand: O^b is 0.1 m along the body's x axis (global +y) and 0.05 m down from the
    # body's origin (0.5, 0, 0.3) in QTM's frame: (0.5, 0.1, 0.25); the basin frame is
    # QTM's yawed by -90 deg and shifted: (x, y) -> (y, -x) + (-1, 2).
    np.testing.assert_allclose(position, (0.1 - 1.0, -0.5 + 2.0, 0.25), atol=1e-12)
    expected = (global_to_basin.rotation @ body_rotation @ rotation_matrix(0.2, 0.0, 0.0))
    np.testing.assert_allclose(quaternion, quaternion_from_matrix(expected), atol=1e-12)
    np.testing.assert_allclose(quaternion, quaternion_from_euler(0.2, 0.0, 0.0), atol=1e-12)


def test_the_pose_vector_eta_is_in_the_thesis_convention():
    pose = PlatformPose(7, 1.0, (1.0, 2.0, 3.0), quaternion_from_euler(0.1, -0.2, 0.3))
    np.testing.assert_allclose(pose.eta, [1.0, 2.0, 3.0, 0.1, -0.2, 0.3], atol=1e-12)


@pytest.mark.parametrize("position, rotation, residual", [
    ((math.nan,) * 3, None, 0.5),
    ((1.0, 2.0, 3.0), np.full((3, 3), np.nan), 0.5),
    ((1.0, 2.0, 3.0), None, math.nan),
])
def test_a_lost_body_gives_no_pose(position, rotation, residual):
    result = PlatformFrame().pose(sample(position_mm=position, rotation=rotation,
                                         residual_mm=residual))
    assert isinstance(result, Rejection) and result.kind == "lost_body"


def test_a_residual_over_the_threshold_gives_no_pose():
    frame = PlatformFrame(max_residual=0.002)
    assert not isinstance(frame.pose(sample(residual_mm=2.0)), Rejection)     # at: taken
    result = frame.pose(sample(residual_mm=2.5))
    assert result == Rejection("residual", "residual 2.50 mm over 2.00 mm")
    assert not isinstance(frame.pose(sample(residual_mm=None)), Rejection)    # 6D: none
    bent = sample(rotation=np.diag([1.0, 1.0, 1.2]))
    assert frame.pose(bent).kind == "malformed"
    with pytest.raises(ValueError, match="max_residual"):
        PlatformFrame(max_residual=0.0)


# --- the stream: counts, drops, stamps ------------------------------------------------------

def stream(window=10.0, **frame) -> PoseStream:
    return PoseStream(PlatformFrame(**frame), window)


def test_dropped_frames_are_counted_from_the_frame_numbers():
    poses = stream()
    for number in (1, 2, 3, 7, 8, 10):
        assert isinstance(poses.process(sample(number), 0.0001 + 0.005 * number), PlatformPose)
    assert (poses.counts.frames, poses.counts.poses, poses.counts.dropped) == (6, 6, 4)
    poses.process(sample(5, timestamp_us=60_000), 0.07)   # back: QTM restarted
    assert poses.counts.frame_number_resets == 1 and poses.counts.dropped == 4
    poses.begin_connection(reconnect=True)                # frames missed while away: no drop
    poses.process(sample(400), 2.1)
    assert poses.counts.dropped == 4 and poses.counts.reconnects == 1


def test_each_rejection_is_counted_and_the_frames_still_count():
    poses = stream(max_residual=0.001)
    results = [poses.process(sample(1, position_mm=(math.nan,) * 3), 0.01),
               poses.process(sample(2, residual_mm=1.5), 0.02),
               poses.process(sample(3), 0.03)]
    poses.count_malformed("a truncated packet")
    assert [getattr(result, "kind", "pose") for result in results] == [
        "lost_body", "residual", "pose"]
    counts = poses.counts
    assert (counts.frames, counts.poses, counts.lost_body, counts.residual,
            counts.malformed) == (3, 1, 1, 1, 1)
    assert poses.last_problem == Rejection("malformed", "a truncated packet")


def test_the_stamp_is_the_frame_time_plus_the_lower_envelope_of_the_delay():
    rng = random.Random(12)
    offset, floor, period = 1.7e9, 0.0008, 0.005
    poses = stream(window=2.0)
    stamps = []
    for number in range(1, 1001):                              # 5 s at 200 Hz
        frame_time = number * period
        delay = floor + rng.expovariate(1 / 0.002)             # jitter above the floor
        if number % 97 == 0:
            delay += 0.05                                      # a stall now and then
        result = poses.process(sample(number, timestamp_us=round(frame_time * 1e6)),
                               offset + frame_time + delay)
        if isinstance(result, PlatformPose):
            stamps.append((frame_time, result.stamp))
    late = [stamp - (offset + frame_time) for frame_time, stamp in stamps[400:]]
    # Past the first window the stamps are the acquisition time plus the floor (the floor is
    # reached within microseconds in a 2 s window of this jitter).
    assert all(floor - 1e-6 <= error <= floor + 1e-4 for error in late), (min(late), max(late))
    assert all(b[1] > a[1] for a, b in zip(stamps, stamps[1:]))
    counts = poses.counts
    assert counts.poses + counts.stamps_withheld == 1000


def test_a_known_latency_takes_the_stamps_back_to_the_exposures():
    """qtm.latency, QTM's shortest exposure -> receipt delay, which the offset's lower
    envelope cannot tell from the clocks' offset: subtracted, the stamps are the exposures."""
    offset, latency, period = 1.7e9, 0.010, 0.005
    poses = PoseStream(PlatformFrame(), 2.0, latency=latency)
    rng = random.Random(3)
    stamps = []
    for number in range(1, 401):
        frame_time = number * period
        result = poses.process(sample(number, timestamp_us=round(frame_time * 1e6)),
                               offset + frame_time + latency + rng.uniform(0.0, 0.002))
        if isinstance(result, PlatformPose):
            stamps.append(result.stamp - (offset + frame_time))
    assert len(stamps) >= 300 and max(abs(error) for error in stamps[100:]) < 1e-4
    with pytest.raises(ValueError, match="latency"):
        PoseStream(PlatformFrame(), 2.0, latency=-0.001)


def test_the_offset_window_slides_and_follows_a_drifting_clock():
    estimator = ClockOffsetEstimator(window=1.0)
    assert estimator.offset is None
    estimator.update(0.0, 10.001)                  # one fast frame...
    for step in range(1, 300):
        estimator.update(step * 0.005, 10.003 + step * 0.005)
    assert estimator.offset == pytest.approx(10.003)   # ...forgotten after the window
    drift = 50e-6                                  # the receiver's clock 50 ppm fast
    estimator = ClockOffsetEstimator(window=10.0)
    for step in range(20_000):                     # 100 s
        frame_time = step * 0.005
        estimator.update(frame_time, 5.0 + frame_time * (1 + drift) + 0.001)
    true_offset = 5.0 + frame_time * drift + 0.001
    assert 0.0 <= true_offset - estimator.offset <= drift * 10.0 + 1e-9
    estimator.update(1.0, 7.0)                     # QTM's clock went back: start afresh
    assert estimator.offset == pytest.approx(6.0)
    with pytest.raises(ValueError, match="window"):
        ClockOffsetEstimator(0.0)


def test_a_stamp_that_would_go_back_is_withheld():
    """A connection's first frame queued 30 ms: once faster frames lower the offset, the next
    stamps would fall before the first one; they are withheld until the stamps pass it."""
    poses = stream()
    first = poses.process(sample(1, timestamp_us=0), 0.030)
    assert isinstance(first, PlatformPose) and first.stamp == pytest.approx(0.030)
    results = {number: poses.process(sample(number, timestamp_us=5000 * (number - 1)),
                                     0.005 * (number - 1) + 0.0005) for number in range(2, 9)}
    assert [number for number, result in results.items()
            if isinstance(result, Rejection)] == [2, 3, 4, 5, 6]
    assert results[7].stamp == pytest.approx(0.0305) and results[7].stamp > first.stamp
    assert poses.counts.stamps_withheld == 5 and results[2].kind == "withheld"


# --- malformed packets ----------------------------------------------------------------------

def data_packet(frame_number=1, poses=(BodyPose((0.1, 0.2, 0.3)),), component=11) -> bytes:
    return WIRE.data(5000 * frame_number, frame_number, [WIRE.six_d(component, poses)])


def six_d_component(kind: int, body_count: int, body_bytes: int) -> bytes:
    data = struct.pack("<ihh", body_count, 0, 0) + bytes(body_bytes)
    return struct.pack("<II", 8 + len(data), kind) + data


def raw_data(*components: bytes, count: int | None = None) -> bytes:
    body = struct.pack("<qII", 5000, 1, len(components) if count is None else count)
    return WIRE.packet(3, body + b"".join(components))


MALFORMED = {
    "unknown packet type": WIRE.packet(99, b"x"),
    "data shorter than its header": WIRE.packet(3, b"\0" * 10),
    "a component missing": raw_data(count=2),
    "component past the packet": raw_data(struct.pack("<II", 500, 5) + bytes(8)),
    "unknown component type": raw_data(struct.pack("<II", 16, 77) + bytes(8)),
    "6D bodies and size disagree": raw_data(six_d_component(11, 2, 52)),
    "negative body count": raw_data(six_d_component(5, -1, 0)),
    "event not one byte": WIRE.packet(6, b"\x01\x02"),
    "unknown event": WIRE.packet(6, b"\x63"),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_a_malformed_packet_is_counted_and_skipped(name):
    screen = PacketScreen()
    good = data_packet()
    passed = screen.feed(good + MALFORMED[name] + good)
    assert passed == [good, good]
    assert screen.malformed == 1 and not screen.framing_lost
    assert len(screen.take_problems()) == 1 and screen.take_problems() == []


@pytest.mark.parametrize("size", [0, 7, MAX_PACKET_BYTES + 1])
def test_a_size_field_that_breaks_the_framing_stops_the_stream(size):
    screen = PacketScreen()
    good = data_packet()
    assert screen.feed(good + struct.pack("<II", size, 3) + good) == [good]
    assert screen.framing_lost and screen.malformed == 1
    assert screen.feed(good) == []


def test_packets_split_anywhere_come_out_whole():
    packets = [WIRE.text(1, "QTM RT Interface connected"), data_packet(1), data_packet(2),
               WIRE.text(2, "<The_6D/>"), WIRE.event(3)]
    stream_bytes = b"".join(packets)
    screen = PacketScreen()
    out = []
    for index in range(len(stream_bytes)):
        out += screen.feed(stream_bytes[index:index + 1])
    assert out == packets and screen.malformed == 0


class _Transport:
    def __init__(self):
        self.closed = False

    def close(self):
        self.closed = True

    def write(self, data):
        pass


def test_qtm_rt_is_fed_only_what_it_can_parse():
    """Behind the screen, qtm-rt's own protocol gets every good packet and never raises
    (unscreened, 7 of these 9 packets raise inside its data_received, which closes the
    connection; the other 2 are read as garbage)."""
    import asyncio
    loop = asyncio.new_event_loop()
    try:
        problems, packets = [], []
        protocol = ScreenedProtocol(loop=loop, on_disconnect=lambda error: None,
                                    on_malformed=problems.append)
        protocol.connection_made(_Transport())
        protocol.set_on_packet(packets.append)
        everything = b"".join([data_packet(1), *MALFORMED.values(), data_packet(2)])
        for start in range(0, len(everything), 7):       # in odd-sized pieces
            protocol.data_received(everything[start:start + 7])
        assert [packet.framenumber for packet in packets] == [1, 2]
        assert len(problems) == len(MALFORMED)
        protocol.data_received(struct.pack("<II", 3, 1))  # framing lost: hang up
        assert protocol.transport.closed
    finally:
        loop.close()


def test_a_frame_without_the_body_is_malformed_not_a_crash():
    from qtm_rt.packet import QRTPacket
    two_bodies = QRTPacket(data_packet(9, (BodyPose((0.1, 0.2, 0.3)), None))[8:])
    tracked = six_dof_sample(two_bodies, 0)
    assert tracked.frame_number == 9 and tracked.timestamp_us == 45000
    np.testing.assert_allclose(tracked.position_mm, (100.0, 200.0, 300.0), rtol=1e-6)
    assert math.isnan(six_dof_sample(two_bodies, 1).position_mm[0])    # lost, not malformed
    with pytest.raises(MalformedFrame, match="2 bodies"):
        six_dof_sample(two_bodies, 2)
    without_residuals = QRTPacket(data_packet(component=5)[8:])
    with pytest.raises(MalformedFrame, match="without a 6D-with-residual"):
        six_dof_sample(without_residuals, 0)


# --- configuration --------------------------------------------------------------------------

def test_the_example_configuration_is_valid_and_every_key_known():
    params = load_parameter_file(REPO / "config/positioning/qtm_client.yaml")
    recorder = KeyRecorder(params)
    settings = qtm_settings_from_params(recorder)
    check_known_keys(params, recorder.asked, ())
    assert (settings.host, settings.port, settings.body) == ("127.0.0.1", 22223, "platform")
    assert settings.max_residual == 0.005 and settings.reconnect == ReconnectPolicy(0.5, 5.0)
    assert recorder.asked >= set(params)


@pytest.mark.parametrize("change, key", [
    ({"qtm.host": None}, "qtm.host"),
    ({"qtm.port": 70000}, "qtm.port"),
    ({"qtm.max_residual": 0.0}, "qtm.max_residual"),
    ({"qtm.body_to_platform.translation": [0.0, 0.1]}, "qtm.body_to_platform.translation"),
    ({"qtm.reconnect.max_delay": 0.1}, "qtm.reconnect.max_delay"),
    ({"qtm.stream_timeout": -1.0}, "qtm.stream_timeout"),
    ({"qtm.latency": -0.01}, "qtm.latency"),
    ({"qtm.latency": 2.0}, "qtm.latency"),
])
def test_a_bad_qtm_parameter_is_named(change, key):
    params = {"qtm.host": "127.0.0.1", "qtm.body": "platform"} | change
    params = {name: value for name, value in params.items() if value is not None}
    with pytest.raises(ParameterError) as error:
        qtm_settings_from_params(params)
    assert error.value.key == key


def test_a_misspelt_qtm_key_is_refused_naming_the_right_one():
    params = {"qtm.host": "127.0.0.1", "qtm.body": "platform", "qtm.max_residul": 0.01}
    recorder = KeyRecorder(params)
    qtm_settings_from_params(recorder)
    with pytest.raises(ParameterError, match="did you mean 'qtm.max_residual'"):
        check_known_keys(params, recorder.asked, ("qtm",))


def test_the_back_off_doubles_up_to_its_ceiling():
    delays = ReconnectPolicy(0.5, 3.0).delays()
    assert [next(delays) for _ in range(6)] == [0.5, 1.0, 2.0, 3.0, 3.0, 3.0]
