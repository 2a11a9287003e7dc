"""Races through the real nodes under `realism real`, and one per fault on demand.

What the stack does when its eyes fail (hover, then land; never fly on blind), with the
runner's exit code.

The faults fly the ideal world, so what is measured is the fault's effect alone; the sim time
at which a fault strikes (8 s) is during drone_frame's approach to gate 0 (the race starts at
~3.2 s) and just before racing_line passes gate 0 (at 8.7-9.4 s), so that racing_line flies
gates 1 and 2 through the fault. The races that must go on through a fault (a latency spike,
dropped frames, telemetry that stops) are flown by racing_line: the one strategy that also
steers on the telemetry, and a third of drone_frame's lap.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from std_msgs.msg import String
from test_race_sim import run_race

from race_control.report import read_events

FAULT_AT_S = 8.0
IMAGE_TIMEOUT_S = 0.7      # params/race_controller.yaml blind.image_timeout_s
LAND_AFTER_S = 2.0         # blind.land_after_s
IDEAL_LATENCY_S = 0.1      # the ideal world's constant latency


def phases(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "phases.jsonl").read_text().splitlines()]


def first(timeline: list[dict], suffix: str) -> float | None:
    return next((p["t"] for p in timeline if p["phase"].endswith(suffix)), None)


def sim_params(**values) -> list[str]:
    argv = []
    for key, value in values.items():
        argv += ["--sim-param", f"realism.{key}={value}"]
    return argv


def test_a_race_under_real_flies_the_real_nodes_and_reports_the_draw(ros_env, tmp_path):
    out = tmp_path / "real"
    proc = run_race(ros_env, out, "--realism", "real", "--strategy", "drone_frame")
    report = json.loads((out / "report.json").read_text())
    drawn = report["realism"]
    assert drawn["preset"] == "real" and drawn["seed"] == 1
    assert 0.7 <= drawn["rc_full_stick_mps"] <= 1.3 and 0.0 <= drawn["camera_pitch_deg"] <= 12.0
    assert drawn["config"]["h264"] is True
    assert drawn["config"]["dead_time_s"] == pytest.approx(0.28)
    # through H.264, 0.15-0.35 s latency, dead time and an unknown camera pitch, the stack still
    # finds gate 0 and flies to it: it passes it or, off by the pitch it does not know, hits it
    events = read_events(out / "events.jsonl")
    reached = [e for e in events if e["type"] in ("gate_passed", "collision") and e["gate"] == 0]
    assert reached, events
    assert report["perception"]["frames"] > 100
    assert (proc.returncode == 0) == (report["gates_passed"] == 3), proc.returncode
    assert (report["reason"] is None) == (report["result"] == "finished")
    assert report["latency_ms"]["p50"] > 0


def test_a_frozen_stream_hovers_then_lands(ros_env, tmp_path):
    out = tmp_path / "freeze"
    proc = run_race(ros_env, out, "--realism", "ideal", "--strategy", "drone_frame",
                    *sim_params(fault_freeze_at_s=FAULT_AT_S, fault_freeze_stream_s=60.0))
    assert proc.returncode == 1, "not every gate can be passed blind"
    report = json.loads((out / "report.json").read_text())
    assert report["reason"].startswith("blind"), report["reason"]
    timeline = phases(out)
    blind, aborted = first(timeline, ":blind"), first(timeline, ":aborted")
    last_image = FAULT_AT_S + IDEAL_LATENCY_S          # the last frame's stamp
    assert blind == pytest.approx(last_image + IMAGE_TIMEOUT_S, abs=0.15), timeline
    assert aborted == pytest.approx(blind + LAND_AFTER_S, abs=0.15), timeline
    events = read_events(out / "events.jsonl")
    landed = [e["t"] for e in events if e["type"] == "landed"]
    assert landed and aborted < landed[0] < aborted + 3.5, events   # ~0.9 m at 0.5 m/s
    assert not [e for e in events if e["type"] == "gate_passed" and e["t"] > FAULT_AT_S]
    assert not [e for e in events if e["type"] == "crash"]


def test_a_latency_spike_hovers_and_the_race_goes_on(ros_env, tmp_path):
    out = tmp_path / "spike"
    # frames captured in [8, 8.5) s arrive 1.5 s late, and the stream keeps its order: ~2 s
    # without a new image, then old pictures with fresh stamps
    proc = run_race(ros_env, out, "--realism", "ideal", "--strategy", "racing_line",
                    *sim_params(fault_latency_spike_at_s=FAULT_AT_S, fault_latency_spike_s=1.5,
                                fault_latency_spike_duration_s=0.5))
    timeline = phases(out)
    blind = first(timeline, ":blind")
    expected = FAULT_AT_S + IDEAL_LATENCY_S + IMAGE_TIMEOUT_S
    assert blind == pytest.approx(expected, abs=0.15), timeline
    assert first(timeline, ":aborted") is None, timeline   # images back before land_after_s
    assert proc.returncode == 0, f"exit {proc.returncode}"
    assert json.loads((out / "report.json").read_text())["gates_passed"] == 3


def test_twenty_percent_of_frames_dropped_still_passes_the_gates(ros_env, tmp_path):
    out = tmp_path / "drops"
    proc = run_race(ros_env, out, "--realism", "ideal", "--strategy", "racing_line",
                    *sim_params(fault_frame_drop_pct=20.0))
    report = json.loads((out / "report.json").read_text())
    assert report["gates_passed"] / report["gates_total"] >= 0.9, report
    assert proc.returncode == 0
    assert first(phases(out), ":aborted") is None


def test_telemetry_that_stops_does_not_stop_the_race(ros_env, probe, tmp_path):
    probe.subscribe(String, "/tello/state_raw", qos=10)
    out = tmp_path / "telemetry"
    proc = run_race(ros_env, out, "--realism", "ideal", "--strategy", "racing_line",
                    *sim_params(fault_telemetry_stop_at_s=FAULT_AT_S))
    assert proc.returncode == 0, f"exit {proc.returncode}"
    # ~10 Hz until the fault at 8 s sim time (sim time runs from the sim's start), then nothing
    count = probe.count("/tello/state_raw")
    assert 40 <= count <= FAULT_AT_S * 10 + 1, count
    last = probe.latest("/tello/state_raw").data
    assert last.startswith("mid:") and "bat:" in last
