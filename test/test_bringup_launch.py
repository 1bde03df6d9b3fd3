"""reathm-launch over DDS: one computer role at a time, on its own domain (the layout checks are
in test_bringup_launch_config.py)."""
import subprocess

import pytest

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from reathm_bringup.launch import resolve_executable
from geometry_msgs.msg import PoseStamped, WrenchStamped
from reathm_common.ros import LOOP_QOS, pose_message

from graph_support import DdsProbe

pytestmark = pytest.mark.ros

DOMAIN_ID = lease_domain()


def test_role_starts_only_its_nodes_and_they_run(repo, tmp_path):
    command = [resolve_executable("reathm_bringup", "reathm-launch"),
               str(repo / "config/graphs/barge_surge_decay.yaml"), "--role", "numerical",
               "--domain-id", str(DOMAIN_ID), "--log-dir", str(tmp_path)]
    launcher = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
    probe = DdsProbe(DOMAIN_ID)
    try:
        seen = []
        probe.node.create_subscription(WrenchStamped, "/reathm/load/numerical", seen.append,
                                       LOOP_QOS)
        poses = probe.node.create_publisher(PoseStamped, "/reathm/platform/pose", LOOP_QOS)
        stamps = iter(5.0 + 0.005 * index for index in range(10 ** 6))   # a new sample each
        probe.spin_until(lambda: bool(seen), 30, "w_I from the launched numerical node",
                         during=lambda: poses.publish(pose_message([0.1, 0, 0, 0, 0, 0],
                                                                   next(stamps))))
        assert seen[-1].wrench.force.x == pytest.approx(-1.6)
        names = sorted(path.stem for path in tmp_path.glob("*.log"))
        assert names == ["numerical_substructure"]
    finally:
        probe.close()
        launcher.terminate()
        output, _ = launcher.communicate(timeout=30)
    assert "started 1 node(s)" in output
    assert launcher.returncode == 0, output
