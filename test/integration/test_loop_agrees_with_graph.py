"""The ROS-free loop (what sweeps run) agrees with the ROS graph (what flies a drone).

The same seeded race, once through `tello-race sim` (the sim, detector and controller as
processes over DDS) and once through race_control.offline: the same gates passed and laps
within LAP_TOLERANCE. They cannot be identical: in the graph the detector and controller run
concurrently with the sim (a few ms of real latency, a timer not locked to the frames), where
the loop runs them in lock-step.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

from race_control.offline import fly_offline

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]
#: lap agreement between the two ways of flying the same race: 10 % of the lap
LAP_TOLERANCE = 0.10


@pytest.mark.parametrize("strategy", ["gate_frame", "racing_line"])
def test_offline_loop_and_graph_agree_on_passes_and_lap(ros_env, tmp_path, strategy):
    track = str(REPO / "params" / "tracks" / "three_gates.yaml")
    argv = [
        sys.executable,
        "-m",
        "race_control.runner",
        "sim",
        "--strategy",
        strategy,
        "--track",
        track,
        "--lighting",
        "daylight",
        "--seed",
        "1",
        # the loop below flies the ideal sim (fly_offline's default); tello-race sim defaults
        # to the real preset
        "--realism",
        "ideal",
        "--no-video",
        "--quiet",
        "--timeout",
        "75",
        "--out",
        str(tmp_path),
    ]
    proc = subprocess.run(argv, env=ros_env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr[-3000:]
    graph = json.loads((tmp_path / "report.json").read_text())
    loop = fly_offline(track, strategy, lighting="daylight", seed=1, timeout_s=75.0)
    assert loop.gates_passed == graph["gates_passed"] == graph["gates_total"]
    assert graph["lap_time_s"] is not None and loop.lap_time_s is not None
    print(f"\n{strategy} lap: loop {loop.lap_time_s:.2f} s, graph {graph['lap_time_s']:.2f} s")
    assert loop.lap_time_s == pytest.approx(graph["lap_time_s"], rel=LAP_TOLERANCE), (
        f"lap: loop {loop.lap_time_s:.2f} s, graph {graph['lap_time_s']:.2f} s"
    )
