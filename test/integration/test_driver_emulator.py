"""tello_driver <-> tello_emulator, both as processes, over real UDP on loopback and real DDS.

What is asserted is what goes over the wire (the emulator's --log of every received datagram,
with CLOCK_MONOTONIC stamps comparable with this process's time.monotonic()) and what the
driver publishes.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
import random
import signal
import socket
import sys
import time

from geometry_msgs.msg import Twist
import pytest
from rclpy.qos import QoSProfile
from sensor_msgs.msg import BatteryState, CameraInfo, Image, Imu, Range
from std_msgs.msg import String
from std_srvs.srv import Trigger

from race_control.processes import start_node, start_process, wait_for
from tello_common.stamps import seconds_from_stamp

REPO = Path(__file__).resolve().parents[2]


def free_udp_port(ip: str = "127.0.0.1", taken: tuple[int, ...] = ()) -> int:
    """Return a port free on `ip` right now.

    It comes from a random range, so concurrent runs reuse ports less. The range lies above
    the kernel's ephemeral ports and above every DDS port of the test domains (1..100 use
    7650-32660): a port among those got the participants' RTPS datagrams on the emulator's
    command port.
    """
    for _ in range(200):
        port = random.randint(61000, 65500)
        if port in taken:   # free now, but another role of the same link will bind it
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind((ip, port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free UDP port")


@dataclass
class Link:
    """Where one emulator listens and where it sends state/video (the driver's ports)."""

    drone_ip: str
    command_port: int
    state_port: int
    video_port: int
    local_command_port: int

    @classmethod
    def allocate(cls, drone_ip: str = "127.0.0.1") -> "Link":
        # four distinct ports: drawn alone, two could coincide, and the emulator's command
        # port then finds the test's state or video socket on it ("Address already in use")
        ports: list[int] = []
        for ip in (drone_ip, "127.0.0.1", "127.0.0.1", "127.0.0.1"):
            ports.append(free_udp_port(ip, tuple(ports)))
        return cls(drone_ip, *ports)

    def driver_params(self, **extra) -> dict:
        return {
            "drone_ip": self.drone_ip,
            "command_port": self.command_port,
            "local_ip": "127.0.0.1",
            "local_command_port": self.local_command_port,
            "state_port": self.state_port,
            "video_port": self.video_port,
            **extra,
        }


def start_emulator(link: Link, tmp_path: Path, *extra: str, name: str = "tello_emulator"):
    argv = [
        sys.executable,
        "-m",
        "tello_sim.emulator",
        "--bind",
        link.drone_ip,
        "--command-port",
        str(link.command_port),
        "--state-port",
        str(link.state_port),
        "--video-port",
        str(link.video_port),
        "--log",
        str(tmp_path / f"{name}.jsonl"),
        "--events",
        str(tmp_path / f"{name}_events.jsonl"),
        "--realism",
        "ideal",
        *extra,
    ]
    import os

    return start_process(name, argv, dict(os.environ, PYTHONUNBUFFERED="1"), log_dir=tmp_path)


def start_driver(link: Link, ros_env, tmp_path: Path, **params):
    return start_node(
        "tello_driver",
        ros_env,
        namespace="/tello",
        params=link.driver_params(**params),
        params_files=[REPO / "params" / "tello_driver.yaml"],
        log_dir=tmp_path,
    )


def wire(tmp_path: Path, name: str = "tello_emulator") -> list[dict]:
    path = tmp_path / f"{name}.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a line being written right now
            pass
    return out


def events(tmp_path: Path, name: str = "tello_emulator") -> list[dict]:
    path = tmp_path / f"{name}_events.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def twist(forward=0.0, left=0.0, up=0.0, yaw_rate=0.0) -> Twist:
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.z = forward, left, up, yaw_rate
    return msg


def publish_for(pub, msg: Twist, seconds: float, rate_hz: float = 20.0) -> float:
    """Publish at rate_hz for `seconds`; returns time.monotonic() of the last publish."""
    end = time.monotonic() + seconds
    last = time.monotonic()
    while time.monotonic() < end:
        pub.publish(msg)
        last = time.monotonic()
        time.sleep(1.0 / rate_hz)
    return last


STATE_SPOOF = (
    "mid:-2;x:-200;y:-200;z:-200;mpry:0,0,0;pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;"
    "templ:60;temph:63;tof:10;h:0;bat:5;baro:0.00;time:0;agx:0.00;agy:0.00;agz:-1000.00;\r\n"
)


def test_fly_through_driver(tmp_path, ros_env, probe, processes):
    link = Link.allocate()
    # the stream is 30 fps whatever the render rate; rendering at 10 Hz keeps the emulator's
    # share of a 2-core machine small so the driver's pipeline is what gets measured
    processes.append(start_emulator(link, tmp_path, "--render-rate", "10"))
    processes.append(start_driver(link, ros_env, tmp_path, controller_timeout_s=20.0))
    # keep only stamps of the images: 400 images would be 1 GB
    image_stamps: list[tuple[float, float]] = []
    probe.subscribe(
        Image,
        "/tello/image_raw",
        keep=2,
        callback=lambda m: image_stamps.append(
            (time.monotonic(), seconds_from_stamp(m.header.stamp))
        ),
    )
    probe.subscribe(CameraInfo, "/tello/camera_info", keep=400)
    probe.subscribe(BatteryState, "/tello/battery", QoSProfile(depth=50))
    probe.subscribe(Imu, "/tello/imu", QoSProfile(depth=50))
    probe.subscribe(Range, "/tello/altitude", QoSProfile(depth=50))
    probe.subscribe(String, "/tello/state_raw", QoSProfile(depth=50))
    cmd = probe.publisher(Twist, "/tello/cmd_vel", QoSProfile(depth=1))

    # connect: `command` then `streamon` on the wire, decoded images and state topics
    assert probe.wait_for(lambda: len(image_stamps) >= 10, 40.0), "no images"
    texts = [r["data"] for r in wire(tmp_path)]
    assert texts.index("streamon") > texts.index("command")
    assert probe.wait_for(
        lambda: probe.count("/tello/battery") > 0 and probe.count("/tello/altitude") > 0, 10.0
    )
    img = probe.latest("/tello/image_raw")
    assert (img.encoding, img.width, img.height, img.header.frame_id) == (
        "bgr8",
        960,
        720,
        "camera_optical_frame",
    )
    assert probe.latest("/tello/battery").percentage == pytest.approx(1.0, abs=0.02)
    imu = probe.latest("/tello/imu")
    assert imu.linear_acceleration.z == pytest.approx(9.81, abs=0.05)  # REP 103: z up at rest

    # frame rate from the image stamps (stamped at decode), over 3 s
    t_start = time.monotonic()
    time.sleep(3.0)
    window = [stamp for t, stamp in list(image_stamps) if t >= t_start]
    fps = (len(window) - 1) / (window[-1] - window[0])
    print(f"\nimage_raw: {fps:.1f} fps over {window[-1] - window[0]:.2f} s")
    assert fps >= 25.0
    info_stamps = {
        seconds_from_stamp(m.header.stamp) for _, m in probe.snapshot("/tello/camera_info")
    }
    matched = sum(1 for s in window if s in info_stamps)
    assert matched >= 0.9 * len(window)  # same stamp as its image

    # takeoff over the service: the reply waits for the emulated climb
    result = probe.call(Trigger, "/tello/takeoff", timeout_s=30.0)
    assert result.success, result.message
    assert probe.wait_for(lambda: probe.latest("/tello/altitude").range > 0.8, 5.0)

    # cmd_vel -> rc on the wire, docs/design.md mapping: a = -left, b = forward, c = up, d = -yaw
    last_publish = publish_for(cmd, twist(0.3, 0.2, -0.1, 0.5), 1.0)
    rc_seen = [r for r in wire(tmp_path) if r["data"] == "rc -20 30 -10 -29"]
    assert len(rc_seen) >= 15, "expected rc stream at >= 20 Hz while commanded"
    span = rc_seen[-1]["mono"] - rc_seen[0]["mono"]
    assert (len(rc_seen) - 1) / span >= 20.0
    # silence -> hover within 0.3 s of the last cmd_vel, measured on the wire: "kt" is when the
    # kernel received the datagram (wall clock), not when a loaded emulator got to read it
    time.sleep(0.8)
    to_monotonic_s = time.monotonic() - time.time()
    hovers = [
        r["kt"] + to_monotonic_s
        for r in wire(tmp_path)
        if r["data"] == "rc 0 0 0 0" and r["kt"] + to_monotonic_s > last_publish
    ]
    assert hovers, "no hover after cmd_vel stopped"
    delay = hovers[0] - last_publish
    print(f"hover {delay * 1000:.0f} ms after the last cmd_vel")
    assert delay <= 0.3
    assert not [
        r
        for r in wire(tmp_path)
        if r["data"] == "rc -20 30 -10 -29" and r["kt"] + to_monotonic_s > hovers[0]
    ]

    # NaN/inf cmd_vel never reaches the wire (dropped, with a warning); too large is clamped
    publish_for(cmd, twist(float("nan"), 0.0, 0.0, 0.0), 0.3)
    publish_for(cmd, twist(0.0, float("inf"), 0.0, 0.0), 0.2)
    publish_for(cmd, twist(5.0, 5.0, 0.0, -5.0), 0.3)
    publish_for(cmd, twist(), 0.3)
    texts = [r["data"] for r in wire(tmp_path)]
    assert not [t for t in texts if "nan" in t.lower() or "inf" in t.lower()]
    assert "rc -100 100 0 100" in texts
    assert "cmd_vel with NaN/inf dropped" in processes[1].log_text()

    # spoofed datagrams from 127.0.0.2 (state with 5 % battery, replies, video junk) change nothing
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoofer.bind(("127.0.0.2", 0))
    n_img = len(image_stamps)
    try:
        for _ in range(20):
            spoofer.sendto(STATE_SPOOF.encode(), ("127.0.0.1", link.state_port))
            spoofer.sendto(b"error Motor stop", ("127.0.0.1", link.local_command_port))
            spoofer.sendto(
                b"\x00\x00\x00\x01\x65" + bytes(range(200)), ("127.0.0.1", link.video_port)
            )
            cmd.publish(twist())
            time.sleep(0.05)
    finally:
        spoofer.close()
    publish_for(cmd, twist(), 0.5)
    battery = [m.percentage for _, m in probe.snapshot("/tello/battery")]
    assert min(battery) > 0.5, "a spoofed state string reached the battery topic"
    assert not any("bat:5;" in m.data for _, m in probe.snapshot("/tello/state_raw"))
    assert "land" not in [r["data"] for r in wire(tmp_path)], (
        "spoofed low battery triggered a land"
    )
    assert len(image_stamps) > n_img + 15  # video undisturbed
    assert probe.latest("/tello/altitude").range > 0.5  # still airborne

    # SIGTERM: rc 0 0 0 0, then land, then exit within 2 s; the emulated drone ends up on the floor
    driver = processes[1]
    stopped_at = time.monotonic()
    driver.send_signal(signal.SIGTERM)
    assert wait_for(lambda: not driver.alive(), 20.0), "driver did not exit on SIGTERM"
    shutdown_s = time.monotonic() - stopped_at
    print(f"shutdown while flying: {shutdown_s:.2f} s")
    assert shutdown_s <= 2.0 and driver.returncode() == 0
    texts = [r["data"] for r in wire(tmp_path)]
    assert "land" in texts
    i_land = texts.index("land")
    assert texts[i_land - 1] == "rc 0 0 0 0"
    assert wait_for(lambda: any(e["type"] == "landed" for e in events(tmp_path)), 10.0)


def test_missing_drone_connects_when_it_appears(tmp_path, ros_env, probe, processes):
    link = Link.allocate()
    probe.subscribe(String, "/tello/state_raw", QoSProfile(depth=50))
    probe.subscribe(Image, "/tello/image_raw", keep=50)
    driver = start_driver(link, ros_env, tmp_path)
    processes.append(driver)
    assert wait_for(lambda: "no Tello answers" in driver.log_text(), 20.0), driver.log_text()
    time.sleep(1.5)
    assert driver.alive()
    processes.append(start_emulator(link, tmp_path))
    assert probe.wait_for(lambda: probe.count("/tello/state_raw") > 0, 30.0), "never connected"
    assert probe.wait_for(lambda: probe.count("/tello/image_raw") > 0, 20.0), (
        "no video after connecting"
    )
    assert "connected to the Tello" in driver.log_text()
    texts = [r["data"] for r in wire(tmp_path)]
    assert texts[0] == "command" and "streamon" in texts
    # parameters are fixed while running (sockets are open): a change is refused with the reason
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    request = SetParameters.Request(
        parameters=[
            Parameter(
                name="cmd_vel_timeout_s",
                value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0),
            )
        ]
    )
    reply = probe.call(
        SetParameters, "/tello/tello_driver/set_parameters", request, timeout_s=10.0
    )
    assert not reply.results[0].successful and "read-only" in reply.results[0].reason
    # land on the floor: the drone's error comes back as the service's message
    result = probe.call(Trigger, "/tello/land", timeout_s=20.0)
    assert not result.success and "Not flying" in result.message
    result = probe.call(Trigger, "/tello/emergency", timeout_s=10.0)
    assert result.success
    assert wait_for(lambda: "emergency" in [r["data"] for r in wire(tmp_path)], 5.0)


@pytest.mark.parametrize(
    "params, reason",
    [
        ({"rc_rate_hz": 5.0}, "rc_rate_hz"),
        ({"drone_ip": "not-an-ip"}, "drone_ip"),
        ({"camera_file": "/nonexistent/cam.yaml"}, "cam.yaml"),
        ({"keepalive_period_s": 20.0}, "keepalive_period_s"),
    ],
)
def test_bad_parameters_exit_with_reason(tmp_path, ros_env, processes, params, reason):
    link = Link.allocate()
    driver = start_driver(link, ros_env, tmp_path, **params)
    processes.append(driver)
    assert wait_for(lambda: not driver.alive(), 20.0)
    assert driver.returncode() == 2
    assert "invalid parameters" in driver.log_text() and reason in driver.log_text()
