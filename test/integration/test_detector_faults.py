"""gate_detector as a process, fed bad camera_info and wrong-size frames by a probe.

It warns naming what is wrong, skips what it cannot use, stays alive, never publishes a pose
measured with the wrong calibration, and keeps measuring good frames to within a few mm.
"""
from __future__ import annotations

import dataclasses
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from race_control.processes import start_node
from tello_common.calibration import load_calibration
from tello_common.stamps import seconds_from_stamp, stamp_from_seconds
from tello_common.track import load_track
from tello_sim.camera import CameraRenderer, gate_pose_in_optical

NS = "/tello"
POSITION, YAW = np.array([0.6, 0.1, 1.0]), 0.0      # 1.37 m in front of gate 0 of three_gates
MAX_ERROR_M = 0.005       # the detector's error on these rendered frames is ~0.7 mm
THROTTLE_S = 5.0          # tello_common.throttle: one line per kind every 5 s


def _image(image: np.ndarray, stamp_s: float) -> Image:
    msg = Image()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = "camera_optical_frame"
    msg.height, msg.width = image.shape[:2]
    msg.encoding = "bgr8"
    msg.step = image.shape[1] * 3
    msg.data = np.ascontiguousarray(image).tobytes()
    return msg


def _camera_info(calib, stamp_s: float, d=None) -> CameraInfo:
    info = CameraInfo(width=calib.width, height=calib.height, distortion_model="plumb_bob")
    info.header.stamp = stamp_from_seconds(stamp_s)
    info.k = [float(v) for v in calib.camera_matrix.reshape(-1)]
    info.d = [float(v) for v in (calib.distortion if d is None else d)]
    return info


@pytest.fixture
def scene(params_dir):
    track = load_track(params_dir / "tracks" / "three_gates.yaml")
    calib = load_calibration(params_dir / "camera" / "tello_960x720.yaml")
    p_true, _ = gate_pose_in_optical(track.gates[0], POSITION, YAW)
    return track, calib, p_true


@pytest.fixture
def detector(ros_env, processes, probe, params_dir, tmp_path):
    proc = start_node("gate_detector", ros_env, namespace=NS,
                      params_files=[params_dir / "gate_detector.yaml"], log_dir=tmp_path)
    processes.append(proc)
    probe.subscribe(PoseStamped, f"{NS}/gate_pose")
    return proc


def _poses_at(probe, stamp_s: float) -> list[PoseStamped]:
    return [m for _, m in probe.snapshot(f"{NS}/gate_pose")
            if seconds_from_stamp(m.header.stamp) == stamp_s]


def _error_m(pose: PoseStamped, p_true: np.ndarray) -> float:
    p = pose.pose.position
    return float(np.linalg.norm(np.array([p.x, p.y, p.z]) - p_true))


def _send_until(probe, send, done, tries: int = 100) -> bool:
    """Best effort drops some 2 MB frames, and the node takes a while to come up: resend."""
    for _ in range(tries):
        send()
        if probe.wait_for(done, 0.2):
            return True
    return done()


def test_distortion_of_length_3_is_rejected_and_poses_keep_coming(detector, probe, scene):
    track, calib, p_true = scene
    frame = CameraRenderer(track, calib, seed=5).render(POSITION, YAW)
    image_pub = probe.publisher(Image, f"{NS}/image_raw", qos_profile_sensor_data)
    info_pub = probe.publisher(CameraInfo, f"{NS}/camera_info", qos_profile_sensor_data)
    why = "camera_info d has 3 coefficients; OpenCV takes 4, 5, 8, 12 or 14 (or none): " \
          "using the intrinsics of the camera file"
    stamp = 10.0

    def send():
        nonlocal stamp
        stamp += 1.0
        # as a driver does: a camera_info with each frame
        info_pub.publish(_camera_info(calib, stamp, d=calib.distortion[:3]))
        image_pub.publish(_image(frame, stamp))
    assert _send_until(probe, send, lambda: why in detector.log_text()), "no warning naming d"
    warned_at, sent_before = time.monotonic(), stamp
    assert detector.alive(), "a camera_info with 3 distortion coefficients killed the detector"
    n0 = probe.count(f"{NS}/gate_pose")
    # at least 5 more camera_infos, so that the throttle below has something to hold back
    assert _send_until(probe, send, lambda: probe.count(f"{NS}/gate_pose") >= n0 + 5
                       and stamp - sent_before >= 5), "no gate_pose after the bad camera_info"
    poses = [m for _, m in probe.snapshot(f"{NS}/gate_pose")[n0:]]
    errors = [_error_m(m, p_true) for m in poses]
    assert max(errors) < MAX_ERROR_M, f"gate centre error up to {max(errors) * 1e3:.1f} mm"
    time.sleep(0.5)
    assert detector.alive()
    # one warning per throttle period, not one per camera_info (the wall time is what it is
    # under load: the bound follows it)
    warnings = detector.log_text().count("d has 3 coefficients")
    allowed = 1 + int((time.monotonic() - warned_at) / THROTTLE_S)
    assert stamp - sent_before >= 5 and warnings <= allowed, \
        f"{warnings} warnings for {stamp - sent_before:.0f} camera_infos: not throttled"


def test_a_frame_of_another_size_gives_no_pose_then_good_frames_do(detector, probe, scene):
    track, calib, p_true = scene
    half = dataclasses.replace(calib, width=480, height=360, projection=None,
                               camera_matrix=calib.camera_matrix * np.array([[0.5], [0.5], [1.0]]))
    small = CameraRenderer(track, half, seed=5).render(POSITION, YAW)
    full = CameraRenderer(track, calib, seed=5).render(POSITION, YAW)
    image_pub = probe.publisher(Image, f"{NS}/image_raw", qos_profile_sensor_data)
    info_pub = probe.publisher(CameraInfo, f"{NS}/camera_info", qos_profile_sensor_data)
    # the driver's case: a good 960x720 camera_info, frames of 480x360 (stamps 20.0, 20.1, ...)
    small_stamps: list[float] = []
    why = "a 480x360 frame with the 960x720 calibration"

    def send_small():
        stamp = 20.0 + 0.1 * len(small_stamps)
        small_stamps.append(stamp)
        info_pub.publish(_camera_info(calib, stamp))
        image_pub.publish(_image(small, stamp))
    measured = lambda: any(_poses_at(probe, s) for s in small_stamps)  # noqa: E731
    _send_until(probe, send_small, lambda: why in detector.log_text() or measured())
    time.sleep(0.5)          # a pose would be out by now
    wrong = [m for s in small_stamps for m in _poses_at(probe, s)]
    assert not wrong, f"gate_pose from a 480x360 frame: {wrong[0].pose.position} (truth {p_true})"
    assert why in detector.log_text(), "no warning for the 480x360 frame"
    assert detector.alive()

    stamp = 30.0

    def send_full():
        info_pub.publish(_camera_info(calib, stamp))
        image_pub.publish(_image(full, stamp))
    assert _send_until(probe, send_full, lambda: bool(_poses_at(probe, stamp))), \
        "no pose for the good frame"
    error = _error_m(_poses_at(probe, stamp)[0], p_true)
    assert error < MAX_ERROR_M, f"gate centre error {error * 1e3:.1f} mm"
    print(f"good frame after the 480x360 ones: gate centre error {error * 1e3:.2f} mm")
