"""Every shipped track can be raced on vision alone.

Just after each pass the next gate's marker (with a one-cell quiet zone) is inside the 960x720
image.

The pose is the one a racer has then: 0.3 m past the previous gate, at its height, heading
along its normal; for gate 0 the start pose after takeoff (0.9 m up). The projection is written
here from the conventions (camera 0.035 m ahead of base_link, optical z forward, x right,
y down, pitch 0) with the shipped calibration and its distortion, independent of the renderer.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from tello_common.calibration import load_calibration
from tello_common.track import Gate, load_track, Track

PARAMS = Path(__file__).resolve().parents[2] / "params"
TRACKS = sorted((PARAMS / "tracks").glob("*.yaml"))
TAKEOFF_HEIGHT_M = 0.9
PAST_GATE_M = 0.3
#: tracks whose whole next gate (not only its marker) must be in view: the paper's setting
WHOLE_GATE = {"three_gates", "slalom", "shared_id"}


def viewpoint(track: Track, index: int) -> tuple[np.ndarray, float]:
    if index == 0:
        return track.start_position + np.array([0.0, 0.0, TAKEOFF_HEIGHT_M]), track.start_yaw_rad
    prev = track.gates[index - 1]
    return prev.from_gate_frame(PAST_GATE_M, 0.0, 0.0), prev.yaw_rad


def project(
    points_world: np.ndarray, position: np.ndarray, yaw: float, calib
) -> np.ndarray | None:
    forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    camera = position + 0.035 * forward
    r_opt_from_world = np.stack([-left, -up, forward])
    p_opt = (np.asarray(points_world) - camera) @ r_opt_from_world.T
    if np.any(p_opt[:, 2] < 0.1):
        return None
    uv, _ = cv2.projectPoints(
        p_opt, np.zeros(3), np.zeros(3), calib.camera_matrix, calib.distortion
    )
    return uv.reshape(-1, 2)


def square(gate: Gate, centre: np.ndarray, half: float) -> np.ndarray:
    return np.array(
        [
            centre + dr * gate.right + du * gate.up
            for dr, du in ((-half, half), (half, half), (half, -half), (-half, -half))
        ]
    )


def in_image(uv: np.ndarray | None, calib) -> bool:
    return uv is not None and bool(np.all((uv >= 0) & (uv <= [calib.width - 1, calib.height - 1])))


@pytest.fixture(scope="module")
def calib():
    return load_calibration(PARAMS / "camera" / "tello_960x720.yaml")


def test_at_least_four_tracks_are_shipped():
    assert {"three_gates", "slalom", "yawed", "shared_id"} <= {p.stem for p in TRACKS}


@pytest.mark.parametrize("path", TRACKS, ids=[p.stem for p in TRACKS])
def test_next_marker_in_view_after_each_pass(path, calib):
    track = load_track(path)
    for gate in track.gates:
        position, yaw = viewpoint(track, gate.index)
        if not gate.has_marker:  # the frame cue needs the whole frame in view
            frame = square(gate, gate.position, gate.outer_size / 2)
            assert in_image(project(frame, position, yaw, calib), calib), (
                f"{path.name}: gate {gate.index} (no marker) not wholly in view"
            )
            continue
        bits = cv2.aruco.getPredefinedDictionary(
            getattr(cv2.aruco, gate.marker_dictionary)
        ).markerSize
        cell = gate.marker_size / (bits + 2)
        plate = square(gate, gate.marker_center, gate.marker_size / 2 + cell)
        uv = project(plate, position, yaw, calib)
        assert in_image(uv, calib), (
            f"{path.name}: marker of gate {gate.index} not in view from "
            f"{np.round(position, 2).tolist()} yaw {math.degrees(yaw):.0f} deg: "
            f"{None if uv is None else np.round(uv).tolist()}"
        )
        if track.name in WHOLE_GATE:
            frame = square(gate, gate.position, gate.outer_size / 2)
            assert in_image(project(frame, position, yaw, calib), calib), (
                f"{path.name}: gate {gate.index} not wholly in view"
            )


@pytest.mark.parametrize("path", TRACKS, ids=[p.stem for p in TRACKS])
def test_gate_spacing_is_raceable(path):
    track = load_track(path)
    gaps = [
        float(np.linalg.norm(b.position - a.position))
        for a, b in zip(track.gates, track.gates[1:])
    ]
    assert all(1.5 <= g <= 3.0 for g in gaps), f"{path.name}: gate spacing {gaps}"
    heights = [g.position[2] for g in track.gates]
    assert all(0.7 <= h <= 1.3 for h in heights), f"{path.name}: gate heights {heights}"


def test_visibility_check_can_fail(calib):
    """The check is not vacuous: a gate 60 deg off the heading is reported out of view."""
    track = load_track(PARAMS / "tracks" / "three_gates.yaml")
    gate = track.gates[0]
    position, _ = viewpoint(track, 0)
    plate = square(gate, gate.marker_center, gate.marker_size / 2)
    assert in_image(project(plate, position, 0.0, calib), calib)
    assert not in_image(project(plate, position, math.radians(60.0), calib), calib)
    assert project(plate, position, math.pi, calib) is None
