"""Bad input through the real nodes over DDS (loopback, own domains): a malformed config fails
at start-up naming the key; non-finite or stale data is rejected, reported on /diagnostics,
and the winch controllers hold the safe pretension until inputs are good again."""
import math
import subprocess

import pytest
from conftest import require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from std_msgs.msg import Bool

from reathm_bringup.launch import graph_environment, resolve_executable
from reathm_common.params import load_parameter_file
from reathm_common.ros import LATCHED_QOS, LOOP_QOS, pose_message, seconds_to_stamp
from reathm_msgs.msg import AllocationStatus, CableForces, WinchCommand, WinchState

from conftest import write_parameter_file
from graph_support import DdsProbe, log_tail, start_node, stop

pytestmark = pytest.mark.ros


@pytest.fixture
def files(repo):
    return [repo / "config/rigs/barge_configuration_2.yaml",
            repo / "config/experiments/barge_surge_decay.yaml"]


def _run_to_exit(package, executable, parameter_files, domain_id):
    command = [resolve_executable(package, executable), "--ros-args"]
    for path in parameter_files:
        command += ["--params-file", str(path)]
    return subprocess.run(command, env=graph_environment(domain_id), capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("package, executable, key, value", [
    ("reathm_numerical", "numerical_substructure", "numerical.mooring.stiffness", None),
    ("reathm_sim", "basin_sim", "sim.platform.mass", "heavy"),
    ("reathm_allocation", "force_allocation", "allocation.alpha", -1.0),
    ("reathm_numerical", "load_reference", "load_reference.order", "three"),
])
def test_malformed_config_fails_at_start_up_naming_the_key(tmp_path, files, domain_id, package,
                                                           executable, key, value):
    merged = {}
    for path in files:
        merged.update(load_parameter_file(path))
    if value is None:
        del merged[key]
    else:
        merged[key] = value
    nested: dict = {}
    for dotted, item in merged.items():
        *parents, leaf = dotted.split(".")
        target = nested
        for parent in parents:
            target = target.setdefault(parent, {})
        target[leaf] = item
    bad = write_parameter_file(tmp_path / "bad.yaml", nested)
    completed = _run_to_exit(package, executable, [bad], domain_id=domain_id)
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert key in completed.stderr
    assert "Traceback" not in completed.stderr


@pytest.mark.parametrize("package, executable, file_index, misspelt, right", [
    # a rig file's optional key, read by every node that reads the rig
    ("reathm_allocation", "force_allocation", 0, "rig.winch_1.drum_radius_growht",
     "rig.winch_1.drum_radius_growth"),
    # an experiment file's optional key, read by the simulator
    ("reathm_sim", "basin_sim", 1, "experiment.setle_time", "experiment.settle_time"),
    # a section name misspelt: unknown to every node
    ("reathm_numerical", "numerical_substructure", 1, "numerical_.mooring.stiffness",
     "numerical.mooring.stiffness"),
])
def test_misspelt_key_stops_the_node_naming_it_and_the_right_one(
        tmp_path, files, domain_id, package, executable, file_index, misspelt, right):
    merged = load_parameter_file(files[file_index])
    right_value = merged.get(right, 0.5)
    nested: dict = {}
    *parents, leaf = misspelt.split(".")
    target = nested
    for parent in parents:
        target = target.setdefault(parent, {})
    target[leaf] = right_value
    extra = write_parameter_file(tmp_path / "misspelt.yaml", nested)
    completed = _run_to_exit(package, executable, files + [extra], domain_id=domain_id)
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert f"'{misspelt}': unknown parameter; did you mean '{right}'?" in completed.stderr, \
        completed.stderr
    assert "Traceback" not in completed.stderr


def _state(angle, force, stamp):
    message = WinchState(shaft_angle=angle + force / 8.0, drum_angle=angle, force=force,
                         drive_state="TEST")
    message.header.stamp = seconds_to_stamp(stamp)
    return message


def test_winch_controller_holds_safe_pretension_on_bad_or_stale_input(tmp_path, files, domain_id):
    domain = domain_id
    process = start_node("reathm_winch_driver", "winch_controller", files, domain,
                         tmp_path / "controller.log", name="winch_controller_winch_1",
                         extra={"winch_name": "winch_1",
                                "winch_controller.controller": "feedforward",
                                "winch_controller.spring_estimator.mode": "offline",
                                "winch_controller.model_estimator.mode": "offline"})
    graph = DdsProbe(domain)
    try:
        node = graph.node
        commands: list[WinchCommand] = []
        diagnostics: list[str] = []
        node.create_subscription(WinchCommand, "/reathm/winch/winch_1/command", commands.append,
                                 LOOP_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diagnostics.extend(
            f"{s.name}|{s.level[0] if isinstance(s.level, bytes) else s.level}|{s.message}"
            for s in m.status), 10)
        states = node.create_publisher(WinchState, "/reathm/winch/winch_1/state", LOOP_QOS)
        targets = node.create_publisher(CableForces, "/reathm/cables/target", LOOP_QOS)
        estop = node.create_publisher(Bool, "/reathm/estop", LATCHED_QOS)
        drum_angle = 0.3
        feed = {"state": True, "target": 12.0}

        def clock():
            return node.get_clock().now().nanoseconds * 1e-9

        def publish_cycle():
            now = clock()
            if feed["state"]:
                states.publish(_state(drum_angle, 10.0, now))
            if feed["target"] is not None:
                message = CableForces(cable_names=["winch_1", "winch_2", "winch_3", "winch_4"],
                                      forces=[feed["target"], 10.0, 10.0, 10.0])
                message.header.stamp = seconds_to_stamp(now)
                targets.publish(message)

        node.create_timer(0.005, publish_cycle)

        def latest_is(safe):
            return bool(commands) and commands[-1].safe_mode is safe

        graph.spin_until(lambda: latest_is(False), 30, "a normal command")
        # feedforward J-3 eq. (7): theta_c = theta_w + f_c / k_theta_r + theta_0
        assert commands[-1].shaft_angle == pytest.approx(drum_angle + 12.0 / 8.0, abs=1e-9)

        feed["target"] = math.nan
        graph.spin_until(lambda: latest_is(True), 5, "safe mode on a non-finite f_c")
        assert commands[-1].shaft_angle == pytest.approx(drum_angle + 10.0 / 8.0, abs=1e-9)
        graph.spin_until(lambda: any("winch_controller_winch_1" in d and "|1|" in d
                                     for d in diagnostics), 5, "a diagnostic on bad f_c")

        feed["target"] = 12.0
        graph.spin_until(lambda: latest_is(False), 5, "recovery on a finite f_c")

        estop.publish(Bool(data=True))
        graph.spin_until(lambda: latest_is(True), 5, "safe mode on e-stop")
        assert commands[-1].shaft_angle == pytest.approx(drum_angle + 10.0 / 8.0, abs=1e-9)
        estop.publish(Bool(data=False))
        graph.spin_until(lambda: latest_is(False), 5, "recovery after the e-stop")

        feed["target"] = None  # f_c goes stale
        graph.spin_until(lambda: latest_is(True), 5, "safe mode on a stale f_c")
        feed["target"] = 12.0
        graph.spin_until(lambda: latest_is(False), 5, "recovery on fresh f_c")

        feed["state"] = False  # the drive goes silent: the watchdog must answer
        graph.spin_until(lambda: latest_is(True), 5, "safe mode on a stale winch state")
        # held from the last good drum angle
        assert commands[-1].shaft_angle == pytest.approx(drum_angle + 10.0 / 8.0, abs=1e-9)
    finally:
        graph.close()
        stop(process)
    assert process.returncode == 0, log_tail(tmp_path / "controller.log")


def test_non_finite_pose_and_wrench_are_rejected_and_reported(tmp_path, files, domain_id):
    domain = domain_id
    numerical = start_node("reathm_numerical", "numerical_substructure", files, domain,
                           tmp_path / "numerical.log")
    allocation = start_node("reathm_allocation", "force_allocation", files, domain,
                            tmp_path / "allocation.log")
    graph = DdsProbe(domain)
    try:
        node = graph.node
        loads: list[WrenchStamped] = []
        forces: list[CableForces] = []
        statuses: list[AllocationStatus] = []
        errors: list[str] = []
        node.create_subscription(WrenchStamped, "/reathm/load/numerical", loads.append, LOOP_QOS)
        node.create_subscription(CableForces, "/reathm/cables/target", forces.append, LOOP_QOS)
        node.create_subscription(AllocationStatus, "/reathm/allocation/status", statuses.append,
                                 LOOP_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: errors.extend(
            f"{s.name}: {s.message}" for s in m.status
            if (s.level[0] if isinstance(s.level, bytes) else s.level) == 2), 10)
        poses = node.create_publisher(PoseStamped, "/reathm/platform/pose", LOOP_QOS)
        references = node.create_publisher(WrenchStamped, "/reathm/load/reference", LOOP_QOS)
        stamp = [1000.0]

        def publish_pose(x):
            stamp[0] += 0.005
            poses.publish(pose_message([x, 0.0, 0.0, 0.0, 0.0, 0.0], stamp[0]))

        graph.spin_until(lambda: bool(loads), 30, "w_I for a finite pose",
                         during=lambda: publish_pose(0.1))
        assert loads[-1].wrench.force.x == pytest.approx(-16.0 * 0.1)
        count = len(loads)
        graph.spin_until(lambda: any("pose rejected" in e for e in errors), 10,
                         "a diagnostic for a NaN pose", during=lambda: publish_pose(math.nan))
        assert all(math.isfinite(load.wrench.force.x) for load in loads[count:])

        def publish_reference(value):
            message = WrenchStamped()
            message.header.stamp = seconds_to_stamp(stamp[0])
            message.wrench.force.x = value
            references.publish(message)

        def publish_pose_and_reference():
            publish_pose(0.0)
            publish_reference(2.0)

        graph.spin_until(lambda: bool(forces), 20, "f_c for a finite w_ref",
                         during=publish_pose_and_reference)
        before, statuses_before = len(forces), len(statuses)
        graph.spin_until(lambda: any(s.fallback for s in statuses[statuses_before:]), 10,
                         "a fallback status for a NaN w_ref",
                         during=lambda: publish_reference(math.inf))
        graph.spin_until(lambda: any("force_allocation" in e for e in errors), 10,
                         "a diagnostic for a NaN w_ref")
        assert all(all(1.0 <= f <= 50.0 for f in message.forces) for message in forces[before:])

        # An infeasible w_ref: the slacked allocation gives bounded forces and says so.
        warnings: list[str] = []
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: warnings.extend(
            s.message for s in m.status if s.name.startswith("force_allocation")), 10)
        graph.spin_until(lambda: any(s.slack_active for s in statuses), 10,
                         "a slacked solve for an infeasible w_ref",
                         during=lambda: publish_reference(-500.0))
        graph.spin_until(lambda: any("slack" in w for w in warnings), 10,
                         "a diagnostic for the slacked solve")
        slacked = [s for s in statuses if s.slack_active][-1]
        assert slacked.load_error[0] > 100.0
        assert all(1.0 <= f <= 50.0 for f in forces[-1].forces)
    finally:
        graph.close()
        stop(numerical, allocation)


