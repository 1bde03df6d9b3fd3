"""SafePretensionPolicy of the CAN bridge on its own: a fake clock and plain winch records, no
threads, no bus, no emulator. Safe pretension (J-3 eq. (7)), latching and recovery, input
faults (bad and stale commands), the bounded targets (force window of J-3 eq. (5), rate limit)
and the plausibility of the feedback."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from reathm_sim.cia402_emulator import WINCH_DRIVE_EDS
from reathm_winch_driver.canopen_bridge import (
    BridgeConfig,
    Cia402State,
    CommandError,
    DiagnosticLevel,
    WinchConfig,
    bridge_config_from_params,
)
from reathm_winch_driver.canopen_bridge.policy import (INT32_MAX, SafePretensionPolicy,
                                                       is_feedback_fault)
from reathm_winch_driver.config import SafetyConfig
from reathm_winch_driver.feedforward import shaft_angle_for_force, spring_force
from reathm_winch_driver.supervisor import SafetySupervisor

from test_canopen_bridge import rig_params

SCALE = 1e-4               # rad per count of the shaft encoder
DRUM_SCALE = 1e-3          # rad per count of the drum encoder
SAFE, F_MIN, F_MAX = 10.0, 1.0, 50.0    # N
STIFFNESS, OFFSET = 8.0, 0.05           # N/rad, rad
MAX_SPEED, SAFE_RAMP = 20.0, 5.0        # rad/s
PERIOD = 0.005             # s, SYNC period
COMMAND_TIMEOUT, FEEDBACK_TIMEOUT = 0.1, 0.1   # s
NAMES = ("winch_1", "winch_2")


def make_config() -> BridgeConfig:
    params = {"can.interface": "virtual", "can.channel": "policy", "can.winches": list(NAMES),
              "can.sync_period": PERIOD, "can.command_timeout": COMMAND_TIMEOUT,
              "can.feedback_timeout": FEEDBACK_TIMEOUT, "can.safe_ramp_speed": SAFE_RAMP,
              "can.max_speed": MAX_SPEED,
              **rig_params(cables=NAMES, safe_pretension=SAFE, force_min=F_MIN,
                           force_max=F_MAX, spring_stiffness=STIFFNESS, spring_offset=OFFSET)}
    for node_id, name in enumerate(NAMES, start=1):
        params.update({f"can.{name}.node_id": node_id, f"can.{name}.eds": str(WINCH_DRIVE_EDS),
                       f"can.{name}.position_scale": SCALE,
                       f"can.{name}.drum_angle.index": 0x2100,
                       f"can.{name}.drum_angle.scale": DRUM_SCALE,
                       f"can.{name}.force.index": 0x2110, f"can.{name}.force.scale": 0.001})
    return bridge_config_from_params(params)


CONFIG = make_config()


@dataclass
class Record:
    """A winch as the policy sees it (the bridge's WinchDrive has the same fields)."""

    name: str
    config: WinchConfig
    command_angle: float = math.nan
    command_time: float | None = None
    enabled: bool = True
    supervised: bool = True
    holding_safe: bool = True
    target_counts: int | None = None
    target_drum_angle: float = math.nan
    window_drum_angle: float = math.nan
    window_lag_since: float = math.nan
    shaft_reference: int | None = None
    shaft_reference_time: float = -math.inf
    shaft_reference_sync: int = -1
    shaft_reference_origin: int = -1
    shaft_reference_floor: int = -1
    drum_reference: float = math.nan
    drum_reference_time: float = -math.inf
    drum_reference_sync: int = -1
    drum_reference_origin: int = -1
    drum_reference_floor: int = -1
    implausible: dict[str, str] = field(default_factory=dict)
    cia402_state: Cia402State = Cia402State.OPERATION_ENABLED


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Harness:
    """The policy over two winch records at fixed drums, with what it reported and latched."""

    def __init__(self, drums=(0.1, -0.2), frame_clock=None):
        self.clock = Clock()
        self.drives = {name: Record(name, CONFIG.winch(name)) for name in NAMES}
        self.events: list[tuple[DiagnosticLevel, str | None, str]] = []
        self.faults: list[tuple[str, str, str]] = []
        self.policy = SafePretensionPolicy(
            CONFIG, self.drives, clock=self.clock,
            report=lambda level, winch, message: self.events.append((level, winch, message)),
            fault=self.fault, **({} if frame_clock is None else {"frame_clock": frame_clock}))
        self.sync = 0
        for drive, drum in zip(self.drives.values(), drums):
            # the shaft where the spring is relaxed: f = 0, below f_min (a slack cable)
            counts = drive.config.counts_from_shaft_angle(drum + OFFSET)
            self.policy.start_from(drive, counts, drum, self.sync)
        self.policy.start_accepting()

    def fault(self, winch: str, kind: str, message: str) -> None:
        self.faults.append((winch, kind, message))
        self.policy.latch(f"{winch}: {message}", feedback=is_feedback_fault(kind))

    def cycle(self, running: bool = True) -> bool:
        """One SYNC period: the decision and every target, then the clock moves on."""
        following = self.policy.update(running)
        self.policy.update_targets(following)
        self.clock.now += PERIOD
        self.sync += 1
        return following

    def target(self, name: str) -> float:
        return self.drives[name].config.shaft_angle_from_counts(self.drives[name].target_counts)

    def force(self, name: str) -> float:
        """The spring force the target asks for at the drum angle (J-3 eq. (5), static)."""
        drive = self.drives[name]
        return spring_force(self.target(name), drive.drum_reference, STIFFNESS, OFFSET)

    def said(self, level: DiagnosticLevel, *words: str) -> bool:
        return any(event[0] == level and all(word in event[2] for word in words)
                   for event in self.events)


def safe_angle(drum: float) -> float:
    return drum + SAFE / STIFFNESS + OFFSET


def test_the_bridge_and_the_supervisor_share_the_eq7_helper():
    assert shaft_angle_for_force(SAFE, 0.3, STIFFNESS, OFFSET) == 0.3 + SAFE / STIFFNESS + OFFSET
    assert CONFIG.winch("winch_1").safe_shaft_angle(0.3) == shaft_angle_for_force(
        SAFE, 0.3, STIFFNESS, OFFSET)
    assert spring_force(shaft_angle_for_force(7.0, -0.4, STIFFNESS, OFFSET), -0.4, STIFFNESS,
                        OFFSET) == pytest.approx(7.0, abs=1e-12)
    # The controller's SafetySupervisor, with the same bounds, stiffness and offset, holds the
    # same safe pretension (eq. (7)) and the same force window (eq. (5)) as the bridge.
    supervisor = SafetySupervisor(SafetyConfig(force_min=F_MIN, force_max=F_MAX,
                                               safe_pretension=SAFE))
    for name in NAMES:
        winch = CONFIG.winch(name)
        for drum in (0.3, -0.4, 0.0, 12.5):
            assert supervisor.safe_command(drum, OFFSET, STIFFNESS) == winch.safe_shaft_angle(drum)
            assert supervisor.limit_command(math.nan, drum, OFFSET, STIFFNESS) == \
                winch.safe_shaft_angle(drum)
            lower = supervisor.limit_command(-math.inf, drum, OFFSET, STIFFNESS)
            upper = supervisor.limit_command(math.inf, drum, OFFSET, STIFFNESS)
            assert spring_force(lower, drum, STIFFNESS, OFFSET) == pytest.approx(F_MIN, abs=1e-9)
            assert spring_force(upper, drum, STIFFNESS, OFFSET) == pytest.approx(F_MAX, abs=1e-9)
            low, high = winch.target_window_counts(drum)
            # the bridge's window is the supervisor's [lower, upper], rounded inwards to counts
            assert lower - 1e-9 <= winch.shaft_angle_from_counts(low) < lower + SCALE
            assert upper - SCALE < winch.shaft_angle_from_counts(high) <= upper + 1e-9
            # and a command inside it is left alone by both
            inside = winch.safe_shaft_angle(drum) + 0.3
            assert supervisor.limit_command(inside, drum, OFFSET, STIFFNESS) == inside
            assert low <= winch.counts_from_shaft_angle(inside) <= high


def test_without_commands_every_winch_ramps_to_safe_pretension_at_the_safe_ramp():
    rig = Harness()
    step = SAFE_RAMP * PERIOD
    previous = {name: rig.target(name) for name in NAMES}
    safe = {name: safe_angle(drive.drum_reference) for name, drive in rig.drives.items()}
    for name in NAMES:
        assert rig.force(name) < F_MIN                # starts slack
    for _ in range(400):
        assert not rig.cycle()
        for name in NAMES:
            assert abs(rig.target(name) - previous[name]) <= step + SCALE
            # starts slack (below f_min) and only moves towards the window
            assert rig.force(name) <= F_MAX
            moved = rig.target(name) - previous[name]
            assert moved * (safe[name] - previous[name]) >= 0.0     # never away from it
            assert abs(safe[name] - rig.target(name)) <= abs(safe[name] - previous[name])
            if abs(safe[name] - previous[name]) > step + SCALE:
                # a full rate-limited step per SYNC while far, no overshoot when near
                assert abs(moved) >= step - SCALE
            # so the force only rises, from slack up to the safe pretension, never beyond it
            before = spring_force(previous[name], rig.drives[name].drum_reference, STIFFNESS,
                                  OFFSET)
            assert before - 1e-9 <= rig.force(name) <= SAFE + STIFFNESS * SCALE
            previous[name] = rig.target(name)
    for name, drive in rig.drives.items():
        assert drive.holding_safe
        assert rig.target(name) == pytest.approx(safe_angle(drive.drum_reference), abs=SCALE)
    assert rig.policy.reason("running", True) == "waiting for a fresh command of every winch"


def test_commands_are_followed_once_every_winch_has_one():
    rig = Harness()
    for _ in range(400):
        rig.cycle()
    assert not rig.policy.accept_commands({"winch_1": safe_angle(0.1) + 0.2}, running=True)
    assert not rig.cycle()            # winch_2 has no command yet
    commands = {"winch_1": safe_angle(0.1) + 0.2, "winch_2": safe_angle(-0.2) - 0.3}
    for _ in range(40):
        assert rig.policy.accept_commands(commands, running=True)
        assert rig.cycle()
    assert rig.said(DiagnosticLevel.OK, "following commands on every winch")
    for name, angle in commands.items():
        assert rig.target(name) == pytest.approx(angle, abs=SCALE)
        assert not rig.drives[name].holding_safe
    assert rig.policy.reason("running", True) == ""
    # Not running (halted, starting): never followed, whatever the commands.
    assert not rig.policy.accept_commands(commands, running=False)
    assert not rig.cycle(running=False)


@pytest.mark.parametrize("bad", [math.nan, math.inf, "x", INT32_MAX * SCALE * 2,
                                 1e306, -1e306])   # finite rad, infinite counts
def test_a_bad_command_is_refused_and_sends_every_winch_to_safe_pretension(bad):
    rig = Harness()
    good = {"winch_1": safe_angle(0.1), "winch_2": safe_angle(-0.2)}
    for _ in range(400):
        rig.policy.accept_commands(good, running=True)
        rig.cycle()
    assert rig.policy.following
    kept = rig.drives["winch_1"].command_angle
    kept_2 = (rig.drives["winch_2"].command_angle, rig.drives["winch_2"].command_time)
    kept_time = rig.drives["winch_1"].command_time
    assert rig.clock.now > kept_2[1]     # a command taken now would change the command time
    with pytest.raises(CommandError):
        # winch_2 (checked first) gets a different, good angle: all or nothing, not taken
        rig.policy.accept_commands({"winch_2": good["winch_2"] + 0.1, "winch_1": bad},
                                   running=True)
    assert rig.drives["winch_1"].command_angle == kept    # nothing of that call was taken
    assert rig.drives["winch_1"].command_time == kept_time
    assert (rig.drives["winch_2"].command_angle, rig.drives["winch_2"].command_time) == kept_2
    assert not rig.policy.following and all(d.holding_safe for d in rig.drives.values())
    assert "rejected command for winch_1" in rig.policy.reason("running", True)
    assert rig.said(DiagnosticLevel.ERROR, "rejected command for winch_1")
    assert not rig.cycle()
    # Not latched: fresh commands of every winch, newer than the bad one, are followed.
    rig.clock.now += PERIOD
    assert rig.policy.accept_commands(good, running=True)
    assert rig.cycle()


def test_only_commands_newer_than_the_input_fault_end_it():
    rig = Harness()
    good = {"winch_1": safe_angle(0.1), "winch_2": safe_angle(-0.2)}
    rig.policy.accept_commands(good, running=True)
    assert rig.cycle()
    fault_time = rig.clock.now
    with pytest.raises(CommandError):
        rig.policy.accept_commands({"winch_1": math.nan}, running=True)
    assert rig.policy.input_fault_time == fault_time
    # Stamped exactly at the fault time (the clock did not move): not newer, still held.
    assert not rig.policy.accept_commands(good, running=True)
    assert rig.drives["winch_1"].command_time == fault_time
    assert not rig.policy.following_possible(True, fault_time)
    assert not rig.cycle()
    assert "rejected command for winch_1" in rig.policy.reason("running", True)
    # One winch newer than the fault is not enough: winch_2's command is still the old one.
    assert not rig.policy.accept_commands({"winch_1": good["winch_1"]}, running=True)
    assert not rig.cycle()
    # Every winch newer than the fault: followed again, the input fault is over.
    assert rig.clock.now > fault_time
    assert rig.policy.accept_commands(good, running=True)
    assert rig.cycle()
    assert rig.policy.reason("running", True) == ""
    # The same boundary after a recovery: a command stamped at resume() is not newer.
    rig.policy.resume()
    assert not rig.policy.accept_commands(good, running=True)
    assert not rig.cycle()
    assert rig.policy.accept_commands(good, running=True)
    assert rig.cycle()


def test_an_unknown_winch_is_refused_without_a_fault():
    rig = Harness()
    with pytest.raises(CommandError, match="no such winch"):
        rig.policy.accept_commands({"winch_9": 1.0}, running=True)
    assert rig.policy.input_fault_reason == ""


def test_a_stale_command_is_an_input_fault_and_fresh_commands_end_it():
    rig = Harness()
    good = {"winch_1": safe_angle(0.1), "winch_2": safe_angle(-0.2)}
    rig.policy.accept_commands(good, running=True)
    assert rig.cycle()
    # winch_2 goes silent: followed until its command is older than the timeout, not after
    cycles = 0
    while rig.policy.following:
        rig.policy.accept_commands({"winch_1": good["winch_1"]}, running=True)
        rig.cycle()
        cycles += 1
        assert cycles < 100
    assert cycles == pytest.approx(COMMAND_TIMEOUT / PERIOD, abs=2)
    assert "stale command for winch_2" in rig.policy.reason("running", True)
    assert rig.said(DiagnosticLevel.WARN, "stale command for winch_2")
    rig.policy.accept_commands(good, running=True)
    assert rig.cycle()
    assert rig.policy.reason("running", True) == ""


def test_a_latched_fault_holds_safe_pretension_until_recovery_and_fresh_commands():
    rig = Harness()
    good = {"winch_1": safe_angle(0.1) + 1.0, "winch_2": safe_angle(-0.2) + 1.0}
    for _ in range(400):
        rig.policy.accept_commands(good, running=True)
        rig.cycle()
    rig.fault("winch_2", "cia402", "drive in FAULT")
    assert not rig.policy.accepting
    assert rig.said(DiagnosticLevel.WARN, "safe pretension on every winch", "winch_2: drive in "
                    "FAULT", "recover()", "winch_1 -> ")
    # The first reason stays; commands are refused, every winch ramps to safe pretension.
    rig.policy.latch("bus error: later")
    assert rig.policy.latched_reason == "winch_2: drive in FAULT"
    for _ in range(400):
        assert not rig.policy.accept_commands(good, running=True)
        assert not rig.cycle()
    for name, drive in rig.drives.items():
        assert rig.target(name) == pytest.approx(safe_angle(drive.drum_reference), abs=SCALE)
    # Recovery: the latch cleared, then safe pretension until commands newer than recovery.
    rig.policy.clear_latch()
    assert not rig.cycle()
    rig.policy.resume()
    assert not rig.cycle()            # the last commands are older than the recovery
    rig.policy.accept_commands(good, running=True)
    assert rig.cycle()


def test_a_command_outside_the_force_window_is_clamped_and_rate_limited():
    rig = Harness()
    far = {"winch_1": 1e3, "winch_2": -1e3}     # asks for far beyond f_max / below f_min
    step = MAX_SPEED * PERIOD
    for _ in range(2000):
        before = {name: rig.target(name) for name in NAMES}
        rig.policy.accept_commands(far, running=True)
        rig.cycle()
        for name in NAMES:
            assert abs(rig.target(name) - before[name]) <= step + SCALE
    assert rig.force("winch_1") == pytest.approx(F_MAX, abs=STIFFNESS * SCALE)
    assert rig.force("winch_2") == pytest.approx(F_MIN, abs=STIFFNESS * SCALE)
    assert F_MIN - 1e-9 <= rig.force("winch_2") and rig.force("winch_1") <= F_MAX + 1e-9
    assert rig.policy.limited_commands > 0
    assert rig.said(DiagnosticLevel.WARN, "command of winch_1 limited")


def test_a_drive_not_enabled_is_sent_its_position_inside_the_window():
    rig = Harness()
    drive = rig.drives["winch_1"]
    drive.cia402_state = Cia402State.FAULT
    # the drive plausibly sits far above the window: the target goes to the window's top
    drive.shaft_reference = drive.config.counts_from_shaft_angle(safe_angle(0.1) + 100.0)
    for _ in range(3000):
        rig.cycle()
    assert rig.force("winch_1") == pytest.approx(F_MAX, abs=STIFFNESS * SCALE)
    # while the bridge brings it up (not supervised) the target follows it: bumpless
    drive.supervised = False
    drive.shaft_reference = drive.target_counts + 10
    rig.cycle()
    assert drive.target_counts == drive.shaft_reference


def test_implausible_feedback_is_refused_and_latched():
    rig = Harness()
    drive = rig.drives["winch_1"]
    shaft, drum = drive.shaft_reference, drive.drum_reference
    rig.clock.now += PERIOD
    rig.sync += 1
    reach = MAX_SPEED * PERIOD       # rad in one SYNC period
    near = shaft + int(0.5 * reach / SCALE)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=near,
                                     drum_angle=drum + 0.5 * reach, source="node 1")
    assert (drive.shaft_reference, drive.drum_reference) == (near, drum + 0.5 * reach)
    # a second sample within the same SYNC interval that moved: dropped, not latched
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=near + 50, source="node 1")
    assert rig.policy.dropped_samples == 1 and drive.shaft_reference == near
    assert not rig.faults
    # a drum jump faster than max_speed: refused, reference kept, latched naming the source
    rig.clock.now += PERIOD
    rig.sync += 1
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         drum_angle=drum + 10.0, source="node 1")
    assert drive.drum_reference == drum + 0.5 * reach
    assert "drum angle" in drive.implausible
    assert rig.policy.implausible_samples == 1
    assert rig.faults and rig.faults[0][:2] == ("winch_1", "implausible drum angle")
    assert "(node 1)" in rig.faults[0][2]
    assert rig.policy.latched_reason.startswith("winch_1: feedback fault: implausible drum")
    # a plausible sample again clears the mark (the latch stays until recovery)
    rig.clock.now += PERIOD
    rig.sync += 1
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)
    assert not drive.implausible and rig.policy.latched_reason


