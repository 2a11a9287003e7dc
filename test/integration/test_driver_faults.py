"""tello_driver under faults a user meets, through the real processes (issue #10).

- video of the wrong size (corrupt H.264, another camera mode): never published;
- the drone gone (emulator killed, frozen) and back: link lost within a set time, land, reconnect,
  and a shutdown within 2 s whatever the link does;
- a 1000 Hz cmd_vel flood on two busy cores: the rc stream keeps its rate and its hover contract.
"""

from __future__ import annotations

import math
import os
import random
import re
import signal
import socket
import sys
import time

from geometry_msgs.msg import Twist
import numpy as np
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger
from test_driver_emulator import events, Link, start_driver, start_emulator, twist, wire

from race_control.processes import start_process, wait_for
from tello_common.h264 import packetise
from tello_sim.emulator_video import EncoderConfig, H264Encoder

CALIBRATED_SIZE = (960, 720)  # params/camera/tello_960x720.yaml


def _scene(width: int, height: int, i: int) -> np.ndarray:
    img = np.zeros((height, width, 3), np.uint8)
    img[:, :, 1] = np.linspace(0, 255, width, dtype=np.uint8)[None, :]
    img[
        height // 4 : height // 2, (5 * i) % (width // 2) : (5 * i) % (width // 2) + width // 4
    ] = 200
    return img


class Camera:
    """Plays the drone's camera: H.264 of a chosen size to the driver's video port.

    Sent from the drone's address (the driver accepts video from that address only).
    """

    def __init__(self, link: Link) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((link.drone_ip, 0))
        self.target = ("127.0.0.1", link.video_port)

    def stream(
        self,
        width: int,
        height: int,
        frames: int,
        fps: float = 30.0,
        until=None,
        max_s: float = 30.0,
    ) -> None:
        """Send `frames` frames, or with `until` frames until until() or max_s.

        The second is for a loaded machine, where fewer of them get through.
        """
        encoder = H264Encoder(EncoderConfig(width=width, height=height, fps=fps, gop=10))
        end_s = time.monotonic() + max_s
        i = 0
        while (i < frames) if until is None else (not until() and time.monotonic() < end_s):
            self.send(encoder.encode(_scene(width, height, i)))
            i += 1
            time.sleep(1.0 / fps)

    def send(self, data: bytes) -> None:
        for chunk in packetise(data):
            self.sock.sendto(chunk, self.target)

    def close(self) -> None:
        self.sock.close()


def test_frames_of_another_size_than_the_calibration_are_never_published(
    tmp_path, ros_env, probe, processes
):
    link = Link.allocate()
    # the emulator answers `streamon` but sends no video: this test is the camera
    processes.append(start_emulator(link, tmp_path, "--no-video"))
    driver = start_driver(link, ros_env, tmp_path)
    processes.append(driver)
    sizes: list[tuple[int, int]] = []
    probe.subscribe(
        Image, "/tello/image_raw", keep=2, callback=lambda m: sizes.append((m.width, m.height))
    )
    assert wait_for(lambda: "connected to the Tello" in driver.log_text(), 30.0), driver.log_text()
    camera = Camera(link)
    try:
        camera.stream(*CALIBRATED_SIZE, frames=0, until=lambda: len(sizes) >= 10)
        assert probe.wait_for(lambda: len(sizes) >= 10, 5.0), "no images of the calibrated size"
        n_good = len(sizes)
        # another size (a camera mode the calibration is not for), then corrupt H.264: random
        # bytes behind a start code, some of them parse as a header of some other size
        camera.stream(448, 352, frames=30)
        rng = random.Random(7)
        for _ in range(200):
            camera.send(
                b"\x00\x00\x00\x01"
                + bytes(rng.randrange(256) for _ in range(rng.randrange(20, 3000)))
            )
        camera.stream(*CALIBRATED_SIZE, frames=0, until=lambda: len(sizes) >= n_good + 20)
        assert probe.wait_for(lambda: len(sizes) >= n_good + 20, 5.0), (
            "the stream did not recover after the wrong-size frames"
        )
    finally:
        camera.close()
    wrong = sorted({s for s in sizes if s != CALIBRATED_SIZE})
    assert not wrong, f"published frames of {wrong}, the calibration is {CALIBRATED_SIZE}"
    log = driver.log_text()
    assert "frame of 448x352" in log and "960x720" in log, log[-3000:]
    # one warning, not thirty: it is throttled, and says how many were skipped
    assert log.count("frame of 448x352") <= 2


def _rc_on_wire(tmp_path) -> list[tuple[float, str]]:
    """(kernel receive time, wall clock; text) of every rc datagram the emulator received."""
    return [(r["kt"], r["data"]) for r in wire(tmp_path) if r["data"].startswith("rc ")]


