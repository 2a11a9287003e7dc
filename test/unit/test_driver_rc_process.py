"""The rc stream in its own process, on loopback UDP.

What reaches the drone, and what happens when the driver or the stream process dies.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time

from test_driver_sdk import FakeDrone

from tello_common.rc_mapping import RcCommand
from tello_driver.rc_process import RcStreamProcess
from tello_driver.sdk import RcStreamConfig

FORWARD = RcCommand(0, 30, 0, 0)


def silent_drone() -> FakeDrone:
    """Return a drone that answers nothing (rc has no reply) and records every datagram."""
    return FakeDrone(lambda _text: None)


def _texts_after(drone: FakeDrone, after_s: float) -> list[str]:
    return [text for t, text, _ in list(drone.received) if t > after_s]


class Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)

    warning = error = info


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is not alive: it is our child until the reader thread reaps it
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] != "Z"


def _wait(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def _one_hover_then_silence(texts: list[str]) -> bool:
    """Tell whether one rc 0 0 0 0 and nothing else came after the last moving command.

    At 50 Hz a stream that went on would have sent ~15 more in the 0.3 s the tests wait.
    """
    last_move = max(i for i, text in enumerate(texts) if text == "rc 0 30 0 0")
    return texts[last_move + 1 :] == ["rc 0 0 0 0"]


def _stream(drone: FakeDrone, log: Log, rate_hz: float = 50.0):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))

    def send(rc: RcCommand) -> None:
        sock.sendto(rc.to_sdk().encode(), drone.address)

    config = RcStreamConfig(rate_hz=rate_hz, cmd_timeout_s=0.25, realtime_priority=0)
    return sock, RcStreamProcess(sock.fileno(), drone.address, send, config, log=log)


def test_the_child_streams_from_the_drivers_socket_and_is_silent_after_its_hover():
    drone, log = silent_drone(), Log()
    sock, rc = _stream(drone, log)
    try:
        time.sleep(0.3)
        assert drone.texts() == []  # not flying: nothing on the wire
        rc.activate()
        t0 = time.monotonic()
        while time.monotonic() < t0 + 1.0:  # cmd_vel at 100 Hz
            rc.set_target(FORWARD)
            time.sleep(0.01)
        rc.deactivate(send_hover=True)
        time.sleep(0.3)
        got = [(t, text) for t, text, _ in drone.received]
        assert _one_hover_then_silence([text for _, text in got])
        moving = [t for t, text in got if text == "rc 0 30 0 0" and t > t0 + 0.2]
        rate = (len(moving) - 1) / (moving[-1] - moving[0])
        assert 45.0 <= rate <= 55.0
        # the same source address as the driver's commands: a Tello replies to that one only
        assert {sender for _, _, sender in drone.received} == {sock.getsockname()}
        assert not rc.in_process and rc.sent >= 40 and not log.lines
    finally:
        rc.close()
        sock.close()
        drone.close()
    assert not _alive(rc.pid)


def test_the_childs_watchdog_hovers_when_cmd_vel_stops():
    drone, log = silent_drone(), Log()
    sock, rc = _stream(drone, log, rate_hz=20.0)
    try:
        rc.activate()
        time.sleep(0.3)  # the child is up
        t0 = time.monotonic()
        rc.set_target(FORWARD)
        time.sleep(0.6)
        got = [(t, text) for t, text, _ in drone.received if t > t0]
        moving = [t for t, text in got if text == "rc 0 30 0 0"]
        assert moving
        # the child streams hover until it reads the target, so one of those can land just
        # after t0: the watchdog's hover is the first one after the drone moved
        hovers = [t for t, text in got if text == "rc 0 0 0 0" and t > moving[0]]
        assert hovers and 0.24 <= hovers[0] - t0 <= 0.35
        rc.deactivate()
        assert rc.watchdog_hovers == 1
    finally:
        rc.close()
        sock.close()
        drone.close()


def test_a_dead_child_hands_the_stream_back_to_the_driver():
    drone, log = silent_drone(), Log()
    sock, rc = _stream(drone, log)
    try:
        rc.activate()
        stop = threading.Event()

        def cmd_vel() -> None:
            while not stop.is_set():
                rc.set_target(FORWARD)
                time.sleep(0.01)

        feeder = threading.Thread(target=cmd_vel, daemon=True)
        feeder.start()
        time.sleep(0.5)
        killed = time.monotonic()
        os.kill(rc.pid, signal.SIGKILL)
        assert _wait(lambda: rc.in_process, 2.0)
        time.sleep(0.5)
        stop.set()
        feeder.join()
        after = [t for t, text, _ in drone.received if t > killed and text == "rc 0 30 0 0"]
        assert after and after[0] - killed <= 0.2, "the stream goes on within a few ticks"
        assert any("rc stream process exited" in line for line in log.lines), log.lines
        rc.deactivate(send_hover=True)  # now in the driver
        time.sleep(0.3)
        assert _one_hover_then_silence(drone.texts())
    finally:
        rc.close()
        sock.close()
        drone.close()


DRIVER = textwrap.dedent(
    """
    import socket, sys, time
    from tello_common.rc_mapping import RcCommand
    from tello_driver.rc_process import RcStreamProcess
    from tello_driver.sdk import RcStreamConfig
    drone = ("127.0.0.1", int(sys.argv[1]))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    rc = RcStreamProcess(sock.fileno(), drone, lambda r: None,
                         RcStreamConfig(rate_hz=30.0, cmd_timeout_s=5.0, realtime_priority=0))
    rc.activate()
    print(rc.pid, flush=True)
    while True:
        rc.set_target(RcCommand(0, 30, 0, 0))
        time.sleep(0.02)
    """
)


def test_a_killed_driver_leaves_the_child_to_hover_and_land_the_drone():
    drone = silent_drone()
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER, str(drone.address[1])], stdout=subprocess.PIPE, text=True
    )
    try:
        child = int(driver.stdout.readline())
        assert _wait(lambda: "rc 0 30 0 0" in drone.texts(), 5.0)
        killed = time.monotonic()
        driver.kill()  # SIGKILL: no shutdown code of the driver runs
        driver.wait()
        assert _wait(lambda: _texts_after(drone, killed).count("land") == 2, 2.0), (
            _texts_after(drone, killed))
        after = [(t, text) for t, text, _ in drone.received if t > killed]
        texts = [text for _, text in after]
        first_land = texts.index("land")
        assert "rc 0 0 0 0" in texts[:first_land], "hover first, then land"
        assert all(text != "rc 0 30 0 0" for text in texts[first_land:])
        assert after[first_land][0] - killed <= 0.5
        assert _wait(lambda: not _alive(child), 2.0), "the child exits after landing the drone"
    finally:
        if driver.poll() is None:
            driver.kill()
        drone.close()