def test_feedback_refused_while_down_is_not_latched_and_nothing_is_judged_before_bring_up():
    rig = Harness()
    drive = rig.drives["winch_2"]
    rig.clock.now += PERIOD
    assert not rig.policy.check_feedback(drive, rig.clock.now, 1, shaft_counts=10 ** 8,
                                         latching=False)
    assert not rig.faults and "shaft angle" in drive.implausible
    fresh = Record("winch_1", CONFIG.winch("winch_1"))
    assert not rig.policy.check_feedback(fresh, rig.clock.now, 1, shaft_counts=5)
    assert fresh.shaft_reference is None and rig.policy.implausible_samples == 1


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_non_finite_feedback_sample_is_refused_and_never_the_reference(signal, value):
    rig = Harness()
    drive = rig.drives["winch_1"]
    shaft, drum = drive.shaft_reference, drive.drum_reference
    rig.clock.now += PERIOD
    rig.sync += 1
    sample = {"shaft_counts": value} if signal == "shaft angle" else {"drum_angle": value}
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, source="node 1",
                                         **sample)
    assert (drive.shaft_reference, drive.drum_reference) == (shaft, drum)
    assert drive.shaft_reference_time == drive.drum_reference_time == 100.0
    assert signal in drive.implausible and rig.policy.implausible_samples == 1
    assert rig.faults and rig.faults[0][:2] == ("winch_1", f"implausible {signal}")
    assert rig.policy.latched_reason.startswith(f"winch_1: feedback fault: implausible {signal}")
    # with a plausible other signal in the same sample: neither is taken
    other = ({"drum_angle": drum + 0.01} if signal == "shaft angle"
             else {"shaft_counts": shaft + 10})
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample, **other)
    assert (drive.shaft_reference, drive.drum_reference) == (shaft, drum)
    # the old reference still judges: a sample near it is plausible, the target stays bounded
    rig.clock.now += PERIOD
    rig.sync += 1
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft + 10,
                                     drum_angle=drum + 0.01)
    assert (drive.shaft_reference, drive.drum_reference) == (shaft + 10, drum + 0.01)
    assert not rig.cycle()
    assert math.isfinite(rig.target("winch_1"))


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_after_a_long_gap_a_jump_is_still_bounded_by_the_feedback_timeout(signal):
    rig = Harness()
    drive = rig.drives["winch_1"]
    shaft, drum = drive.shaft_reference, drive.drum_reference
    gap = 100 * FEEDBACK_TIMEOUT                 # no sample for a long time, SYNCs went on
    rig.clock.now += gap
    rig.sync += round(gap / PERIOD)
    cap = MAX_SPEED * FEEDBACK_TIMEOUT           # rad: the most credited, however long the gap

    def sample(jump: float) -> dict:
        if signal == "shaft angle":
            return {"shaft_counts": shaft + int(round(jump / SCALE))}
        return {"drum_angle": drum + jump}
    # 1.5 x the cap (far less than max_speed x the gap): refused and latched
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, source="node 1",
                                         **sample(1.5 * cap))
    assert (drive.shaft_reference, drive.drum_reference) == (shaft, drum)
    assert rig.faults and rig.faults[0][:2] == ("winch_1", f"implausible {signal}")
    assert f"in {FEEDBACK_TIMEOUT * 1e3:.1f} ms" in rig.faults[0][2]
    # within the cap (more than one SYNC period allows): plausible
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(0.9 * cap))
    assert drive.implausible == {}


