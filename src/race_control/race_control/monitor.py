"""The runner's own ROS node (race_monitor), spun on a background thread.

It records what the race publishes (race_events, ground truth, the controller's pose estimate,
phases, gate counts, detect and latency samples, images for onboard.mp4), prints the progress
lines, and calls the services (takeoff, start, stop, land) and parameters (strategy,
expected_id) the race needs. Every
callback that changes what a wait may be waiting for notifies the shared Wakeup; service and
parameter calls wait on their future's done callback, with a timeout.
"""
from __future__ import annotations

import json
import threading
import time
from typing import Any, Callable

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Float64, Int32, String
from std_srvs.srv import Trigger

from tello_common.frames import quaternion_to_matrix
from tello_common.stamps import nanoseconds_from_stamp, seconds_from_stamp

from .plots import phase_at
from .wakeup import Wakeup

#: discovery (a service becoming ready) has no callback: a wait on it re-checks at least this often
DISCOVERY_CHECK_S = 0.25
#: the Trigger services of the race, their clients made up front: a client made when it is
#: needed first has to discover its service (~0.2 s), which a landing must not wait for
TRIGGER_SERVICES = ("takeoff", "land", "start", "stop")
#: best effort like the camera (so it hears any writer, best effort or reliable), but 30
#: messages deep (1-3 s): this node's one thread feeds the recorder (a JPEG and a bag write per
#: frame) and may stall on a loaded machine, and sensor-data QoS keeps only 5. A frame the
#: detector answered but the bag lost is one a replay cannot reproduce (up to ~60 MB of raw
#: frames when it does); a camera_info or gates lost is a bag that disagrees with the report
#: (seen on CI. Under 6 busy processes and a disk writer on 2 cores, 5 of 10 recorded races
#: lost 1-9 camera_infos, several in a row, at 10 Hz, 5 deep; 30 deep, 0 of 12 lost any)
DEEP_SENSOR_QOS = QoSProfile(depth=30, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)


