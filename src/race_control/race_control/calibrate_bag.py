"""Chessboard views from a recorded bag: every n-th camera frame (rosbags, no rclpy).

A user records while holding a printed board in front of the drone (`tello-race tello` writes
DIR/bag/ with image_raw/compressed, and image_raw with --record-raw-images); the frames are
read with rosbags (a pip package, imported only here) and decoded to BGR.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from gate_perception.calibrate import CalibrateError

RAW_SUFFIX, COMPRESSED_SUFFIX = "image_raw", "image_raw/compressed"


def _raw_to_bgr(msg) -> np.ndarray:
    """Decode a sensor_msgs/Image (bgr8, rgb8 or mono8) to BGR."""
    channels = {"bgr8": 3, "rgb8": 3, "mono8": 1}.get(msg.encoding)
    if channels is None:
        raise CalibrateError(f"image encoding {msg.encoding!r} is not supported "
                             "(bgr8, rgb8, mono8)")
    data = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)
    image = data[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
    if msg.encoding == "rgb8":
        return cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if channels == 1:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return image.copy()


def image_topic(topics: set[str], path: Path) -> str:
    """Pick the bag's camera topic: image_raw (exact frames) if recorded, else its JPEGs."""
    for suffix in (RAW_SUFFIX, COMPRESSED_SUFFIX):
        found = sorted(t for t in topics if t.endswith("/" + suffix) or t == suffix)
        if found:
            return found[0]
    raise CalibrateError(f"{path}: no image_raw or image_raw/compressed topic in the bag "
                         f"(topics: {', '.join(sorted(topics)) or 'none'})")


def bag_views(path: str | Path, every: int = 10) -> Iterator[tuple[str, np.ndarray]]:
    """Yield (name, BGR image) for every `every`-th frame of the bag's camera topic."""
    if every < 1:
        raise CalibrateError(f"every must be >= 1 (every n-th frame), got {every}")
    path = Path(path)
    if not (path / "metadata.yaml").exists():
        raise CalibrateError(f"{path}: not a rosbag2 folder (no metadata.yaml)")
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:
        raise CalibrateError("reading a bag needs the rosbags package (pip install rosbags)") \
            from exc
    with AnyReader([path]) as reader:
        topic = image_topic({c.topic for c in reader.connections}, path)
        conns = [c for c in reader.connections if c.topic == topic]
        for i, (conn, stamp_ns, data) in enumerate(reader.messages(connections=conns)):
            if i % every:
                continue
            msg = reader.deserialize(data, conn.msgtype)
            if topic.endswith(COMPRESSED_SUFFIX):
                image = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
                if image is None:
                    raise CalibrateError(f"{path}: frame {i} of {topic} is not a JPEG/PNG")
            else:
                image = _raw_to_bgr(msg)
            yield f"{topic}#{i}@{stamp_ns * 1e-9:.3f}s", image
