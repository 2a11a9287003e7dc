"""Command/reply over loopback UDP against a scripted drone; the rc stream and its watchdog."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from tello_common.rc_mapping import HOVER, RcCommand
from tello_driver.sdk import (
    CommandConfig,
    CommandTimeoutError,
    RcStreamConfig,
    RcStreamer,
    Reply,
    TelloCommander,
)


class FakeDrone:
    """Answers per a script: reply(text) -> str | None (None: stay silent)."""

    def __init__(self, reply, ip: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((ip, 0))
        self.sock.settimeout(0.1)
        self.reply = reply
        self.received: list[tuple[float, str, tuple]] = []
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    @property
    def address(self):
        return self.sock.getsockname()

    def _run(self):
        while not self._stop:
            try:
                data, addr = self.sock.recvfrom(4096)
            except socket.timeout:
                continue
            except OSError:
                return
            text = data.decode()
            self.received.append((time.monotonic(), text, addr))
            answer = self.reply(text)
            if answer is not None:
                self.sock.sendto(answer.encode(), addr)

    def texts(self):
        return [t for _, t, _ in self.received]

    def close(self):
        self._stop = True
        self._t.join(1.0)
        self.sock.close()


def _commander(drone: FakeDrone, **kw) -> TelloCommander:
    ip, port = drone.address
    return TelloCommander(
        CommandConfig(drone_ip=ip, command_port=port, local_ip="127.0.0.1", **kw)
    )


def test_reply_kinds():
    answers = {
        "command": "ok",
        "battery?": "87",
        "flip x": "error Not joystick",
        "sdk?": "unknown command: sdk?",
    }
    drone = FakeDrone(lambda t: answers.get(t))
    cmd = _commander(drone)
    try:
        assert cmd.send("command").ok
        r = cmd.send("battery?")
        assert r.value == "87" and not r.ok and not r.is_error
        assert cmd.send("flip x").is_error
        assert cmd.send("sdk?").is_error
    finally:
        cmd.close()
        drone.close()


def test_timeout_retries_then_raises():
    drone = FakeDrone(lambda t: None)
    cmd = _commander(drone, reply_timeout_s=0.15, retries=2)
    try:
        with pytest.raises(CommandTimeoutError, match="3 attempt"):
            cmd.send("takeoff")
        assert drone.texts() == ["takeoff"] * 3
    finally:
        cmd.close()
        drone.close()


def test_retry_succeeds_when_a_reply_was_lost():
    seen = []

    def flaky(text):
        seen.append(text)
        return "ok" if len(seen) >= 2 else None

    drone = FakeDrone(flaky)
    cmd = _commander(drone, reply_timeout_s=0.15, retries=2)
    try:
        r = cmd.send("streamon")
        assert r.ok and r.attempts == 2
    finally:
        cmd.close()
        drone.close()


def test_commands_spaced_but_rc_is_not():
    drone = FakeDrone(lambda t: None if t.startswith("rc") else "ok")
    cmd = _commander(drone)
    try:
        for _ in range(4):
            cmd.send("battery?")
        for i in range(5):
            cmd.send_rc(RcCommand(i, 0, 0, 0))
        deadline = time.monotonic() + 2
        while len(drone.received) < 9 and time.monotonic() < deadline:
            time.sleep(0.01)
        times = [t for t, text, _ in drone.received if not text.startswith("rc")]
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert len(gaps) == 3 and min(gaps) >= 0.099
        rc_times = [t for t, text, _ in drone.received if text.startswith("rc")]
        assert [text for _, text, _ in drone.received if text.startswith("rc")] == [
            f"rc {i} 0 0 0" for i in range(5)
        ]
        assert rc_times[-1] - rc_times[0] < 0.1  # no spacing, no waiting
    finally:
        cmd.close()
        drone.close()


def test_reply_from_another_address_is_ignored():
    drone = FakeDrone(lambda t: None)  # the real drone is silent
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoofer.bind(("127.0.0.2", 0))
    cmd = _commander(drone, reply_timeout_s=0.4, retries=0)
    result: list = []

    def call():
        try:
            result.append(cmd.send("takeoff"))
        except CommandTimeoutError as exc:
            result.append(exc)

    t = threading.Thread(target=call)
    t.start()
    time.sleep(0.1)
    # same port, other host; and the drone's host, other port: neither is the drone
    spoofer.sendto(b"ok", cmd.local_address)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    other.sendto(b"ok", cmd.local_address)
    t.join(2)
    try:
        assert isinstance(result[0], CommandTimeoutError)
        assert cmd.ignored_datagrams == 2
    finally:
        cmd.close()
        drone.close()
        spoofer.close()
        other.close()


def test_late_reply_does_not_answer_the_next_command():
    def slow(text):
        if text == "takeoff":
            time.sleep(0.3)  # answers after the client gave up
            return "ok"
        return "42"

    drone = FakeDrone(slow)
    cmd = _commander(drone, reply_timeout_s=0.2, retries=0, command_interval_s=0.15)
    try:
        with pytest.raises(CommandTimeoutError):
            cmd.send("takeoff")
        time.sleep(0.2)  # the late "ok" arrives meanwhile
        assert cmd.send("battery?").value == "42"
    finally:
        cmd.close()
        drone.close()


def test_reply_properties():
    assert Reply("x", "ok\r\n", 1, 0.0).ok
    assert Reply("x", "error", 1, 0.0).is_error
    assert not Reply("x", "100", 1, 0.0).is_error


class _Recorder:
    def __init__(self):
        self.sent: list[tuple[float, RcCommand]] = []
        self.lock = threading.Lock()

    def __call__(self, rc):
        with self.lock:
            self.sent.append((time.monotonic(), rc))


def test_rc_stream_rate_and_inactive():
    rec = _Recorder()
    rc = RcStreamer(rec, RcStreamConfig(rate_hz=50.0, cmd_timeout_s=0.25))
    try:
        time.sleep(0.2)
        assert rec.sent == []  # not flying: nothing on the wire
        rc.activate()
        cmd = RcCommand(0, 30, 0, 0)
        t0 = time.monotonic()
        rc.set_target(cmd)
        time.sleep(0.8)
        sent = list(rec.sent)
        moving = [t for t, c in sent if c == cmd]
        hovers = [t for t, c in sent if c == HOVER and t > t0]
        assert len(moving) >= 5 and hovers
        assert all(t < hovers[0] for t in moving)  # after the timeout only hover
        late = [t for t, _ in sent if t > t0 + 0.3]
        rate = (len(late) - 1) / (late[-1] - late[0])
        assert 30 <= rate <= 60  # hover keeps streaming at the rate
        rc.deactivate(send_hover=True)
        n = len(rec.sent)
        time.sleep(0.2)
        assert len(rec.sent) == n
        assert rec.sent[-1][1] == HOVER
    finally:
        rc.close()


def test_rc_watchdog_hovers_at_the_timeout_not_at_the_next_tick():
    rec = _Recorder()
    # 5 Hz: a tick-driven watchdog would hover only at 0.4 s; ours wakes at 0.25 s
    rc = RcStreamer(rec, RcStreamConfig(rate_hz=5.0, cmd_timeout_s=0.25))
    try:
        rc.activate()
        time.sleep(0.05)
        t0 = time.monotonic()
        rc.set_target(RcCommand(10, 0, 0, 0))
        time.sleep(0.6)
        moving = [t for t, c in rec.sent if c == RcCommand(10, 0, 0, 0)]
        assert moving
        # a tick that read the hover target just before set_target can send it after t0
        hovers = [t for t, c in rec.sent if c == HOVER and t > moving[0]]
        assert hovers and 0.249 <= hovers[0] - t0 <= 0.37
        assert rc.watchdog_hovers == 1
    finally:
        rc.close()


def test_rc_stream_config_rejects_bad_values():
    for kw in ({"rate_hz": 0.0}, {"rate_hz": float("nan")}, {"cmd_timeout_s": -1.0}):
        with pytest.raises(ValueError):
            RcStreamConfig(**kw)
    for kw in (
        {"command_port": 0},
        {"reply_timeout_s": 0.0},
        {"retries": -1},
        {"local_command_port": 70000},
    ):
        with pytest.raises(ValueError):
            CommandConfig(**kw)
