"""Faults on demand in the UDP emulator, through the real driver and the real nodes.

`tello-race tello` against `tello_emulator --realism ideal --realism-set fault_...`: what the
emulator received (the rc strings and the land command, its --log) is held against what it
sent (its --video-log of every video frame), both on the emulator's CLOCK_MONOTONIC. The
fault times count from the takeoff (the emulator's --fault-clock default).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import select
import socket
import subprocess
import sys
import time

import pytest
from test_driver_emulator import events, Link, start_emulator, wait_for, wire

from race_control.processes import start_process

#: the approach to gate 0: after the climb, ~2 s before racing_line passes it (7.1 s after the
#: takeoff here; at 6.0 s the 0.7 s flown blind before the hover still carried it through)
FAULT_AFTER_TAKEOFF_S = 5.0
#: racing_line: what a fault does to a race is the guard's, not the strategy's, and its lap is a
#: third of drone_frame's
STRATEGY = "racing_line"
IMAGE_TIMEOUT_S = 0.7  # params/race_controller.yaml blind.image_timeout_s
LAND_AFTER_S = 2.0  # blind.land_after_s
HOVER = "rc 0 0 0 0"


def realism_set(**values) -> list[str]:
    argv = []
    for key, value in values.items():
        argv += ["--realism-set", f"{key}={value}"]
    return argv


def sent_frames(path: Path) -> list[tuple[float, float]]:
    """Return (monotonic s, sim release time of the image) of every video frame sent."""
    lines = path.read_text().splitlines() if path.exists() else []
    return [(r["mono"], r["t"]) for r in (json.loads(x) for x in lines if x.endswith("}"))]


def fly(tmp_path: Path, ros_domain: int, processes, repo: Path, *emulator_args: str):
    """Start the emulator, race `tello-race tello` against it; the runner's result."""
    track = repo / "params" / "tracks" / "three_gates.yaml"
    link = Link.allocate()
    emulator = start_emulator(
        link, tmp_path, "--track", str(track), "--seed", "1",
        "--video-log", str(tmp_path / "video.jsonl"), *emulator_args,
    )
    processes.append(emulator)
    # building the renderer takes 1-2 s, much longer on a loaded machine
    assert wait_for(lambda: "Tello emulator on" in emulator.log_text(), 120.0), emulator.log_text()
    out = tmp_path / "race"
    argv = [
        sys.executable, "-m", "race_control.runner", "tello", "--strategy", STRATEGY,
        "--drone-ip", link.drone_ip, "--track", str(track), "--out", str(out),
        "--domain-id", str(ros_domain), "--no-video", "--no-record", "--timeout", "90",
        "--quiet",
    ]
    p = link.driver_params()
    for key in ("command_port", "state_port", "video_port", "local_ip", "local_command_port"):
        argv += ["--driver-param", f"{key}={p[key]}"]
    race = subprocess.run(argv, capture_output=True, text=True, timeout=300, cwd=repo)
    report_path = out / "report.json"
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    detail = (
        f"runner exit {race.returncode}\n{race.stdout[-3000:]}\n{race.stderr[-3000:]}\n"
        f"emulator events: {json.dumps(events(tmp_path))}"
    )
    return race, report, emulator, detail


@pytest.mark.slow
def test_a_frozen_stream_over_udp_hovers_then_lands(tmp_path, ros_domain, processes, repo):
    race, report, emulator, detail = fly(
        tmp_path, ros_domain, processes, repo,
        *realism_set(fault_freeze_at_s=FAULT_AFTER_TAKEOFF_S, fault_freeze_stream_s=120.0),
    )
    assert race.returncode == 1, "not every gate can be passed blind\n" + detail
    assert report["reason"].startswith("blind"), report.get("reason")
    received = [(r["mono"], r["data"].strip()) for r in wire(tmp_path)]
    origin = float(re.search(r"fault clock started at takeoff \(sim ([\d.]+) s\)",
                             emulator.log_text()).group(1))
    # the freeze lasts past the race: the last frame sent is the last one before the fault
    last_frame, last_release_t = sent_frames(tmp_path / "video.jsonl")[-1]
    assert FAULT_AFTER_TAKEOFF_S - 0.1 < last_release_t - origin < FAULT_AFTER_TAKEOFF_S + 0.01
    land = next(t for t, text in received if text == "land" and t > last_frame)
    rcs = [(t, text) for t, text in received if text.startswith("rc ") and last_frame < t < land]
    # the strategy flies on until the guard's image timeout, then rc 0 0 0 0 until the land
    moving = [t for t, text in rcs if text != HOVER]
    assert moving, "the drone was not flying when the stream froze: " + detail
    hover = min(t for t, text in rcs if text == HOVER and t > moving[-1])
    print(f"\nlast frame -> hover {hover - last_frame:.3f} s, hover -> land {land - hover:.3f} s")
    # image age is judged on the driver's decode stamp (a few ms after the send) at the
    # controller's tick (30 Hz), and the driver sends rc at its own 30 Hz
    assert IMAGE_TIMEOUT_S < hover - last_frame < IMAGE_TIMEOUT_S + 0.3, rcs[:5]
    assert LAND_AFTER_S - 0.1 < land - hover < LAND_AFTER_S + 0.3
    evs = events(tmp_path)
    freeze_t = next(e["t"] for e in evs if e["type"] == "takeoff") + FAULT_AFTER_TAKEOFF_S
    assert not [e for e in evs if e["type"] == "crash"], detail
    assert not [e for e in evs if e["type"] == "gate_passed" and e["t"] > freeze_t], evs
    assert wait_for(lambda: any(e["type"] == "landed" for e in events(tmp_path)), 20.0), detail
    assert emulator.stop() is not None


