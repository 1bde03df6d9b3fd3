"""The four sources of load actuation error of thesis Table 2.1, from a run's bag (ROS-free).

Thesis section 2.3 (Fig. 2.11) follows the numerically calculated load w_I through delay
compensation (w_ref), force allocation (f_c, eq. 2.7), the winch force controllers and the
load cells to the load w = W(eta) f that the cables apply (eq. 2.4, forces in {a}, moments
about O^b). Table 2.1 names the error of each step:

    (1) delay-induced force error      w_ref - w_I
    (2) force allocation error         (W - W_hat) f_c
    (3) force estimation error         W (f - f_hat)
    (4) target force tracking error    W (f_hat - f_c)

This module evaluates them on a recorded run (:class:`reathm_bringup.bagdata.RunRecord`),
per controlled DOF of the rig (``rig.controlled_dofs``, e.g. x, y, yaw), so that they add up
to the total load error w - w_I. The definitions, made exact:

* **Sample instants.** Everything is evaluated at the simulator's sample instants t, the
  stamps of /reathm/sim/cable_forces (the uniform 200 Hz grid; the winch states and
  /reathm/sim/pose of a sample carry the same stamp).
* **W** = W(eta(t)) (eq. 2.4, :func:`reathm_allocation.kinematics.structure_matrix`, rows of
  the controlled DOFs) at the TRUE hybrid pose eta(t) (/reathm/sim/pose).
* **w_I(t)** is the run's numerical substructure model evaluated at the true pose and time t:
  built from the run's recorded parameters
  (:func:`reathm_numerical.config.substructure_factory_from_params`) and driven by a
  :class:`reathm_numerical.substructure.SubstructureStepper` over the whole true pose series
  (started at its first sample, as the numerical_substructure node drives it over the
  measured poses), so stateful models (MoorDyn) work too. The velocity is the stepper's
  backward difference of consecutive true poses (its default rate window of 2): they carry
  no noise, so a wider window that a run may configure for the measured poses
  (``numerical.pose_rate_window``) would only add lag here. The model's clock is the one
  the run's model had: the stamp (ROS time) for a DDS run, sim time (stamp minus the stamp
  of the first simulator sample, sim time 0) for an in-process run.
* **f(t)** are the true tensions (/reathm/sim/cable_forces), **f_hat(t)** the measured ones:
  the force of the winch states (/reathm/winch/<name>/state) of the same sample (stamp).
* **f_c(t)** is the target force vector IN EFFECT at t: the last /reathm/cables/target
  received by t, by the bag's log (receive) time; a receipt within :data:`TIME_TOLERANCE` of
  t counts as received by t (the bag's clocks are integer nanoseconds read as float seconds).
  Over DDS the recorder's receipt stands for the winch controllers' (or, with ideal
  actuators, the simulator's); where a theta_c carrying its stamp was received earlier, that
  receipt does (:func:`target_receipts`: a control process that hands f_c to its controllers
  directly writes f_c's DDS copy after they had it).
* **w_ref(t)** is the /reathm/load/reference with the same stamp as that f_c (the pose
  acquisition time of the chain), in the controlled DOFs.
* **W_hat f_c** = w_ref + the allocation's own residual: ``AllocationStatus.load_error``
  (W_hat f_c - w_ref, nonzero when the slack is active) of the same stamp. W_hat is W at the
  measured pose the allocation used. So source (2) is W f_c - w_ref, reported split into
  (W - W_hat) f_c (the pose: delay and noise of the motion capture, a mischaracterised rig)
  and the allocation residual.

With these, (1) + (2) + (3) + (4) = (w_ref - w_I) + (W f_c - w_ref) + W (f - f_hat)
+ W (f_hat - f_c) = W f - w_I, the total, exactly: the identity residual is float rounding.
Since w_I is taken at the true pose and w_ref was computed from the measured one, (1) holds
the pose's own errors too (operation (c) of thesis 2.3: the motion capture's delay and
noise, through the prediction), besides the delay and the extrapolation error.

Samples left out (counted in :class:`SampleSelection`): those before the release (the
platform held; the ``release_time`` the simulator reports; all samples when the run reports
none), those before the first f_c in effect, and those of which a message is missing from the
bag (a true pose, a winch state, the w_ref or the allocation status of the f_c's stamp: a DDS
recorder can lose a best-effort message) or for which the model gave no w_I.

Typical use::

    sources = load_error_sources(read_run(bag))
    sources.rms_by_dof()["delay_induced"]["x"]     # N
    sources.identity_residual()                    # max |(1)+(2)+(3)+(4) - total|
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from reathm_allocation.kinematics import structure_matrix
from reathm_bringup.bagdata import RunRecord, Series, release_time
from reathm_common.params import ParameterError
from reathm_common.rig import DOF_NAMES, Rig, rig_from_params
from reathm_numerical.config import substructure_factory_from_params, velocity_gap_from_params
from reathm_numerical.substructure import SubstructureStepper

__all__ = ["SOURCE_NAMES", "ALLOCATION_PARTS", "TIME_TOLERANCE", "LoadErrorDataError",
           "SampleSelection", "LoadErrorSources", "load_error_sources", "match_stamps",
           "targets_in_effect", "dof_unit", "load_error_summary"]

#: The four sources of thesis Table 2.1, in its order.
SOURCE_NAMES = ("delay_induced", "force_allocation", "force_estimation",
                "target_force_tracking")
#: The two parts of source (2): (W - W_hat) f_c, and the allocation's residual
#: W_hat f_c - w_ref.
ALLOCATION_PARTS = ("allocation_structure_matrix", "allocation_residual")
#: s: stamps this close are the same stamp, a receipt this close to a sample instant is by it.
TIME_TOLERANCE = 1e-6

SAMPLE_TOPIC = "/reathm/sim/cable_forces"
TRUE_POSE_TOPIC = "/reathm/sim/pose"
TARGET_TOPIC = "/reathm/cables/target"
REFERENCE_TOPIC = "/reathm/load/reference"
STATUS_TOPIC = "/reathm/allocation/status"
_WRENCH_FIELDS = ("fx", "fy", "fz", "mx", "my", "mz")
_POSE_FIELDS = ("x", "y", "z", "roll", "pitch", "yaw")


class LoadErrorDataError(ValueError):
    """The run lacks what the sources need (a topic, a release, a matching sample); the
    message says what."""


def dof_unit(dof_name: str) -> str:
    """N for a force DOF (x, y, z), N m for a moment DOF (roll, pitch, yaw)."""
    return "N" if DOF_NAMES.index(dof_name) < 3 else "N m"


def match_stamps(stamps: np.ndarray, queries: np.ndarray,
                 tolerance: float = TIME_TOLERANCE) -> np.ndarray:
    """For each of ``queries``, the index of the entry of ``stamps`` with the same stamp
    (within ``tolerance``), -1 where there is none. ``stamps`` need not be sorted; of equal
    stamps the last one recorded is taken."""
    stamps = np.asarray(stamps, dtype=float)
    queries = np.asarray(queries, dtype=float)
    result = np.full(queries.shape, -1, dtype=int)
    if stamps.size == 0 or queries.size == 0:
        return result
    order = np.argsort(stamps, kind="stable")
    ordered = stamps[order]
    # The last entry <= query + tolerance, then is it within tolerance of the query?
    position = np.searchsorted(ordered, queries + tolerance, side="right") - 1
    found = position >= 0
    close = np.zeros(queries.shape, dtype=bool)
    close[found] = np.abs(ordered[position[found]] - queries[found]) <= tolerance
    result[close] = order[position[close]]
    return result


def targets_in_effect(sample_times: np.ndarray, receive_times: np.ndarray,
                      tolerance: float = TIME_TOLERANCE) -> np.ndarray:
    """For each sample instant, the index of the target received last by then (receive time
    <= t + ``tolerance``), -1 before the first. ``receive_times`` in the order received
    (non-decreasing, as the bag's log times are read back)."""
    receive_times = np.asarray(receive_times, dtype=float)
    if np.any(np.diff(receive_times) < 0.0):
        raise ValueError("receive_times must be non-decreasing (the order received)")
    return np.searchsorted(receive_times, np.asarray(sample_times, dtype=float) + tolerance,
                           side="right") - 1


def target_receipts(record: RunRecord, targets: Series) -> np.ndarray:
    """When each f_c of ``targets`` reached the winch controllers, as the bag shows it: its
    own receipt, or the first receipt of a theta_c (not a safe-pretension one) carrying its
    stamp where that came earlier. A control process that hands f_c to its controllers
    directly writes f_c's DDS copy after they had it and published theta_c (docs/
    ARCHITECTURE.md, "Processes"). Each receipt is no later than the next one's, so they keep
    the order received."""
    receipts = np.array(targets.log_time, dtype=float)
    for topic in sorted(record.topics):
        if not (topic.startswith("/reathm/winch/") and topic.endswith("/command")):
            continue
        commands = record.series(topic)
        normal = ~commands.values["safe_mode"].astype(bool)
        index = match_stamps(commands.stamp[normal], targets.stamp)
        found = index >= 0
        receipts[found] = np.minimum(receipts[found], commands.log_time[normal][index[found]])
    return np.minimum.accumulate(receipts[::-1])[::-1]


@dataclass(frozen=True)
class SampleSelection:
    """Which simulator samples the sources use, and why the others are left out."""

    recorded: int                    # samples of /reathm/sim/cable_forces
    used: int
    before_release: int
    before_first_target: int
    unmatched: dict[str, int]        # per missing message (topic), among the rest
    no_numerical_load: int           # the model refused the pose or failed
    release_time: float | None       # stamp s, None: the run reports no release
    numerical_model_failure: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"recorded": self.recorded, "used": self.used,
                "left_out": {"before_release": self.before_release,
                             "before_first_target": self.before_first_target,
                             "message_missing": dict(self.unmatched),
                             "no_numerical_load": self.no_numerical_load},
                "numerical_model_failure": self.numerical_model_failure,
                "release_time": self.release_time,
                "rule": "simulator sample instants (/reathm/sim/cable_forces stamps) from the "
                        "release on, once an f_c is in effect (received by the sample "
                        "instant), with the true pose, every winch state, and the w_ref and "
                        "allocation status of the f_c's stamp in the bag"}