def test_cmd_vel_flood_on_busy_cores_keeps_rc_rate_and_hover_contract(
    tmp_path, ros_env, probe, processes
):
    rc_rate_hz, flood_hz, flood_s = 30.0, 1000.0, 5.0
    link = Link.allocate()
    processes.append(start_emulator(link, tmp_path, "--render-rate", "10"))
    driver = start_driver(
        link, ros_env, tmp_path, controller_timeout_s=20.0, rc_rate_hz=rc_rate_hz
    )
    processes.append(driver)
    cmd = probe.publisher(Twist, "/tello/cmd_vel", QoSProfile(depth=1))
    assert wait_for(lambda: "connected to the Tello" in driver.log_text(), 30.0), driver.log_text()
    result = probe.call(Trigger, "/tello/takeoff", timeout_s=30.0)
    assert result.success, result.message
    # another process keeps one of the two cores busy for the whole flood
    burner = start_process("burner", [sys.executable, "-c", "while True: pass"], dict(os.environ))
    processes.append(burner)
    msg = twist(0.3, 0.0, 0.0, 0.0)  # rc 0 30 0 0
    started_wall = time.time()
    next_s = time.monotonic()
    end_s = next_s + flood_s
    published = 0
    while time.monotonic() < end_s:
        cmd.publish(msg)
        published += 1
        next_s += 1.0 / flood_hz
        pause = next_s - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    last_publish_wall = time.time()
    burner.stop()
    achieved_hz = published / (last_publish_wall - started_wall)
    time.sleep(1.0)
    rc = _rc_on_wire(tmp_path)
    # the stream settles on the commanded value within 0.5 s; from then on until the flood ends
    window = [(t, text) for t, text in rc if started_wall + 0.5 <= t <= last_publish_wall]
    stamps = [t for t, _ in window]
    gaps = np.diff(stamps) if len(stamps) > 1 else np.array([math.inf])
    rate_hz = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    hovers_during = [t for t, text in window if text == "rc 0 0 0 0"]
    hovers_after = [t for t, text in rc if text == "rc 0 0 0 0" and t > last_publish_wall]
    hover_delay_s = hovers_after[0] - last_publish_wall if hovers_after else math.inf
    print(
        f"\ncmd_vel flood {achieved_hz:.0f} Hz for {flood_s:g} s beside a busy core: rc "
        f"{rate_hz:.1f} Hz on the wire, largest gap {1000 * gaps.max():.0f} ms, "
        f"{len(hovers_during)} hovers during it, hover {1000 * hover_delay_s:.0f} ms after it"
    )
    assert achieved_hz >= 0.8 * flood_hz, "the test did not flood"
    assert rate_hz >= 0.9 * rc_rate_hz
    # no tick lost nor even half a period late: the stream's own process (rc_process) does not
    # share the GIL with the flood (as a thread of the driver: gaps of 36-69 ms in 8 runs, 70
    # and 73 ms in CI)
    assert gaps.max() <= 1.5 / rc_rate_hz
    assert not hovers_during, "a hover while cmd_vel kept coming"
    assert all(text == "rc 0 30 0 0" for _, text in window)
    assert hover_delay_s <= 0.3
    result = probe.call(Trigger, "/tello/land", timeout_s=30.0)
    assert result.success, result.message


def test_a_killed_driver_still_hovers_and_lands_the_drone(tmp_path, ros_env, probe, processes):
    """Kill the driver with SIGKILL mid-flight: the drone hovers and lands.

    The OOM killer or a segfault in a C extension: no shutdown code of the driver runs, but its
    rc stream process sees the pipe close and sends rc 0 0 0 0 and land.
    """
    link = Link.allocate()
    processes.append(start_emulator(link, tmp_path, "--render-rate", "10"))
    driver = start_driver(link, ros_env, tmp_path, controller_timeout_s=20.0)
    processes.append(driver)
    cmd = probe.publisher(Twist, "/tello/cmd_vel", QoSProfile(depth=1))
    assert wait_for(lambda: "connected to the Tello" in driver.log_text(), 30.0), driver.log_text()
    assert probe.call(Trigger, "/tello/takeoff", timeout_s=30.0).success
    end_s = time.monotonic() + 1.0
    while time.monotonic() < end_s:
        cmd.publish(twist(0.3, 0.0, 0.0, 0.0))
        time.sleep(0.02)
    assert wait_for(lambda: any(r["data"] == "rc 0 30 0 0" for r in wire(tmp_path)), 2.0)
    killed_wall = time.time()
    os.kill(driver.pid, signal.SIGKILL)  # the driver only, not its process group
    assert wait_for(lambda: not driver.alive(), 5.0)
    assert wait_for(lambda: any(e["type"] == "landed" for e in events(tmp_path)), 15.0), (
        f"a drone whose driver died must land; on the wire after the kill: "
        f"{[r['data'] for r in wire(tmp_path) if r['kt'] > killed_wall]}"
    )
    after = [(r["kt"], r["data"]) for r in wire(tmp_path) if r["kt"] > killed_wall]
    texts = [text for _, text in after]
    first_land = texts.index("land")
    print(f"\nkilled driver: rc 0 0 0 0 then land {after[first_land][0] - killed_wall:.2f} s "
          f"after the kill")
    assert "rc 0 0 0 0" in texts[:first_land] and after[first_land][0] - killed_wall <= 0.5
    assert "rc 0 30 0 0" not in texts[first_land:], "no stick command after the land"
    # the stream process is gone too: nothing of the driver is left in its process group
    assert wait_for(lambda: not _group_alive(driver.pid), 3.0)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


