"""Faults on demand in the UDP emulator, through the real driver and the real nodes.

`tello-race tello` against `tello_emulator --realism ideal --realism-set fault_...`: what the
emulator received (the rc strings and the land command, its --log) is held against what it
sent (its --video-log of every video frame), both on the emulator's CLOCK_MONOTONIC. The
fault times count from the takeoff (the emulator's --fault-clock default).
"""

from __future__ import annotations

import json
from pathlib import Path
import re
import subprocess
import sys

import pytest
from test_driver_emulator import events, Link, start_emulator, wait_for, wire

FAULT_AFTER_TAKEOFF_S = 6.0  # the approach to gate 0: after the climb, before the gate
IMAGE_TIMEOUT_S = 0.7  # params/race_controller.yaml blind.image_timeout_s
LAND_AFTER_S = 2.0  # blind.land_after_s
HOVER = "rc 0 0 0 0"


def realism_set(**values) -> list[str]:
    argv = []
    for key, value in values.items():
        argv += ["--realism-set", f"{key}={value}"]
    return argv


def video_frames(tmp_path: Path) -> list[float]:
    """Return the emulator's send times (monotonic s) of every video frame."""
    path = tmp_path / "video.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    return [json.loads(line)["mono"] for line in lines if line.endswith("}")]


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
        sys.executable, "-m", "race_control.runner", "tello",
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
    takeoff = next(t for t, text in received if text == "takeoff")
    last_frame = video_frames(tmp_path)[-1]  # the freeze lasts past the race: no frame after
    # the stream stopped at the fault (the takeoff reply comes ~1-2 s after the command)
    assert FAULT_AFTER_TAKEOFF_S - 0.3 < last_frame - takeoff < FAULT_AFTER_TAKEOFF_S + 1.0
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
    match = re.search(r"video (\d+) frames sent .* (\d+) dropped", emulator.log_text())
    assert match, emulator.log_text()[-2000:]
    sent, dropped = int(match.group(1)), int(match.group(2))
    print(f"\nvideo: {sent} frames sent, {dropped} dropped ({dropped / (sent + dropped):.1%})")
    assert 0.15 < dropped / (sent + dropped) < 0.25
