"""qtm_client: the platform pose from Qualisys QTM (thesis 2.2.2, the positioning system
computer), on the loop's pose topic. Role ``positioning``.

Publishes ``platform/pose`` (geometry_msgs/PoseStamped in the graph's namespace, frame
``basin``, best effort as every loop topic), one per QTM frame that gives a pose, stamped with
the frame's acquisition time: QTM's frame time mapped onto the ROS clock by the offset the
client estimates (reathm_positioning.clock_offset: the stamp is the acquisition time plus the
fastest transport delay seen). Diagnostics on /diagnostics: the connection's condition and the
counts of frames, poses, drops, lost-body frames, residual rejections, malformed packets,
reconnects, stamps withheld, the frame rate and the clock offset.

The QTM client (reathm_positioning.stream_client, on qtm-rt's asyncio) runs in a thread of
its own (reathm_positioning.client_thread): a pose is published from that thread the moment
its frame is parsed. Its status changes are queued and turned into diagnostics by a short
timer of the node's executor (rclpy's EventsExecutor has no guard conditions to wake it from
another thread). A body name QTM does not have ends the node with exit code 2 and one line
listing QTM's bodies. Parameters: ``qtm.*`` (reathm_positioning.config), read-only.
"""
from __future__ import annotations

import queue
import sys

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from reathm_common import wire
from reathm_common.ros import (
    ERROR, OK, WARN, Diagnostics, check_node_parameters, create_wire_publisher,
    recorded_parameters,
    run_node,
)
from reathm_positioning.client_thread import ClientThread
from reathm_positioning.config import qtm_settings_from_params
from reathm_positioning.platform_frame import PlatformPose
from reathm_positioning.pose_stream import PoseStream
from reathm_positioning.stream_client import ClientStatus, Level, QtmStreamClient

#: How often queued statuses become diagnostics, and counts are refreshed (s).
STATUS_PERIOD = 0.1
#: Diagnostic levels of the client's.
LEVELS = {Level.OK: OK, Level.WARN: WARN, Level.ERROR: ERROR, Level.FATAL: ERROR}


def platform_pose_bytes(pose: PlatformPose, frame_id: str = "basin") -> bytes:
    """The PoseStamped of ``pose`` as the CDR bytes the publisher sends as they are
    (reathm_common.wire: 200 Hz without building rclpy message objects)."""
    return wire.encode_pose_stamped(
        wire.header(pose.stamp, frame_id), tuple(float(value) for value in pose.position),
        tuple(float(value) for value in pose.quaternion))


class QtmClientNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("qtm_client", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._settings = qtm_settings_from_params(params)
        check_node_parameters(self, params, owned=("qtm",))
        self.finished = False
        self.exit_code = 0
        self._publisher = create_wire_publisher(self, PoseStamped, "platform/pose")
        self._diagnostics = Diagnostics(self, "QTM real-time client")
        self._statuses: queue.SimpleQueue[ClientStatus] = queue.SimpleQueue()
        self._stream = PoseStream(self._settings.platform_frame(),
                                  self._settings.clock_offset_window, self._settings.latency)
        self._rate_reference: tuple[float, int] | None = None
        self._diagnostics.report(WARN, f"connecting to QTM at {self._settings.address}",
                                 self._values())
        client = QtmStreamClient(self._settings, self._stream, self._publish,
                                 self._statuses.put, self._now)
        self._client = ClientThread(client)
        self.create_timer(STATUS_PERIOD, self._pump_statuses)
        self._client.start()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish(self, pose: PlatformPose) -> None:
        """In the client's thread: rclpy publishers may be used from any thread."""
        self._publisher.publish(platform_pose_bytes(pose))

    def _values(self) -> dict[str, object]:
        counts = self._stream.counts
        values: dict[str, object] = {
            "host": self._settings.address, "body": self._settings.body,
            "frames": counts.frames, "poses": counts.poses, "dropped": counts.dropped,
            "lost_body": counts.lost_body, "residual_rejected": counts.residual,
            "malformed": counts.malformed, "reconnects": counts.reconnects,
            "stamps_withheld": counts.stamps_withheld,
            "frame_number_resets": counts.frame_number_resets}
        offset = self._stream.offset
        if offset is not None:
            values["clock_offset_s"] = f"{offset:.6f}"
        now = self._now()
        if self._rate_reference is not None and now - self._rate_reference[0] >= 1.0:
            then, frames = self._rate_reference
            values["frame_rate_hz"] = f"{(counts.frames - frames) / (now - then):.1f}"
            self._rate_reference = (now, counts.frames)
        elif self._rate_reference is None:
            self._rate_reference = (now, counts.frames)
        return values

    def _pump_statuses(self) -> None:
        values = self._values()
        reported = False
        while True:
            try:
                status = self._statuses.get_nowait()
            except queue.Empty:
                break
            self._diagnostics.report(LEVELS[status.level], status.message, values)
            reported = True
            if status.level is Level.FATAL and not self.finished:
                what = "configuration error" if status.configuration_error else "error"
                print(f"{what}: {status.message}", file=sys.stderr, flush=True)
                self.finished = True
                self.exit_code = 2 if status.configuration_error else 1
        if not reported:
            self._diagnostics.update_values(values)

    def destroy_node(self) -> None:
        self._client.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(QtmClientNode, args)


if __name__ == "__main__":
    sys.exit(main())
