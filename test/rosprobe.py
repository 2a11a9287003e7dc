"""A test-side ROS node on its own thread: subscribe, collect, call services.

Integration tests start the real nodes as processes (race_control.processes) and watch them
through a RosProbe in the test process, on the same isolated domain.
"""

from __future__ import annotations

from collections import defaultdict
import os
import threading
import time
from typing import Any, Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile


def _init_with_camera_profile(context: Context, domain_id: int, name: str) -> Node:
    """Start the probe's participant with the camera publishers' Fast DDS profile.

    Tests publish 2 MB frames from the probe as the driver and the sim do, and a writer without
    their large shared-memory segment (tello_common.dds) loses most of them: 2-15 % of the
    probe's best-effort frames reached the detector, so a test waiting 50 sends for one frame
    failed now and then under load. Fast DDS reads the profile once per process, at its first
    participant; the variable is put back at once so that the nodes a test starts keep their
    own environment.
    """
    from tello_common.dds import apply_large_image_profile, PROFILE_VARS

    saved = {v: os.environ.get(v) for v in PROFILE_VARS}
    apply_large_image_profile()
    try:
        rclpy.init(context=context, domain_id=domain_id)
        return Node(name, context=context)
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


class RosProbe:
    def __init__(self, domain_id: int, name: str = "test_probe") -> None:
        self.context = Context()
        self.node = _init_with_camera_profile(self.context, domain_id, name)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list[tuple[float, Any]]] = defaultdict(list)
        self._lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutdown races end the loop
                if self._stop:
                    break
                raise

    def subscribe(
        self,
        msg_type,
        topic: str,
        qos: QoSProfile | int = qos_profile_sensor_data,
        keep: int = 10000,
        callback: Callable[[Any], None] | None = None,
    ) -> list:
        store = self.messages[topic]

        def on_msg(msg) -> None:
            with self._lock:
                store.append((time.monotonic(), msg))
                if len(store) > keep:
                    del store[: len(store) - keep]
            if callback:
                callback(msg)

        self.node.create_subscription(msg_type, topic, on_msg, qos)
        return store

    def latest(self, topic: str):
        with self._lock:
            return self.messages[topic][-1][1] if self.messages[topic] else None

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self.messages[topic])

    def snapshot(self, topic: str) -> list[tuple[float, Any]]:
        with self._lock:
            return list(self.messages[topic])

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.02)
        return bool(predicate())

    def call(self, srv_type, name: str, request=None, timeout_s: float = 10.0):
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise TimeoutError(f"service {name} not available after {timeout_s} s")
            future = client.call_async(request if request is not None else srv_type.Request())
            deadline = time.monotonic() + timeout_s
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if not future.done():
                raise TimeoutError(f"service {name} did not answer within {timeout_s} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def publisher(self, msg_type, topic: str, qos: QoSProfile | int = 10):
        return self.node.create_publisher(msg_type, topic, qos)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
