"""The frame cue: a gate's pose from its coloured opening, in rendered images.

What a user cares about: the pose error (mm, deg) against the truth per distance, in both
lighting presets; that with markers the pose does not stop where the marker leaves the view;
that the cue runs only when it is needed (the marker path keeps its speed).
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from gate_perception.config import config_for_track
from gate_perception.detector import ConfigError, DetectorConfig, GateDetector
from gate_perception.frame_cue import find_openings, FrameCueConfig
from tello_common.calibration import load_calibration
from tello_common.paths import default_camera_file, params_dir
from tello_common.track import load_track
from tello_sim.camera import CameraRenderer, gate_pose_in_optical

CAL = load_calibration(default_camera_file())
MARKERLESS = "three_gates_markerless.yaml"
MARKED = "three_gates.yaml"
LATERAL_M, BELOW_M = 0.05, 0.03  # off the gate's centre line, as a real approach is


def _detector(track_name: str, **overrides) -> GateDetector:
    cfg = config_for_track(params_dir() / "tracks" / track_name,
                           {"selection": "expected_id", "expected_id": 0, "frame_cue": True})
    return GateDetector(replace(cfg, **overrides), CAL.camera_matrix, CAL.distortion)


def _view(renderer: CameraRenderer, distance_m: float, yaw_off: float = 0.03):
    """Render gate 0 from `distance_m` before it; return (image, true centre, true rotation)."""
    gate = renderer.track.gates[0]
    pos = gate.position - distance_m * gate.normal + LATERAL_M * gate.right
    pos = pos - np.array([0.0, 0.0, BELOW_M])
    image = renderer.render(pos, gate.yaw_rad + yaw_off, velocity_world=0.6 * gate.normal)
    p, r = gate_pose_in_optical(gate, pos, gate.yaw_rad + yaw_off)
    return image, p, r


def _yaw_error_deg(r: np.ndarray, truth: np.ndarray) -> float:
    d = r @ truth.T
    return abs(math.degrees(math.atan2(d[0, 2], d[0, 0])))


@pytest.fixture(scope="module", params=["daylight", "artificial"])
def markerless(request):
    track = load_track(params_dir() / "tracks" / MARKERLESS)
    return CameraRenderer(track, CAL, lighting=request.param, seed=3)


# distance along the gate's normal -> (position error mm, yaw error deg) bounds, one image each
# (closer, the opening touches the view's border: a fresh detector has no pose to continue, see
# the approach below); measured
# (test/benchmarks/bench_frame_cue.py, both presets): <= 23 mm / 6.2 deg at 2-2.6 m, <= 7 mm /
# 5.2 deg at 1-1.5 m, <= 5 mm / 2.7 deg at 0.7-1 m, <= 4 mm / 1 deg at 0.5-0.7 m
BOUNDS = {2.5: (30.0, 8.0), 1.5: (15.0, 6.0), 1.0: (10.0, 6.0), 0.8: (8.0, 3.0), 0.7: (6.0, 3.0)}


@pytest.mark.parametrize("distance_m", sorted(BOUNDS, reverse=True))
def test_frame_cue_pose_error_against_the_truth(markerless, distance_m):
    image, p, r = _view(markerless, distance_m)
    result = _detector(MARKERLESS).detect(image)
    gate = result.chosen
    assert gate is not None, f"no pose at {distance_m} m"
    assert (gate.marker_id, gate.source) == (0, "frame")
    max_mm, max_deg = BOUNDS[distance_m]
    assert float(np.linalg.norm(gate.position_m - p)) * 1e3 < max_mm
    assert _yaw_error_deg(gate.rotation, r) < max_deg


def test_the_pose_goes_on_below_the_whole_opening(markerless):
    """Below ~0.5 m the opening no longer fits in the view; its sides in view carry the pose.

    An approach from 0.8 m, 2 cm a frame: a pose in every frame down to 0.46 m (5 cm off the
    centre line, the last where two of the frame's edges are in view), within 10 mm.
    """
    det = _detector(MARKERLESS)
    whole = []
    for d in np.arange(0.80, 0.455, -0.02):
        image, p, _ = _view(markerless, float(d))
        gate = det.detect(image).chosen
        assert gate is not None and gate.marker_id == 0, f"no pose at {d:.2f} m"
        assert float(np.linalg.norm(gate.position_m - p)) * 1e3 < 10.0, f"at {d:.2f} m"
        openings = find_openings(
            image, (20, 110, 245), FrameCueConfig(), CAL.camera_matrix, CAL.distortion
        )
        whole.append(any(o.side_px > 400 for o in openings))  # gate 0's, not one beyond
    assert whole[0] and not whole[-1], "the opening is whole at first, the fit carries the end"


def test_a_gate_too_close_to_be_whole_is_not_taken_for_one_beyond(markerless):
    """Without a last pose, gate 0 cut by the view's border leaves gate 1 whole behind it.

    That opening is not gate 0, and with no gate continued it gets no id: no pose.
    """
    image, _, _ = _view(markerless, 0.5)
    assert _detector(MARKERLESS).detect(image).chosen is None


def test_fusion_keeps_a_pose_when_the_marker_leaves_the_view():
    """With markers: the marker alone loses the gate close up, the frame cue does not."""
    track = load_track(params_dir() / "tracks" / MARKED)
    renderer = CameraRenderer(track, CAL, lighting="artificial", seed=3)
    fused, alone = _detector(MARKED), _detector(MARKED, frame_cue=False)
    lost_alone, sources = 0, set()
    for d in np.arange(1.2, 0.455, -0.02):
        image, p, _ = _view(renderer, float(d))
        gate = fused.detect(image).chosen
        assert gate is not None and gate.marker_id == 0, f"no pose at {d:.2f} m"
        assert float(np.linalg.norm(gate.position_m - p)) * 1e3 < 10.0, f"at {d:.2f} m"
        sources.add(gate.source)
        lost_alone += alone.detect(image).chosen is None
    assert lost_alone >= 3, "the marker alone should lose the gate close up"
    assert {"fused", "frame"} <= sources


def test_the_frame_cue_runs_only_when_needed():
    """At range with the marker in view the frame cue does not run; lost, it does."""
    track = load_track(params_dir() / "tracks" / MARKED)
    renderer = CameraRenderer(track, CAL, lighting="daylight", seed=3)
    det = _detector(MARKED)
    image, _, _ = _view(renderer, 1.8)
    result = det.detect(image)
    assert result.chosen is not None and result.chosen.source == "marker"
    assert not result.frame_cue
    wall = renderer.render(np.array([0.5, 0.0, 1.0]), math.pi)  # the back wall: no gate
    result = det.detect(wall)
    assert result.chosen is None and result.frame_cue


def test_bad_frame_cue_settings_are_refused():
    with pytest.raises(ConfigError, match="frame_hue_tolerance_deg"):
        DetectorConfig(frame=FrameCueConfig(hue_tolerance_deg=0.0)).validate()
    with pytest.raises(ConfigError, match="frame_cue must be on"):
        DetectorConfig(markers=False, frame_cue=False).validate()


def _pass_of_gate_0(step_m: float = 0.02) -> list[tuple[np.ndarray, float]]:
    """Return the drone poses (position, yaw) of drone_frame's pass of gate 0, then its turn.

    As flown in the graph race that stopped after gate 0 (its ground truth): fly_through from
    0.9 m before gate 0, nose 6.6 deg left, 0.3 m/s; 0.4 m past the gate the pass is counted
    and rotate_to_marker turns right to -10 deg.
    """
    poses = []
    start, end = np.array([1.10, 0.10, 1.0]), np.array([2.40, 0.28, 1.0])
    n = int(round(float(np.linalg.norm(end - start)) / step_m))
    for k in range(n + 1):
        poses.append((start + (end - start) * k / n, math.radians(6.6)))
    for yaw_deg in np.arange(6.6, -10.0, -1.0):
        poses.append((end, math.radians(float(yaw_deg))))
    return poses


@pytest.mark.parametrize("late_frames", [0, 10])
def test_after_a_pass_the_gate_beyond_is_not_taken_for_the_next(late_frames):
    """A track without markers: after gate 0, the opening the drone turns to is gate 1 or none.

    The runner tells the detector the next gate when the strategy counts the pass, 0.4 m
    beyond the gate, and over the graph a parameter call later still (`late_frames`). Until
    then gate 0 (expected) is out of view behind the drone and gate 1 (lookahead) leaves the
    view at its side, while gate 2 stays ahead: it used to get the expected id, kept it by
    continuity, and drone_frame flew at it as gate 1 (and passed beside gate 1). What a user
    cares about: every id the detector reports is that gate's (its pose within 0.25 m of the
    truth), and from the count on the gate handed to the strategy is gate 1, never gate 2.
    Between the count and the late call an opening may still carry the passed gate's id: the
    strategy then wants the gate it is (gate 1), so only the chosen one is checked there.
    """
    track = load_track(params_dir() / "tracks" / MARKERLESS)
    renderer = CameraRenderer(track, CAL, lighting="daylight", seed=3)
    det = _detector(MARKERLESS, lookahead_id=1)
    poses = _pass_of_gate_0()
    count_at = next(k for k, (p, _) in enumerate(poses) if p[0] >= 2.40)
    switch_at = count_at + late_frames
    chosen_after: list[int] = []
    for k, (pos, yaw) in enumerate(poses):
        if k == switch_at:
            det.set_selection("expected_id", 1, -1)
        image = renderer.render(pos, yaw, velocity_world=np.array([0.3, 0.0, 0.0]))
        result = det.detect(image)
        truths = [gate_pose_in_optical(g, pos, yaw)[0] for g in track.gates]
        told = not (count_at <= k < switch_at)
        for g in result.gates if told else []:
            err = float(np.linalg.norm(g.position_m - truths[g.marker_id]))
            assert err < 0.25, f"frame {k} at x={pos[0]:.2f}: id {g.marker_id} is {err:.2f} m off"
        if k >= count_at and result.chosen is not None:
            errs = [float(np.linalg.norm(result.chosen.position_m - t)) for t in truths]
            chosen_after.append(int(np.argmin(errs)))
            assert min(errs) < 0.25, f"frame {k}: the chosen gate is {min(errs):.2f} m off"
    assert 2 not in chosen_after, f"gate 2 handed to the strategy: {chosen_after}"
    assert chosen_after and set(chosen_after) == {1}, "gate 1 is found in the turn"


def test_a_nearer_opening_takes_the_id_a_farther_one_was_told_first():
    """A track without markers, the start of the race: gate 0 ahead, gates 1 and 2 behind it.

    Gate 1 (4 m) and gate 2 (6 m) are nearly in line from the start, so the frame cue finds
    one or the other. Gate 2 was found first and, as the first opening beyond gate 0, told
    gate 1; when the real gate 1 came into view 2 m nearer it was told gate 2 ("gate 1 was seen
    elsewhere just now") and kept that id by continuity through the pass of gate 0, so after
    it drone_frame had no gate 1 and turned for 18 s (offline seed 5), or over the graph found
    gate 0 from behind and flew it the wrong way as gate 1. What a user cares about: every id
    the detector reports is that gate's (its pose nearer that gate's truth than any other's)
    once both have been seen. The poses are those of drone_frame's approach in that race.
    """
    track = load_track(params_dir() / "tracks" / MARKERLESS)
    renderer = CameraRenderer(track, CAL, lighting="daylight", seed=3)
    det = _detector(MARKERLESS, lookahead_id=1)
    start, end = np.array([0.0, 0.005, 0.90]), np.array([0.35, 0.03, 0.97])
    wrong: list[str] = []
    ids_seen: set[int] = set()
    for k in range(60):
        pos = start + (end - start) * k / 59
        yaw = math.radians(min(6.4, 0.16 * k))
        result = det.detect(renderer.render(pos, yaw, velocity_world=np.array([0.4, 0.0, 0.0])))
        truths = [gate_pose_in_optical(g, pos, yaw)[0] for g in track.gates]
        for g in result.gates:
            ids_seen.add(g.marker_id)
            errs = [float(np.linalg.norm(g.position_m - t)) for t in truths]
            if int(np.argmin(errs)) != g.marker_id and 1 in ids_seen and 2 in ids_seen:
                wrong.append(f"frame {k}: id {g.marker_id} is gate {int(np.argmin(errs))}")
    assert {0, 1, 2} <= ids_seen, ids_seen
    assert not wrong, wrong