@dataclass(frozen=True)
class LoadErrorSources:
    """The sources of thesis Table 2.1 at the used sample instants (module docstring).

    Every load array has shape (k, m): k used samples, m controlled DOFs (``dof_names``),
    N or N m (:func:`dof_unit`), forces in {a}, moments about O^b.
    """

    dof_names: tuple[str, ...]
    times: np.ndarray                   # stamp s of each used sample, shape (k,)
    target_stamps: np.ndarray           # stamp of the f_c in effect at each, shape (k,)
    numerical_load: np.ndarray          # w_I at the true pose
    applied_load: np.ndarray            # w = W f
    delay_induced: np.ndarray           # (1) w_ref - w_I
    allocation_structure_matrix: np.ndarray   # (W - W_hat) f_c
    allocation_residual: np.ndarray     # W_hat f_c - w_ref (AllocationStatus.load_error)
    force_estimation: np.ndarray        # (3) W (f - f_hat)
    target_force_tracking: np.ndarray   # (4) W (f_hat - f_c)
    selection: SampleSelection

    @property
    def force_allocation(self) -> np.ndarray:
        """(2) W f_c - w_ref = (W - W_hat) f_c + the allocation residual."""
        return self.allocation_structure_matrix + self.allocation_residual

    @property
    def total(self) -> np.ndarray:
        """The total load error w - w_I = W f - w_I."""
        return self.applied_load - self.numerical_load

    @property
    def target_ages(self) -> np.ndarray:
        """s, t minus the stamp of the f_c in effect: the delay from the pose acquisition
        behind the applied target to the sample instant."""
        return self.times - self.target_stamps

    def sources(self) -> dict[str, np.ndarray]:
        """The four sources of Table 2.1 by name (:data:`SOURCE_NAMES`)."""
        return {name: getattr(self, name) for name in SOURCE_NAMES}

    def source_sum(self) -> np.ndarray:
        """(1) + (2) + (3) + (4), which equals :attr:`total` to rounding."""
        return (self.delay_induced + self.force_allocation + self.force_estimation
                + self.target_force_tracking)

    def identity_residual(self) -> float:
        """max |(1) + (2) + (3) + (4) - (w - w_I)| over samples and DOFs (N or N m)."""
        if self.times.size == 0:
            return 0.0
        return float(np.max(np.abs(self.source_sum() - self.total)))

    def rms_by_dof(self) -> dict[str, dict[str, float]]:
        """RMS over the used samples per DOF of each source, of the two parts of (2), of the
        total and of w_I (for scale): {name: {dof: value}}."""
        series = {**self.sources(),
                  **{name: getattr(self, name) for name in ALLOCATION_PARTS},
                  "total": self.total, "numerical_load": self.numerical_load}
        return {name: {dof: _rms(values[:, column]) for column, dof in enumerate(self.dof_names)}
                for name, values in series.items()}

    def dominant_dof(self) -> str:
        """The controlled DOF with the largest RMS of w_I (the load the run mainly actuates;
        N and N m compared as numbers)."""
        scale = self.rms_by_dof()["numerical_load"]
        return max(self.dof_names, key=lambda dof: (scale[dof], -self.dof_names.index(dof)))

    def summary(self) -> dict[str, Any]:
        """JSON-ready: RMS per source and DOF, the total, the identity residual, the samples
        used (times in s since the release, or since the first sample without one)."""
        origin = self.selection.release_time
        if origin is None:
            origin = float(self.times[0]) if self.times.size else 0.0
        ages = self.target_ages * 1e3
        total_scale = float(np.max(np.abs(self.total))) if self.times.size else 0.0
        result: dict[str, Any] = {
            "reference": "thesis Table 2.1 (1) w_ref - w_I, (2) (W - W_hat) f_c, "
                         "(3) W (f - f_hat), (4) W (f_hat - f_c); total w - w_I, w = W f "
                         "(eq. 2.4), W at the true pose",
            "dofs": list(self.dof_names),
            "units": {dof: dof_unit(dof) for dof in self.dof_names},
            "rms": self.rms_by_dof() if self.times.size else {},
            "identity_residual": self.identity_residual(),
            "total_max_abs": total_scale,
            "samples": {**self.selection.as_dict(),
                        "span_since_release": ([float(self.times[0] - origin),
                                                float(self.times[-1] - origin)]
                                               if self.times.size else None)},
        }
        if self.times.size:
            result["dominant_dof"] = self.dominant_dof()
            result["target_age_ms"] = {"median": float(np.median(ages)),
                                       "min": float(np.min(ages)), "max": float(np.max(ages))}
        return result


