"""gate_perception.detector on frames rendered by the simulator's camera (tello_sim.camera).

Checked against the renderer's ground truth (gate_pose_in_optical).
"""

from __future__ import annotations

from dataclasses import replace
import math

import cv2
import numpy as np
import pytest

from gate_perception.baseline import BaselineDetector
from gate_perception.detector import (
    ConfigError,
    DetectorConfig,
    GateDetector,
    GateGeometry,
    markers_from_aruco,
)
from gate_perception.track_geometry import geometry_from_track
from tello_common.calibration import load_calibration
from tello_common.frames import matrix_to_quaternion
from tello_common.paths import default_camera_file
from tello_common.track import Gate, Track
from tello_sim.camera import CameraRenderer, gate_pose_in_optical, world_to_optical

CAL = load_calibration(default_camera_file())
K, D = CAL.camera_matrix, CAL.distortion


def make_gate(index, marker_id, position, yaw_deg=0.0, dictionary="DICT_4X4_50") -> Gate:
    return Gate(
        index=index,
        marker_id=marker_id,
        position=np.asarray(position, float),
        yaw_rad=math.radians(yaw_deg),
        outer_size=0.5,
        bar_width=0.05,
        marker_size=0.08,
        marker_dictionary=dictionary,
        marker_offset=(0.19, -0.19),
    )


def make_track(*gates) -> Track:
    return Track(name="test", start_position=np.zeros(3), start_yaw_rad=0.0, gates=tuple(gates))


def config_for(gate: Gate, **kw) -> DetectorConfig:
    return DetectorConfig(
        dictionary=gate.marker_dictionary,
        geometry=GateGeometry(gate.marker_size, gate.marker_offset),
        **kw,
    )


def drone_looking_at_marker(
    gate: Gate, distance_m: float, rel_yaw_deg: float
) -> tuple[np.ndarray, float]:
    """Place a level drone `distance_m` from the marker, nose pointing at the marker.

    On a bearing `rel_yaw_deg` off the gate normal, so the gate is seen rel_yaw_deg obliquely.
    """
    bearing = gate.yaw_rad + math.radians(rel_yaw_deg)
    direction = np.array([math.cos(bearing), math.sin(bearing), 0.0])
    position = gate.marker_center - (distance_m + 0.035) * direction
    return position, bearing


def angle_deg(r_a: np.ndarray, r_b: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(r_a @ r_b.T)[0])))


@pytest.fixture(scope="module")
def single():
    gate = make_gate(0, 0, [2.0, 0.2, 1.0])
    track = make_track(gate)
    return gate, {
        preset: CameraRenderer(track, CAL, lighting=preset, seed=1)
        for preset in ("daylight", "artificial")
    }


@pytest.mark.parametrize("preset", ["daylight", "artificial"])
@pytest.mark.parametrize("distance_m", [0.8, 1.5, 2.2])
@pytest.mark.parametrize("rel_yaw_deg", [-25.0, 0.0, 25.0])
def test_gate_pose_within_tolerance(single, preset, distance_m, rel_yaw_deg):
    gate, renderers = single
    position, yaw = drone_looking_at_marker(gate, distance_m, rel_yaw_deg)
    image = renderers[preset].render(position, yaw)
    result = GateDetector(config_for(gate), K, D).detect(image)
    assert result.chosen is not None and result.chosen.marker_id == 0
    p_true, r_true = gate_pose_in_optical(gate, position, yaw)
    err = np.abs(result.chosen.position_m - p_true)
    # lateral within 1 cm, depth within 2 % of the distance (+5 mm), orientation within 3 deg
    assert err[0] < 0.01 and err[1] < 0.01, f"lateral error {err[:2] * 1e3} mm"
    assert err[2] < 0.02 * distance_m + 0.005, (
        f"depth error {err[2] * 1e3:.1f} mm at {distance_m} m"
    )
    # head-on, the two IPPE solutions fit about equally and are blended (picking one made a
    # 4 deg tilt out of corner noise); the gate's yaw, what the strategies steer by, within 1 deg
    rv = cv2.Rodrigues(result.chosen.rotation @ r_true.T)[0].reshape(3)
    assert abs(math.degrees(rv[1])) < 1.0, f"yaw error {math.degrees(rv[1]):.2f} deg"
    assert angle_deg(result.chosen.rotation, r_true) < 3.0


