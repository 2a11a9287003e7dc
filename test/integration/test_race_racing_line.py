"""racing_line through the real nodes: its estimate (`odom`), its path and what the report says.

`tello-race sim --strategy racing_line --realism ideal` flies three_gates.yaml while a probe
in the test's domain listens to the controller's `odom` and `planned_path`. What a user cares
about: every gate passed; the estimate in the expected frames and within 0.10 m (median) of the
truth, as report.json says; every planned path through the centres of the gates still ahead.

The controller is told the kind world's video latency (the sim's constant image_latency_s,
0.1 s) instead of the 0.25 s it assumes for a real stream: with 0.25 s every sighting is
carried 0.15 s too far forward and the estimate leads the truth by ~0.1 m along the flight
(offline, seed 1: median 0.113 m, against 0.022 m when told 0.1 s).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from race_control.report import read_events
from race_control.strategies import parameters_from_yaml

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TRACK = REPO / "params" / "tracks" / "three_gates.yaml"
NS = "/tello"
#: the strategy counts a pass on its estimate, up to ~0.1 s before the referee sees it (and
#: drops that gate from the next plan): a gate is "ahead" of a path until this long before
#: the referee's pass
PASS_MARGIN_S = 0.5
#: how close a plan passes to the centre of every gate ahead: through it (a plan made within
#: the straight run before a gate once crossed it by offset x 0.6 / (0.6 + distance) off
#: centre, 7 cm for 12 cm at 0.4 m; with 0.15 m here then, this test could not see it)
PATH_TO_GATE_M = 0.02


def distance_to_polyline(point: np.ndarray, line: np.ndarray) -> float:
    """Return the shortest distance from `point` to the segments joining `line`'s rows."""
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    u = np.clip(np.sum((point - a) * ab, axis=1) / length2, 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + u[:, None] * ab - point, axis=1)))


def crossing(gate, toward_marker_m: float) -> np.ndarray:
    """Return where a plan crosses `gate`.

    Its centre, moved toward its marker in height by up to `racing_line.cross_toward_marker_m`:
    computed here from the track as the parameter's description says, not by the strategy.
    """
    point = np.asarray(gate.position, float).copy()
    if gate.has_marker and toward_marker_m > 0.0:
        dz = float(gate.marker_center[2] - point[2])
        point[2] += math.copysign(min(toward_marker_m, abs(dz)), dz)
    return point


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def test_racing_line_publishes_its_estimate_and_path_and_reports_the_error(
    ros_env, probe, tmp_path
):
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from tello_common.track import load_track

    latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.subscribe(Odometry, f"{NS}/odom", 50)
    probe.subscribe(PathMsg, f"{NS}/planned_path", latched)
    out = tmp_path / "race"
    latency_s = parameters_from_yaml(REPO / "params" / "tello_sim.yaml")["image_latency_s"]
    argv = [
        sys.executable, "-m", "race_control.runner", "sim",
        "--strategy", "racing_line", "--realism", "ideal",
        "--track", str(TRACK), "--lighting", "daylight", "--seed", "1",
        "--no-video", "--no-record", "--quiet", "--timeout", "40",
        "--namespace", NS, "--out", str(out),
        "--controller-param", f"racing_line.latency_s={latency_s}",
    ]
    proc = subprocess.run(argv, env=ros_env, cwd=REPO, capture_output=True, text=True,
                          timeout=180)
    sys.stdout.write(proc.stdout[-2000:])
    sys.stderr.write(proc.stderr[-2000:])
    for log in sorted((out / "logs").glob("*.log")) if proc.returncode else []:
        sys.stderr.write(f"\n----- {log.name} -----\n{log.read_text(errors='replace')[-2500:]}\n")
    assert proc.returncode == 0, f"exit {proc.returncode}"

    report = json.loads((out / "report.json").read_text())
    assert report["result"] == "finished"
    assert report["gates_passed"] == report["gates_total"] == 3
    assert (out / "track.png").stat().st_size > 10_000
    estimate = report["estimate"]
    print(f"\nestimate: {estimate}")
    assert estimate is not None and estimate["samples"] > 100  # ~30 Hz over a ~10 s lap
    err = estimate["error_m"]
    assert 0.0 <= err["median"] <= err["p90"] <= err["max"]
    assert err["median"] < 0.10

    # odom: REP 105 names as docs/design.md chose them, finite, in time order
    odom = [m for _, m in probe.snapshot(f"{NS}/odom")]
    assert len(odom) > 100
    assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {("world", "base_link")}
    stamps = [stamp_s(m.header) for m in odom]
    assert stamps == sorted(stamps)
    for m in odom:
        p, q = m.pose.pose.position, m.pose.pose.orientation
        assert all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w))
        assert math.hypot(q.x, q.y, q.z, q.w) == pytest.approx(1.0, abs=1e-6)

    # planned_path: in `world`, finite, through the crossing of every gate still ahead
    passes = {e["gate"]: e["t"] for e in read_events(out / "events.jsonl")
              if e["type"] == "gate_passed"}
    gates = load_track(TRACK).gates
    toward_m = parameters_from_yaml(REPO / "params" / "race_controller.yaml")[
        "racing_line.cross_toward_marker_m"]
    paths = [m for _, m in probe.snapshot(f"{NS}/planned_path")]
    assert paths, "no planned_path message"
    checked = 0
    for msg in paths:
        assert msg.header.frame_id == "world"
        line = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                         for p in msg.poses])
        assert len(line) >= 2 and np.all(np.isfinite(line))
        t = stamp_s(msg.header)
        for gate in gates:
            if passes[gate.index] - PASS_MARGIN_S < t:
                continue            # passed (or about to be): the plan may have dropped it
            d = distance_to_polyline(crossing(gate, toward_m), line)
            assert d < PATH_TO_GATE_M, f"path at t={t:.2f} s misses gate {gate.index} by {d} m"
            checked += 1
    # the first plan (before gate 0) goes through all three gates
    assert checked >= 3, f"{len(paths)} paths, {checked} gate checks"
