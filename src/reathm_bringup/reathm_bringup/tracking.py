"""Force tracking of a run, read from its bag (ROS-free): how well each winch applied f_c.

Per winch, from /reathm/winch/<name>/state (the measured force f_m at its acquisition stamps)
and /reathm/winch/<name>/controller (the f_c each control cycle used, the active controller,
safe mode), on the uniform grid of the state's sample period:

    e_k = f'(t_k) - f_c(t_k),   f' = f_m low-passed at 10 Hz (second-order Butterworth,
                                     phase-free), as in J-3 post-processing;
    MAE* = mean |e_k - b_0|,    b_0 = mean e_k  (J-3 eq. (6)), with the bias b_0 and max |e_k|.

Samples count from ``warmup`` after the start of the run and from ``settle_time`` after the
start of each controller phase, outside safe mode and drive faults (both reported as shares of
the run) and the second after them: the windows of reathm-cosim
(``cosim.warmup``, ``cosim.settle_time`` when the run played a scenario file), so a graph run
and the co-simulation of the same scenario give comparable figures. The start of the run is the
force profile's start (force_profile diagnostics), else the simulator's release, else the first
f_c. A phase is a stretch with one controller name, e.g. J-3 Test 9's (7) -> (17) -> (21).

:func:`can_facts` collects what the canopen_bridge node reported on /diagnostics: SYNC cycles
and overruns, per drive its CiA 402 and NMT state, the age of the states at publication, and
every error it raised.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from reathm_bringup.bagdata import RunRecord, Series
from reathm_common.params import get_float
from reathm_sim.metrics import MAE_FILTER_CUTOFF, lowpass, mae_star
from reathm_sim.scenarios import DEFAULT_SETTLE_TIME, DEFAULT_WARMUP

__all__ = ["TrackingTrace", "PhaseTracking", "WinchTracking", "tracking_winches",
           "tracking_windows", "run_start", "tracking_trace", "analyse_trace",
           "analyse_tracking", "can_facts", "tracking_headline", "tracking_plot"]

_MIN_SAMPLES = 20
#: s after a safe-mode or drive-fault episode left out of MAE* (the force returning from the
#: held pretension is no tracking of f_c); the episodes themselves are reported as shares.
RECOVERY_TIME = 1.0


@dataclass(frozen=True)
class TrackingTrace:
    """One winch on a uniform time grid (stamp seconds)."""

    winch: str
    sample_period: float        # s
    time: np.ndarray            # s, stamps of the grid
    measured_force: np.ndarray  # N, f_m interpolated onto the grid
    filtered_force: np.ndarray  # N, f'
    target_force: np.ndarray    # N, f_c in use (NaN where none is known)
    safe_mode: np.ndarray       # bool, the controller held the safe pretension
    drive_fault: np.ndarray     # bool, the winch state reported a fault (the drive side holds)
    controller: np.ndarray      # str, the active controller

    @property
    def error(self) -> np.ndarray:
        """f' - f_c, N."""
        return self.filtered_force - self.target_force


@dataclass(frozen=True)
class PhaseTracking:
    """The figures of one controller phase (times in s since the start of the run)."""

    controller: str
    start: float
    end: float
    samples: int              # in the MAE* (settled, outside safe mode)
    mae_star: float           # N, J-3 eq. (6)
    bias: float               # N, b_0
    max_abs_error: float      # N, max |f' - f_c|
    mae: float                # N, mean |f' - f_c| (not bias-adjusted)


@dataclass(frozen=True)
class WinchTracking:
    winch: str
    sample_period: float       # s
    state_rate: float          # Hz, winch state samples per second of stamps
    start_time: float          # s, stamp of the start of the run
    safe_mode_fraction: float  # share of the grid after warm-up in safe mode
    drive_fault_fraction: float  # share of the grid after warm-up with a drive fault
    phases: tuple[PhaseTracking, ...]

    def as_dict(self) -> dict[str, Any]:
        result = asdict(self)
        result["phases"] = [asdict(phase) for phase in self.phases]
        return result


def tracking_winches(record: RunRecord) -> list[str]:
    """Winches with both a state and a controller topic in the bag."""
    names = []
    for topic in sorted(record.topics):
        parts = topic.split("/")
        if len(parts) == 5 and parts[1:3] == ["reathm", "winch"] and parts[4] == "state":
            if f"/reathm/winch/{parts[3]}/controller" in record.topics:
                names.append(parts[3])
    return names