def test_parameters_are_described_and_a_change_that_cannot_take_effect_is_refused(
        tmp_path, files, domain_id):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, SetParameters

    process = start_node("reathm_winch_driver", "winch_controller", files, domain_id,
                         tmp_path / "controller.log", name="winch_controller_winch_1",
                         extra={"winch_name": "winch_1"})
    graph = DdsProbe(domain_id)
    try:
        service = "/reathm/winch_controller_winch_1"
        describe = graph.node.create_client(DescribeParameters, f"{service}/describe_parameters")
        change = graph.node.create_client(SetParameters, f"{service}/set_parameters")
        graph.spin_until(lambda: describe.service_is_ready() and change.service_is_ready(),
                         30.0, "the controller's parameter services")

        def call(client, request):
            future = client.call_async(request)
            graph.spin_until(future.done, 10.0, f"an answer of {client.srv_name}")
            return future.result()

        described = call(describe, DescribeParameters.Request(
            names=["winch_controller.prediction.horizon", "winch_controller.controller"]))
        horizon, controller = described.descriptors
        assert horizon.read_only and "double" in horizon.description
        assert horizon.floating_point_range and horizon.floating_point_range[0].from_value == 0.0
        assert not controller.read_only and "one of feedforward" in controller.description

        def parameter(name, **value):
            return Parameter(name=name, value=ParameterValue(**value))

        answers = call(change, SetParameters.Request(parameters=[
            parameter("winch_controller.controller", type=ParameterType.PARAMETER_STRING,
                      string_value="feedforward"),
            parameter("winch_controller.prediction.horizon",
                      type=ParameterType.PARAMETER_DOUBLE, double_value=0.01),
            parameter("winch_controller.no_such_key", type=ParameterType.PARAMETER_DOUBLE,
                      double_value=1.0),
        ])).results
        assert answers[0].successful, answers[0].reason
        assert not answers[1].successful and "read-only" in answers[1].reason
        assert not answers[2].successful
        # A run-time switch the files leave at its default is there to be set.
        adaptive = call(change, SetParameters.Request(parameters=[
            parameter("winch_controller.prediction.adaptive",
                      type=ParameterType.PARAMETER_BOOL, bool_value=True)])).results[0]
        assert adaptive.successful, adaptive.reason
    finally:
        graph.close()
        stop(process)
    assert process.returncode in (0, -15), log_tail(tmp_path / "controller.log")
