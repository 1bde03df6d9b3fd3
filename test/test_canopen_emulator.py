"""The CiA 402 drive emulator of reathm_sim, driven by a plain canopen master (RemoteNode)
over python-can's virtual bus: state machine, EMCY, SDO aborts, PDOs on SYNC, servo delay."""
from __future__ import annotations

import math
import threading
import uuid

import can
import canopen
import pytest
from canopen.sdo import SdoAbortedError

from reathm_sim.cia402_emulator import (
    WINCH_DRIVE_EDS,
    DeviceState,
    DriveMechanics,
    EmulatedDriveRack,
)

NODE = 7
WAIT = 2.0   # s, upper bound of every wait on an event (never a sleep)


@pytest.fixture()
def bench():
    channel = f"emulator-{uuid.uuid4().hex}"
    rack = EmulatedDriveRack.on_virtual_channel(channel, [NODE], record_history=1000,
                                                drum_angles={NODE: 0.3})
    bus = can.Bus(interface="virtual", channel=channel)
    network = canopen.Network(bus)
    network.NOTIFIER_CYCLE = 0.05
    network.connect()
    master = network.add_node(NODE, str(WINCH_DRIVE_EDS))
    yield rack[NODE], master, network
    network.disconnect()
    rack.close()


def _state_bits(statusword: int) -> int:
    return statusword & 0x6F


def test_boots_into_switch_on_disabled_with_boot_up_and_preoperational(bench):
    drive, master, _ = bench
    assert drive.state is DeviceState.SWITCH_ON_DISABLED
    assert drive.nmt_state == "PRE-OPERATIONAL"
    assert master.sdo[0x1000].raw == 0x00020192          # CiA 402 servo drive
    assert master.sdo[0x6041].raw & 0x4F == 0x40         # SWITCH ON DISABLED pattern


def test_controlword_walks_the_cia402_state_machine(bench):
    drive, master, _ = bench
    # (controlword, expected state, statusword bits 0-3,5,6 of the CiA 402 table)
    walk = [
        (0x0006, DeviceState.READY_TO_SWITCH_ON, 0x21),    # 2
        (0x0007, DeviceState.SWITCHED_ON, 0x23),           # 3
        (0x000F, DeviceState.OPERATION_ENABLED, 0x27),     # 4
        (0x0002, DeviceState.QUICK_STOP_ACTIVE, 0x07),     # 11
        (0x000F, DeviceState.OPERATION_ENABLED, 0x27),     # 16
        (0x0007, DeviceState.SWITCHED_ON, 0x23),           # 5
        (0x0006, DeviceState.READY_TO_SWITCH_ON, 0x21),    # 6
        (0x0000, DeviceState.SWITCH_ON_DISABLED, 0x40),    # 7
    ]
    for controlword, state, bits in walk:
        master.sdo[0x6040].raw = controlword
        assert drive.state is state, f"controlword 0x{controlword:04X}"
        word = master.sdo[0x6041].raw
        assert word & (0x4F if state is DeviceState.SWITCH_ON_DISABLED else 0x6F) == bits
    # Enable operation straight from READY TO SWITCH ON takes 3 then 4 on the next evaluation.
    master.sdo[0x6040].raw = 0x0006
    master.sdo[0x6040].raw = 0x000F
    assert drive.state is DeviceState.SWITCHED_ON
    master.sdo[0x6040].raw = 0x000F
    assert drive.state is DeviceState.OPERATION_ENABLED