def _rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def _series(record: RunRecord, topic: str) -> Series:
    if topic not in record.topics:
        raise LoadErrorDataError(f"the run has no {topic}, which the load error sources need"
                                 + (" (recorded before the simulator published it)"
                                    if topic == TRUE_POSE_TOPIC else ""))
    return record.topics[topic]


def _in_rig_order(series: Series, rig: Rig, topic: str) -> np.ndarray:
    """The ``forces`` column of a CableForces series in the rig's cable order, (k, n)."""
    names = [str(name) for name in series.values["cable_names"][0]]
    missing = [name for name in rig.cable_names if name not in names]
    if missing:
        raise LoadErrorDataError(f"{topic} names the cables {names}, not the rig's {missing}")
    return series.values["forces"][:, [names.index(name) for name in rig.cable_names]]


def _numerical_loads(record: RunRecord, pose_series: Series, rig: Rig
                     ) -> tuple[np.ndarray, np.ndarray, str | None]:
    """w_I (controlled DOFs) at every true pose sample, in stamp order: (stamps, loads, the
    model failure or None). A pose the model refuses, and every sample after a failure, get
    NaN."""
    params = record.parameters
    stepper = SubstructureStepper(substructure_factory_from_params(params)(),
                                  velocity_gap_from_params(params))
    stamps, first = np.unique(pose_series.stamp, return_index=True)   # sorted, deduplicated
    poses = np.column_stack([pose_series.values[name][first] for name in _POSE_FIELDS])
    # The model's clock: ROS time over DDS; sim time in-process (the first simulator sample
    # is sim time 0 there, written before anything else).
    clock_origin = float(np.min(record.topics[SAMPLE_TOPIC].stamp)) \
        if record.transport == "in-process" else 0.0
    loads = np.full((stamps.size, len(rig.controlled_dofs)), math.nan)
    dofs = list(rig.controlled_dofs)
    failure = None
    for index, (stamp, pose) in enumerate(zip(stamps, poses)):
        try:
            loads[index] = stepper.push(float(stamp) - clock_origin, pose)[dofs]
        except ValueError:
            continue                       # refused, as the node refuses it; the model as it was
        except RuntimeError as error:      # the model failed (SubstructureModelFailure)
            failure = f"{type(error).__name__}: {error}"
            break
    return stamps, loads, failure