def tracking_windows(params: Mapping[str, Any]) -> tuple[float, float]:
    """(warmup, settle_time) in s: the scenario's (with reathm-cosim's defaults,
    reathm_sim.scenarios.DEFAULT_WARMUP and DEFAULT_SETTLE_TIME), or DEFAULT_WARMUP and 0 s
    for a run that played no scenario file."""
    scenario = "cosim.name" in params
    return (get_float(params, "cosim.warmup", DEFAULT_WARMUP, minimum=0.0),
            get_float(params, "cosim.settle_time", DEFAULT_SETTLE_TIME if scenario else 0.0,
                      minimum=0.0))


def run_start(record: RunRecord) -> float | None:
    """Stamp seconds of the start of the run (module docstring), None without any f_c."""
    for key in ("profile_start", "release_time"):
        for entry in record.diagnostics:
            if key in entry.values:
                try:
                    return float(entry.values[key])
                except ValueError:
                    continue
    if "/reathm/cables/target" in record.topics and len(record.topics["/reathm/cables/target"]):
        return float(np.min(record.topics["/reathm/cables/target"].stamp))
    return None


def _ordered(series: Series) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(series.stamp, kind="stable")
    return series.stamp[order], order


def tracking_trace(record: RunRecord, winch: str, cutoff: float = MAE_FILTER_CUTOFF
                   ) -> TrackingTrace:
    """The winch's measured, filtered and target force on the state's uniform sample grid.

    Raises ValueError when the bag holds too few samples of the winch to filter."""
    state = record.series(f"/reathm/winch/{winch}/state")
    stamps, order = _ordered(state)
    forces = state.values["force"][order]
    faults = (state.values["fault"][order].astype(bool) if "fault" in state.values
              else np.zeros(stamps.size, bool))
    keep = np.concatenate(([True], np.diff(stamps) > 0.0)) & np.isfinite(forces)
    stamps, forces, faults = stamps[keep], forces[keep], faults[keep]
    if stamps.size < _MIN_SAMPLES:
        raise ValueError(f"{winch}: {stamps.size} winch states, too few to analyse")
    period = float(np.median(np.diff(stamps)))
    grid = stamps[0] + period * np.arange(int(math.floor((stamps[-1] - stamps[0]) / period)) + 1)
    measured = np.interp(grid, stamps, forces)
    filtered = lowpass(measured, period, cutoff)
    fault = faults[np.clip(np.searchsorted(stamps, grid, side="right") - 1, 0, stamps.size - 1)]

    controller = record.series(f"/reathm/winch/{winch}/controller")
    c_stamps, c_order = _ordered(controller)
    c_target = controller.values["target_force"][c_order].astype(float)
    c_safe = controller.values["safe_mode"][c_order].astype(bool)
    c_names = (controller.values["controller"][c_order] if "controller" in controller.values
               else np.full(c_stamps.size, "unknown"))
    good = ~c_safe & np.isfinite(c_target)
    if np.any(good):
        target = np.interp(grid, c_stamps[good], c_target[good], left=np.nan, right=np.nan)
    else:
        target = np.full(grid.size, np.nan)
    index = np.searchsorted(c_stamps, grid, side="right") - 1
    before = index < 0
    index = np.clip(index, 0, max(c_stamps.size - 1, 0))
    safe = np.where(before, True, c_safe[index]) if c_stamps.size else np.ones(grid.size, bool)
    # Before the first recorded cycle (the recorder subscribes once it discovers the topic)
    # the phase is the first one recorded; those samples stay out as "safe" (nothing known).
    names = c_names[index] if c_stamps.size else np.full(grid.size, "none")
    return TrackingTrace(winch=winch, sample_period=period, time=grid, measured_force=measured,
                         filtered_force=filtered, target_force=target, safe_mode=safe,
                         drive_fault=fault, controller=names)


