"""The frame cue below the last two sides in view: a pose down to <= 0.4 m from the gate.

What a user cares about: on an approach 5 cm off the centre line the pose goes on from 0.44 m
(where only one bar's inner edge is left in view) to 0.34 m within a few mm; where the gate is
across that edge is measured, not guessed (the test drifts sideways where a prediction alone
would not follow); and the pose stops when the gate is gone (past the edge's view, the
camera turned away) or after `frame_continue_frames` such frames.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gate_perception.config import config_for_track
from gate_perception.detector import ConfigError, DetectorConfig, GateDetector
from tello_common.calibration import load_calibration
from tello_common.paths import default_camera_file, params_dir
from tello_common.track import load_track
from tello_sim.camera import CameraRenderer, gate_pose_in_optical

CAL = load_calibration(default_camera_file())
MARKERLESS = "three_gates_markerless.yaml"
LATERAL_M, BELOW_M, YAW_OFF = 0.05, 0.03, 0.03
#: measured (test/benchmarks/bench_frame_cue.py, both presets): <= 3 mm at 0.34-0.44 m on a
#: straight approach; 8 mm still catches a lateral offset left at its prediction (30 mm here)
NEAR_MAX_MM = 8.0


def _detector(**overrides) -> GateDetector:
    cfg = config_for_track(params_dir() / "tracks" / MARKERLESS,
                           {"selection": "expected_id", "expected_id": 0, "frame_cue": True})
    return GateDetector(replace(cfg, **overrides), CAL.camera_matrix, CAL.distortion)


@pytest.fixture(scope="module", params=["daylight", "artificial"])
def renderer(request):
    track = load_track(params_dir() / "tracks" / MARKERLESS)
    return CameraRenderer(track, CAL, lighting=request.param, seed=3)


def _view(renderer: CameraRenderer, distance_m: float, lateral_m: float = LATERAL_M,
          yaw_off: float = YAW_OFF):
    """Render gate 0 from `distance_m` before it; return (image, true centre)."""
    gate = renderer.track.gates[0]
    pos = gate.position - distance_m * gate.normal + lateral_m * gate.right
    pos = pos - np.array([0.0, 0.0, BELOW_M])
    image = renderer.render(pos, gate.yaw_rad + yaw_off, velocity_world=0.6 * gate.normal)
    p, _ = gate_pose_in_optical(gate, pos, gate.yaw_rad + yaw_off)
    return image, p


def _approach(det: GateDetector, renderer: CameraRenderer, until_m: float, drift_m=0.0):
    """Fly 0.8 m -> `until_m`, 2 cm a frame; below 0.45 m drift `drift_m` a frame sideways.

    Return [(distance, chosen gate or None, true centre)].
    """
    out = []
    for d in np.arange(0.80, until_m - 1e-6, -0.02):
        d = float(d)
        lateral = LATERAL_M + drift_m * max(0, round((0.46 - d) / 0.02))
        image, p = _view(renderer, d, lateral)
        out.append((d, det.detect(image).chosen, p))
    return out


def _error_mm(gate, p) -> float:
    return float(np.linalg.norm(gate.position_m - p)) * 1e3


def test_a_pose_down_to_0_4_m_from_the_one_edge_in_view(renderer):
    det = _detector()
    rows = _approach(det, renderer, 0.34)
    for d, gate, p in rows:
        assert gate is not None and gate.marker_id == 0, f"no pose at {d:.2f} m"
        if d < 0.45:
            assert gate.source == "predicted", f"at {d:.2f} m: {gate.source}"
            assert _error_mm(gate, p) < NEAR_MAX_MM, f"at {d:.2f} m: {_error_mm(gate, p):.1f} mm"
        else:
            assert gate.source == "frame"


def test_the_lateral_offset_is_measured_not_predicted(renderer):
    """Below 0.45 m the drone drifts 5 mm a frame sideways: the pose follows it.

    A constant-velocity prediction alone would be 5 mm further off each frame (30 mm at 0.34 m).
    """
    rows = _approach(_detector(), renderer, 0.34, drift_m=0.005)
    near = [(d, gate, p) for d, gate, p in rows if d < 0.45]
    assert len(near) == 6
    for d, gate, p in near:
        assert gate is not None and gate.source == "predicted", f"no pose at {d:.2f} m"
        assert _error_mm(gate, p) < NEAR_MAX_MM, f"at {d:.2f} m: {_error_mm(gate, p):.1f} mm"


def test_the_pose_stops_when_the_gate_is_gone(renderer):
    """Past the last edge in view (0.32 m), or with the camera turned away: no pose."""
    det = _detector()
    rows = _approach(det, renderer, 0.28)
    assert [gate is None for d, gate, _ in rows if d < 0.33] == [True, True, True]
    det = _detector()
    _approach(det, renderer, 0.40)
    image, _ = _view(renderer, 0.38, yaw_off=YAW_OFF + 1.2)  # turned ~70 deg to the left
    assert det.detect(image).chosen is None
    image, _ = _view(renderer, 0.36)  # and back: nothing to continue any more
    assert det.detect(image).chosen is None


def test_the_continuation_is_bounded_and_can_be_switched_off(renderer):
    rows = _approach(_detector(frame_continue_frames=2), renderer, 0.38)
    assert [gate is not None for d, gate, _ in rows if d < 0.45] == [True, True, False, False]
    rows = _approach(_detector(frame_continue_frames=0), renderer, 0.42)
    assert all(gate is None for d, gate, _ in rows if d < 0.45)
    with pytest.raises(ConfigError, match="frame_continue_frames"):
        DetectorConfig(frame_continue_frames=-1).validate()
