"""Two rigs on one ROS domain under their own namespaces (graph.namespace): each node hears only
its own namespace's topics (the nodes name them relative), so two experiments can share a
domain; /diagnostics stays global."""
import subprocess

import pytest

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from geometry_msgs.msg import PoseStamped, WrenchStamped

from reathm_bringup.bagdata import read_run
from reathm_bringup.launch import graph_environment, resolve_executable
from reathm_common.ros import LOOP_QOS, pose_message

from graph_support import DdsProbe, log_tail, start_node, stop

pytestmark = pytest.mark.ros

DOMAIN_ID = lease_domain()


def test_a_node_hears_and_speaks_only_in_its_own_namespace(tmp_path, repo):
    files = [repo / "config/experiments/barge_surge_decay.yaml"]
    processes = {namespace: start_node("reathm_numerical", "numerical_substructure", files,
                                       DOMAIN_ID, tmp_path / f"{namespace[1:]}.log",
                                       namespace=namespace)
                 for namespace in ("/basin_a", "/basin_b")}
    probe = DdsProbe(DOMAIN_ID)
    try:
        loads = {namespace: [] for namespace in ("/basin_a", "/basin_b", "/reathm")}
        for namespace, received in loads.items():
            probe.node.create_subscription(WrenchStamped, f"{namespace}/load/numerical",
                                           received.append, LOOP_QOS)
        poses = probe.node.create_publisher(PoseStamped, "/basin_a/platform/pose", LOOP_QOS)
        stamp = [100.0]

        def publish():
            stamp[0] += 0.005
            poses.publish(pose_message([0.1, 0.0, 0.0, 0.0, 0.0, 0.0], stamp[0]))

        probe.spin_until(lambda: len(loads["/basin_a"]) >= 20, 30.0,
                         "20 loads from the /basin_a node", during=publish)
        assert loads["/basin_b"] == [] and loads["/reathm"] == []
        # x = 0.1 m on the linear mooring of the experiment file: F_x = -k_x x (C-2 eq. (1)).
        assert loads["/basin_a"][-1].wrench.force.x == pytest.approx(-16.0 * 0.1)
    finally:
        probe.close()
        stop(*processes.values())
    for namespace, process in processes.items():
        assert process.returncode in (0, -15), log_tail(tmp_path / f"{namespace[1:]}.log")


def test_a_run_recorded_under_its_namespace_reads_as_any_other(tmp_path, repo):
    """The recorder records its own namespace (and /diagnostics only); read_run names the
    topics as the analysis does, and keeps the namespace the run had."""
    bag = tmp_path / "bag"
    recorder = subprocess.Popen(
        [resolve_executable("reathm_bringup", "reathm-record"), "--output", str(bag),
         "--ros-args", "-r", "__node:=reathm_recorder", "-r", "__ns:=/basin_a"],
        env=graph_environment(DOMAIN_ID), stdout=(tmp_path / "recorder.log").open("wb"),
        stderr=subprocess.STDOUT)
    probe = DdsProbe(DOMAIN_ID)
    try:
        ours = probe.node.create_publisher(PoseStamped, "/basin_a/platform/pose", LOOP_QOS)
        theirs = probe.node.create_publisher(PoseStamped, "/basin_b/platform/pose", LOOP_QOS)
        probe.spin_until(lambda: ours.get_subscription_count() > 0, 30.0,
                         "the recorder on /basin_a/platform/pose")
        for index in range(50):
            ours.publish(pose_message([0.01 * index, 0.0, 0.0, 0.0, 0.0, 0.0], 100.0 + index))
            theirs.publish(pose_message([9.0, 0.0, 0.0, 0.0, 0.0, 0.0], 100.0 + index))
            probe.executor.spin_once(timeout_sec=0.005)
    finally:
        probe.close()
        stop(recorder)
    assert recorder.returncode == 0, log_tail(tmp_path / "recorder.log")
    record = read_run(bag)
    assert record.namespace == "/basin_a"
    assert "/reathm/platform/pose" in record.topics
    assert not any("basin_b" in topic for topic in record.topics)
    assert max(record.series("/reathm/platform/pose").values["x"]) < 1.0   # none of /basin_b's


def test_nodes_composed_in_one_process_keep_their_own_names_and_parameters(tmp_path, repo):
    """reathm-container (graph.<entry>.process): two numerical substructures in one process,
    each with its own namespace and its own -p override, answer each on its own topic; a bad
    value in one of them stops the process at start-up, exit 2, naming that node."""
    files = [str(repo / "config/experiments/barge_surge_decay.yaml")]

    def node_arguments(namespace: str, stiffness_x: str) -> list[str]:
        return ["--node", "reathm_numerical/numerical_substructure", "--ros-args",
                "-r", f"__ns:={namespace}", "-r", f"__node:=numerical_{namespace[1:]}",
                "--params-file", files[0],
                "-p", f"numerical.mooring.stiffness:=[{stiffness_x}, 30.0, 12.0]"]

    container = resolve_executable("reathm_bringup", "reathm-container")
    log = tmp_path / "container.log"
    process = subprocess.Popen([container] + node_arguments("/basin_a", "16.0")
                               + node_arguments("/basin_b", "32.0"),
                               env=graph_environment(DOMAIN_ID), stdout=log.open("wb"),
                               stderr=subprocess.STDOUT)
    probe = DdsProbe(DOMAIN_ID)
    try:
        loads = {namespace: [] for namespace in ("/basin_a", "/basin_b")}
        publishers = {}
        for namespace, received in loads.items():
            probe.node.create_subscription(WrenchStamped, f"{namespace}/load/numerical",
                                           received.append, LOOP_QOS)
            publishers[namespace] = probe.node.create_publisher(
                PoseStamped, f"{namespace}/platform/pose", LOOP_QOS)
        stamp = [100.0]

        def publish():
            stamp[0] += 0.005
            for publisher in publishers.values():
                publisher.publish(pose_message([0.1, 0.0, 0.0, 0.0, 0.0, 0.0], stamp[0]))

        probe.spin_until(lambda: min(len(v) for v in loads.values()) >= 20, 30.0,
                         "20 loads from each composed node", during=publish)
        # F_x = -k_x x (C-2 eq. (1)), each node with its own k_x.
        assert loads["/basin_a"][-1].wrench.force.x == pytest.approx(-16.0 * 0.1)
        assert loads["/basin_b"][-1].wrench.force.x == pytest.approx(-32.0 * 0.1)
    finally:
        probe.close()
        stop(process)
    assert process.returncode in (0, -15), log_tail(log)

    bad = subprocess.run([container] + node_arguments("/basin_a", "16.0")
                         + node_arguments("/basin_b", "-5.0"),
                         env=graph_environment(DOMAIN_ID), capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2, bad.stdout + bad.stderr
    assert "configuration error in node numerical_basin_b" in bad.stderr, bad.stderr
    assert "numerical.mooring.stiffness" in bad.stderr, bad.stderr
