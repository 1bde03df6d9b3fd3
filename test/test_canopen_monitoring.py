"""What the canopen_bridge node publishes (stamps on the ROS clock, drum speed, one WinchState per
new TPDO) and the emulated configuration-1 drives it can start: J-3 eq. (5) behind a load cell
of eq. 2.8, with the bridge's scales, against the CanopenBridge core on a virtual bus."""
from __future__ import annotations

import math
import uuid

import can
import numpy as np
import pytest

from reathm_common.params import ParameterError
from reathm_sim.emulated_drives import emulated_winches_from_params, start_emulated_drives
from reathm_winch_driver.canopen_bridge import CanopenBridge, bridge_config_from_params
from reathm_winch_driver.canopen_bridge.drive import WinchDriveState
from reathm_winch_driver.canopen_bridge.monitoring import (
    DrumVelocityEstimator,
    StampMapper,
    WinchStateMonitor,
)
from test_canopen_bridge import rig_params

WALL = 1.8e9    # s, a wall clock reading (seconds since the epoch)


def drive_state(stamp: float, drum: float = 0.0, state: str = "OPERATION ENABLED",
                fault: str = "") -> WinchDriveState:
    return WinchDriveState(name="winch_1", shaft_angle=1.0, drum_angle=drum, force=5.0,
                           cia402_state=state, statusword=0x1637, nmt_state="OPERATIONAL",
                           fault=fault, safe_pretension=False, target_shaft_angle=1.0, stamp=stamp)


# ---------------------------------------------------------------- stamps and drum speed
def test_wall_clock_stamps_keep_their_time_on_the_node_clock():
    mapper = StampMapper()
    assert (mapper.to_clock(WALL - 0.004, clock_now=WALL, wall_now=WALL)
            == pytest.approx(WALL - 0.004))
    # A node clock 2 s ahead of the wall clock (e.g. a PTP-disciplined ROS time source).
    assert mapper.to_clock(WALL - 0.004, clock_now=WALL + 2.0, wall_now=WALL) == \
        pytest.approx(WALL + 2.0 - 0.004)
    assert math.isnan(mapper.to_clock(math.nan, WALL, WALL))


def test_stamps_of_another_clock_get_the_smallest_seen_offset():
    mapper = StampMapper()
    # Adapter uptime stamps: received 3 ms, then 1 ms, then 2 ms after stamping.
    first = mapper.to_clock(100.0, clock_now=WALL + 0.003, wall_now=WALL + 0.003)
    assert first == pytest.approx(WALL)
    second = mapper.to_clock(100.005, clock_now=WALL + 0.006, wall_now=WALL + 0.006)
    assert second == pytest.approx(WALL + 0.005)          # offset shrank to the 1 ms receipt
    third = mapper.to_clock(100.010, clock_now=WALL + 0.012, wall_now=WALL + 0.012)
    assert third == pytest.approx(WALL + 0.009)           # keeps the smallest offset
    with pytest.raises(ValueError, match="epoch_tolerance"):
        StampMapper(0.0)


def test_drum_velocity_is_the_slope_over_the_window_and_restarts_after_a_gap():
    estimator = DrumVelocityEstimator(window=5, max_gap=0.05)
    rng = np.random.default_rng(3)
    times = 10.0 + 0.005 * np.arange(20) + rng.uniform(-5e-4, 5e-4, 20)
    velocities = [estimator.update(t, 0.3 - 1.36 * (t - 10.0)) for t in times]
    assert velocities[0] == 0.0
    assert velocities[-1] == pytest.approx(-1.36, rel=1e-9)
    assert estimator.update(times[-1] + 0.2, 5.0) == 0.0   # a gap: no slope across it
    assert math.isnan(estimator.update(math.nan, 1.0))
    with pytest.raises(ValueError, match="window"):
        DrumVelocityEstimator(window=1)


def test_monitor_publishes_each_tpdo_once_and_state_changes_without_one():
    monitor = WinchStateMonitor("winch_1", velocity_window=3)
    assert monitor.update(drive_state(math.nan, state="UNKNOWN"), WALL, WALL) is None
    first = monitor.update(drive_state(WALL - 0.010, drum=0.0), WALL, WALL)
    assert first is not None and first.stamp == pytest.approx(WALL - 0.010)
    assert first.drive_state == "OPERATION ENABLED" and not first.fault
    assert monitor.update(drive_state(WALL - 0.010, drum=0.0), WALL + 0.001, WALL + 0.001) is None
    second = monitor.update(drive_state(WALL - 0.005, drum=0.01), WALL + 0.002, WALL + 0.002)
    assert second.drum_velocity == pytest.approx(2.0, rel=1e-4)   # epoch stamps: ~0.2 us steps
    # A latched fault (e.g. lost heartbeat) with no new TPDO: published with the old stamp.
    faulted = monitor.update(drive_state(WALL - 0.005, drum=0.01, fault="lost heartbeat"),
                             WALL + 0.2, WALL + 0.2)
    assert faulted.fault and faulted.stamp == second.stamp
    assert faulted.drum_velocity == second.drum_velocity
    assert monitor.published == 3
    ages = monitor.ages.summary_ms()
    # 10 ms and 7 ms old when published.
    assert ages["median_ms"] == pytest.approx(8.5, abs=1e-3)


