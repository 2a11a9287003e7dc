"""gate_detector: image_raw + camera_info -> gate_pose, gates, detect_ms (and debug_image).

Wiring only; the detector is gate_perception.detector. Parameters: the table in
gate_perception.parameters (= params/gate_detector.yaml, docs/parameters.md). selection,
expected_id and lookahead_id (the gate reported while the expected one is out of view: the
runner sets it during a pass) can be changed at runtime; the rest is read-only.

Bad input never ends the process (gate_perception.guard): a camera_info that cannot be used is
rejected with a throttled warning naming the field (the intrinsics in use stay: the last good
camera_info, else the camera file); a frame whose size is not the calibration's is skipped with
a warning, never measured; an unexpected error inside the detector skips that one frame.

`~/reset` (std_srvs/Trigger) forgets the tracks, as at start-up, and answers with the image
stamp of the last frame answered before it (JSON `{"after_stamp_ns": ...}`): the runner resets
the detector before takeoff and records that stamp, so a replay of the bag starts the
detector's history at the same frame (frames it answered before the bag heard it are no
longer part of that history).
"""

from __future__ import annotations

from collections import deque
import json
import statistics
import sys
import time

from geometry_msgs.msg import Pose, PoseArray, PoseStamped
import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from tello_common.calibration import CalibrationError, load_calibration
from tello_common.params import ConfigError
from tello_common.paths import default_camera_file, resolve_param_path
from tello_common.ros_msgs import bgr_image_msg, CAMERA_FRAME
from tello_common.ros_params import NodeParameters
from tello_common.spin import spin_node
from tello_common.throttle import Throttle

from .camera_model import Intrinsics, intrinsics_from_calibration, IntrinsicsError
from .config import config_from_values
from .detector import DetectionResult, DetectorConfig, GateDetection, GateDetector
from .guard import CAMERA_FILE, GuardedDetector, SkippedFrameError
from .image import image_from_fields, ImageError
from .parameters import PARAMETERS
from .track_geometry import cues_from_track, TrackCues


def _pose(gate: GateDetection) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in gate.position_m)
    q = gate.quaternion_xyzw()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
        float(v) for v in q
    )
    return pose


