"""A node spun by tello_common.spin ends cleanly on SIGINT/SIGTERM, even mid-take of a message.

The crash this guards against: Python's SIGINT handler raised KeyboardInterrupt inside rclpy's
C++ take (the generated converter runs the message class's Python setters), and the node died
with pybind11's "Unable to convert call argument '0' to Python object" and exit code 1. Here the
`height` setter of Image is slowed down, so nearly all of the node's time is spent inside that
conversion and a signal lands there almost surely (without the fix: the crash, nearly every
time).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

NODE = '''
import sys
import time

from rclpy.node import Node
from sensor_msgs.msg import _image, Image

from tello_common.spin import spin_node

prop = _image.Image.height


def slow_height(self, value, _set=prop.fset):
    time.sleep(0.05)  # the conversion of every taken Image, stretched
    _set(self, value)


_image.Image.height = property(prop.fget, slow_height)


class Flood(Node):
    def __init__(self):
        super().__init__("flood")
        self.taken = 0
        self.create_subscription(Image, "flood_image", self._on_image, 10)
        pub = self.create_publisher(Image, "flood_image", 10)
        msg = Image(height=72, width=96, encoding="bgr8", step=288, data=bytes(72 * 96 * 3))
        self.create_timer(0.005, lambda: pub.publish(msg))

    def _on_image(self, _msg):
        self.taken += 1
        if self.taken == 3:
            print("taking images", flush=True)


sys.exit(spin_node(Flood, "flood"))
'''


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_a_message_is_taken_ends_the_node_cleanly(ros_env, tmp_path, sig):
    script = tmp_path / "flood.py"
    script.write_text(NODE)
    env = dict(ros_env, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env, start_new_session=True,
    )
    try:
        line = proc.stdout.readline()  # blocks until the node takes images (or dies)
        assert line.strip() == "taking images", proc.stderr.read()
        time.sleep(0.3)
        sent = time.monotonic()
        proc.send_signal(sig)
        _out, err = proc.communicate(timeout=30)
        took = time.monotonic() - sent
        assert "Unable to convert call argument" not in err, err
        assert "Traceback" not in err, err
        assert proc.returncode == 0, err
        # within a take (50 ms here) and one bounded wait of the spin (0.1 s), plus load
        assert took < 5.0, took
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