# ---------------------------------------------------------------- emulated drives
DRIVE_EDS = "package://reathm_winch_driver/eds/winch_drive.eds"


def can_params(channel: str, **overrides) -> dict:
    params = {
        "can.interface": "virtual", "can.channel": channel, "can.winches": ["winch_1"],
        "can.winch_1.node_id": 1, "can.winch_1.eds": DRIVE_EDS,
        "can.winch_1.position_scale": 2 * math.pi / 2 ** 20,
        "can.winch_1.drum_angle.index": 0x2100,
        "can.winch_1.drum_angle.scale": 2 * math.pi / 2 ** 14,
        "can.winch_1.force.index": 0x2110, "can.winch_1.force.scale": 0.001,
        **rig_params(safe_pretension=4.0, force_min=1.0, force_max=30.0, spring_stiffness=8.0,
                     spring_offset=0.0),
        "can.emulation.seed": 5, "can.emulation.servo_delay": 0.015,
        "can.emulation.spring_stiffness_scale": 1.02, "can.emulation.spring_offset_error": 0.02,
        "can.emulation.winch_1.drum_angle": 0.25,
        "can.emulation.load_cell.bias": 0.05, "can.emulation.load_cell.noise": 0.03,
    }
    params.update(overrides)
    return params


def test_emulated_drive_is_configuration_1_behind_a_load_cell():
    channel = f"emulated-{uuid.uuid4().hex}"
    params = can_params(channel)
    config = bridge_config_from_params(params)
    (winch,) = emulated_winches_from_params(params, config)
    assert winch.mechanics.spring_stiffness == pytest.approx(8.16)
    assert winch.mechanics.spring_offset == pytest.approx(0.02)
    assert winch.mechanics.default_cycle_period == config.sync_period
    rack = start_emulated_drives(channel, [winch])
    bus = can.Bus(interface="virtual", channel=channel)
    bridge = CanopenBridge(bus, config)
    forces: list[float] = []
    command = 0.25 + 8.0 / 8.0            # theta_c for 8 N with the nominal spring, J-3 eq. (7)

    def on_cycle(_index: int) -> None:
        bridge.command({"winch_1": command})
        state = bridge.states()["winch_1"]
        if abs(state.shaft_angle - command) < 1e-5:
            forces.append(state.force)

    try:
        bridge.start()
        bridge.add_cycle_callback(on_cycle)
        assert bridge.wait_until(lambda: len(forces) >= 200, 10.0)
        drive = rack[1]
        true_force = 8.16 * (command - 0.25 - 0.02)                # J-3 eq. (5), fixed drum
        assert drive.force == pytest.approx(true_force, abs=1e-4)
        assert drive.drum_angle == 0.25
        readings = np.array(forces[-200:])
        assert readings.mean() == pytest.approx(true_force + 0.05, abs=0.01)    # eq. 2.8 bias
        assert readings.std() == pytest.approx(0.03, rel=0.25)                  # eq. 2.8 noise
        assert bridge.states()["winch_1"].drum_angle == pytest.approx(0.25, abs=4e-4)
    finally:
        bridge.stop()
        bus.shutdown()
        rack.close()


@pytest.mark.parametrize("overrides, key", [
    ({"can.interface": "socketcan"}, "can.emulate_drives"),
    ({"can.winch_1.force.offset": 0.5}, "can.winch_1.force.offset"),
    ({"can.emulation.load_cell.noise": -0.1}, "can.emulation.load_cell.noise"),
    ({"can.emulation.winch_1.servo_delay": -0.01}, "can.emulation.winch_1.servo_delay"),
    ({"can.emulation.spring_stiffness_scale": 0.0}, "can.emulation.spring_stiffness_scale"),
])
def test_bad_emulation_settings_name_their_key(overrides, key):
    params = can_params("unused", **overrides)
    config = bridge_config_from_params(params)
    with pytest.raises(ParameterError) as error:
        emulated_winches_from_params(params, config)
    assert error.value.key == key


def test_a_load_cell_on_another_node_cannot_be_emulated():
    params = can_params("unused", **{"can.winch_1.force.node_id": 9,
                                     "can.winch_1.force.eds": DRIVE_EDS})
    with pytest.raises(ParameterError) as error:
        emulated_winches_from_params(params, bridge_config_from_params(params))
    assert error.value.key == "can.winch_1.force.node_id"