def analyse_trace(trace: TrackingTrace, start_time: float, warmup: float, settle_time: float,
                  state_rate: float = math.nan, cutoff: float = MAE_FILTER_CUTOFF,
                  recovery_time: float = RECOVERY_TIME) -> WinchTracking:
    """J-3 eq. (6) per controller phase of one winch (module docstring)."""
    error = trace.error
    time = trace.time
    in_run = time >= start_time
    after_warmup = time >= start_time + warmup
    # Left out: safe mode and drive faults, the filter's reach (3 / cutoff) before them, where
    # f' already carries the held force, and RECOVERY_TIME after them, while the force comes
    # back from the held pretension (``recovery_time``).
    held = trace.safe_mode | trace.drive_fault
    if held.any():
        before = int(math.ceil(3.0 / (cutoff * trace.sample_period)))
        after = int(math.ceil(recovery_time / trace.sample_period))
        kernel = np.ones(before + after + 1)
        spread = np.convolve(held.astype(float), kernel, mode="full")[before:before + held.size]
        held = spread > 0.0
    valid = after_warmup & ~held & np.isfinite(error)
    phases = []
    run_index = np.flatnonzero(in_run)
    if run_index.size:
        names = trace.controller[run_index]
        changes = np.flatnonzero(names[1:] != names[:-1]) + 1
        starts = np.concatenate(([0], changes))
        ends = np.concatenate((changes, [names.size]))
        for first, last in zip(starts, ends):
            span = run_index[first:last]
            phase_start = start_time if first == 0 else float(time[span[0]])
            mask = np.zeros(time.size, bool)
            mask[span] = True
            settled = valid & mask & (time >= phase_start + settle_time)
            errors = error[settled]
            phases.append(PhaseTracking(
                controller=str(names[first]), start=phase_start - start_time,
                end=float(time[span[-1]] + trace.sample_period - start_time),
                samples=int(errors.size), mae_star=mae_star(errors),
                bias=float(errors.mean()) if errors.size else math.nan,
                max_abs_error=float(np.max(np.abs(errors))) if errors.size else math.nan,
                mae=float(np.mean(np.abs(errors))) if errors.size else math.nan))
    considered = after_warmup & np.isfinite(trace.filtered_force)
    safe_fraction = float(np.mean(trace.safe_mode[considered])) if considered.any() else math.nan
    fault_fraction = (float(np.mean(trace.drive_fault[considered])) if considered.any()
                      else math.nan)
    return WinchTracking(winch=trace.winch, sample_period=trace.sample_period,
                         state_rate=state_rate, start_time=start_time,
                         safe_mode_fraction=safe_fraction, drive_fault_fraction=fault_fraction,
                         phases=tuple(phases))


def analyse_tracking(record: RunRecord, warmup: float | None = None,
                     settle_time: float | None = None, cutoff: float = MAE_FILTER_CUTOFF,
                     recovery_time: float = RECOVERY_TIME) -> dict[str, Any]:
    """The tracking section of the report: every winch with state and controller topics."""
    default_warmup, default_settle = tracking_windows(record.parameters)
    warmup = default_warmup if warmup is None else warmup
    settle_time = default_settle if settle_time is None else settle_time
    start = run_start(record)
    result: dict[str, Any] = {"filter_cutoff_hz": cutoff, "warmup": warmup,
                              "settle_time": settle_time, "recovery_time": recovery_time,
                              "start_time": start, "winches": {}}
    for winch in tracking_winches(record):
        try:
            trace = tracking_trace(record, winch, cutoff)
        except ValueError as error:
            result["winches"][winch] = {"error": str(error)}
            continue
        state = record.series(f"/reathm/winch/{winch}/state")
        span = float(np.ptp(state.stamp)) if len(state) > 1 else 0.0
        rate = (len(state) - 1) / span if span > 0.0 else math.nan
        begin = start if start is not None else float(trace.time[0])
        result["winches"][winch] = analyse_trace(trace, begin, warmup, settle_time, rate,
                                                 cutoff, recovery_time).as_dict()
    can = can_facts(record)
    if can is not None:
        result["can"] = can
    return _json_ready(result)