LOST, BACK = "link lost: nothing from", "link back after"  # the driver's transition lines


def _log_times(log: str, text: str) -> list[float]:
    """Wall-clock stamps of the ROS log lines that contain `text`."""
    out = []
    for line in log.splitlines():
        if text in line:
            match = re.search(r"\] \[(\d+\.\d+)\] \[", line)
            if match:
                out.append(float(match.group(1)))
    return out


def test_link_lost_land_reconnect_and_prompt_shutdown(tmp_path, ros_env, probe, processes):
    link_lost_timeout_s = 2.0  # the default
    # silence starts at the last state datagram, up to one 0.1 s state period before the fault
    early_s = 0.15
    link = Link.allocate()
    emulator = start_emulator(link, tmp_path, "--render-rate", "10")
    processes.append(emulator)
    driver = start_driver(link, ros_env, tmp_path, controller_timeout_s=120.0)
    processes.append(driver)
    images: list[float] = []
    probe.subscribe(
        Image, "/tello/image_raw", keep=2, callback=lambda m: images.append(time.time())
    )
    assert probe.wait_for(lambda: len(images) >= 5, 40.0), "no images"
    assert probe.call(Trigger, "/tello/takeoff", timeout_s=30.0).success

    # 1. the drone freezes for 3 s mid-flight: link lost once, then back, and it is landed
    frozen_at = time.time()
    emulator.send_signal(signal.SIGSTOP)
    time.sleep(3.0)
    emulator.send_signal(signal.SIGCONT)
    assert wait_for(lambda: _log_times(driver.log_text(), BACK), 10.0), driver.log_text()
    lost = _log_times(driver.log_text(), LOST)
    assert len(lost) == 1 and len(_log_times(driver.log_text(), BACK)) == 1
    print(f"\nfrozen drone: link lost declared {lost[0] - frozen_at:.2f} s after the freeze")
    assert link_lost_timeout_s - early_s <= lost[0] - frozen_at <= link_lost_timeout_s + 1.0
    assert wait_for(lambda: any(e["type"] == "landed" for e in events(tmp_path)), 15.0), (
        "a drone that lost its link must land, not fly on"
    )

    # 2. the drone dies mid-flight (emulator killed): link lost, land fails fast, restart on the
    # same ports: `command` and `streamon` again, images again, and the driver knows it landed
    n_back = len(_log_times(driver.log_text(), BACK))
    assert probe.call(Trigger, "/tello/takeoff", timeout_s=30.0).success
    killed_at = time.time()
    emulator.send_signal(signal.SIGKILL)
    assert wait_for(lambda: len(_log_times(driver.log_text(), LOST)) == 2, 10.0)
    lost = _log_times(driver.log_text(), LOST)[1]
    print(f"killed drone: link lost declared {lost - killed_at:.2f} s after the kill")
    assert link_lost_timeout_s - early_s <= lost - killed_at <= link_lost_timeout_s + 1.0
    asked = time.monotonic()
    result = probe.call(Trigger, "/tello/land", timeout_s=10.0)
    land_call_s = time.monotonic() - asked
    print(f"land while the link is lost: {land_call_s:.2f} s, {result.message!r}")
    assert not result.success and "link" in result.message and land_call_s <= 2.0
    time.sleep(3.0)
    assert len(_log_times(driver.log_text(), LOST)) == 2, "logged once per loss"
    back = start_emulator(link, tmp_path, "--render-rate", "10", name="tello_emulator_back")
    processes.append(back)
    n_images = len(images)
    assert wait_for(lambda: len(_log_times(driver.log_text(), BACK)) == n_back + 1, 30.0)
    texts = [r["data"] for r in wire(tmp_path, "tello_emulator_back")]
    assert "command" in texts and "streamon" in texts[texts.index("command") :]
    assert probe.wait_for(lambda: len(images) >= n_images + 10, 30.0), (
        "no images after the reconnect"
    )

    # 3. lost again while flying, then SIGTERM: out within 2 s whatever the link does
    assert probe.call(Trigger, "/tello/takeoff", timeout_s=30.0).success
    back.send_signal(signal.SIGKILL)
    assert wait_for(lambda: len(_log_times(driver.log_text(), LOST)) == 3, 10.0)
    stopped_at = time.monotonic()
    driver.send_signal(signal.SIGTERM)
    assert wait_for(lambda: not driver.alive(), 10.0)
    shutdown_s = time.monotonic() - stopped_at
    print(f"shutdown with the link lost: {shutdown_s:.2f} s")
    assert shutdown_s <= 2.0 and driver.returncode() == 0
