"""Session failsafes and connection handling against a scripted drone on loopback."""

from __future__ import annotations

import socket
import time

import pytest
from test_driver_sdk import FakeDrone

from tello_driver.rc_process import RcStreamProcess
from tello_driver.sdk import CommandConfig, RcStreamConfig, RcStreamer
from tello_driver.session import SessionConfig, TelloSession

STATE = (
    "mid:-2;x:-200;y:-200;z:-200;mpry:0,0,0;pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;"
    "templ:60;temph:63;tof:90;h:90;bat:{bat};baro:100.90;time:3;agx:0.00;agy:0.00;agz:-1000.00;\r\n"
)


def free_port(ip: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((ip, 0))
        return s.getsockname()[1]


def wait(pred, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not pred():
        time.sleep(0.01)
    return pred()


def ok_unless_rc(text):
    if text.startswith("rc"):
        return None
    return "90" if text.endswith("?") else "ok"


def make(drone: FakeDrone, video=False, **kw) -> TelloSession:
    ip, port = drone.address
    cfg = SessionConfig(
        command=CommandConfig(
            drone_ip=ip, command_port=port, local_ip="127.0.0.1", reply_timeout_s=0.5
        ),
        state_port=free_port(),
        video_port=free_port(),
        video=video,
        connect_retry_s=0.2,
        connect_timeout_s=0.2,
        **kw,
    )
    return TelloSession(cfg)


@pytest.fixture
def drone():
    d = FakeDrone(ok_unless_rc)
    yield d
    d.close()


def test_missing_drone_is_retried_and_connected_when_it_appears():
    present = {"on": False}
    d = FakeDrone(lambda t: ok_unless_rc(t) if present["on"] else None)
    s = make(d, video=True)
    try:
        assert wait(lambda: d.texts().count("command") >= 3)  # keeps trying, does not crash
        assert not s.connected
        assert not s.takeoff().success  # clear refusal meanwhile
        present["on"] = True
        assert wait(lambda: s.connected)
        assert wait(lambda: "streamon" in d.texts())
        assert d.texts().index("streamon") > d.texts().index("command")
    finally:
        s.shutdown()
        d.close()


def test_controller_silence_lands(drone):
    s = make(drone, controller_timeout_s=0.6)
    try:
        assert wait(lambda: s.connected)
        t0 = time.monotonic()
        assert s.takeoff().success
        assert wait(lambda: "land" in drone.texts(), 3.0)
        t_land = next(t for t, text, _ in drone.received if text == "land")
        assert t_land - t0 >= 0.6
        assert wait(lambda: not s.flying, 2.0)  # once the reply to `land` is in
        assert s.failsafe_landings == ["no cmd_vel for 0.6 s"]
    finally:
        s.shutdown()


def test_commands_keep_controller_failsafe_quiet(drone):
    s = make(drone, controller_timeout_s=0.6)
    try:
        assert wait(lambda: s.connected)
        assert s.takeoff().success
        for _ in range(12):
            assert s.set_velocity(0.0, 0.0, 0.0, 0.0)
            time.sleep(0.1)
        assert "land" not in drone.texts() and s.flying
    finally:
        s.shutdown()


def test_low_battery_lands_but_spoofed_state_does_not(drone):
    s = make(drone, low_battery_pct=10)
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoofer.bind(("127.0.0.2", 0))
    try:
        assert wait(lambda: s.connected)
        assert s.takeoff().success
        s.set_velocity(0.1, 0, 0, 0)
        port = s.config.state_port
        for _ in range(5):
            spoofer.sendto(STATE.format(bat=5).encode(), ("127.0.0.1", port))
            drone.sock.sendto(STATE.format(bat=50).encode(), ("127.0.0.1", port))
            time.sleep(0.05)
        time.sleep(0.3)
        assert "land" not in drone.texts() and s.flying
        assert s.state_rx.ignored == 5
        drone.sock.sendto(STATE.format(bat=10).encode(), ("127.0.0.1", port))
        assert wait(lambda: "land" in drone.texts(), 2.0)
        assert s.failsafe_landings == ["battery 10 % <= 10 %"]
    finally:
        s.shutdown()
        spoofer.close()


def test_keepalive_while_landed(drone):
    s = make(drone, keepalive_period_s=0.3)
    try:
        assert wait(lambda: s.connected)
        assert wait(lambda: drone.texts().count("battery?") >= 3, 3.0)
    finally:
        s.shutdown()


def test_cmd_vel_non_finite_dropped_large_clamped(drone):
    s = make(drone, rc=RcStreamConfig(rate_hz=30.0, cmd_timeout_s=1.0))
    try:
        assert wait(lambda: s.connected)
        assert s.takeoff().success
        assert not s.set_velocity(float("nan"), 0, 0, 0)
        assert not s.set_velocity(0, float("inf"), 0, 0)
        assert s.set_velocity(5.0, -3.0, 0.2, 10.0)  # way beyond +-100 rc
        assert wait(lambda: "rc 100 100 20 -100" in drone.texts(), 2.0)
        assert not any("nan" in t or "inf" in t for t in drone.texts())
    finally:
        s.shutdown()


@pytest.mark.parametrize("own_process", [True, False], ids=["rc process", "rc thread"])
def test_shutdown_while_flying_hovers_then_lands(drone, own_process):
    s = make(drone, rc=RcStreamConfig(own_process=own_process))
    assert isinstance(s.rc, RcStreamProcess if own_process else RcStreamer)
    assert wait(lambda: s.connected)
    assert s.takeoff().success
    s.set_velocity(0.3, 0, 0, 0)
    assert wait(lambda: "rc 0 30 0 0" in drone.texts())
    s.shutdown()
    texts = drone.texts()
    i_land = texts.index("land")
    assert texts[i_land - 1] == "rc 0 0 0 0"
    assert not any(t.startswith("rc") and t != "rc 0 0 0 0" for t in texts[i_land:])


def test_streamon_repeated_while_no_video_arrives(drone):
    s = make(drone, video=True, video_retry_s=0.4)
    try:
        assert wait(lambda: s.connected)
        assert wait(lambda: drone.texts().count("streamon") >= 3, 3.0)
    finally:
        s.shutdown()


def test_bad_session_config_rejected():
    for kw in (
        {"keepalive_period_s": 15.0},
        {"low_battery_pct": 101},
        {"controller_timeout_s": -1.0},
        {"video_retry_s": 0.0},
        {"state_port": 0},
    ):
        with pytest.raises(ValueError):
            SessionConfig(**kw)


def test_link_lost_is_declared_in_time_then_back_lands_and_reconnects():
    present = {"on": True}
    d = FakeDrone(lambda t: ok_unless_rc(t) if present["on"] else None)
    s = make(d, video=True, link_lost_timeout_s=0.8)
    try:
        assert wait(lambda: s.connected)
        assert s.takeoff().success
        present["on"] = False
        silent_from = d.received[-1][0]
        assert wait(lambda: s.link_lost, 3.0)
        declared_after = time.monotonic() - silent_from
        assert 0.8 <= declared_after <= 1.6 and s.links_lost == 1
        asked = time.monotonic()
        result = s.land()
        assert not result.success and "lost" in result.message
        assert time.monotonic() - asked < 0.1  # no 2 x 15 s wait
        n = len(d.texts())
        assert wait(lambda: d.texts()[n:].count("land") >= 2 and "command" in d.texts()[n:], 3.0)
        assert not [t for t in d.texts()[n:] if t.startswith("rc") and t != "rc 0 0 0 0"]
        present["on"] = True
        assert wait(lambda: s.connected and not s.flying, 3.0)  # it answered `land` with ok
        assert not s.link_lost and "streamon" in d.texts()[n:]
    finally:
        s.shutdown()
        d.close()


def test_shutdown_is_quick_whatever_the_link_does(drone):
    s = make(drone)
    assert wait(lambda: s.connected)
    assert s.takeoff().success
    drone.reply = lambda t: None  # the drone goes silent
    t0 = time.monotonic()
    s.shutdown()
    assert time.monotonic() - t0 < 1.5
    assert drone.texts()[-2:] == ["land", "land"]


def test_cancel_cuts_a_reply_wait_short_and_only_that_one():
    from tello_driver.sdk import CommandCancelledError, TelloCommander

    answer = {"on": False}
    d = FakeDrone(lambda t: "ok" if answer["on"] else None)
    ip, port = d.address
    c = TelloCommander(CommandConfig(drone_ip=ip, command_port=port, local_ip="127.0.0.1"))
    try:
        import threading

        outcome = {}

        def wait_takeoff():
            t0 = time.monotonic()
            try:
                c.send("takeoff", timeout_s=20.0, retries=0)
            except CommandCancelledError:
                outcome["cancelled_after_s"] = time.monotonic() - t0

        worker = threading.Thread(target=wait_takeoff)
        worker.start()
        time.sleep(0.3)
        c.cancel()
        worker.join(2.0)
        assert outcome["cancelled_after_s"] < 0.6
        answer["on"] = True
        assert c.send("command", timeout_s=1.0).ok  # later sends are not affected
    finally:
        c.close()
        d.close()
