"""The `tello_driver` node: ROS wiring around tello_driver.session (all protocol logic is there).

Topics (relative, so a namespace per drone): image_raw + camera_info (sensor data QoS, same stamp,
stamped when the frame was decoded), battery, imu, altitude, state_raw, velocity (reliable;
velocity is TwistWithCovarianceStamped in m/s, REP 103 axes, frame per velocity_frame); cmd_vel in.
Services: takeoff, land, emergency (std_srvs/Trigger). Parameters: params/tello_driver.yaml.

Threads: the session's own threads do the UDP work (state, video, connection/keep-alive/
failsafes) and the rc stream + its watchdog run in a child process (rc_process), so a 20 s
takeoff service call blocks nothing that matters; services still run in a reentrant group on
a MultiThreadedExecutor so `land` and `emergency` are served while `takeoff` waits for its
reply.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time

from geometry_msgs.msg import Twist, TwistWithCovarianceStamped
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import BatteryState, CameraInfo, Image, Imu, Range
from std_msgs.msg import String
from std_srvs.srv import Trigger

from tello_common.calibration import CalibrationError, load_calibration
from tello_common.dds import apply_large_image_profile
from tello_common.h264 import DecodedFrame
from tello_common.params import ConfigError
from tello_common.paths import default_camera_file, resolve_param_path
from tello_common.rc_mapping import RcMapping
from tello_common.ros_msgs import bgr_image_msg, camera_info_msg, state_messages, velocity_message
from tello_common.ros_params import NodeParameters
from tello_common.spin import log_invalid_parameters, PARAMETER_ERRORS

from .parameters import PARAMETERS
from .sdk import CommandConfig, RcStreamConfig
from .session import SessionConfig, TelloSession
from .state import StateSample

RC_THREAD_SWITCH_INTERVAL_S = 0.0005  # see main()


class TelloDriverNode(Node):
    def __init__(self) -> None:
        super().__init__("tello_driver")
        # every parameter is read-only: checked once here (ConfigError: main() exits 2)
        params = NodeParameters(self, PARAMETERS, self._build_config)
        p = params.values
        self.config, self.calibration = params.config
        self.frame_id = str(p["frame_id"])
        self.body_frame_id = str(p["body_frame_id"])
        # range and choices checked by the table (velocity_unit_mps > 0, velocity_frame)
        self.velocity_unit_mps = float(p["velocity_unit_mps"])
        self.velocity_frame = str(p["velocity_frame"])

        self.image_pub = self.create_publisher(Image, "image_raw", qos_profile_sensor_data)
        self.info_pub = self.create_publisher(CameraInfo, "camera_info", qos_profile_sensor_data)
        reliable = QoSProfile(depth=10)
        self.battery_pub = self.create_publisher(BatteryState, "battery", reliable)
        self.imu_pub = self.create_publisher(Imu, "imu", reliable)
        self.altitude_pub = self.create_publisher(Range, "altitude", reliable)
        self.state_pub = self.create_publisher(String, "state_raw", reliable)
        self.velocity_pub = self.create_publisher(TwistWithCovarianceStamped, "velocity", reliable)
        self._bad_cmd_vel = 0
        group = ReentrantCallbackGroup()
        # cmd_vel in a group of its own, one callback at a time: a flood keeps one executor
        # thread busy, not all of them (the services stay served, the GIL less contended)
        self.create_subscription(
            Twist,
            "cmd_vel",
            self._on_cmd_vel,
            QoSProfile(depth=1),
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(Trigger, "takeoff", self._srv_takeoff, callback_group=group)
        self.create_service(Trigger, "land", self._srv_land, callback_group=group)
        self.create_service(Trigger, "emergency", self._srv_emergency, callback_group=group)

        self.session = TelloSession(
            self.config, on_frame=self._on_frame, on_state=self._on_state, log=_RosLog(self)
        )
        self._stats_last = (time.monotonic(), 0)
        self.create_timer(10.0, self._log_stats)
        c = self.config.command
        self.get_logger().info(
            f"tello_driver: drone {c.drone_ip}:{c.command_port}, local {c.local_ip} "
            f"(command {self.session.commander.local_address[1]}, state {self.config.state_port}, "
            f"video {self.config.video_port}), rc {self.config.rc.rate_hz:g} Hz, hover after "
            f"{self.config.rc.cmd_timeout_s:g} s without cmd_vel"
        )

    @staticmethod
    def _build_config(p: dict):
        """Build (SessionConfig, calibration) from checked parameter values.

        Raises ConfigError naming the parameter.
        """
        camera_file = str(p["camera_file"])
        try:
            path = (
                resolve_param_path(camera_file, "camera") if camera_file else default_camera_file()
            )
            calibration = load_calibration(path)
        except (CalibrationError, FileNotFoundError) as exc:
            raise ConfigError(f"parameter camera_file: {exc}") from exc
        try:
            command = CommandConfig(
                drone_ip=str(p["drone_ip"]),
                command_port=p["command_port"],
                local_ip=str(p["local_ip"]),
                local_command_port=p["local_command_port"],
                command_interval_s=float(p["command_interval_s"]),
                reply_timeout_s=float(p["reply_timeout_s"]),
                retries=p["command_retries"],
            )
            _check_ipv4("drone_ip", command.drone_ip)
            _check_ipv4("local_ip", command.local_ip)
            config = SessionConfig(
                command=command,
                state_port=p["state_port"],
                video_port=p["video_port"],
                video=bool(p["video"]),
                video_size=(calibration.width, calibration.height),
                rc=RcStreamConfig(
                    rate_hz=float(p["rc_rate_hz"]),
                    cmd_timeout_s=float(p["cmd_vel_timeout_s"]),
                    realtime_priority=p["rc_realtime_priority"],
                    own_process=bool(p["rc_own_process"]),
                ),
                rc_mapping=RcMapping(float(p["rc_per_mps"]), float(p["rc_per_radps"])),
                connect_retry_s=float(p["connect_retry_s"]),
                connect_timeout_s=float(p["connect_timeout_s"]),
                keepalive_period_s=float(p["keepalive_period_s"]),
                video_retry_s=float(p["video_retry_s"]),
                takeoff_timeout_s=float(p["takeoff_timeout_s"]),
                land_timeout_s=float(p["land_timeout_s"]),
                controller_timeout_s=float(p["controller_timeout_s"]),
                low_battery_pct=p["low_battery_pct"],
                link_lost_timeout_s=float(p["link_lost_timeout_s"]),
            )
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc)) from exc
        return config, calibration

    def _log_stats(self) -> None:
        """Log a line every 10 s: what a user checks first when the video seems slow."""
        rx = self.session.video_rx
        if rx is None:
            return
        now, frames = time.monotonic(), rx.decoder.frames_decoded
        t0, f0 = self._stats_last
        self._stats_last = (now, frames)
        if not self.session.connected:
            return
        d = rx.decoder
        self.get_logger().info(
            f"video {(frames - f0) / (now - t0):.1f} fps, "
            f"decode {1000 * d.decode_time_s / max(1, frames):.1f} "
            f"ms/frame, {d.decode_errors} decode errors, "
            f"{rx.wrong_size_frames} of the wrong size skipped; "
            f"state {self.session.state_rx.malformed} malformed; "
            f"ignored from other hosts: {rx.ignored_datagrams} video, "
            f"{self.session.state_rx.ignored} state, "
            f"{self.session.commander.ignored_datagrams} replies"
        )

    # ---- callbacks -------------------------------------------------------------------------
    def _on_cmd_vel(self, msg: Twist, info: dict) -> None:
        # the watchdog counts from when DDS received the message, not from this callback, which
        # a busy executor may run late (received_timestamp: ns of the system clock)
        received_wall_s = info["received_timestamp"] * 1e-9
        received_monotonic_s = time.monotonic() - max(0.0, time.time() - received_wall_s)
        if not self.session.set_velocity(
            msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.z, received_monotonic_s
        ):
            self._bad_cmd_vel += 1
            self.get_logger().warning(
                f"cmd_vel with NaN/inf dropped ({self._bad_cmd_vel} so far)",
                throttle_duration_sec=2.0,
            )

    def _on_frame(self, frame: DecodedFrame) -> None:
        stamp = self.get_clock().now().to_msg()
        self.image_pub.publish(bgr_image_msg(frame.image, stamp, self.frame_id))
        self.info_pub.publish(camera_info_msg(self.calibration, stamp, self.frame_id))

    def _on_state(self, sample: StateSample) -> None:
        s = sample.state
        stamp = self.get_clock().now().to_msg()
        self.state_pub.publish(String(data=sample.raw))

        battery, imu, altitude = state_messages(s, stamp, self.body_frame_id)
        self.battery_pub.publish(battery)
        self.imu_pub.publish(imu)
        self.altitude_pub.publish(altitude)
        self.velocity_pub.publish(
            velocity_message(
                s, stamp, self.body_frame_id, self.velocity_unit_mps, self.velocity_frame
            )
        )

    def _srv_takeoff(self, _request, response):
        result = self.session.takeoff()
        response.success, response.message = result.success, result.message
        (self.get_logger().info if result.success else self.get_logger().error)(
            f"takeoff: {result.message}"
        )
        return response

    def _srv_land(self, _request, response):
        result = self.session.land()
        response.success, response.message = result.success, result.message
        (self.get_logger().info if result.success else self.get_logger().error)(
            f"land: {result.message}"
        )
        return response

    def _srv_emergency(self, _request, response):
        result = self.session.emergency()
        response.success, response.message = result.success, result.message
        self.get_logger().warning(f"emergency: {result.message}")
        return response


class _RosLog:
    """The session logs through the node's logger (stdout, with the node name)."""

    def __init__(self, node: Node) -> None:
        self._logger = node.get_logger()

    def info(self, text: str) -> None:
        self._logger.info(text)

    def warning(self, text: str) -> None:
        self._logger.warning(text)

    def error(self, text: str) -> None:
        self._logger.error(text)


