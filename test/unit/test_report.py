"""report.json from recorded race_events, and the track.png and onboard.mp4 writers.

The report follows docs/report_format.md (results, percentiles); the writers run on synthetic
data.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from race_control.plots import draw_track, phase_at
from race_control.report import (
    build_report,
    percentile,
    RaceRecord,
    read_events,
    write_events,
    write_report,
)

EVENTS = [
    {"t": 0.2, "type": "takeoff"},
    {"t": 9.1, "type": "gate_passed", "gate": 0, "offset_m": [0.03, -0.02], "collision": False},
    {"t": 15.0, "type": "collision", "gate": 1, "bars": ["left"], "offset_m": [-0.17, 0.0]},
    {"t": 15.2, "type": "gate_passed", "gate": 1, "offset_m": [-0.12, 0.01], "collision": True},
    {"t": 21.4, "type": "gate_passed", "gate": 2, "offset_m": [0.0, 0.0], "collision": False},
    {"t": 21.4, "type": "finished", "lap_time_s": 18.5, "gates_passed": 3, "collisions": 1},
]


def record(events, **kw) -> RaceRecord:
    return RaceRecord(
        strategy="gate_frame",
        track="three_gates",
        gates_total=3,
        lighting="daylight",
        seed=1,
        events=list(events),
        detect_ms=[2.0, 3.0, 4.0],
        latency_ms=[5.0, 10.0, 15.0, 100.0],
        **kw,
    )


def test_report_has_exactly_the_design_schema():
    report = build_report(record(EVENTS))
    assert list(report) == [
        "strategy",
        "track",
        "lighting",
        "seed",
        "result",
        "reason",
        "gates_total",
        "gates_passed",
        "collisions",
        "lap_time_s",
        "passes",
        "perception",
        "latency_ms",
        "realism",
        "estimate",
    ]
    assert report["realism"] is None  # the sim's draw, when the sim ran
    assert report["estimate"] is None  # gate_frame has no pose estimate
    assert (
        report["result"] == "finished"
        and report["reason"] is None
        and report["gates_passed"] == 3
        and report["collisions"] == 1
    )
    assert report["lap_time_s"] == 18.5
    assert report["passes"][1] == {
        "gate": 1,
        "t": 15.2,
        "offset_m": [-0.12, 0.01],
        "collision": True,
    }
    assert report["perception"] == {"frames": 3, "detect_ms_p50": 3.0}
    assert report["latency_ms"]["p50"] == 12.5 and report["latency_ms"]["p99"] == pytest.approx(
        97.45
    )
    json.dumps(report)  # serialisable as is


def test_results_crash_timeout_error():
    crash = EVENTS[:2] + [
        {"t": 10.0, "type": "crash", "reason": "floor", "position": [2.1, 0.0, 0.0]}
    ]
    assert build_report(record(crash))["result"] == "crashed"
    assert build_report(record(EVENTS[:3]))["result"] == "timeout"
    r = build_report(record(EVENTS[:2], error="tello_sim exited with code 2"))
    assert r["result"] == "error" and r["gates_passed"] == 1 and r["lap_time_s"] is None


def test_the_reason_of_a_failure_is_in_the_report():
    died = "race_controller exited with code -9 (log: out/race/logs/race_controller.log)"
    assert build_report(record(EVENTS[:2], error=died))["reason"] == died
    crash = EVENTS[:2] + [
        {"t": 10.0, "type": "crash", "reason": "floor", "position": [2.1, 0.0, 0.0]}
    ]
    assert build_report(record(crash))["reason"] == "crash: floor"
    timeout = build_report(record(EVENTS[:3], timed_out=True, reason="timeout after 75.0 s"))
    assert timeout["result"] == "timeout" and timeout["reason"] == "timeout after 75.0 s"
    assert build_report(record(EVENTS[:3]))["reason"]  # never a bare "timeout"


def test_a_real_drone_has_no_referee_the_strategy_count_is_used():
    rec = RaceRecord(
        strategy="drone_frame",
        track="three_gates",
        gates_total=3,
        controller_gates_passed=3,
        controller_pass_times=[8.0, 16.0, 25.0],
    )
    r = build_report(rec)
    assert r["result"] == "finished" and r["gates_passed"] == 3 and r["lighting"] is None
    assert [p["t"] for p in r["passes"]] == [8.0, 16.0, 25.0]


def test_percentiles():
    assert percentile([], 50) is None
    assert percentile([7.0], 99) == 7.0
    assert percentile([1, 2, 3, 4], 50) == 2.5
    assert percentile(list(range(101)), 99) == 99.0
    assert percentile([1.0, float("nan"), 3.0], 50) == 2.0


def test_events_round_trip(tmp_path):
    write_events(EVENTS, tmp_path / "events.jsonl")
    assert read_events(tmp_path / "events.jsonl") == EVENTS
    write_report(build_report(record(EVENTS)), tmp_path / "report.json")
    assert json.loads((tmp_path / "report.json").read_text())["gates_passed"] == 3


def test_phase_at():
    timeline = [(1.0, "s:a"), (2.0, "s:b"), (5.0, "s:c")]
    assert phase_at(timeline, 0.5) == "idle"
    assert (
        phase_at(timeline, 1.0) == "s:a"
        and phase_at(timeline, 4.9) == "s:b"
        and phase_at(timeline, 9) == "s:c"
    )


def test_track_png_is_drawn(tmp_path, params_dir):
    from tello_common.track import load_track

    track = load_track(params_dir / "tracks" / "three_gates.yaml")
    traj = [(t, t * 0.3, 0.1 * np.sin(t), 1.0) for t in np.arange(0.0, 22.0, 0.1)]
    draw_track(
        tmp_path / "track.png",
        track,
        traj,
        [(0.0, "gate_frame:go_to_pivot"), (8.0, "gate_frame:fly_at_gate")],
        EVENTS,
        "three_gates: finished",
    )
    data = (tmp_path / "track.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_track_png_draws_the_estimate_beside_the_truth(tmp_path, params_dir, monkeypatch):
    """racing_line's estimate is a second line on the picture, with its own legend entry."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from tello_common.track import load_track

    track = load_track(params_dir / "tracks" / "three_gates.yaml")
    traj = [(t, t * 0.3, 0.1 * np.sin(t), 1.0) for t in np.arange(0.0, 22.0, 0.1)]
    estimate = [(t, x + 0.05, y - 0.2, z) for t, x, y, z in traj[20:]]
    drawn = []
    real_savefig = Figure.savefig

    def keep(fig, *args, **kwargs):
        ax = fig.axes[0]
        drawn.append(({ln.get_label(): ln.get_data() for ln in ax.get_lines()},
                      [t.get_text() for t in ax.get_legend().get_texts()]))
        return real_savefig(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    phases = [(0.0, "racing_line:track")]
    draw_track(tmp_path / "with.png", track, traj, phases, EVENTS, "t", estimate=estimate)
    draw_track(tmp_path / "without.png", track, traj, phases, EVENTS, "t")
    (lines, legend), (lines_without, legend_without) = drawn
    assert "estimate" in legend and "estimate" not in legend_without
    assert "estimate" not in lines_without
    x, y = lines["estimate"]
    assert list(x) == pytest.approx([p[1] for p in estimate])
    assert list(y) == pytest.approx([p[2] for p in estimate])
    assert (tmp_path / "with.png").stat().st_size > 20_000


def test_onboard_video_is_h264_at_the_image_rate(tmp_path):
    import av

    from race_control.video import OnboardVideo

    video = OnboardVideo(
        tmp_path / "onboard.mp4", rate_hz=30.0, phase_at=lambda t: "gate_frame:go_to_pivot"
    )
    k = np.array([[910.0, 0, 480], [0, 910.0, 360], [0, 0, 1]])
    video.set_camera(k, np.zeros(5))
    for i in range(45):
        stamp = 1_000_000_000 + i * 33_333_333
        video.add_pose(stamp, np.array([0.0, 0.0, 2.0]), np.diag([1.0, -1.0, -1.0]))
        video.add_image(stamp, np.full((720, 960, 3), 90, np.uint8))
    video.close()
    assert video.error is None and video.frames_written == 45
    with av.open(str(tmp_path / "onboard.mp4")) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264" and (s.width, s.height) == (960, 720)
        assert round(float(s.average_rate)) == 30
        frame = next(c.decode(video=0)).to_ndarray(format="bgr24")
    # the projected gate outline (green) is drawn around the image centre
    assert frame[360 - 125 : 360 + 125, 480 - 125 : 480 + 125, 1].max() > 200