def test_motion_credit_counts_syncs_not_reception_times():
    """A drive moves at most one step per SYNC. Answers processed in a bunch (the bridge's
    process held up) are judged by the SYNC intervals they are labelled with, not by the time
    between their processing; and processing time that passed without SYNCs earns no credit
    (only a SYNC sent late does: test_canopen_policy_stamps.py)."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    shaft = drive.shaft_reference
    step = int(MAX_SPEED * PERIOD / SCALE)
    # two SYNC intervals, a step each, received 0.1 ms apart: plausible
    for k in (1, 2):
        rig.sync += 1
        rig.clock.now += 1e-4
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + k * step), k
    # a long hold-up with one SYNC: one step is credited, not the time's worth
    rig.clock.now += 10 * FEEDBACK_TIMEOUT
    rig.sync += 1
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + 5 * step, latching=False)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                     shaft_counts=shaft + 3 * step)


def test_answers_processed_late_in_one_interval_credit_the_syncs_they_answered():
    """Three answers (SYNCs k, k+1, k+2) processed together in interval k+2: the first is
    taken, the two later ones dropped, and the reference's credit goes back one SYNC per
    dropped answer, never past the reference before it: the answer to k+3 may be three steps
    on, not four; a burst in the next interval buys nothing more."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    shaft = drive.shaft_reference
    step = int(MAX_SPEED * PERIOD / SCALE)
    rig.sync += 1
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft)
    rig.sync += 2                                       # interval k+2 (k = this one - 2)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft + step)
    for k in (2, 3):
        assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                             shaft_counts=shaft + k * step)
    assert drive.shaft_reference == shaft + step and rig.policy.dropped_samples == 2
    rig.sync += 1
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + 5 * step, latching=False)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft + 4 * step)
    # repeats cannot age a reference past the one before it
    for _ in range(10):
        assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                             shaft_counts=shaft + 5 * step)
    rig.sync += 1
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + 7 * step, latching=False)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft + 6 * step)
    assert not rig.faults


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_standstill_answer_in_the_references_interval_keeps_its_credit(signal):
    """Answers to SYNCs 1-4 processed in intervals 3, 3, 3, 4, moving 0, 0, 1, 1 steps: the
    second (no motion) is taken without resetting the credit, the third is a dropped repeat,
    and the fourth, two steps from the first, is plausible; one step more is not. After a
    normal take, two steps in the next interval are refused."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    shaft_signal = signal == "shaft angle"
    base = drive.shaft_reference if shaft_signal else drive.drum_reference
    step_units = MAX_SPEED * PERIOD / SCALE if shaft_signal else MAX_SPEED * PERIOD

    def sample(steps):
        value = base + steps * step_units
        return {"shaft_counts": int(round(value))} if shaft_signal else {"drum_angle": value}
    rig.sync = 3
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(0))
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(0))
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(1))
    rig.sync = 4
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(3.2),
                                         latching=False)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(2))
    rig.sync = 5
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(4.2),
                                         latching=False)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(3))
    rig.sync = 6
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync, **sample(5),
                                         latching=False)
    assert not rig.faults


def test_a_second_bring_up_counts_from_its_own_reading():
    rig = Harness()
    drive = rig.drives["winch_1"]
    step = int(MAX_SPEED * PERIOD / SCALE)
    shaft = drive.shaft_reference
    for _ in range(3):                                  # repeats age the first reference
        rig.sync += 1
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft)
        assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                             shaft_counts=shaft + step)
    rig.sync += 40
    rig.policy.start_from(drive, shaft, drive.drum_reference, rig.sync)
    rig.sync += 1
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + 2 * step, latching=False)
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, shaft_counts=shaft + step)


def test_a_drive_the_bridge_has_not_enabled_is_sent_its_plausible_position():
    rig = Harness()
    drive, other = rig.drives["winch_1"], rig.drives["winch_2"]
    # being brought up: not enabled by the bridge, not supervised, not OPERATION ENABLED; it
    # sits slack, below the force window (f = 0 < f_min)
    drive.enabled, drive.supervised = False, False
    drive.cia402_state = Cia402State.SWITCH_ON_DISABLED
    low, _high = drive.config.target_window_counts(drive.drum_reference)
    assert drive.shaft_reference < low
    commands = {"winch_1": safe_angle(0.1) + 0.5, "winch_2": safe_angle(-0.2) + 0.5}
    step = drive.config.counts_step(MAX_SPEED, PERIOD)
    assert not rig.cycle()
    assert drive.target_counts == drive.shaft_reference
    for _ in range(20):
        # fresh commands of every winch, and the drive creeps plausibly: none is followed
        assert not rig.policy.accept_commands(commands, running=True)
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=drive.shaft_reference + 50)
        assert not rig.cycle()
        assert drive.target_counts == drive.shaft_reference      # not clamped, no command
        assert drive.holding_safe and other.holding_safe and not rig.policy.following
    assert drive.target_counts < low
    assert "waiting for a fresh command" in rig.policy.reason("running", True)
    # an implausible sample is no position to send: the target stays at the plausible one
    plausible = drive.shaft_reference
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=plausible + 10 ** 6, latching=False)
    assert not rig.cycle()
    assert drive.target_counts == plausible
    # enabled by the bridge: the commands are followed (within the window, rate-limited)
    drive.implausible.clear()
    drive.enabled, drive.supervised = True, True
    drive.cia402_state = Cia402State.OPERATION_ENABLED
    assert rig.policy.accept_commands(commands, running=True)
    assert rig.cycle()
    assert drive.target_counts == plausible + step     # from its position, one step at most


def test_the_first_target_after_start_is_the_drives_position():
    rig = Harness()
    drive = rig.drives["winch_1"]
    config = drive.config
    # bring-up read a position far above the window and away from safe pretension
    position = config.counts_from_shaft_angle(safe_angle(0.3) + 7.0)
    rig.policy.start_from(drive, position, 0.3, rig.sync)
    assert drive.target_counts == drive.shaft_reference == position     # enabling: no jump
    assert drive.drum_reference == 0.3
    low, high = config.target_window_counts(0.3)
    assert position > high
    # the first cycle moves from there by one safe-ramp step towards the window
    assert not rig.cycle()
    assert drive.target_counts == position - config.counts_step(SAFE_RAMP, PERIOD)
    # a drive not yet enabled is sent the position itself
    fresh = Record("winch_1", config, enabled=False, supervised=False,
                   cia402_state=Cia402State.READY_TO_SWITCH_ON)
    rig.policy.start_from(fresh, position, 0.3, rig.sync)
    rig.policy.update_target(fresh, False)
    assert fresh.target_counts == position


def test_an_answer_that_came_a_sync_late_leaves_the_next_one_a_step_more():
    """A drive answers each SYNC once: when two samples land in one SYNC interval, one of them
    answered the SYNC before and came late. The next sample, one period on, may then be two
    steps from the reference (the drive moved over two SYNCs), but not three; a burst of such
    repeats credits no more than that one step."""
    for burst in (1, 20):
        rig = Harness()
        drive = rig.drives["winch_1"]
        shaft = drive.shaft_reference
        step = int(MAX_SPEED * PERIOD / SCALE)          # counts the drive moves in one SYNC
        rig.clock.now += PERIOD
        rig.sync += 1
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + step)
        for _ in range(burst):                           # the same interval again: dropped
            assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                                 shaft_counts=shaft + 2 * step)
        assert drive.shaft_reference == shaft + step and not rig.faults
        rig.clock.now += PERIOD
        rig.sync += 1
        assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                             shaft_counts=shaft + 4 * step, latching=False)
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=shaft + 3 * step), burst
        assert drive.shaft_reference == shaft + 3 * step