def load_error_sources(record: RunRecord) -> LoadErrorSources:
    """The four sources of Table 2.1 of the run ``record`` (module docstring: the
    definitions). Raises LoadErrorDataError when a topic it needs is missing (e.g. a bag
    recorded before /reathm/sim/pose existed), ParameterError for the run's parameters."""
    params = record.parameters
    rig = rig_from_params(params)
    dofs = list(rig.controlled_dofs)
    samples = _series(record, SAMPLE_TOPIC)
    true_poses = _series(record, TRUE_POSE_TOPIC)
    targets = _series(record, TARGET_TOPIC)
    references = _series(record, REFERENCE_TOPIC)
    statuses = _series(record, STATUS_TOPIC)
    states = [_series(record, f"/reathm/winch/{name}/state") for name in rig.cable_names]
    if "load_error" not in statuses.values:
        raise LoadErrorDataError(f"{STATUS_TOPIC} has no load_error column")

    # Sample instants in stamp order, each once.
    times, sample_rows = np.unique(samples.stamp, return_index=True)
    true_forces = _in_rig_order(samples, rig, SAMPLE_TOPIC)[sample_rows]
    release = release_time(record)
    keep = np.ones(times.size, dtype=bool)
    before_release = 0
    if release is not None:
        released = times >= release - TIME_TOLERANCE
        before_release = int(np.count_nonzero(~released))
        keep &= released
    target_index = targets_in_effect(times, target_receipts(record, targets))
    has_target = target_index >= 0
    before_first_target = int(np.count_nonzero(keep & ~has_target))
    keep &= has_target

    # Every message the used samples need, matched by stamp.
    unmatched: dict[str, int] = {}

    def require(found: np.ndarray, topic: str) -> None:
        nonlocal keep
        missing = int(np.count_nonzero(keep & ~found))
        if missing:
            unmatched[topic] = missing
        keep &= found

    pose_stamps, pose_loads, failure = _numerical_loads(record, true_poses, rig)
    pose_index = match_stamps(pose_stamps, times)
    require(pose_index >= 0, TRUE_POSE_TOPIC)
    state_index = [match_stamps(state.stamp, times) for state in states]
    for name, index in zip(rig.cable_names, state_index):
        require(index >= 0, f"/reathm/winch/{name}/state")
    target_stamps = np.where(has_target, targets.stamp[np.maximum(target_index, 0)], math.nan)
    reference_index = match_stamps(references.stamp, target_stamps)
    require(reference_index >= 0, REFERENCE_TOPIC)
    status_index = match_stamps(statuses.stamp, target_stamps)
    residual_found = np.zeros(times.size, dtype=bool)
    residual_found[status_index >= 0] = np.all(np.isfinite(
        statuses.values["load_error"][status_index[status_index >= 0]]), axis=1)
    require(residual_found, STATUS_TOPIC)
    load_found = np.zeros(times.size, dtype=bool)
    load_found[pose_index >= 0] = np.all(np.isfinite(pose_loads[pose_index[pose_index >= 0]]),
                                         axis=1)
    no_numerical_load = int(np.count_nonzero(keep & ~load_found))
    keep &= load_found

    used = np.flatnonzero(keep)
    numerical_load = pose_loads[pose_index[used]]
    pose_rows = np.unique(true_poses.stamp, return_index=True)[1][pose_index[used]]
    poses = np.column_stack([true_poses.values[name][pose_rows] for name in _POSE_FIELDS])
    forces = true_forces[used]
    measured = np.column_stack([state.values["force"][index[used]]
                                for state, index in zip(states, state_index)]) \
        if used.size else np.zeros((0, rig.cable_count))
    target_forces = _in_rig_order(targets, rig, TARGET_TOPIC)[target_index[used]]
    load_reference = np.column_stack([references.values[_WRENCH_FIELDS[dof]]
                                      for dof in dofs])[reference_index[used]]
    residual = statuses.values["load_error"][status_index[used]]
    if residual.ndim != 2 or residual.shape[1] != len(dofs):
        raise LoadErrorDataError(f"{STATUS_TOPIC} load_error has {residual.shape[1:]} "
                                 f"components, the rig controls {len(dofs)} DOFs")

    structure_matrices = np.array([structure_matrix(pose, rig.exit_points, rig.anchors, dofs)
                                   for pose in poses]).reshape(used.size, len(dofs),
                                                               rig.cable_count)

    def applied(cable_forces: np.ndarray) -> np.ndarray:   # W(eta(t)) times forces, per sample
        return np.einsum("kmn,kn->km", structure_matrices, cable_forces)

    commanded_load = applied(target_forces)      # W f_c
    measured_load = applied(measured)            # W f_hat
    applied_load = applied(forces)               # w = W f
    selection = SampleSelection(
        recorded=int(times.size), used=int(used.size), before_release=before_release,
        before_first_target=before_first_target, unmatched=unmatched,
        no_numerical_load=no_numerical_load, release_time=release,
        numerical_model_failure=failure)
    return LoadErrorSources(
        dof_names=tuple(DOF_NAMES[dof] for dof in dofs),
        times=times[used], target_stamps=target_stamps[used],
        numerical_load=numerical_load, applied_load=applied_load,
        delay_induced=load_reference - numerical_load,
        allocation_structure_matrix=commanded_load - load_reference - residual,
        allocation_residual=residual,
        force_estimation=applied_load - measured_load,
        target_force_tracking=measured_load - commanded_load,
        selection=selection)




def load_error_summary(record: RunRecord) -> tuple[dict[str, Any], LoadErrorSources | None]:
    """The report's section: (:meth:`LoadErrorSources.summary`, the sources), or ({"error":
    why}, None) when the run cannot give them."""
    try:
        sources = load_error_sources(record)
    except (LoadErrorDataError, ParameterError) as error:
        return {"error": str(error)}, None
    return sources.summary(), sources