def _check_ipv4(name: str, value: str) -> None:
    import ipaddress

    try:
        ipaddress.IPv4Address(value)
    except ValueError as exc:
        raise ConfigError(f"parameter {name} must be an IPv4 address, got {value!r}") from exc


def main(args: list[str] | None = None) -> None:
    profile = apply_large_image_profile()  # before rclpy.init: see tello_common.dds
    # When the rc stream runs as a thread here (rc_own_process false, or its process died) it
    # must get the GIL within a fraction of its 33 ms period even while a cmd_vel flood keeps
    # executor threads busy: Python hands the GIL to a waiting thread only after the switch
    # interval (default 5 ms), and several busy threads each take one. 0.5 ms cut the rc
    # thread's p90 lateness under a 1000 Hz flood from ~17 ms to ~2 ms (test_driver_faults:
    # the flood test). It cannot cure a GIL holder the kernel preempted: see rc_process.
    sys.setswitchinterval(RC_THREAD_SWITCH_INTERVAL_S)
    # our own SIGINT/SIGTERM handling: the shutdown sequence (hover, land) needs the sockets,
    # and rclpy's default handler would tear the context down first
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    stop_asked_s = [math.inf]

    def on_signal(signum, _frame) -> None:
        stop_asked_s[0] = min(stop_asked_s[0], time.monotonic())
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = TelloDriverNode()
    except PARAMETER_ERRORS as exc:
        code = log_invalid_parameters("tello_driver", exc)
        rclpy.try_shutdown()
        sys.exit(code)
    except OSError as exc:
        rclpy.logging.get_logger("tello_driver").error(
            f"cannot open the UDP sockets ({exc}); is another driver using these ports?"
        )
        rclpy.try_shutdown()
        sys.exit(1)
    if profile is not None:
        node.get_logger().info(f"Fast DDS profile {profile} (32 MB shared memory for the images)")
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.get_logger().info("stopping: rc 0 0 0 0, then land if flying")
        node.session.shutdown()
        executor.shutdown(timeout_sec=0.5)
        if math.isfinite(stop_asked_s[0]):
            node.get_logger().info(
                f"stopped {time.monotonic() - stop_asked_s[0]:.2f} s after the signal"
            )
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