def test_depth_has_no_bias(single):
    """Corners from the edge lines: no systematic depth error.

    Corner-based refinement read these small markers ~1 % too far.
    """
    gate, renderers = single
    errors = []
    for preset in ("daylight", "artificial"):
        for distance_m, rel_yaw_deg in (
            (1.0, -12.0),
            (1.4, 18.0),
            (1.8, -5.0),
            (2.1, 22.0),
            (2.4, 8.0),
        ):
            position, yaw = drone_looking_at_marker(gate, distance_m, rel_yaw_deg)
            g = (
                GateDetector(config_for(gate), K, D)
                .detect(renderers[preset].render(position, yaw))
                .chosen
            )
            errors.append(g.position_m[2] - gate_pose_in_optical(gate, position, yaw)[0][2])
    errors = np.array(errors) * 1e3
    assert abs(errors.mean()) < 2.0 and np.abs(errors).mean() < 4.0, (
        f"depth errors {errors.round(1)} mm"
    )


def test_gate_centre_offset_is_applied(single):
    gate, renderers = single
    position, yaw = drone_looking_at_marker(gate, 1.2, 10.0)
    g = (
        GateDetector(config_for(gate), K, D)
        .detect(renderers["daylight"].render(position, yaw))
        .chosen
    )
    r, t = world_to_optical(position, yaw)
    marker_true = r @ gate.marker_center + t
    centre_true, _ = gate_pose_in_optical(gate, position, yaw)
    assert np.linalg.norm(g.marker_position_m - marker_true) < 0.02
    assert np.linalg.norm(g.position_m - centre_true) < 0.02
    # the reported point is the opening's centre, 0.19 m left and 0.19 m up of the marker
    assert abs(np.linalg.norm(g.position_m - g.marker_position_m) - math.hypot(0.19, 0.19)) < 1e-6
    assert g.position_m[1] < g.marker_position_m[1] - 0.15  # up is optical -y
    # gate frame as in the conventions: seen from the front, rotated ~180 deg about optical x
    assert angle_deg(g.rotation, np.diag([1.0, -1.0, -1.0])) < 15.0
    q = g.quaternion_xyzw()
    assert np.allclose(np.abs(q), np.abs(matrix_to_quaternion(g.rotation)))
    assert angle_deg(cv2.Rodrigues(cv2.Rodrigues(g.rotation)[0])[0], g.rotation) < 1e-6


def _two_gate_scene(marker_ids, dictionary="DICT_4X4_50"):
    """Two gates side by side, 1.3 m and 2.3 m in front of a drone at (0, 0, 1)."""
    near = make_gate(0, marker_ids[0], [1.3, 0.3, 1.0], dictionary=dictionary)
    far = make_gate(1, marker_ids[1], [2.3, -0.35, 1.0], dictionary=dictionary)
    track = make_track(near, far)
    position, yaw = np.array([0.0, 0.0, 1.0]), 0.0
    image = CameraRenderer(track, CAL, seed=2).render(position, yaw)
    truth = [gate_pose_in_optical(g, position, yaw)[0] for g in (near, far)]
    return near, image, truth


def test_nearest_gate_is_chosen_and_all_are_listed():
    near, image, (p_near, p_far) = _two_gate_scene((0, 1))
    result = GateDetector(config_for(near), K, D).detect(image)
    assert [g.marker_id for g in result.gates] == [0, 1]  # nearest first
    assert result.chosen.marker_id == 0
    assert np.linalg.norm(result.chosen.position_m - p_near) < 0.03
    assert np.linalg.norm(result.gates[1].position_m - p_far) < 0.06


def test_gates_sharing_one_id_like_the_paper():
    near, image, (p_near, p_far) = _two_gate_scene((303, 303), dictionary="DICT_ARUCO_ORIGINAL")
    result = GateDetector(config_for(near), K, D).detect(image)
    assert [g.marker_id for g in result.gates] == [303, 303]
    assert np.linalg.norm(result.chosen.position_m - p_near) < 0.03
    assert np.linalg.norm(result.gates[1].position_m - p_far) < 0.06
    # the paper's pipeline sees both and picks the near one too (its far pose may be an IPPE flip)
    result = BaselineDetector(config_for(near), K, D).detect(image)
    assert [g.marker_id for g in result.gates] == [303, 303]
    assert np.linalg.norm(result.chosen.position_m - p_near) < 0.06


