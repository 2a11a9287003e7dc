"""What the race publishes, handed to the bag and the live view as serialized messages.

Runs on the monitor's node: a raw subscription (CDR bytes, no deserialize) per topic of the
contract, and every second a look at the graph for other topics under the namespace (odom,
planned_path, battery, imu, ...), subscribed with QoS that matches their publishers. The camera
comes from the monitor's own image subscription (one deserialized copy for the video, the bag
and the live view). Transforms are made here from the ground truth (sim) and the estimate
(`odom`, where a strategy publishes one).

A sink has on_cdr(topic, msgtype, t_ns, cdr), on_image(t_ns, stamp_ns, frame_id, image, msg)
and on_transforms(t_ns, stamp_ns, transforms, static), a transform being
(parent, child, xyz, xyzw).
"""
from __future__ import annotations

import importlib
import threading
from typing import Any, Sequence

from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from tello_common.stamps import nanoseconds_from_stamp

from .graph import DETECTOR_RESET
from .monitor import DEEP_SENSOR_QOS
from .recorder import (
    BODY_FRAME,
    CAMERA_FRAME,
    camera_mount,
    CONTRACT_TOPICS,
    ESTIMATE_FRAME,
    NOT_RECORDED,
    RUNNER_PARAMETERS_TOPIC,
    WORLD_FRAME,
)

#: how often the graph is searched for topics outside the contract
DISCOVERY_PERIOD_S = 1.0


def message_class(msgtype: str):
    """Return the Python class of 'pkg/msg/Name' (ImportError, AttributeError, ValueError)."""
    pkg, sub, name = msgtype.split("/")
    if sub != "msg":
        raise ValueError(f"{msgtype}: not a message type")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def header_stamp_ns(cdr: bytes) -> int:
    """Return the header stamp of a serialized message that starts with a std_msgs/Header.

    CDR: a 4-byte encapsulation header, then the stamp's int32 sec and uint32 nanosec.
    """
    sec = int.from_bytes(cdr[4:8], "little" if cdr[1] == 1 else "big", signed=True)
    nsec = int.from_bytes(cdr[8:12], "little" if cdr[1] == 1 else "big")
    return sec * 1_000_000_000 + nsec


def _qos(kind: str) -> QoSProfile:
    if kind == "sensor":
        return DEEP_SENSOR_QOS
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if kind == "latched"
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def _kind_of_publishers(infos: Sequence[Any]) -> str:
    """Return the QoS kind that hears every publisher.

    Best effort if one is; latched if all are.
    """
    profiles = [i.qos_profile for i in infos]
    if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles):
        return "sensor"
    if profiles and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles):
        return "latched"
    return "reliable"


