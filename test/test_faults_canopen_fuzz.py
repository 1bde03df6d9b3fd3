"""Fuzz of the CANopen bridge: seeded random frames (random COB-IDs, the bridge's own TPDO,
EMCY, heartbeat and SDO COB-IDs among them, random lengths 0-8 and payloads, some 29-bit)
while the bridge runs one emulated CiA 402 drive on python-can's virtual bus and a controller
streams wild commands.

Phase A sends only frames the bridge must reject or ignore (a wrong length where the COB-ID
is the drive's): the bridge keeps following the commands, clamped and rate-limited. Phase B
sends anything, forged feedback of the right length included: the bridge latches faults and
holds safe pretension. Throughout, every target the bridge sends keeps the spring force of
J-3 eq. (5) (static term) within [f_min, f_max] at the last plausible drum angle, moves at most
max_speed x sync_period per cycle, and the bridge stays responsive. The frames are sent on the
emulator's own bus, so the emulated drive acts only on what the bridge sends it.

Run with ``-s`` to see the figures (frames sent, largest commanded spring force).
"""
from __future__ import annotations

import math
import random
import struct
import threading
import time
import uuid

import can
import pytest

from reathm_sim.cia402_emulator import EmulatedDriveRack, InterruptibleBus
from reathm_winch_driver.canopen_bridge import BridgePhase, CanopenBridge

from test_canopen_bridge import (
    FORCE_MAX,
    FORCE_MIN,
    MECHANICS,
    SAFE_PRETENSION,
    SPRING_OFFSET,
    STIFFNESS,
    WAIT,
    bridge_params,
)

pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")

SEED = 20250909
NODE = 1
DRUM = 0.1                                   # rad, the fixed drum of the emulated drive
SCALE = MECHANICS.position_scale
MAX_STEP = math.floor(20.0 * 0.005 / SCALE)  # counts: can.max_speed x can.sync_period
DRUM_TOL = MECHANICS.drum_scale              # rad, the drum reading is quantised
PHASE_A_FRAMES = 1500
PHASE_B_FRAMES = 2500
BURST = 10                                   # frames per burst, one burst every 10 ms
# COB-IDs of the drive that the bridge receives (TPDO 1, TPDO 2, EMCY, heartbeat, SDO
# response) with the data length they carry, and NMT.
OWN = {0x180 + NODE: 6, 0x280 + NODE: 8, 0x080 + NODE: 8, 0x700 + NODE: 1, 0x580 + NODE: 8,
       0x000: 2}


class RecordingBus(InterruptibleBus):
    """The bridge's bus, keeping every frame the bridge sends."""

    def __init__(self, inner: can.BusABC):
        super().__init__(inner)
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)
        super().send(msg, timeout)


def spring_force(counts: int, drum_angle: float) -> float:
    """Static clockspring term of J-3 eq. (5) at a shaft position in counts, N."""
    return STIFFNESS * (counts * SCALE - drum_angle - SPRING_OFFSET)


def random_frame(rng: random.Random, hostile: bool) -> can.Message:
    """One fuzz frame; ``hostile``: also frames of the right length on the drive's COB-IDs."""
    if rng.random() < 0.05:
        return can.Message(arbitration_id=rng.randrange(1 << 29), is_extended_id=True,
                           data=rng.randbytes(rng.randrange(9)))
    cob_id = rng.choice(list(OWN)) if rng.random() < 0.5 else rng.randrange(0x800)
    length = rng.randrange(9)
    if not hostile and cob_id in OWN and length == OWN[cob_id]:
        length = (length + 1 + rng.randrange(8)) % 9        # any other length
    return can.Message(arbitration_id=cob_id, is_extended_id=False, data=rng.randbytes(length))


def call_within(function, timeout: float):
    """function() in a helper thread; its result, or AssertionError if it does not return."""
    result: list = []
    worker = threading.Thread(target=lambda: result.append(function()), daemon=True)
    worker.start()
    worker.join(timeout)
    assert not worker.is_alive(), f"{function.__name__}() did not return within {timeout} s"
    return result[0]


