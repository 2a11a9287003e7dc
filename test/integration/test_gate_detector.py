"""gate_detector + tello_sim as processes over real DDS.

A hovering drone 1.5 m in front of a gate gets gate_pose stamped with the image's stamp, within
3 cm of the ground-truth gate centre.
"""

from __future__ import annotations

import json
import math
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
from sensor_msgs.msg import Image
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from race_control.processes import start_node
from tello_common.stamps import seconds_from_stamp
from tello_common.track import load_track
from tello_sim.camera import gate_pose_in_optical

NS = "/tello"
LATENCY_S = 0.1  # the sim's image_latency_s: an image stamped t shows the pose at t - latency


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def test_gate_pose_has_the_image_stamp_and_matches_ground_truth(
    ros_env, processes, probe, repo, params_dir, tmp_path
):
    track_file = repo / "test" / "data" / "perception_gate_ahead.yaml"
    gate = load_track(track_file).gates[0]
    processes.append(
        start_node(
            "tello_sim",
            ros_env,
            namespace=NS,
            params_files=[params_dir / "tello_sim.yaml"],
            params={
                "track": str(track_file),
                "lighting": "daylight",
                "seed": 3,
                "image_latency_s": LATENCY_S,
                "realism": "ideal",
                "real_time_factor": 1.0,
            },
            log_dir=tmp_path,
        )
    )
    processes.append(
        start_node(
            "gate_detector",
            ros_env,
            namespace=NS,
            params_files=[params_dir / "gate_detector.yaml"],
            params={"track": str(track_file), "use_sim_time": True},
            log_dir=tmp_path,
        )
    )
    image_stamps: set[float] = set()
    probe.subscribe(
        Image,
        f"{NS}/image_raw",
        callback=lambda m: image_stamps.add(seconds_from_stamp(m.header.stamp)),
        keep=5,
    )
    probe.subscribe(PoseStamped, f"{NS}/gate_pose")
    probe.subscribe(PoseStamped, f"{NS}/ground_truth", qos=10)
    probe.subscribe(Float64, f"{NS}/detect_ms", qos=10)
    assert probe.wait_for(lambda: probe.count(f"{NS}/detect_ms") >= 3, 60.0), (
        "detector processed no image"
    )

    reply = probe.call(Trigger, f"{NS}/takeoff", timeout_s=60.0)
    assert reply.success, reply.message
    n0 = probe.count(f"{NS}/gate_pose")
    # hover (no cmd_vel at all = zero command) and collect poses
    assert probe.wait_for(lambda: probe.count(f"{NS}/gate_pose") >= n0 + 30, 60.0), (
        "no gate_pose while hovering"
    )

    truth = [
        (seconds_from_stamp(m.header.stamp), m.pose)
        for _, m in probe.snapshot(f"{NS}/ground_truth")
    ]
    truth_t = np.array([t for t, _ in truth])
    poses = [m for _, m in probe.snapshot(f"{NS}/gate_pose")[n0:]]
    # the probe (best effort, 2 MB frames) may miss some images the detector got, so: many
    # poses carry exactly a stamp the probe received, and every one sits on the image clock
    # (30 Hz frames: capture k/30 s + latency), never a receive time
    stamps = [seconds_from_stamp(m.header.stamp) for m in poses]
    matched = [s for s in stamps if s in image_stamps]
    assert len(matched) >= 10, (
        f"only {len(matched)} of {len(stamps)} gate_pose stamps equal a received image stamp"
    )
    ref = min(image_stamps)
    off_grid = [s for s in stamps if abs((s - ref) * 30.0 - round((s - ref) * 30.0)) > 1e-4]
    assert not off_grid, f"gate_pose stamps not on the image clock: {off_grid[:5]}"
    errors = []
    for msg, stamp in zip(poses, stamps):
        assert msg.header.frame_id == "camera_optical_frame"
        i = int(np.argmin(np.abs(truth_t - (stamp - LATENCY_S))))
        if abs(truth_t[i] - (stamp - LATENCY_S)) > 0.05:
            continue  # no ground truth near the capture time
        p = truth[i][1]
        position = np.array([p.position.x, p.position.y, p.position.z])
        p_true, _ = gate_pose_in_optical(gate, position, _yaw(p.orientation))
        assert 1.0 <= np.linalg.norm(p_true) <= 2.0
        got = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
        errors.append(float(np.linalg.norm(got - p_true)))
    assert len(errors) >= 20, f"only {len(errors)} gate poses could be matched to ground truth"
    assert max(errors) < 0.03, (
        f"gate centre error up to {max(errors) * 1e3:.0f} mm (median "
        f"{np.median(errors) * 1e3:.0f} mm)"
    )
    probe.call(Trigger, f"{NS}/land", timeout_s=30.0)