def test_expected_id_selection():
    near, image, (_, p_far) = _two_gate_scene((0, 1))
    det = GateDetector(config_for(near, selection="expected_id", expected_id=1), K, D)
    result = det.detect(image)
    assert result.chosen.marker_id == 1 and np.linalg.norm(result.chosen.position_m - p_far) < 0.06
    det.set_selection("expected_id", 7)  # a gate not in view: nothing chosen, still listed
    result = det.detect(image)
    assert result.chosen is None and len(result.gates) == 2
    with pytest.raises(ConfigError):
        det.set_selection("expected_id", -1)


@pytest.mark.parametrize(
    "ids",
    [None, np.empty((0,), np.int32), np.empty((0, 1), np.int32)],
    ids=["opencv4-None", "opencv5-empty", "empty-Nx1"],
)
def test_no_marker_in_either_opencv_convention(ids):
    assert markers_from_aruco((), ids) == []
    assert markers_from_aruco(None, ids) == []


@pytest.mark.parametrize("shape", [(2, 1), (2,)], ids=["opencv4-Nx1", "opencv5-N"])
def test_found_markers_in_either_opencv_convention(shape):
    corners = (np.zeros((1, 4, 2), np.float32), np.ones((1, 4, 2), np.float32))
    found = markers_from_aruco(corners, np.array([5, 9], np.int32).reshape(shape))
    assert [i for i, _ in found] == [5, 9] and found[1][1].shape == (4, 2)
    with pytest.raises(ValueError):
        markers_from_aruco(corners[:1], np.array([5, 9]).reshape(shape))


def test_frame_without_marker(single):
    gate, renderers = single
    image = renderers["artificial"].render(
        np.array([2.0, 0.2, 1.0]) - [1.5, 0, 0], math.pi
    )  # facing away
    for det in (GateDetector(config_for(gate), K, D), BaselineDetector(config_for(gate), K, D)):
        for _ in range(2):
            result = det.detect(image)
            assert result.gates == () and result.chosen is None


@pytest.mark.parametrize(
    "start_m,step_m", [(2.0, 0.06), (0.75, 0.03)], ids=["far", "near-subsampled-roi"]
)
def test_tracking_gives_the_same_pose_as_full_frame(single, start_m, step_m):
    gate, renderers = single
    tracked = GateDetector(config_for(gate), K, D)
    full = GateDetector(config_for(gate, tracking=False), K, D)
    modes = []
    for i in range(12):
        position, yaw = drone_looking_at_marker(gate, start_m - step_m * i, 8.0 - i)
        image = renderers["daylight"].render(position, yaw)
        a, b = tracked.detect(image), full.detect(image)
        modes.append(a.mode)
        assert a.chosen is not None and b.chosen is not None
        # cornerSubPix started from other initial corners converges within ~0.05 px
        assert np.linalg.norm(a.chosen.position_m - b.chosen.position_m) < 0.005
        assert angle_deg(a.chosen.rotation, b.chosen.rotation) < 0.5
    assert modes[0] == "full" and modes.count("roi") >= 9, modes


def test_reset_makes_the_next_frame_as_the_first(single):
    """After reset() a detector answers exactly as a new one (the replay relies on it)."""
    gate, renderers = single
    images = [renderers["daylight"].render(*drone_looking_at_marker(gate, 1.6 - 0.05 * i, 3.0))
              for i in range(5)]
    used = GateDetector(config_for(gate), K, D)
    for image in images[:3]:
        used.detect(image)
    assert used.detect(images[3]).mode == "roi"
    used.reset()
    fresh = GateDetector(config_for(gate), K, D)
    for image in images[3:]:
        a, b = used.detect(image), fresh.detect(image)
        assert a.mode == b.mode
        assert np.array_equal(a.chosen.position_m, b.chosen.position_m)
    assert a.mode == "roi"


def test_tracking_falls_back_to_full_frame_when_the_marker_jumps(single):
    gate, renderers = single
    det = GateDetector(config_for(gate), K, D)
    p1, y1 = drone_looking_at_marker(gate, 1.5, -20.0)
    p2, y2 = drone_looking_at_marker(gate, 1.0, 20.0)
    det.detect(renderers["daylight"].render(p1, y1))
    r = det.detect(renderers["daylight"].render(p2 + [0, 0.3, 0.2], y2))  # far from the prediction
    assert r.chosen is not None and r.mode == "full"
    p_true, _ = gate_pose_in_optical(gate, p2 + [0, 0.3, 0.2], y2)
    assert np.linalg.norm(r.chosen.position_m - p_true) < 0.03