@pytest.mark.slow
def test_twenty_percent_of_frames_dropped_over_udp_still_passes_the_gates(
    tmp_path, ros_domain, processes, repo
):
    race, _report, emulator, detail = fly(
        tmp_path, ros_domain, processes, repo, *realism_set(fault_frame_drop_pct=20.0)
    )
    evs = events(tmp_path)
    passed = sorted({e["gate"] for e in evs if e["type"] == "gate_passed"})
    assert len(passed) / 3 >= 0.9, detail  # by the emulator's referee
    assert not [e for e in evs if e["type"] == "crash"], detail
    assert race.returncode == 0, detail
    assert emulator.stop() is not None
    # the fault acted: about a fifth of the rendered frames never went out
    match = re.search(r"of (\d+) released (\d+) dropped", emulator.log_text())
    assert match, emulator.log_text()[-2000:]
    released, dropped = int(match.group(1)), int(match.group(2))
    print(f"\nvideo: of {released} frames released {dropped} dropped ({dropped / released:.1%})")
    assert 0.15 < dropped / released < 0.25


def silence_before(frames: list[tuple[float, float]], release_t: float) -> float:
    """Wall time without a video frame sent before the first frame released at >= release_t."""
    i = next(i for i, (_, t) in enumerate(frames) if t >= release_t)
    return frames[i][0] - frames[i - 1][0]


def test_the_faults_on_the_wire(tmp_path):
    """Without a driver: the video and state datagrams a client receives, around each fault.

    Fault times are sim time; the emulator's video log maps them to the wall clock (sim time
    runs slower than the wall on a loaded machine, so a silence only grows there).
    """
    link = Link.allocate()
    log = tmp_path / "video.jsonl"
    emulator = start_process(
        "tello_emulator",
        [sys.executable, "-m", "tello_sim.emulator", "--bind", link.drone_ip,
         "--command-port", str(link.command_port), "--state-port", str(link.state_port),
         "--video-port", str(link.video_port), "--realism", "ideal", "--render-rate", "15",
         "--no-noise", "--video-log", str(log),
         *realism_set(fault_latency_spike_at_s=2.0, fault_latency_spike_s=1.5,
                      fault_latency_spike_duration_s=0.5, fault_freeze_at_s=6.0,
                      fault_freeze_stream_s=2.0, fault_telemetry_stop_at_s=9.0)],
        dict(os.environ, PYTHONUNBUFFERED="1"), log_dir=tmp_path,
    )
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3)]
    command, state, video = socks
    state_mono: list[float] = []
    try:
        command.bind(("127.0.0.1", 0))
        state.bind(("127.0.0.1", link.state_port))
        video.bind(("127.0.0.1", link.video_port))  # the stream goes somewhere, as to a driver
        drone = (link.drone_ip, link.command_port)

        def ask(text: str, timeout_s: float) -> str:
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:  # the emulator may still be starting
                assert emulator.alive(), f"the emulator exited: {emulator.log_text()[-1000:]}"
                command.sendto(text.encode(), drone)
                command.settimeout(1.0)
                try:
                    return command.recvfrom(1024)[0].decode()
                except socket.timeout:
                    continue
            raise TimeoutError(text)

        assert ask("command", 120.0) == "ok"
        assert ask("streamon", 10.0) == "ok"
        command.sendto(b"takeoff", drone)
        assert wait_for(lambda: "fault clock started" in emulator.log_text(), 30.0)
        origin = float(re.search(r"fault clock started at takeoff \(sim ([\d.]+) s\)",
                                 emulator.log_text()).group(1))
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline:  # until the stream shows sim 10.5 s after takeoff
            ready, _, _ = select.select([state, video], [], [], 0.2)
            for sock in ready:
                sock.recvfrom(2048)
                if sock is state:
                    state_mono.append(time.monotonic())
            frames = sent_frames(log)
            if frames and frames[-1][1] > origin + 10.5:
                break
    finally:
        for sock in socks:
            sock.close()
        emulator.stop()
    frames = sent_frames(log)
    assert frames and frames[-1][1] > origin + 10.5, emulator.log_text()
    released = sorted({t - origin for _, t in frames})
    # nothing released while the spike held the frames of [2, 2.5) s back 1.5 s, nor from
    # the freeze: frames captured in [6, 8) s never arrive
    assert not [t for t in released if 2.1 < t < 3.45 or 6.1 < t < 7.95], released
    spike, freeze = silence_before(frames, origin + 3.45), silence_before(frames, origin + 7.95)
    print(f"\nwire: {spike:.2f} s without video in the spike, {freeze:.2f} s in the freeze")
    # the stream repeats its last image for 0.25 s (--repeat-limit), then is silent
    assert spike > 1.5 - 0.25 - 0.15 and freeze > 2.0 - 0.25 - 0.15, (spike, freeze)
    # the state: 10 Hz until the telemetry stops at 9 s sim, nothing after
    mono_at = {round(t - origin, 2): m for m, t in frames}
    stop_mono = next(m for t, m in sorted(mono_at.items()) if t >= 9.0)
    assert max(state_mono) < stop_mono + 0.3, (max(state_mono), stop_mono)
    assert [m for m in state_mono if m > stop_mono - 0.5], "the state stopped early"