class GateDetectorNode(Node):
    def __init__(self) -> None:
        super().__init__("gate_detector")
        self._throttle = Throttle()
        self._track_cache: dict[str, tuple] = {}
        # checked at start-up (ConfigError: main() exits 2) and on every change
        self._params = NodeParameters(self, PARAMETERS, self._config_from_values, self._on_change)
        self.config = self._params.config
        self._fallback = self._load_fallback_calibration()
        self._detector = GateDetector(
            self.config, self._fallback.camera_matrix, self._fallback.distortion
        )
        self._guard = GuardedDetector(self._detector, self._fallback)
        self._camera_info_seen = False
        #: image stamp of the last frame answered (the reset service's answer)
        self._last_answered_ns: int | None = None
        #: the last frame answered and its result: the same frame sent again (a replay that
        #: missed the best-effort answer) is answered again without a second detection, so the
        #: tracks see each frame once
        self._last_answer: tuple[Image, np.ndarray, DetectionResult] | None = None
        self._detect_ms: deque[float] = deque(maxlen=1000)
        self._last_stats = time.monotonic()

        self._pose_pub = self.create_publisher(PoseStamped, "gate_pose", qos_profile_sensor_data)
        self._gates_pub = self.create_publisher(PoseArray, "gates", qos_profile_sensor_data)
        self._debug_pub = self.create_publisher(Image, "debug_image", qos_profile_sensor_data)
        # reliable: the runner's p50 needs every sample, and a reliable publisher also serves
        # best-effort subscribers
        self._ms_pub = self.create_publisher(Float64, "detect_ms", 10)
        self.create_subscription(
            CameraInfo, "camera_info", self._on_camera_info, qos_profile_sensor_data
        )
        self.create_subscription(Image, "image_raw", self._on_image, qos_profile_sensor_data)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.get_logger().info(
            f"gate_detector: "
            f"{self.config.dictionary if self.config.markers else 'no markers (frames only)'}, "
            f"frame cue {'on' if self.config.frame_cue else 'off'}, "
            f"selection {self.config.selection}"
            + (
                " id %d" % self.config.expected_id
                if self.config.selection == "expected_id"
                else ""
            )
            + ", "
            f"{len(self.config.geometry_by_id) or 'any'} gate ids, tracking {self.config.tracking}"
        )

    # --- parameters ----------------------------------------------------------------------------
    def _config_from_values(self, v: dict) -> DetectorConfig:
        """Build the detector's config from checked parameter values.

        Types and ranges are the table's; ConfigError names what else is wrong.
        """
        cues = TrackCues(v["dictionary"])
        if v["track"]:
            # a runtime change (expected_id on every gate) must not re-read the track file
            if v["track"] not in self._track_cache:
                self._track_cache[v["track"]] = cues_from_track(v["track"])
            cues = self._track_cache[v["track"]]
        return config_from_values(v, cues)

    def _on_change(self, config: DetectorConfig, _changed: set[str]) -> None:
        """Only selection, expected_id and lookahead_id can change (the rest is read-only)."""
        self._detector.set_selection(config.selection, config.expected_id, config.lookahead_id)
        self.config = self._detector.config

    def _load_fallback_calibration(self) -> Intrinsics:
        value = self._params["camera_file"]
        path = resolve_param_path(value, "camera") if value else default_camera_file()
        try:
            return intrinsics_from_calibration(load_calibration(path), str(path))
        except (CalibrationError, IntrinsicsError) as exc:
            raise ConfigError(f"parameter camera_file: {exc}") from exc

    # --- callbacks -----------------------------------------------------------------------------
    def _on_camera_info(self, msg: CameraInfo) -> None:
        self._camera_info_seen = True
        try:
            changed = self._guard.use_camera_info(
                msg.k, msg.d, msg.width, msg.height, msg.distortion_model
            )
        except IntrinsicsError as exc:
            # one line per kind of fault every few seconds (a driver repeats it at 30 Hz)
            if self._throttle("camera_info:" + str(exc)[:32]):
                using = (
                    "the camera file"
                    if self._guard.source == CAMERA_FILE
                    else "the last good camera_info"
                )
                self.get_logger().warning(f"{exc}: using the intrinsics of {using}")
            return
        if changed:
            self._last_answer = None
            size = self._guard.intrinsics.size_text
            self.get_logger().info(f"intrinsics from camera_info ({size})")

    def _on_reset(self, _request, response):
        """Forget the tracks; answer with the stamp of the last frame answered before."""
        self._detector.reset()
        self._last_answer = None
        response.success = True
        response.message = json.dumps({"after_stamp_ns": self._last_answered_ns})
        self.get_logger().info(f"tracks reset after frame stamp {self._last_answered_ns} ns")
        return response

    def _on_image(self, msg: Image) -> None:
        if self._is_last_answered(msg):
            _, image, result = self._last_answer
            self._publish(msg, image, result, detected=False)
            return
        try:
            image = image_from_fields(msg.encoding, msg.width, msg.height, msg.step, msg.data)
        except ImageError as exc:
            if self._throttle("image:" + type(exc).__name__ + str(exc)[:24]):
                self.get_logger().warning(f"skipping image: {exc}")
            return
        if not self._camera_info_seen and self._throttle("intrinsics"):
            self.get_logger().warning(
                "no camera_info received: using the intrinsics of the camera file"
            )
        try:
            result = self._guard.detect(image)
        except SkippedFrameError as exc:
            cause = type(exc.__cause__).__name__ if exc.__cause__ is not None else ""
            if self._throttle(f"frame:{exc.kind}:{cause}"):
                self.get_logger().warning(str(exc))
            return
        self._publish(msg, image, result)
        self._last_answered_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._last_answer = (msg, image, result)
        self._detect_ms.append(result.detect_ms)
        self.get_logger().debug(
            f"detect {result.detect_ms:.2f} ms ({result.mode}"
            f"{', frame cue' if result.frame_cue else ''}), {len(result.gates)} gates"
        )
        now = time.monotonic()
        if now - self._last_stats >= self._params["stats_period_s"] and self._detect_ms:
            self._last_stats = now
            self.get_logger().info(
                f"detect_ms p50 {statistics.median(self._detect_ms):.2f} "
                f"max {max(self._detect_ms):.2f} over the last {len(self._detect_ms)} frames"
            )

    def _is_last_answered(self, msg: Image) -> bool:
        """Return whether `msg` is the frame answered last: same stamp, size and pixels."""
        if self._last_answer is None:
            return False
        last = self._last_answer[0]
        return (msg.header.stamp == last.header.stamp and msg.encoding == last.encoding
                and (msg.width, msg.height, msg.step) == (last.width, last.height, last.step)
                and msg.data == last.data)

    def _publish(self, msg: Image, image: np.ndarray, result: DetectionResult,
                 detected: bool = True) -> None:
        """Publish the answer to `msg`; detect_ms only when a detection ran (`detected`)."""
        frame_id = msg.header.frame_id or CAMERA_FRAME
        if result.chosen is not None:
            out = PoseStamped()
            out.header.stamp = msg.header.stamp
            out.header.frame_id = frame_id
            out.pose = _pose(result.chosen)
            self._pose_pub.publish(out)
        arr = PoseArray()
        arr.header.stamp = msg.header.stamp
        arr.header.frame_id = frame_id
        arr.poses = [_pose(g) for g in result.gates]
        self._gates_pub.publish(arr)
        if detected:
            self._ms_pub.publish(Float64(data=float(result.detect_ms)))
        if self._debug_pub.get_subscription_count() > 0:
            from .debug import draw_detections

            annotated = draw_detections(
                image, result, self._detector.camera_matrix, self._detector.distortion
            )
            self._debug_pub.publish(
                bgr_image_msg(annotated, msg.header.stamp, msg.header.frame_id)
            )


def main(args=None) -> int:
    return spin_node(GateDetectorNode, "gate_detector", args=args)


if __name__ == "__main__":
    sys.exit(main())
