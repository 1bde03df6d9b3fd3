"""reathm_bringup.rehearsal: which errors of the rig rehearsal are faults of the run (up to the
emulator's end of experiment) and which come after it (the bridge's link to the emulator
breaking as the emulator exits)."""
from types import SimpleNamespace

from reathm_bringup.bagdata import DiagnosticRecord
from reathm_bringup.rehearsal import _errors, _run_end

BROKEN_PIPE = "CAN bus socketcand can0: internal error in the CAN cycle: BrokenPipeError"
SUMMARY = {"messages_lost": {"window": [100.0, 160.0]}}


def _record(*entries):
    return SimpleNamespace(diagnostics=[DiagnosticRecord(log_time, name, level, message, {})
                                        for log_time, name, level, message in entries])


def test_the_run_ends_at_the_emulators_end_of_experiment():
    record = _record((159.0, "rig_emulator: rig emulator", 0, "experiment finished"),
                     (159.5, "canopen_bridge: CAN bus", 2, BROKEN_PIPE))
    assert _run_end(record, SUMMARY) == (159.0, "emulator")
    assert _errors(record, 159.0) == ([], [f"canopen_bridge: CAN bus: {BROKEN_PIPE}"])


def test_without_its_end_in_the_bag_the_experiments_window_ends_the_run():
    """The emulator's last status did not reach the bag: the run still ends with the
    experiment (release + duration), so the link breaking after it is no fault of the run."""
    record = _record((160.05, "canopen_bridge: CAN bus", 2, BROKEN_PIPE))
    assert _run_end(record, SUMMARY) == (160.0, "window")
    faults, after = _errors(record, 160.0)
    assert faults == [] and len(after) == 1


def test_an_error_during_the_run_stays_a_fault():
    record = _record((130.0, "canopen_bridge: CAN bus", 2, BROKEN_PIPE),
                     (160.05, "canopen_bridge: CAN bus", 2, BROKEN_PIPE))
    faults, after = _errors(record, _run_end(record, SUMMARY)[0])
    assert faults == [f"canopen_bridge: CAN bus: {BROKEN_PIPE}"] and after == []


def test_a_run_never_released_has_no_end_and_every_error_is_a_fault():
    record = _record((20.0, "rig_emulator: rig emulator", 2, "the loop never closed"))
    assert _run_end(record, {"messages_lost": {"error": "no release"}}) == (None, "none")
    assert _errors(record, None) == (["rig_emulator: rig emulator: the loop never closed"], [])