def test_fuzzed_frames_never_drive_a_cable_past_its_bounds():
    channel = f"fuzz-{uuid.uuid4().hex}"
    safe_angle = DRUM + SAFE_PRETENSION / STIFFNESS + SPRING_OFFSET
    rack = EmulatedDriveRack.on_virtual_channel(
        channel, (NODE,), mechanics=MECHANICS, drum_angles={NODE: DRUM},
        shaft_angles={NODE: safe_angle}, record_history=5000)
    bus = RecordingBus(can.Bus(interface="virtual", channel=channel))
    bridge = CanopenBridge(bus, bridge_params(names=("winch_1",)))
    command_rng = random.Random(SEED + 1)
    frame_rng = random.Random(SEED)
    targets: list[tuple[float, float, float]] = []   # (target, reference drum, force) per cycle
    held = [150.0, -150.0]                           # rad, offsets from the safe angle

    def controller(_index: int) -> None:
        state = bridge.states()["winch_1"]
        targets.append((state.target_shaft_angle, state.reference_drum_angle,
                        state.commanded_force))
        # A new command every cycle around one held for 100 cycles: +-150 rad first (far
        # outside the force window on both sides), then random ones.
        hold = len(targets) // 100
        if hold >= len(held):
            held.append(command_rng.uniform(-150.0, 150.0))
        jitter = command_rng.uniform(-0.05, 0.05)
        bridge.command({"winch_1": safe_angle + held[hold] + jitter})

    sent = 0
    try:
        bridge.start()
        bridge.add_cycle_callback(controller)
        assert bridge.wait_until(lambda: bridge.status().following_commands, WAIT)
        cycles_before = bridge.status().cycles
        for phase, count in (("A", PHASE_A_FRAMES), ("B", PHASE_B_FRAMES)):
            for burst in range(count // BURST):
                for _ in range(BURST):
                    rack.bus.send(random_frame(frame_rng, hostile=phase == "B"))
                    sent += 1
                time.sleep(0.01)                            # pacing, not synchronisation
                if burst % 20 == 0:
                    call_within(bridge.status, WAIT)        # answers while being fuzzed
            if phase == "A":
                status = bridge.status()
                # Only wrong lengths and strangers so far: rejected, nothing latched.
                assert status.following_commands and not status.latched_faults, status
                assert status.rejected_frames > 0 and status.limited_commands > 0, status
        status = call_within(bridge.status, WAIT)
        assert bridge.wait_until(lambda: bridge.status().cycles > cycles_before + 100, WAIT)
        call_within(bridge.stop, 3 * WAIT)
        assert bridge.phase is BridgePhase.STOPPED
    finally:
        bridge.stop()
        bus.shutdown()
        rack.close()

    rpdos = [msg for msg in bus.sent if msg.arbitration_id == 0x200 + NODE]
    finite = [entry for entry in targets if math.isfinite(entry[2])]
    largest = max(force for _, _, force in finite)
    smallest = min(force for _, _, force in finite)
    rpdo_counts = [struct.unpack_from("<i", msg.data, 2)[0] for msg in rpdos]
    true_forces = [spring_force(counts, DRUM) for counts in rpdo_counts]
    shaft_forces = [spring_force(record.position_actual, DRUM) for record in rack[NODE].history]
    figures = (f"fuzz: {sent} frames sent (seed {SEED}); bridge: {len(rpdos)} RPDOs, "
               f"{status.rejected_frames} frames rejected, {status.implausible_samples} "
               f"implausible samples, {status.limited_commands} commands limited, "
               f"{len(status.latched_faults)} faults latched; commanded spring force "
               f"{smallest:.3f} .. {largest:.3f} N at the last plausible drum angle "
               f"({min(true_forces):.3f} .. {max(true_forces):.3f} N at the true drum), "
               f"f_min {FORCE_MIN} N, f_max {FORCE_MAX} N")
    print("\n" + figures)
    # Every target sent, as the bridge saw it: inside [f_min, f_max] at the last plausible
    # drum angle (the window is rounded inwards to whole counts).
    assert len(finite) == len(targets) and len(targets) > 200, figures
    assert FORCE_MIN - 1e-9 <= smallest and largest <= FORCE_MAX + 1e-9, figures
    # Every RPDO on the bus: the mapped length, bounded steps, and within the bounds at the
    # true drum angle too (to the drum encoder's resolution).
    assert rpdos and all(len(msg.data) == 6 for msg in rpdos), figures
    steps = [abs(b - a) for a, b in zip(rpdo_counts, rpdo_counts[1:])]
    assert max(steps) <= MAX_STEP, (max(steps), figures)
    tolerance = STIFFNESS * DRUM_TOL
    assert FORCE_MIN - tolerance <= min(true_forces), figures
    assert max(true_forces) <= FORCE_MAX + tolerance, figures
    # And the cable itself: the emulated shaft kept the force within the bounds.
    assert FORCE_MIN - tolerance <= min(shaft_forces), figures
    assert max(shaft_forces) <= FORCE_MAX + tolerance, figures
    # Phase B did hit: forged feedback was refused and latched.
    assert status.implausible_samples > 0 and status.latched_faults, figures
    assert not status.following_commands, figures