def _image(encoding: str, image: np.ndarray, stamp_s: float) -> Image:
    from tello_common.stamps import stamp_from_seconds

    msg = Image()
    msg.header.stamp = stamp_from_seconds(stamp_s)
    msg.header.frame_id = "camera_optical_frame"
    msg.height, msg.width = image.shape[:2]
    msg.encoding = encoding
    msg.step = image.shape[1] * (1 if image.ndim == 2 else 3)
    msg.data = np.ascontiguousarray(image).tobytes()
    return msg


def test_detector_survives_bad_images_and_falls_back_to_the_camera_file(
    ros_env, processes, probe, params_dir, tmp_path
):
    """Fall back to the camera file, take every encoding, skip bad frames, serve debug_image.

    No camera_info at all (intrinsics from the camera file, with a warning); bgr8, rgb8 and
    mono8 frames give the same gate; bad frames are skipped with a warning and no crash;
    debug_image flows once someone subscribes.
    """
    from rclpy.qos import qos_profile_sensor_data

    from tello_common.calibration import load_calibration
    from tello_sim.camera import CameraRenderer

    track = load_track(params_dir / "tracks" / "three_gates.yaml")
    calib = load_calibration(params_dir / "camera" / "tello_960x720.yaml")
    position, yaw = np.array([0.6, 0.1, 1.0]), 0.0
    bgr = CameraRenderer(track, calib, seed=5).render(position, yaw)
    p_true, _ = gate_pose_in_optical(track.gates[0], position, yaw)

    proc = start_node(
        "gate_detector",
        ros_env,
        namespace=NS,
        params_files=[params_dir / "gate_detector.yaml"],
        log_dir=tmp_path,
    )
    processes.append(proc)
    probe.subscribe(PoseStamped, f"{NS}/gate_pose")
    probe.subscribe(Float64, f"{NS}/detect_ms", qos=10)
    pub = probe.publisher(Image, f"{NS}/image_raw", qos_profile_sensor_data)
    bad = Image(encoding="yuv422", width=4, height=2, step=8, data=bytes(16))
    # a small short frame: a 2 MB one is fragmented, and best effort lost all of 50 of them
    # on a loaded CI machine; the size check is the same for any size
    short = _image("bgr8", bgr[:48, :64], 1.0)
    short.data = short.data[:-7]
    empty = Image(encoding="bgr8", width=0, height=0, step=0)
    frames = [("bgr8", bgr), ("rgb8", bgr[:, :, ::-1]), ("mono8", bgr[:, :, 1])]
    stamp = 10.0
    got: dict[str, PoseStamped] = {}
    for encoding, image in frames:

        def arrived(stamp_s=stamp):
            return any(
                seconds_from_stamp(m.header.stamp) == stamp_s
                for _, m in probe.snapshot(f"{NS}/gate_pose")
            )

        for _ in range(100):  # best effort: repeat until the node is up and the frame got through
            pub.publish(_image(encoding, image, stamp))
            if probe.wait_for(arrived, 0.2):
                break
        assert arrived(), f"no gate_pose for the {encoding} frame"
        got[encoding] = next(
            m
            for _, m in probe.snapshot(f"{NS}/gate_pose")
            if seconds_from_stamp(m.header.stamp) == stamp
        )
        stamp += 1.0
    # ~/reset forgets the tracks and names the last frame answered before it (the runner
    # records that stamp so a replay resets after the same frame)
    reply = probe.call(Trigger, f"{NS}/gate_detector/reset", timeout_s=10.0)
    assert reply.success
    assert json.loads(reply.message) == {"after_stamp_ns": int((stamp - 1.0) * 1e9)}
    # bad frames: each one until its warning shows (best effort may drop one)
    for msg, why in (
        (bad, "unsupported encoding 'yuv422'"),
        (short, "needs 9216"),
        (empty, "empty image"),
    ):
        for _ in range(50):
            pub.publish(msg)
            if probe.wait_for(lambda: why in proc.log_text(), 0.2):
                break
        assert why in proc.log_text(), f"no warning for {why}"
        if msg is bad:
            # a burst of the same bad frame within the throttle period (5 s) warns no more
            for _ in range(30):
                pub.publish(bad)
            time.sleep(0.5)
            assert proc.log_text().count("unsupported encoding") == 1, "warnings are not throttled"
    # an all-zero camera_info (an uncalibrated driver) is no better than none: warned, file used
    from sensor_msgs.msg import CameraInfo

    info_pub = probe.publisher(CameraInfo, f"{NS}/camera_info", qos_profile_sensor_data)
    zero_why = (
        "camera_info has no focal length (all zero): using the intrinsics of the camera file"
    )
    for _ in range(50):
        info_pub.publish(CameraInfo(width=960, height=720))
        pub.publish(_image("bgr8", bgr, stamp))
        if probe.wait_for(lambda: zero_why in proc.log_text(), 0.2):
            break
    assert zero_why in proc.log_text()
    msg = probe.latest(f"{NS}/gate_pose")
    p = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
    assert np.linalg.norm(p - p_true) < 0.03
    for encoding, msg in got.items():
        p = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
        assert np.linalg.norm(p - p_true) < 0.03, f"{encoding}: {p} vs {p_true}"

    probe.subscribe(Image, f"{NS}/debug_image")
    for _ in range(100):
        pub.publish(_image("bgr8", bgr, stamp))
        if probe.wait_for(lambda: probe.count(f"{NS}/debug_image") > 0, 0.2):
            break
    debug = probe.latest(f"{NS}/debug_image")
    assert debug is not None and (debug.width, debug.height, debug.encoding) == (960, 720, "bgr8")
    assert proc.alive(), "the detector died"
    proc.stop()
    log = proc.log_text()
    assert "no camera_info received: using the intrinsics of the camera file" in log