def _latched(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def describe_event(event: dict) -> str:
    """Return the progress line of one race event."""
    kind = event.get("type")
    if kind == "gate_passed":
        off = event.get("offset_m", [0, 0])
        return (f"gate {event.get('gate')} passed at t={event.get('t'):.2f} s, offset "
                f"[{off[0]:+.3f}, {off[1]:+.3f}] m"
                f"{' (collision)' if event.get('collision') else ''}")
    if kind == "finished":
        return f"finished: lap time {event.get('lap_time_s')} s"
    if kind in ("collision", "crash"):
        return f"{kind}: {json.dumps(event)}"
    return f"event {kind}"


class Monitor:
    """The runner's ROS node and what it recorded; read the lists under `lock`."""

    def __init__(self, domain_id: int, namespace: str, use_sim_time: bool, video: bool,
                 quiet: bool, wakeup: Wakeup, images: bool = False) -> None:
        """Join `domain_id`, subscribe under `namespace` and start spinning.

        images: subscribe to the camera even without a video, for the image listeners (the
        bag, the live view), which get every decoded frame with its message.
        """
        self.quiet = quiet
        self.wakeup = wakeup
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.SignalHandlerOptions.NO)
        self.node = Node("race_monitor", namespace=namespace, context=self.context,
                         parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.events: list[dict] = []
        self.trajectory: list[tuple[float, float, float, float]] = []
        #: (t, x, y, z) of the controller's pose estimate (`odom`, racing_line only), in `world`
        self.estimate: list[tuple[float, float, float, float]] = []
        self.phases: list[tuple[float, str]] = []
        self.detect_ms: list[float] = []
        self.latency_ms: list[float] = []
        self.gate_poses = 0
        self.images = 0
        self.camera_info = None
        self.controller_gates = 0
        self.controller_pass_times: list[float] = []
        self.realism: dict | None = None       # what the sim drew for this race
        self.video = None            # an OnboardVideo, set by the race when it records one
        #: called with (Image message, bgr8 array) for every frame; add before the first image
        self.image_listeners: list[Callable[[Any, np.ndarray], None]] = []
        self._clients: dict[str, Any] = {}
        for service in TRIGGER_SERVICES:
            self._client(Trigger, service)
        self._subscribe(video or images)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _subscribe(self, video: bool) -> None:
        n = self.node
        n.create_subscription(String, "race_events", self._on_event, _latched(200))
        n.create_subscription(String, "realism", self._on_realism, _latched(10))
        n.create_subscription(PoseStamped, "ground_truth", self._on_truth, 50)
        n.create_subscription(Odometry, "odom", self._on_odom, 50)
        n.create_subscription(String, "phase", self._on_phase, _latched(50))
        n.create_subscription(Int32, "gates_passed", self._on_gates, _latched(10))
        n.create_subscription(Float64, "detect_ms",
                              lambda m: self._append(self.detect_ms, m.data), 200)
        n.create_subscription(Float64, "control_latency_ms",
                              lambda m: self._append(self.latency_ms, m.data), 200)
        n.create_subscription(PoseStamped, "gate_pose", self._on_gate_pose, DEEP_SENSOR_QOS)
        n.create_subscription(CameraInfo, "camera_info", self._on_camera_info, DEEP_SENSOR_QOS)
        if video:
            n.create_subscription(Image, "image_raw", self._on_image, DEEP_SENSOR_QOS)

    def _spin(self) -> None:
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutdown races end the loop
                if self._stop:
                    break
                raise

    def now_s(self) -> float:
        """Return the node's clock (sim time under use_sim_time) in seconds."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def say(self, text: str) -> None:
        """Print a progress line stamped with the node's clock (unless quiet)."""
        if not self.quiet:
            print(f"[{self.now_s():7.2f}] {text}", flush=True)

    # --- what the race publishes ---------------------------------------------------------------
    def _append(self, store: list, value: float) -> None:
        with self.lock:
            store.append(float(value))

    def _on_event(self, msg) -> None:
        try:
            event = json.loads(msg.data)
        except json.JSONDecodeError:
            return
        with self.lock:
            self.events.append(event)
        self.wakeup.notify()
        self.say(describe_event(event))

    def _on_realism(self, msg) -> None:
        with self.lock:
            self.realism = json.loads(msg.data)

    def _on_truth(self, msg) -> None:
        t = seconds_from_stamp(msg.header.stamp)
        p = msg.pose.position
        with self.lock:
            self.trajectory.append((t, p.x, p.y, p.z))
        self.wakeup.notify()

    def _on_odom(self, msg) -> None:
        t = seconds_from_stamp(msg.header.stamp)
        p = msg.pose.pose.position
        with self.lock:
            self.estimate.append((t, p.x, p.y, p.z))

    def _on_phase(self, msg) -> None:
        t = self.now_s()
        with self.lock:
            self.phases.append((t, msg.data))
        self.wakeup.notify()
        self.say(f"phase {msg.data}")

    def _on_gates(self, msg) -> None:
        with self.lock:
            if msg.data > self.controller_gates:
                self.controller_pass_times.append(self.now_s())
            self.controller_gates = int(msg.data)
        self.wakeup.notify()

    def _on_camera_info(self, msg) -> None:
        self.camera_info = msg
        self.wakeup.notify()
        if self.video is not None and msg.k[0] > 0:
            self.video.set_camera(np.array(msg.k), np.array(msg.d) if len(msg.d) else np.zeros(5))

    def _on_gate_pose(self, msg) -> None:
        self.gate_poses += 1
        if self.video is None:
            return
        p, q = msg.pose.position, msg.pose.orientation
        try:
            r = quaternion_to_matrix(q.x, q.y, q.z, q.w)
        except ValueError:
            return
        self.video.add_pose(nanoseconds_from_stamp(msg.header.stamp), np.array([p.x, p.y, p.z]), r)

    def _on_image(self, msg) -> None:
        self.images += 1
        if (self.video is None and not self.image_listeners) or msg.encoding != "bgr8":
            return
        img = np.frombuffer(bytes(msg.data), dtype=np.uint8)
        try:
            img = img.reshape(msg.height, msg.step)[:, : msg.width * 3]
            img = img.reshape(msg.height, msg.width, 3)
        except ValueError:
            return
        if self.video is not None:
            self.video.add_image(nanoseconds_from_stamp(msg.header.stamp), img)
        for listener in self.image_listeners:
            listener(msg, img)

    # --- reading it ----------------------------------------------------------------------------
    def event_types(self) -> set[str]:
        """Return the types of the race events so far."""
        with self.lock:
            return {e.get("type") for e in self.events}

    def phase(self) -> str:
        """Return the controller's latest phase ('' before the first)."""
        with self.lock:
            return self.phases[-1][1] if self.phases else ""

    def height_m(self) -> float | None:
        """Return the latest ground-truth height (sim only), None before the first sample."""
        with self.lock:
            return self.trajectory[-1][3] if self.trajectory else None

    def phase_at(self, t: float) -> str:
        """Return the phase in force at time t (for the video overlay)."""
        with self.lock:
            timeline = list(self.phases)
        return phase_at(timeline, t)

    # --- services and parameters ---------------------------------------------------------------
    def until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Wait for predicate() on the Wakeup, re-checking at least every DISCOVERY_CHECK_S."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.wakeup.wait_for(predicate, min(DISCOVERY_CHECK_S, remaining))
        return True

    def _client(self, srv_type, name: str):
        """Return the node's one client of service `name` (kept: see TRIGGER_SERVICES)."""
        if name not in self._clients:
            self._clients[name] = self.node.create_client(srv_type, name)
        return self._clients[name]

    def wait_for_service(self, service: str, timeout_s: float,
                         give_up: Callable[[], bool] = lambda: False) -> bool:
        """Until the Trigger service is ready (True), give_up() or timeout_s (False)."""
        client = self._client(Trigger, service)
        self.until(lambda: client.service_is_ready() or give_up(), timeout_s)
        return client.service_is_ready()

    def _call(self, srv_type, name: str, request, timeout_s: float,
              give_up: Callable[[], bool]) -> tuple[Any, str]:
        """Call a service: (response, '') or (None, why not).

        Up to timeout_s for the service to be there, as long again for its answer, waiting on
        the future's done callback.
        """
        client = self._client(srv_type, name)
        if not self.until(lambda: client.service_is_ready() or give_up(), timeout_s) \
                or not client.service_is_ready():
            return None, f"service {name} not available"
        future = client.call_async(request)
        future.add_done_callback(lambda _: self.wakeup.notify())
        if not self.wakeup.wait_for(lambda: future.done() or give_up(), timeout_s) \
                or not future.done():
            client.remove_pending_request(future)
            return None, f"service {name} did not answer within {timeout_s} s"
        return future.result(), ""

    def call_trigger(self, service: str, timeout_s: float = 10.0,
                     give_up: Callable[[], bool] = lambda: False) -> tuple[bool, str]:
        """Call a std_srvs/Trigger service: (success, message or why it failed)."""
        response, why = self._call(Trigger, service, Trigger.Request(), timeout_s, give_up)
        if response is None:
            return False, why
        return bool(response.success), str(response.message)

    def set_parameter(self, node_name: str, name: str, value: Any, timeout_s: float = 10.0,
                      give_up: Callable[[], bool] = lambda: False) -> tuple[bool, str]:
        """Set one parameter of another node: (successful, reason)."""
        req = SetParameters.Request()
        req.parameters = [Parameter(name, value=value).to_parameter_msg()]
        response, why = self._call(SetParameters, f"{node_name}/set_parameters", req, timeout_s,
                                   give_up)
        if response is None:
            return False, why
        result = response.results[0]
        return bool(result.successful), str(result.reason)

    def close(self) -> None:
        """Stop spinning and leave the domain."""
        self._stop = True
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.shutdown(context=self.context)
        except Exception:  # noqa: BLE001 - already shut down
            pass
