"""Closed loop over real DDS: `tello-race sim` flies three_gates.yaml in daylight.

tello_sim + gate_detector + race_controller, each its own process. What a user cares about: every
gate passed, no crash, result finished, exit 0, and a report that agrees with the race_events it
recorded.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

import pytest

from race_control.report import read_events

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


def run_race(
    ros_env, out: Path, *args: str, timeout_s: float = 240.0
) -> subprocess.CompletedProcess:
    argv = [
        sys.executable,
        "-m",
        "race_control.runner",
        "sim",
        "--track",
        str(REPO / "params" / "tracks" / "three_gates.yaml"),
        "--lighting",
        "daylight",
        "--seed",
        "1",
        "--no-video",
        "--timeout",
        "75",
        "--out",
        str(out),
        *args,
    ]
    if "--realism" not in args:
        argv += [
            "--realism",
            "ideal",
        ]  # these tests fly the kind world; test_race_real the real one
    proc = subprocess.run(
        argv, env=ros_env, cwd=REPO, capture_output=True, text=True, timeout=timeout_s
    )
    sys.stdout.write(proc.stdout[-3000:])
    sys.stderr.write(proc.stderr[-3000:])
    for log in sorted((out / "logs").glob("*.log")) if proc.returncode else []:
        sys.stderr.write(f"\n----- {log.name} -----\n{log.read_text(errors='replace')[-2500:]}\n")
    return proc


def check_report_against_events(out: Path, strategy: str) -> dict:
    report = json.loads((out / "report.json").read_text())
    events = read_events(out / "events.jsonl")
    passes = [e for e in events if e["type"] == "gate_passed"]
    finished = [e for e in events if e["type"] == "finished"]
    assert report["strategy"] == strategy and report["track"] == "three_gates"
    assert report["lighting"] == "daylight" and report["seed"] == 1
    assert report["result"] == "finished"
    assert not [e for e in events if e["type"] == "crash"], events
    assert report["gates_total"] == 3 and report["gates_passed"] == 3
    assert [p["gate"] for p in report["passes"]] == [0, 1, 2] == [e["gate"] for e in passes]
    for r, e in zip(report["passes"], passes):
        assert r["t"] == pytest.approx(e["t"]) and r["offset_m"] == pytest.approx(e["offset_m"])
        assert r["collision"] == e["collision"]
        assert (
            abs(r["offset_m"][0]) < 0.2 and abs(r["offset_m"][1]) < 0.2
        )  # inside the 0.4 m opening
    assert report["collisions"] == sum(1 for e in events if e["type"] == "collision")
    assert len(finished) == 1 and report["lap_time_s"] == pytest.approx(finished[0]["lap_time_s"])
    assert 0.0 < report["lap_time_s"] < passes[-1]["t"]
    assert report["perception"]["frames"] > 100 and report["perception"]["detect_ms_p50"] > 0
    assert report["latency_ms"]["p50"] is not None and report["latency_ms"]["p50"] >= 0
    assert (out / "track.png").stat().st_size > 10_000
    return report


@pytest.mark.parametrize("strategy", ["drone_frame", "gate_frame"])
def test_each_strategy_flies_three_gates(ros_env, tmp_path, strategy):
    out = tmp_path / strategy
    proc = run_race(ros_env, out, "--strategy", strategy)
    assert proc.returncode == 0, f"exit {proc.returncode}"
    report = check_report_against_events(out, strategy)
    assert report["estimate"] is None  # the paper's strategies publish no pose estimate
    phases = [
        json.loads(line)["phase"] for line in (out / "phases.jsonl").read_text().splitlines()
    ]
    assert f"{strategy}:fly_through" in phases


def test_switching_strategy_mid_flight_still_finishes(ros_env, tmp_path):
    """drone_frame takes off and approaches gate 0, then the strategy is switched at runtime.

    4 s after start the controller's `strategy` parameter is set to racing_line over the
    parameter service (what `ros2 param set` does): the drone hovers, then racing_line, which
    starts from no estimate mid-flight, places the drone from its first sighting and flies the
    whole track. (test_race_controller_node.py switches between the paper's two.)
    """
    out = tmp_path / "switch"
    proc = run_race(
        ros_env, out, "--strategy", "drone_frame", "--switch-strategy-at", "4:racing_line"
    )
    assert proc.returncode == 0, f"exit {proc.returncode}"
    assert "switch strategy to racing_line: ok" in proc.stdout
    check_report_against_events(out, "drone_frame")
    timeline = [json.loads(line) for line in (out / "phases.jsonl").read_text().splitlines()]
    names = [p["phase"] for p in timeline]
    assert "drone_frame:approach" in names
    i = names.index("racing_line:switching")
    assert names[i + 1] == "racing_line:approach"  # hover first, then its first phase
    assert "racing_line:fly_through" in names[i:]
    passes = [e for e in read_events(out / "events.jsonl") if e["type"] == "gate_passed"]
    assert passes[0]["t"] > timeline[i]["t"]  # racing_line flew every gate


def _node_pid(module: str, domain_id: int) -> int | None:
    """Return the pid of `python -m <module>` started in this test's ROS domain."""
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            argv = (proc / "cmdline").read_bytes().split(b"\0")
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if module.encode() in argv and f"ROS_DOMAIN_ID={domain_id}".encode() in env:
            return int(proc.name)
    return None


def sim_clock_at(clock: list[tuple[float, Any]], wall_s: float, window_s: float = 0.3) -> float:
    """Return the sim's clock at monotonic time `wall_s`, from /clock and when it arrived.

    The newest message received is as stale as the probe's delivery: on a loaded machine its
    thread can lag by most of a second, which a test of how soon something follows would
    charge to the node under test. A message arrives after it was sent, never before, so the
    one of the last `window_s` that came soonest (the largest sim - arrival) dates the clock
    best; the sim runs at about wall speed over that short a window.
    """
    recent = [(wall, m.clock.sec + m.clock.nanosec * 1e-9) for wall, m in clock
              if wall_s - window_s <= wall <= wall_s]
    if not recent:
        wall, m = clock[-1]
        return m.clock.sec + m.clock.nanosec * 1e-9
    return wall_s + max(sim - wall for wall, sim in recent)


def test_the_drone_lands_at_once_when_the_controller_dies(ros_env, ros_domain, probe, tmp_path):
    """SIGKILL the race_controller 2 s (sim) after start, mid-approach.

    The runner must land at once (not wait on the dead node's `stop`, nor let the drone fly on its
    last cmd_vel), exit 1 and say in report.json which node died.
    """
    import os
    import signal
    import threading

    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock

    from tello_common.stamps import seconds_from_stamp

    probe.subscribe(Clock, "/clock", 10)
    probe.subscribe(PoseStamped, "/tello/ground_truth", 10)
    out = tmp_path / "killed"
    argv = [
        sys.executable,
        "-m",
        "race_control.runner",
        "sim",
        "--track",
        str(REPO / "params" / "tracks" / "three_gates.yaml"),
        "--seed",
        "1",
        "--no-video",
        "--timeout",
        "60",
        "--out",
        str(out),
    ]
    runner = subprocess.Popen(
        argv, env=ros_env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(runner.stdout), daemon=True)
    reader.start()
    try:

        def sim_now() -> float:
            msg = probe.latest("/clock")
            return -1.0 if msg is None else msg.clock.sec + msg.clock.nanosec * 1e-9

        assert probe.wait_for(lambda: any("] start: " in ln for ln in lines), 150.0), lines
        t_start = sim_now()
        assert probe.wait_for(lambda: sim_now() >= t_start + 2.0, 30.0)
        pid = _node_pid("race_control.node", ros_domain)
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        wall_kill = time.monotonic()
        t_kill = sim_clock_at(probe.snapshot("/clock"), wall_kill)
        t_newest = sim_now()
        pose = probe.latest("/tello/ground_truth").pose.position
        rc = runner.wait(timeout=120)
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.wait()
    reader.join(timeout=5.0)
    sys.stdout.write("".join(lines[-30:]))
    truth = [
        (seconds_from_stamp(m.header.stamp), m.pose.position)
        for _, m in probe.snapshot("/tello/ground_truth")
    ]
    after = [(t, p) for t, p in truth if t >= t_kill]
    before = [(t, p) for t, p in truth if t_kill - 0.2 <= t < t_kill]
    vz_mps = (before[-1][1].z - before[0][1].z) / (before[-1][0] - before[0][0])
    drift_m = max(((p.x - pose.x) ** 2 + (p.y - pose.y) ** 2) ** 0.5 for _, p in after)
    landed_t = next(e["t"] for e in read_events(out / "events.jsonl") if e["type"] == "landed")
    # a land commanded at the kill takes z / 0.5 m/s + tau + vz * tau / 0.5 m/s (the climb
    # rate's first-order response, tau 0.5 s, from vz at the kill): the rest of the time to
    # touchdown is how long the runner took to command it
    late_s = landed_t - t_kill - (pose.z / 0.5 + 0.5 + vz_mps)
    print(
        f"\nkill at sim {t_kill:.2f} s (z {pose.z:.2f} m, vz {vz_mps:+.2f} m/s): landed after "
        f"{landed_t - t_kill:.2f} s ({late_s:+.2f} s beyond the descent), moved {drift_m:.2f} m"
        f"; the newest /clock the probe had then: {t_newest:.2f} s"
    )
    assert rc == 1
    # the land follows the death at once (before: after the dead controller's 3 s `stop`
    # timeout, flying on at the approach speed meanwhile)
    assert late_s < 0.5
    assert drift_m < 0.25  # ~0.13 m: the forward speed's 0.5 s decay
    report = json.loads((out / "report.json").read_text())
    assert report["result"] == "error"
    assert report["reason"].startswith("race_controller exited with code -9 (log: ")
