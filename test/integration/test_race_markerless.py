"""Closed loop over real DDS on a track without markers: only the gates' frames are seen.

`tello-race sim --track three_gates_markerless.yaml --realism ideal`: the sim draws bare orange
frames, gate_detector finds them by the frame cue alone (no marker to read: each gate is
known by its place in the track, the runner tells the detector which one is next), and
drone_frame flies them. What a user cares about: every gate passed in order, inside the
opening, and the race finished with exit 0.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

from race_control.report import read_events

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


def test_drone_frame_flies_the_markerless_track_through_every_gate(ros_env, tmp_path):
    out = tmp_path / "markerless"
    argv = [
        sys.executable, "-m", "race_control.runner", "sim",
        "--track", str(REPO / "params" / "tracks" / "three_gates_markerless.yaml"),
        "--strategy", "drone_frame", "--lighting", "daylight", "--seed", "1",
        "--realism", "ideal", "--no-video", "--timeout", "75", "--out", str(out),
    ]
    proc = subprocess.run(
        argv, env=ros_env, cwd=REPO, capture_output=True, text=True, timeout=240.0
    )
    sys.stdout.write(proc.stdout[-3000:])
    sys.stderr.write(proc.stderr[-3000:])
    for log in sorted((out / "logs").glob("*.log")) if proc.returncode else []:
        sys.stderr.write(f"\n----- {log.name} -----\n{log.read_text(errors='replace')[-2500:]}\n")
    assert proc.returncode == 0, f"exit {proc.returncode}"
    report = json.loads((out / "report.json").read_text())
    events = read_events(out / "events.jsonl")
    passes = [e for e in events if e["type"] == "gate_passed"]
    assert report["track"] == "three_gates_markerless" and report["result"] == "finished"
    assert not [e for e in events if e["type"] == "crash"], events
    assert report["gates_total"] == 3 and report["gates_passed"] == 3
    assert [e["gate"] for e in passes] == [0, 1, 2]
    for e in passes:
        assert abs(e["offset_m"][0]) < 0.2 and abs(e["offset_m"][1]) < 0.2, e  # in the opening
    assert report["perception"]["frames"] > 100


def test_the_offline_loop_flies_the_markerless_track():
    """The same race without ROS (race_control.offline), in lock-step sim time."""
    from race_control.offline import fly_offline

    result = fly_offline("three_gates_markerless.yaml", "drone_frame", realism="ideal", seed=1,
                         timeout_s=60.0)
    assert (result.outcome, result.gates_passed, result.collisions) == ("finished", 3, 0)