@pytest.mark.parametrize(
    "change,why",
    [
        ({"dictionary": "DICT_NOPE"}, "dictionary"),
        ({"selection": "closest"}, "selection"),
        ({"selection": "expected_id"}, "expected_id"),
        ({"search_scale": 0.0}, "search_scale"),
        ({"rescan_period": 0}, "rescan_period"),
        ({"thresh_win_min": 9, "thresh_win_max": 5}, "threshold"),
        ({"recheck_win_min": 13, "recheck_win_max": 3}, "recheck"),
        ({"small_frame_thresh_win": 8}, "small_frame_thresh_win"),
        ({"search_min_side_px": -1}, "search_min_side_px"),
        ({"max_verify": -1}, "max_verify"),
        ({"geometry": GateGeometry(marker_size_m=0.0)}, "marker_size_m"),
        ({"aruco_parameters": {"noSuchField": 1}}, "noSuchField"),
    ],
)
def test_invalid_configuration_is_rejected(change, why):
    with pytest.raises(ConfigError, match=why):
        GateDetector(replace(DetectorConfig(), **change), K, D)


def test_geometry_from_track(tmp_path, params_dir):
    dictionary, by_id = geometry_from_track(str(params_dir / "tracks" / "three_gates.yaml"))
    assert dictionary == "DICT_4X4_50" and sorted(by_id) == [0, 1, 2]
    assert by_id[1] == GateGeometry(0.08, (0.19, -0.19))
    bad = tmp_path / "clash.yaml"
    bad.write_text(
        "name: clash\ngate: {outer_size: 0.5, bar_width: 0.05, marker_size: 0.08, "
        "marker_dictionary: DICT_4X4_50, marker_offset: [0.19, -0.19]}\n"
        "gates:\n  - {marker_id: 3, position: [2, 0, 1], yaw_deg: 0}\n"
        "  - {marker_id: 3, position: [4, 0, 1], yaw_deg: 0, marker_size: 0.1}\n"
    )
    with pytest.raises(ConfigError, match="sharing marker id 3"):
        geometry_from_track(str(bad))
    with pytest.raises(ConfigError, match="track"):
        geometry_from_track(str(tmp_path / "missing.yaml"))


def test_only_known_ids_ignores_stray_markers():
    near, image, _ = _two_gate_scene((0, 1))
    cfg = config_for(
        near, geometry_by_id={1: GateGeometry(0.08, (0.19, -0.19))}, only_known_ids=True
    )
    result = GateDetector(cfg, K, D).detect(image)
    assert [g.marker_id for g in result.gates] == [1]


def test_direct_tracking_skips_the_window_search_and_keeps_the_pose(single, monkeypatch):
    gate, renderers = single
    tracked = GateDetector(config_for(gate), K, D)
    searched = GateDetector(config_for(gate, direct_tracking=False), K, D)
    windows = []
    original = GateDetector._search_window
    monkeypatch.setattr(
        GateDetector,
        "_search_window",
        lambda self, *a, **k: windows.append(self) or original(self, *a, **k),
    )
    for i in range(10):
        position, yaw = drone_looking_at_marker(gate, 1.8 - 0.05 * i, 6.0 - i)
        image = renderers["daylight"].render(position, yaw)
        a, b = tracked.detect(image), searched.detect(image)
        assert a.chosen is not None and b.chosen is not None
        assert np.linalg.norm(a.chosen.position_m - b.chosen.position_m) < 0.003
    # the first frame is a full search (which re-reads its hit in a window); after that the
    # tracked detector found the marker from its prediction alone, the other searched each frame
    assert windows.count(tracked) <= 1 and windows.count(searched) >= 9


def test_the_lookahead_gate_is_reported_only_while_the_expected_one_is_not_in_view():
    from gate_perception.detector import GateDetection, select_gate

    def gate(marker_id, distance):
        return GateDetection(
            marker_id,
            np.zeros((4, 2)),
            np.array([0.0, 0.0, distance]),
            np.eye(3),
            np.array([0.0, 0.0, distance]),
            0.0,
        )

    flown, nxt = gate(1, 0.7), gate(2, 1.8)
    assert select_gate([flown, nxt], "expected_id", 1, lookahead_id=2) is flown
    assert select_gate([nxt], "expected_id", 1, lookahead_id=2) is nxt
    assert select_gate([nxt], "expected_id", 1) is None
    assert select_gate([gate(3, 1.0)], "expected_id", 1, lookahead_id=2) is None
