"""The tello_driver node's parameters: one table (tello_common.params).

No rclpy, so the runner, the docs and the tests read it without ROS; params/tello_driver.yaml
is tested equal to it.

Every one is read-only: they open sockets and start threads, so a change needs a restart.
"""
from __future__ import annotations

from tello_common.params import ParamSpec
from tello_common.state_string import VELOCITY_FRAMES

CAMERA_FRAME = "camera_optical_frame"   # = ros_msgs.CAMERA_FRAME (that module needs ROS messages)
PORT = (1, 65535)
SECONDS = (0.01, 3600.0)


def _p(name: str, default, description: str, **kw) -> ParamSpec:
    return ParamSpec(name, default, description, read_only=True, **kw)


PARAMETERS: tuple[ParamSpec, ...] = (
    _p("drone_ip", "192.168.10.1", "the Tello's IPv4 address; datagrams from any other are "
       "ignored"),
    _p("command_port", 8889, "the Tello's command port", range=PORT),
    _p("local_ip", "0.0.0.0", "local IPv4 bind address of all three sockets"),
    _p("local_command_port", 0, "local command port, 0 = any free port", range=(0, 65535)),
    _p("state_port", 8890, "local port the Tello pushes its state string to", range=PORT),
    _p("video_port", 11111, "local port the Tello streams H.264 to", range=PORT),
    _p("video", True, "send streamon and publish image_raw"),
    _p("camera_file", "", "camera calibration YAML (a params/camera name or a path); empty = "
       "params/camera/tello_960x720.yaml"),
    _p("frame_id", CAMERA_FRAME, "frame_id of image_raw and camera_info"),
    _p("body_frame_id", "base_link", "frame_id of imu and altitude"),
    _p("rc_rate_hz", 30.0, "rate of `rc a b c d` while flying: >= 20 Hz for smooth control and "
       "as the keep-alive; the SDK takes at most ~100 commands/s", range=(20.0, 100.0)),
    _p("cmd_vel_timeout_s", 0.25, "no cmd_vel this long -> rc 0 0 0 0 (hover)",
       range=SECONDS),
    _p("rc_realtime_priority", 1, "SCHED_RR priority of the rc stream thread, so it keeps its "
       "rate on a busy machine (needs CAP_SYS_NICE, else a warning); 0 = normal priority",
       range=(0, 99)),
    _p("rc_own_process", True, "run the rc stream in a child process with its own GIL, so no "
       "thread of the driver (video, a cmd_vel flood) can delay a tick, and the child lands the "
       "drone if the driver dies; false = a thread in the driver"),
    _p("controller_timeout_s", 5.0, "no cmd_vel this long while flying -> land; 0 = off",
       range=(0.0, 3600.0)),
    _p("low_battery_pct", 10, "battery at or below this while flying -> land; 0 = off",
       range=(0, 100)),
    _p("link_lost_timeout_s", 2.0, "nothing from the drone (no state, no reply) this long -> "
       "link lost: no rc, `land` and `command` until it answers, then it lands",
       range=(0.6, 60.0)),
    _p("keepalive_period_s", 5.0, "period of the `battery?` keep-alive (the Tello lands by "
       "itself after 15 s without a command)", range=(0.1, 14.0)),
    _p("video_retry_s", 5.0, "connected but no video frame this long -> streamon again",
       range=SECONDS),
    _p("connect_retry_s", 1.0, "period of `command` while the drone is missing",
       range=SECONDS),
    _p("connect_timeout_s", 0.5, "reply timeout of each connect attempt", range=SECONDS),
    _p("reply_timeout_s", 3.0, "reply timeout of ordinary commands", range=SECONDS),
    _p("command_retries", 2, "extra attempts of a command after a timeout", range=(0, 10)),
    _p("command_interval_s", 0.1, "minimum spacing of commands (the SDK needs >= 0.1 s)",
       range=(0.0, 10.0)),
    _p("takeoff_timeout_s", 20.0, "how long takeoff waits for its reply", range=SECONDS),
    _p("land_timeout_s", 15.0, "how long land waits for its reply", range=SECONDS),
    _p("rc_per_mps", 100.0, "rc units per m/s of cmd_vel (the shared rc mapping: 1 unit ~ "
       "1 cm/s)", range=(1.0, 1000.0)),
    _p("rc_per_radps", 57.3, "rc units per rad/s of cmd_vel (1 unit ~ 1 deg/s)",
       range=(1.0, 1000.0)),
    _p("velocity_unit_mps", 0.1, "m/s per unit of the state string's vgx/vgy/vgz (the SDK does "
       "not say; logs of real flights read dm/s)", range=(0.001, 1.0)),
    _p("velocity_frame", "body", "what vgx/vgy follow: body, or takeoff (the heading at "
       "take-off; velocity then has frame_id odom)", choices=VELOCITY_FRAMES),
)
