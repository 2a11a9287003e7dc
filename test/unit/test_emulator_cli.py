"""tello_emulator as a process: side-by-side instances, clean exit, bad arguments."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from test_driver_session import free_port


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "tello_sim.emulator", "--quiet", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )


def ask(sock: socket.socket, text: str, drone: tuple[str, int], timeout_s: float = 15.0) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:  # the emulator may still be starting
        sock.sendto(text.encode(), drone)
        sock.settimeout(0.3)
        try:
            data, addr = sock.recvfrom(1024)
        except socket.timeout:
            continue
        assert addr == drone  # the reply comes from the drone's address
        return data.decode()
    raise TimeoutError(text)


def test_two_emulators_side_by_side_on_one_port():
    port = free_port("127.0.0.3")
    state_a, state_b = free_port(), free_port()
    procs = [
        start(
            "--bind",
            "127.0.0.3",
            "--command-port",
            str(port),
            "--state-port",
            str(state_a),
            "--no-video",
        ),
        start(
            "--bind",
            "127.0.0.4",
            "--command-port",
            str(port),
            "--state-port",
            str(state_b),
            "--no-video",
            "--seed",
            "2",
        ),
    ]
    socks = []
    try:
        for ip, state_port in (("127.0.0.3", state_a), ("127.0.0.4", state_b)):
            cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            cmd.bind(("127.0.0.1", 0))
            st = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            st.bind(("127.0.0.1", state_port))
            st.settimeout(3.0)
            socks += [cmd, st]
            assert ask(cmd, "command", (ip, port)) == "ok"
            assert ask(cmd, "battery?", (ip, port)) == "100"
            data, addr = st.recvfrom(1024)  # its state, from its own address, to our port
            assert addr[0] == ip and b"bat:100;" in data
        for p in procs:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            assert p.wait(10) == 0  # clean exit on SIGTERM
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for s in socks:
            s.close()


@pytest.mark.parametrize(
    "args, reason",
    [
        (["--bind", "localhost-ish"], "--bind"),
        (["--command-port", "0"], "--command-port"),
        (["--realtime-factor", "0"], "--realtime-factor"),
        (["--track", "/nonexistent/track.yaml"], "track.yaml"),
        (["--lighting", "moonlight"], "lighting"),
    ],
)
def test_bad_arguments_exit_2_with_reason(args, reason):
    p = start(*args, "--no-video")
    _out, err = p.communicate(timeout=30)
    assert p.returncode == 2
    assert reason in err


def test_a_binary_datagram_gets_an_ascii_reply_and_the_emulator_flies_on():
    """Any bytes may reach a drone's port (a DDS participant's RTPS once did, and crashed it)."""
    port, state_port = free_port(), free_port()
    proc = start("--command-port", str(port), "--state-port", str(state_port), "--no-video")
    drone = ("127.0.0.1", port)
    cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cmd.bind(("127.0.0.1", 0))
    try:
        assert ask(cmd, "command", drone) == "ok"
        rtps = b"RTPS\x02\x03\x01\x0f\xff\xfe\x80 \xe9\x00"  # header of an SPDP announcement
        cmd.sendto(rtps, drone)
        cmd.settimeout(3.0)
        data, _addr = cmd.recvfrom(1024)
        assert data.startswith(b"unknown command: RTPS")
        assert all(b < 128 for b in data), data  # the wire stays ASCII
        assert ask(cmd, "battery?", drone) == "100"  # and the drone still answers
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        cmd.close()