def test_fault_sends_emcy_and_needs_a_fault_reset_edge(bench):
    drive, master, _ = bench
    received = {0x2310: threading.Event(), 0x0000: threading.Event()}
    master.emcy.add_callback(lambda emcy: received.get(emcy.code, threading.Event()).set())
    for controlword in (0x06, 0x07, 0x0F):
        master.sdo[0x6040].raw = controlword
    drive.inject_fault(0x2310)
    assert received[0x2310].wait(WAIT)
    assert master.emcy.active[-1].register & 0x03 == 0x03   # generic + current
    assert drive.wait_until(lambda: drive.state is DeviceState.FAULT, WAIT)
    assert master.sdo[0x603F].raw == 0x2310
    assert master.sdo[0x1001].raw == 0x03
    assert master.sdo[0x6041].raw & 0x4F == 0x08
    master.sdo[0x6040].raw = 0x000F                  # ignored in FAULT
    assert drive.state is DeviceState.FAULT
    master.sdo[0x6040].raw = 0x0080                  # rising edge of bit 7: transition 15
    assert drive.state is DeviceState.SWITCH_ON_DISABLED
    assert master.sdo[0x603F].raw == 0
    assert received[0x0000].wait(WAIT)               # EMCY error reset
    assert not master.emcy.active


def test_persistent_fault_survives_reset_until_cleared(bench):
    drive, master, _ = bench
    drive.inject_fault(0x4310, persistent=True)
    assert drive.wait_until(lambda: drive.state is DeviceState.FAULT, WAIT)
    master.sdo[0x6040].raw = 0x0000
    master.sdo[0x6040].raw = 0x0080
    assert drive.state is DeviceState.FAULT
    drive.clear_fault()
    master.sdo[0x6040].raw = 0x0000
    master.sdo[0x6040].raw = 0x0080
    assert drive.state is DeviceState.SWITCH_ON_DISABLED


def test_safe_torque_off_refuses_operation_enabled(bench):
    drive, master, _ = bench
    drive.safe_torque_off = True
    for controlword in (0x06, 0x07, 0x0F, 0x0F):
        master.sdo[0x6040].raw = controlword
    assert drive.state is DeviceState.SWITCHED_ON
    drive.safe_torque_off = False
    master.sdo[0x6040].raw = 0x0F
    assert drive.state is DeviceState.OPERATION_ENABLED


def test_sdo_aborts_for_unsupported_mode_and_unmappable_object(bench):
    drive, master, _ = bench
    master.sdo[0x6060].raw = 8
    assert master.sdo[0x6061].raw == 8
    with pytest.raises(SdoAbortedError) as mode_error:
        master.sdo[0x6060].raw = 1                   # profile position: not supported
    assert mode_error.value.code == 0x06090030
    with pytest.raises(SdoAbortedError) as map_error:
        master.sdo[0x1A02][1].raw = 0x60650020       # following error window: not mappable
    assert map_error.value.code == 0x06040041
    with pytest.raises(SdoAbortedError) as missing_error:
        master.sdo[0x1A02][1].raw = 0x29990020       # no such object
    assert missing_error.value.code == 0x06040041


def _configure_pdos_and_start(master: canopen.RemoteNode, network: canopen.Network,
                              cycle_us: int) -> None:
    master.sdo[0x1006].raw = cycle_us
    master.sdo[0x6060].raw = 8
    master.tpdo.read()
    master.rpdo.read()
    for pdo_map in (master.tpdo[1], master.tpdo[2], master.rpdo[1]):
        pdo_map.trans_type = 1
        pdo_map.enabled = True
        pdo_map.save()
    master.nmt.state = "OPERATIONAL"


def _cycle(drive, master, network, controlword: int, target: int) -> None:
    """One master cycle: RPDO, then SYNC; wait until the drive has processed it."""
    count = drive.sync_count
    master.rpdo[1]["Controlword"].raw = controlword
    master.rpdo[1]["Target position"].raw = target
    master.rpdo[1].transmit()
    network.sync.transmit()
    assert drive.wait_until(lambda: drive.sync_count == count + 1, WAIT)


