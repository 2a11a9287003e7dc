"""The whole race on the real protocol: tello-race tello -> tello_driver -> UDP -> emulator.

The emulator's referee (not the runner) says whether each gate was passed: it flies the same
SimWorld as the sim, behind SDK 2.0 and an H.264 stream, so this is the closest we get to a
real flight without a drone. Flown by racing_line: besides the images and rc, it needs the
driver's telemetry (the velocity estimate, attitude and height, decoded from the state
datagrams), so the race uses every stream a real Tello gives.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from test_driver_emulator import events, Link, start_emulator, wait_for

from tello_common.track import load_track


@pytest.mark.slow
def test_race_through_driver_and_emulator(tmp_path, ros_domain, processes, repo):
    track = load_track(repo / "params" / "tracks" / "three_gates.yaml")
    link = Link.allocate()
    emulator = start_emulator(
        link,
        tmp_path,
        "--track",
        str(repo / "params" / "tracks" / "three_gates.yaml"),
        "--seed",
        "1",
    )
    processes.append(emulator)
    assert wait_for(lambda: "Tello emulator on" in emulator.log_text(), 30.0), emulator.log_text()
    out = tmp_path / "race"
    p = link.driver_params()
    argv = [
        sys.executable,
        "-m",
        "race_control.runner",
        "tello",
        "--strategy",
        "racing_line",
        "--drone-ip",
        link.drone_ip,
        "--track",
        str(repo / "params" / "tracks" / "three_gates.yaml"),
        "--out",
        str(out),
        "--domain-id",
        str(ros_domain),
        "--no-video",
        "--timeout",
        "90",
        "--quiet",
    ]
    for key in ("command_port", "state_port", "video_port", "local_ip", "local_command_port"):
        argv += ["--driver-param", f"{key}={p[key]}"]
    race = subprocess.run(argv, capture_output=True, text=True, timeout=240, cwd=repo)
    evs = events(tmp_path)
    passed = sorted({e["gate"] for e in evs if e["type"] == "gate_passed"})
    detail = (
        f"runner exit {race.returncode}\n{race.stdout[-3000:]}\n{race.stderr[-3000:]}\n"
        f"emulator events: {json.dumps(evs)}"
    )
    assert race.returncode != 2, detail
    assert passed == list(range(len(track.gates))), detail  # every gate, by the emulator's referee
    assert not [e for e in evs if e["type"] == "crash"], detail
    assert wait_for(lambda: any(e["type"] == "landed" for e in events(tmp_path)), 20.0), detail
    assert race.returncode == 0, detail