def test_a_frame_sent_again_is_answered_again_from_one_detection(
    ros_env, processes, probe, params_dir, tmp_path
):
    """A replay sends a frame again when its best-effort answer is lost: the same answer comes.

    The same stamp and pixels get the first detection's gates again and no detect_ms (no
    detection ran, so the tracks see the frame once); new pixels on that stamp are detected.
    """
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import qos_profile_sensor_data

    from tello_common.calibration import load_calibration
    from tello_sim.camera import CameraRenderer

    track = load_track(params_dir / "tracks" / "three_gates.yaml")
    calib = load_calibration(params_dir / "camera" / "tello_960x720.yaml")
    renderer = CameraRenderer(track, calib, seed=5)
    frame = renderer.render(np.array([0.6, 0.1, 1.0]), 0.0)
    moved = renderer.render(np.array([0.7, 0.0, 1.0]), 0.0)   # same stamp, the drone moved
    processes.append(start_node("gate_detector", ros_env, namespace=NS,
                                params_files=[params_dir / "gate_detector.yaml"],
                                log_dir=tmp_path))
    probe.subscribe(PoseArray, f"{NS}/gates", keep=50)
    probe.subscribe(Float64, f"{NS}/detect_ms", qos=10)
    pub = probe.publisher(Image, f"{NS}/image_raw", qos_profile_sensor_data)
    stamp_ns = 20_000_000_000

    def answers() -> list:
        return [m for _, m in probe.snapshot(f"{NS}/gates")
                if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == stamp_ns]

    for _ in range(100):   # best effort: until the node is up and one frame got through
        pub.publish(_image("bgr8", frame, stamp_ns * 1e-9))
        if probe.wait_for(lambda: answers() and probe.count(f"{NS}/detect_ms") >= 1, 0.3):
            break
    first = answers()
    assert first and first[0].poses, "no gate in the first answer"
    time.sleep(0.5)                                 # late answers to the retries are in
    detections, n = probe.count(f"{NS}/detect_ms"), len(answers())
    for _ in range(3):
        for _ in range(50):   # the probe's 2 MB frames are fragmented: best effort loses some
            pub.publish(_image("bgr8", frame, stamp_ns * 1e-9))
            if probe.wait_for(lambda k=n: len(answers()) > k, 0.3):
                break
        assert len(answers()) > n, "the frame sent again was not answered"
        n = len(answers())
    time.sleep(0.3)
    assert probe.count(f"{NS}/detect_ms") == detections, "a frame sent again was detected again"
    again = answers()[-1]
    assert [(q.position.x, q.position.y, q.position.z) for q in again.poses] == \
        [(q.position.x, q.position.y, q.position.z) for q in first[0].poses]
    for _ in range(50):
        pub.publish(_image("bgr8", moved, stamp_ns * 1e-9))
        if probe.wait_for(lambda: probe.count(f"{NS}/detect_ms") > detections, 0.3):
            break
    assert probe.count(f"{NS}/detect_ms") > detections, "new pixels on the same stamp not detected"
    x_moved = answers()[-1].poses[0].position.x
    assert abs(x_moved - first[0].poses[0].position.x) > 0.05


def test_invalid_parameters_are_rejected_at_start(ros_env, tmp_path):
    for bad, why in (
        ({"selection": "closest"}, "parameter selection: got 'closest'"),
        ({"dictionary": "DICT_NOPE"}, "DICT_NOPE"),
        ({"track": "no_such_track.yaml"}, "track"),
        ({"search_scale": "big"}, "parameter search_scale: got 'big', expected a number"),
        ({"search_scale": 3.0}, "search_scale: got 3.0, expected a number in [0.1, 1]"),
    ):
        # no params file: rcl drops a `-p` override whose type differs from the file's value
        proc = start_node(
            "gate_detector",
            ros_env,
            namespace=NS,
            params=bad,
            log_dir=tmp_path,
            name=f"gate_detector_bad{len(list(tmp_path.iterdir()))}",
        )
        try:
            proc.popen.wait(30.0)
        finally:
            proc.stop()
        assert proc.returncode() == 2, f"{bad}: exit code {proc.returncode()}"
        assert "invalid parameters" in proc.log_text() and why in proc.log_text()