def test_shaft_follows_target_with_the_servo_delay_on_sync(bench):
    drive, master, network = bench
    _configure_pdos_and_start(master, network, cycle_us=5000)
    assert drive.wait_until(lambda: drive.nmt_state == "OPERATIONAL", WAIT)
    assert drive.delay_cycles == 3                   # 15 ms / 5 ms
    for controlword in (0x06, 0x07, 0x0F):
        _cycle(drive, master, network, controlword, 0)
    assert drive.state is DeviceState.OPERATION_ENABLED
    targets = [1000 * k * k for k in range(1, 21)]
    first = drive.sync_count + 1
    for target in targets:
        _cycle(drive, master, network, 0x0F, target)
    records = [record for record in drive.history if record.sync_index >= first]
    assert [record.target_position for record in records] == targets
    actual = [record.position_actual for record in records]
    assert actual[:3] == [0, 0, 0]                   # nothing moves during the delay
    assert actual[3:] == targets[:-3]                # theta_s(k) = theta_c(k - 3)
    # The TPDO sampled at the last SYNC carries that position, the spring force and the drum.
    mechanics = drive.mechanics
    assert drive.wait_until(lambda: master.tpdo[1]["Position actual value"].raw == targets[-4],
                            WAIT)
    expected_force = mechanics.spring_stiffness * (targets[-4] * mechanics.position_scale - 0.3)
    assert master.tpdo[2]["Cable force input"].raw * mechanics.force_scale == pytest.approx(
        expected_force, abs=mechanics.force_scale)
    assert master.tpdo[2]["Drum encoder position"].raw * mechanics.drum_scale == pytest.approx(
        0.3, abs=mechanics.drum_scale)


def test_delay_in_cycles_follows_the_cycle_period(bench):
    drive, master, _ = bench
    master.sdo[0x1006].raw = 2500
    assert drive.delay_cycles == 6
    master.sdo[0x1006].raw = 10000
    assert drive.delay_cycles == 2                   # round(1.5)


def test_heartbeat_producer_and_consumer(bench):
    drive, master, network = bench
    master.sdo[0x1017].raw = 20
    assert master.nmt.wait_for_heartbeat(timeout=WAIT) == "PRE-OPERATIONAL"
    drive.stop_heartbeat()
    with pytest.raises(canopen.nmt.NmtError):
        master.nmt.wait_for_heartbeat(timeout=0.2)
    drive.resume_heartbeat()
    assert master.nmt.wait_for_heartbeat(timeout=WAIT) == "PRE-OPERATIONAL"
    # The drive watches the master (node 127, 60 ms): silence after one heartbeat -> fault.
    master.sdo[0x1016][1].raw = (127 << 16) | 60
    for controlword in (0x06, 0x07, 0x0F):
        master.sdo[0x6040].raw = controlword
    heartbeat_error = threading.Event()
    master.emcy.add_callback(lambda emcy: emcy.code == 0x8130 and heartbeat_error.set())
    network.send_message(0x77F, [0x05])
    assert heartbeat_error.wait(WAIT)
    assert drive.wait_until(lambda: drive.state is DeviceState.FAULT, WAIT)


def test_mechanics_are_validated():
    with pytest.raises(ValueError, match="servo_delay"):
        DriveMechanics(servo_delay=math.nan)
    with pytest.raises(ValueError, match="position_scale"):
        DriveMechanics(position_scale=0.0)


def test_nmt_reset_node_reboots_with_boot_up_and_default_configuration(bench):
    drive, master, network = bench
    master.sdo[0x1017].raw = 20
    master.sdo[0x6060].raw = 8
    for controlword in (0x06, 0x07, 0x0F):
        master.sdo[0x6040].raw = controlword
    booted = threading.Event()
    network.subscribe(0x700 + NODE, lambda can_id, data, stamp: data[0] == 0 and booted.set())
    master.nmt.state = "RESET"
    assert booted.wait(WAIT)                         # boot-up message
    assert drive.wait_until(lambda: drive.nmt_state == "PRE-OPERATIONAL", WAIT)
    assert drive.state is DeviceState.SWITCH_ON_DISABLED
    assert master.sdo[0x1017].raw == 0               # back to the EDS default
    assert master.sdo[0x6061].raw == 0
