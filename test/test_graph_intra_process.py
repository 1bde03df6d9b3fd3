"""Composition with and without intra-process delivery (graph.intra_process, reathm-container
--intra-process): load_reference and force_allocation in one process, fed w_I and poses over
DDS by the test. Either way every w_I gives exactly one w_ref and one f_c (the DDS copy of a
message handed over directly is not taken a second time), w_ref still goes out on DDS for
readers elsewhere, and a w_ref from another process still reaches the composed allocation."""
import subprocess

import pytest
from conftest import require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped

from reathm_bringup.graph import INTRA_PROCESS_FLAG
from reathm_bringup.launch import graph_environment, resolve_executable
from reathm_common.ros import LOOP_QOS, pose_message, seconds_to_stamp
from reathm_msgs.msg import AllocationStatus, CableForces

from graph_support import DdsProbe, log_tail, stop

pytestmark = pytest.mark.ros

SAMPLES = 120
FOREIGN_STAMP = 900.0   # a w_ref published by the test itself, far from the loop's stamps


def _stamp(message) -> float:
    return round(message.header.stamp.sec + message.header.stamp.nanosec * 1e-9, 6)


@pytest.mark.parametrize("intra_process", [True, False], ids=["intra-process", "dds-only"])
def test_a_composed_chain_handles_each_sample_once(tmp_path, repo, domain_id, intra_process):
    files = [repo / "config/rigs/barge_configuration_2.yaml",
             repo / "config/experiments/barge_surge_decay.yaml"]
    arguments = [INTRA_PROCESS_FLAG] if intra_process else []
    for executable, package in (("load_reference", "reathm_numerical"),
                                ("force_allocation", "reathm_allocation")):
        arguments += ["--node", f"{package}/{executable}", "--ros-args", "-r", "__ns:=/reathm"]
        for path in files:
            arguments += ["--params-file", str(path)]
    log = tmp_path / "container.log"
    process = subprocess.Popen([resolve_executable("reathm_bringup", "reathm-container")]
                               + arguments, env=graph_environment(domain_id),
                               stdout=log.open("wb"), stderr=subprocess.STDOUT)
    probe = DdsProbe(domain_id)
    try:
        references, forces, statuses, counts = [], [], [], {}
        node = probe.node
        node.create_subscription(WrenchStamped, "/reathm/load/reference",
                                 lambda m: references.append(_stamp(m)), LOOP_QOS)
        node.create_subscription(CableForces, "/reathm/cables/target",
                                 lambda m: forces.append(_stamp(m)), LOOP_QOS)
        node.create_subscription(AllocationStatus, "/reathm/allocation/status",
                                 lambda m: statuses.append(_stamp(m)), LOOP_QOS)

        def on_diagnostics(message):
            for status in message.status:
                values = {value.key: value.value for value in status.values}
                if "intra_process_delivered" in values:
                    counts[status.name.split(":")[0]] = values
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
        pose = node.create_publisher(PoseStamped, "/reathm/platform/pose", LOOP_QOS)
        load = node.create_publisher(WrenchStamped, "/reathm/load/numerical", LOOP_QOS)
        reference = node.create_publisher(WrenchStamped, "/reathm/load/reference", LOOP_QOS)
        sent: list[float] = []

        def send_sample():
            stamp = 100.0 + 0.005 * len(sent)
            pose.publish(pose_message([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], stamp))
            message = WrenchStamped()
            message.header.stamp = seconds_to_stamp(stamp)
            message.header.frame_id = "basin"
            message.wrench.force.x = -0.3
            load.publish(message)
            sent.append(round(stamp, 6))
        # The chain is up once f_c answers; then a run of samples at 200 Hz, each answered once.
        probe.spin_until(lambda: forces, 30.0, "the first f_c", during=send_sample)
        first = len(sent)
        timer = node.create_timer(0.005, send_sample)
        probe.spin_until(lambda: len(sent) >= first + SAMPLES, 10.0, f"{SAMPLES} samples sent")
        timer.cancel()
        run = set(sent[first:])
        probe.spin_until(lambda: sum(1 for s in statuses if s in run) >= 0.9 * SAMPLES, 10.0,
                         "an allocation status for nine in ten samples")
        foreign = WrenchStamped()
        foreign.header.stamp = seconds_to_stamp(FOREIGN_STAMP)
        foreign.wrench.force.x = -0.2
        probe.spin_until(lambda: FOREIGN_STAMP in forces, 10.0,
                         "f_c for the w_ref of another process",
                         during=lambda: reference.publish(foreign))
        if intra_process:
            probe.spin_until(lambda: len(counts) == 2 and min(
                int(values["intra_process_delivered"]) for values in counts.values())
                >= 0.9 * SAMPLES, 5.0, "the run's intra-process counts on /diagnostics")
    finally:
        probe.close()
        stop(process)
    assert process.returncode in (0, -15), log_tail(log)
    for name, received in (("w_ref", references), ("f_c", forces), ("status", statuses)):
        in_run = [stamp for stamp in received if stamp in run]
        assert len(in_run) == len(set(in_run)), f"a {name} was produced twice"
        assert len(in_run) >= 0.9 * SAMPLES, (name, len(in_run))
    assert set(forces) - {FOREIGN_STAMP} <= set(references) | set(sent[:first])
    if intra_process:
        for name, values in counts.items():
            # w_ref handed over directly, and its DDS copy dropped, for (nearly) every sample
            assert int(values["intra_process_delivered"]) >= 0.9 * SAMPLES, (name, values)
            assert int(values["intra_process_echoes_dropped"]) >= 0.5 * SAMPLES, (name, values)