class Tap:
    """The race's topics, serialized, to every sink."""

    def __init__(self, node, namespace: str, sinks: Sequence[Any],
                 camera_pitch_rad: float = 0.0) -> None:
        """Subscribe on `node` (the monitor's) under `namespace`."""
        self.node = node
        self.namespace = namespace.rstrip("/") or ""
        self.sinks = list(sinks)
        self._lock = threading.Lock()
        self._subscribed: set[str] = set()
        self._subscriptions: dict[str, Any] = {}
        self._has_truth = False
        self._static_sent = False
        self._early: list[tuple[str, str, bytes]] = []
        #: header stamp of the latest `gates` (one per frame the detector processed)
        self.last_detected_stamp_ns: int | None = None
        #: called after each `gates` (the replay waits on it for the detector's answer)
        self.on_detected = lambda: None
        self._camera_mount = camera_mount(camera_pitch_rad)
        for topic, msgtype, kind in CONTRACT_TOPICS:
            self._subscribe(self.full(topic), msgtype, kind)
        self._timer = node.create_timer(DISCOVERY_PERIOD_S, self.discover)

    def full(self, topic: str) -> str:
        """Return the topic's full name under the namespace."""
        return f"{self.namespace}/{topic}"

    def now_ns(self) -> int:
        """Return the node's clock (sim time under use_sim_time; 0 before the first /clock)."""
        return self.node.get_clock().now().nanoseconds

    # --- subscriptions -------------------------------------------------------------------------
    def _subscribe(self, name: str, msgtype: str, kind: str) -> None:
        try:
            cls = message_class(msgtype)
        except (AttributeError, ImportError, ValueError):
            return                   # a type this machine has no Python for: not recorded
        self._subscribed.add(name)
        if name.endswith("/ground_truth") or name.endswith("/odom"):
            def callback(data, name=name, msgtype=msgtype, cls=cls):
                self._on_pose_source(name, msgtype, cls, data)
        elif name.endswith("/gates"):
            def callback(data, name=name, msgtype=msgtype):
                self.last_detected_stamp_ns = header_stamp_ns(data)
                self._emit(name, msgtype, data)
                self.on_detected()
        else:
            def callback(data, name=name, msgtype=msgtype):
                self._emit(name, msgtype, data)
        self._subscriptions[name] = self.node.create_subscription(cls, name, callback,
                                                                  _qos(kind), raw=True)

    def publisher_count(self, topic: str) -> int:
        """Return how many publishers of `topic` (under the namespace) this tap has matched."""
        sub = self._subscriptions.get(self.full(topic))
        return sub.get_publisher_count() if sub is not None else 0

    def discover(self) -> None:
        """Subscribe to every new topic under the namespace (not the raw camera)."""
        prefix = self.namespace + "/"
        skip = {self.full(t) for t in NOT_RECORDED}
        for name, types in self.node.get_topic_names_and_types():
            if name in self._subscribed or name in skip or not name.startswith(prefix) \
                    or len(types) != 1 or name.endswith("/set_parameters"):
                continue
            infos = self.node.get_publishers_info_by_topic(name)
            if not infos:
                continue
            self._subscribe(name, types[0], _kind_of_publishers(infos))

    def note_parameter(self, node_name: str, name: str, value: Any) -> None:
        """Record a parameter the runner set on a node, after the latest detected frame."""
        self.note({"node": node_name, "name": name, "value": value})

    def note_service(self, node_name: str, service: str,
                     after_stamp_ns: int | None | str = "latest") -> None:
        """Record a Trigger service the runner called (e.g. the controller's start).

        after_stamp_ns: the frame the node itself says it acted after (the detector's reset
        names it), else the latest the tap heard answered.
        """
        record: dict[str, Any] = {"node": node_name, "service": service}
        if after_stamp_ns != "latest":
            record["after_stamp_ns"] = after_stamp_ns
        self.note(record)

    def note_detector_reset(self, answer: str) -> None:
        """Record the detector's reset after the frame its answer names (JSON after_stamp_ns).

        An answer that names none is recorded after the latest frame the tap heard answered.
        """
        import json

        try:
            after: int | None | str = json.loads(answer)["after_stamp_ns"]
        except (ValueError, KeyError, TypeError):
            after = "latest"
        self.note_service("gate_detector", DETECTOR_RESET, after_stamp_ns=after)

    def note(self, record: dict) -> None:
        """Record on runner/parameters (JSON) what the runner told a node, and when.

        after_stamp_ns: the image stamp of the latest frame the detector had answered, so a
        replay tells its nodes the same after the same frame.
        """
        import json

        from rclpy.serialization import serialize_message
        from std_msgs.msg import String
        text = json.dumps({"after_stamp_ns": self.last_detected_stamp_ns, **record})
        self._emit(self.full(RUNNER_PARAMETERS_TOPIC), "std_msgs/msg/String",
                   serialize_message(String(data=text)))

    # --- callbacks -------------------------------------------------------------------------------
    def _emit(self, name: str, msgtype: str, data: bytes) -> None:
        t_ns = self.now_ns()
        with self._lock:
            if t_ns == 0:
                # before sim time starts (a latched message, say): held, then logged at the
                # clock's first value, so no message of the bag sits at time zero
                self._early.append((name, msgtype, bytes(data)))
                return
            early, self._early = self._early, []
        for e_name, e_type, e_data in early:
            for sink in self.sinks:
                sink.on_cdr(e_name, e_type, t_ns, e_data)
        for sink in self.sinks:
            sink.on_cdr(name, msgtype, t_ns, data)

    def _on_pose_source(self, name: str, msgtype: str, cls, data: bytes) -> None:
        """Ground truth or odometry: recorded as it is, and as world -> base_link."""
        self._emit(name, msgtype, data)
        msg = deserialize_message(data, cls)
        truth = cls is PoseStamped
        if truth:
            self._has_truth = True
        pose = msg.pose if truth else msg.pose.pose
        # the sim's truth is base_link; an estimate beside a truth gets its own frame
        child = BODY_FRAME if truth or not self._has_truth else ESTIMATE_FRAME
        p, q = pose.position, pose.orientation
        stamp_ns = nanoseconds_from_stamp(msg.header.stamp)
        self._send_static(stamp_ns)
        transform = (WORLD_FRAME, child, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
        t_ns = self.now_ns() or stamp_ns
        for sink in self.sinks:
            sink.on_transforms(t_ns, stamp_ns, [transform], False)

    def _send_static(self, stamp_ns: int) -> None:
        with self._lock:
            if self._static_sent:
                return
            self._static_sent = True
        xyz, quat = self._camera_mount
        t_ns = self.now_ns() or stamp_ns
        for sink in self.sinks:
            sink.on_transforms(t_ns, stamp_ns, [(BODY_FRAME, CAMERA_FRAME, xyz, quat)], True)

    def on_image(self, msg, image) -> None:
        """Call from the monitor's image callback: one decoded bgr8 frame and its message."""
        stamp_ns = nanoseconds_from_stamp(msg.header.stamp)
        t_ns = self.now_ns() or stamp_ns
        self._send_static(stamp_ns)
        for sink in self.sinks:
            sink.on_image(t_ns, stamp_ns, msg.header.frame_id or CAMERA_FRAME, image, msg)


class BagSink:
    """The tap's messages into a BagRecorder."""

    def __init__(self, recorder) -> None:
        """Write into `recorder` (a race_control.recorder.BagRecorder)."""
        self.recorder = recorder

    def on_cdr(self, topic: str, msgtype: str, t_ns: int, cdr: bytes) -> None:
        """Record a message as it came."""
        self.recorder.write(topic, msgtype, t_ns, bytes(cdr))

    def on_image(self, t_ns: int, stamp_ns: int, frame_id: str, image, msg) -> None:
        """Record a frame (compressed; raw too when asked)."""
        from rclpy.serialization import serialize_message
        self.recorder.write_image(t_ns, stamp_ns, frame_id, image,
                                  raw_cdr=lambda: bytes(serialize_message(msg)))

    def on_transforms(self, t_ns: int, stamp_ns: int, transforms, static: bool) -> None:
        """Record /tf or /tf_static (log time t_ns, header stamps stamp_ns)."""
        from .recorder import transform_msg
        ts = self.recorder.typestore
        msgs = [transform_msg(ts, stamp_ns, parent, child, xyz, q)
                for parent, child, xyz, q in transforms]
        self.recorder.write_transforms(t_ns, msgs, static)
