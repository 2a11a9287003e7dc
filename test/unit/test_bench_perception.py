"""The perception benchmark's realism bookkeeping (test/benchmarks/bench_perception.py).

What its published numbers rest on: a frame the channel never delivered reaches no detector and
leaves recall for both, a lost datagram smears until the next keyframe, the scripted flight
tilts the camera only under the real preset, and the truth uses the render camera's pitch.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
import sys
from types import SimpleNamespace

import numpy as np

from tello_common.calibration import load_calibration
from tello_common.track import load_track
from tello_sim.reality import IDEAL, REAL


def _load_bench():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_perception.py"
    spec = importlib.util.spec_from_file_location("bench_perception", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


bench = _load_bench()


def _track():
    return load_track(bench.TRACK)


def _frame_before_gate0(track, index: int) -> dict:
    gate = track.gates[0]
    return {
        "preset": "daylight",
        "index": index,
        "position": gate.from_gate_frame(-1.5, 0.0, 0.0).tolist(),
        "yaw": gate.yaw_rad,
        "target": 0,
        "visible": [0],
    }


class _Scripted:
    """A detector whose answer per frame is given; records which frames it was shown."""

    def __init__(self, answers: dict[int, list]) -> None:
        self.answers = answers
        self.shown: list[int] = []

    def detect(self, image: np.ndarray) -> SimpleNamespace:
        i = int(image[0, 0])
        self.shown.append(i)
        return SimpleNamespace(gates=self.answers[i], detect_ms=1.0)


def test_undelivered_frame_reaches_no_detector_and_leaves_recall_for_both() -> None:
    track = _track()
    gate = track.gates[0]
    frames = [_frame_before_gate0(track, i) for i in range(4)]
    truth, _ = bench.true_gate_pose(gate, frames[0])
    hit = [SimpleNamespace(marker_id=gate.marker_id, position_m=truth)]
    images = [np.full((2, 2), i, np.uint8) for i in range(4)]
    images[2] = None  # the channel dropped frame 2
    ours = _Scripted({0: hit, 1: hit, 3: hit})
    paper = _Scripted({0: hit, 1: [], 3: hit})
    runs = bench.run_sequences(
        {"paper": lambda: paper, "ours": lambda: ours}, frames, images, track, 1, gop=30
    )
    assert ours.shown == [0, 1, 3] and paper.shown == [0, 1, 3]
    assert runs["ours"]["recall"] == 1.0
    assert abs(runs["paper"]["recall"] - 2 / 3) < 1e-9
    assert runs["ours"]["recall_drops_as_misses"] == 0.75
    assert runs["ours"]["eligible"] == 3 and runs["ours"]["eligible_dropped"] == 1


def test_a_detection_off_by_more_than_the_tolerance_is_a_miss() -> None:
    track = _track()
    gate = track.gates[0]
    frame = _frame_before_gate0(track, 0)
    truth, _ = bench.true_gate_pose(gate, frame)
    off = [SimpleNamespace(marker_id=gate.marker_id, position_m=truth + [0.2, 0.0, 0.0])]
    assert not bench.correct(SimpleNamespace(gates=off), gate, frame)


def test_smear_lasts_from_a_damaged_frame_to_the_next_keyframe() -> None:
    frames = [{"index": i, "damaged": i == 5} for i in range(70)]
    smear = bench.smeared(frames, gop=30)
    assert not smear[:5].any()
    assert smear[5:30].all()
    assert not smear[30:].any()


def test_flight_tilts_only_under_the_real_preset() -> None:
    track = _track()
    poses = bench.flight(track, 1.2)
    level = np.degrees(np.array(bench.attitudes(poses, IDEAL)))
    tilted = np.degrees(np.array(bench.attitudes(poses, REAL)))
    assert np.all(level == 0.0)
    assert np.all(tilted[:10] == 0.0)  # the take-off hover does not accelerate
    assert 5.0 < np.abs(tilted).max() <= REAL.max_tilt_deg


def test_real_world_renders_with_the_drawn_camera_and_truth_follows_its_pitch() -> None:
    calib = load_calibration(bench.CAMERA)
    real = bench.make_world("real", 1, calib)
    ideal = bench.make_world("ideal", 1, calib)
    assert ideal.draw.render_calibration is calib and ideal.camera_pitch_rad == 0.0
    k_real = real.draw.render_calibration.camera_matrix
    assert abs(k_real[0, 2] - calib.camera_matrix[0, 2]) > 1.0  # the mismatch is there
    track = _track()
    frame = _frame_before_gate0(track, 0)
    level, _ = bench.true_gate_pose(track.gates[0], frame)
    pitched, _ = bench.true_gate_pose(
        track.gates[0], dict(frame, camera_pitch=real.camera_pitch_rad)
    )
    # a camera pitched down sees the gate higher in the image: optical y (down) decreases
    assert pitched[1] < level[1] - 0.1