def _json_ready(value: Any) -> Any:
    """NaN -> None, numpy scalars -> Python (summary.json is strict JSON)."""
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(item) for item in value]
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def can_facts(record: RunRecord) -> dict[str, Any] | None:
    """What a canopen_bridge reported on /diagnostics (None when no bridge ran)."""
    bus = [entry for entry in record.diagnostics if "sync_cycles" in entry.values]
    if not bus:
        return None
    last = bus[-1]
    facts: dict[str, Any] = {"status": last.name, "message": last.message}
    for key in ("sync_period_ms", "sync_cycles", "sync_overruns"):
        try:
            facts[key] = float(last.values[key])
        except (KeyError, ValueError):
            facts[key] = None
    facts["bus_error"] = last.values.get("bus_error", "")
    drives: dict[str, dict[str, Any]] = {}
    for entry in record.diagnostics:
        if "cia402_state" in entry.values:
            drives[entry.name] = {key: entry.values.get(key) for key in (
                "cia402_state", "nmt_state", "fault", "states_published", "rejected_commands",
                "state_age_median_ms", "state_age_p99_ms")}
    facts["drives"] = drives
    bridges = {entry.name.split(":")[0] for entry in bus}
    facts["errors"] = sorted({f"{entry.name}: {entry.message}" for entry in record.diagnostics
                              if entry.level >= 2 and entry.name.split(":")[0] in bridges})
    return facts


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def tracking_headline(tracking: Mapping[str, Any]) -> list[str]:
    """The report's headline lines of the tracking section."""
    lines = []
    for winch, entry in tracking.get("winches", {}).items():
        if "error" in entry:
            lines.append(f"force tracking {winch}: {entry['error']}")
            continue
        for phase in entry["phases"]:
            if not phase["samples"]:   # e.g. the instant before the first controller switch
                continue
            lines.append(
                f"force tracking {winch} [{phase['controller']}, {phase['start']:.0f}-"
                f"{phase['end']:.0f} s]: MAE* {phase['mae_star']:.4f} N (J-3 eq. 6, f' at "
                f"{tracking['filter_cutoff_hz']:g} Hz), bias {phase['bias']:+.4f} N, "
                f"max |f' - f_c| {phase['max_abs_error']:.3f} N")
        fraction = _number(entry["safe_mode_fraction"])
        faults = _number(entry["drive_fault_fraction"])
        lines.append(f"{winch}: winch states at {_number(entry['state_rate']):.1f} Hz; after "
                     f"warm-up, controller in safe mode {fraction * 100:.2f} % and drive "
                     f"faulted {faults * 100:.2f} % of the time (both left out of MAE*)")
    can = tracking.get("can")
    if can:
        line = (f"CAN: {can['sync_cycles']:.0f} SYNC cycles of {can['sync_period_ms']:g} ms, "
                f"{can['sync_overruns']:.0f} overruns")
        for name, drive in can["drives"].items():
            line += (f"; {name.split(': ')[-1]} {drive['cia402_state']}, state age median "
                     f"{_number(drive['state_age_median_ms']):.2f} ms p99 "
                     f"{_number(drive['state_age_p99_ms']):.2f} ms")
        line += f"; {len(can['errors'])} error(s) reported"
        lines.append(line)
    return lines


def tracking_plot(record: RunRecord, tracking: Mapping[str, Any], out, outputs=None) -> list[str]:
    """tracking.png: per winch f_c and f' against time since the start of the run, and the
    error f' - f_c with the controller phases. Returns the file names written. With
    ``outputs`` (a reathm_common.output.StagedOutputs) the file is staged there, to be renamed
    into place with the rest of the report."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    winches = [name for name, entry in tracking.get("winches", {}).items() if "error" not in entry]
    if not winches:
        return []
    figure, axes = plt.subplots(2 * len(winches), 1, figsize=(10, 3.2 * 2 * len(winches)),
                                sharex=True, squeeze=False)
    for row, winch in enumerate(winches):
        entry = tracking["winches"][winch]
        trace = tracking_trace(record, winch, tracking["filter_cutoff_hz"])
        time = trace.time - entry["start_time"]
        stride = max(1, trace.time.size // 20000)
        force_axis, error_axis = axes[2 * row, 0], axes[2 * row + 1, 0]
        force_axis.plot(time[::stride], trace.measured_force[::stride], color="0.75", lw=0.5,
                        label="f_m (load cell)")
        force_axis.plot(time[::stride], trace.filtered_force[::stride], lw=0.9,
                        label=f"f' (f_m at {tracking['filter_cutoff_hz']:g} Hz)")
        force_axis.plot(time[::stride], trace.target_force[::stride], "--", lw=0.9, label="f_c")
        force_axis.set(ylabel="force [N]", title=f"Force tracking, {winch}")
        error = np.where(trace.safe_mode, np.nan, trace.error)
        error_axis.plot(time[::stride], error[::stride], lw=0.6, color="tab:red")
        for phase in entry["phases"]:
            if not phase["samples"]:
                continue
            error_axis.axvline(phase["start"], color="k", lw=0.6)
            force_axis.axvline(phase["start"], color="k", lw=0.6)
            error_axis.text(phase["start"], 1.0, f" {phase['controller']}: MAE* "
                            f"{phase['mae_star']:.3f} N",
                            transform=error_axis.get_xaxis_transform(), va="top", fontsize=8)
        analysed = (time >= tracking["warmup"]) & np.isfinite(error)
        if analysed.any():   # scale to the analysed part, not the start-up transient
            reach = 1.2 * float(np.max(np.abs(error[analysed])))
            error_axis.set_ylim(-reach, reach)
            error_axis.axvspan(time[0], tracking["warmup"], color="0.9")
        error_axis.set(ylabel="f' - f_c [N]")
        force_axis.grid(True)
        error_axis.grid(True)
        force_axis.legend(fontsize=7, loc="lower right")
    axes[-1, 0].set(xlabel="time since the start of the run [s]")
    figure.tight_layout()
    target = out / "tracking.png"
    figure.savefig(target if outputs is None else outputs.stage(target), dpi=110)
    plt.close(figure)
    return ["tracking.png"]
