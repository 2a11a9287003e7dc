"""The recorder's tap keeps every camera_info and gates through a stall of its thread.

The tap runs on the runner's one ROS thread, which also feeds the recorder, and on a loaded
machine that thread stalls. Sensor-data QoS keeps 5 messages, so a stall over 0.5 s at 10 Hz
dropped camera_infos from the bag (CI once; 5 of 10 races under 6 busy processes). Here the
tap's thread does not spin while a best-effort writer, as the sim's and the driver's are, sends
20 of each; then it spins and must hand all 20 to its sink, in order.
"""
from __future__ import annotations

import time

from geometry_msgs.msg import PoseArray
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo

from race_control.tap import header_stamp_ns, Tap

NS = "/stall"
SENT = 20


class _Sink:
    def __init__(self) -> None:
        self.stamps: dict[str, list[int]] = {}

    def on_cdr(self, topic, msgtype, t_ns, cdr) -> None:
        self.stamps.setdefault(topic, []).append(header_stamp_ns(cdr))

    def on_image(self, *args) -> None:
        pass

    def on_transforms(self, *args) -> None:
        pass


def test_a_2_s_stall_of_the_tap_loses_no_camera_info_and_no_gates(probe, ros_domain):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = Node("stalled_tap", context=context)
        sink = _Sink()
        tap = Tap(node, NS, [sink])
        info_pub = probe.node.create_publisher(CameraInfo, f"{NS}/camera_info",
                                               qos_profile_sensor_data)
        gates_pub = probe.node.create_publisher(PoseArray, f"{NS}/gates",
                                                qos_profile_sensor_data)
        assert probe.wait_for(lambda: tap.publisher_count("camera_info")
                              and tap.publisher_count("gates")
                              and info_pub.get_subscription_count()
                              and gates_pub.get_subscription_count(), 10.0)
        # the tap's thread is stalled (nothing spins its node) while 2 s of 10 Hz arrive
        for i in range(1, SENT + 1):
            info, gates = CameraInfo(), PoseArray()
            for msg in (info, gates):
                msg.header.stamp.sec = i
            info_pub.publish(info)
            gates_pub.publish(gates)
            time.sleep(0.1)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and min(
                len(sink.stamps.get(f"{NS}/{t}", [])) for t in ("camera_info", "gates")) < SENT:
            executor.spin_once(timeout_sec=0.1)
        expected = [i * 1_000_000_000 for i in range(1, SENT + 1)]
        assert sink.stamps.get(f"{NS}/camera_info") == expected
        assert sink.stamps.get(f"{NS}/gates") == expected
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
