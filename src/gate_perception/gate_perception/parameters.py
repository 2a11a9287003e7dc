"""The gate_detector node's parameters: one table (tello_common.params).

No rclpy and no OpenCV, so the runner, the docs and the tests read it without ROS;
params/gate_detector.yaml is tested equal to it.

selection, expected_id and lookahead_id change at runtime (the runner points the detector at
the next gate); the rest builds the detector and is read-only.
"""
from __future__ import annotations

from tello_common.params import ParamSpec

SELECTIONS = ("nearest", "expected_id")     # = detector.SELECTIONS (that module needs OpenCV)
RUNTIME_PARAMS = ("selection", "expected_id", "lookahead_id")
MARKER_ID = (-1, 999)                       # -1: none; ArUco dictionaries stop below 1000


def _ro(name: str, default, description: str, **kw) -> ParamSpec:
    return ParamSpec(name, default, description, read_only=True, **kw)


PARAMETERS: tuple[ParamSpec, ...] = (
    _ro("dictionary", "DICT_4X4_50", "cv2.aruco dictionary name of the gates' markers (the "
        "paper's gates: DICT_ARUCO_ORIGINAL); `track` overrides it"),
    _ro("marker_size_m", 0.08, "marker side, black border to black border (the paper: "
        "0.065 m)", range=(0.005, 2.0)),
    _ro("marker_offset_m", [0.19, -0.19], "marker centre from the gate centre, [+right, +up] "
        "as seen approaching", range=(-5.0, 5.0), length=2),
    ParamSpec("selection", "nearest", "which gate gate_pose reports: nearest (the paper) or "
              "expected_id", choices=SELECTIONS),
    ParamSpec("expected_id", -1, "marker id of the gate to report when selection = "
              "expected_id (-1: none)", range=MARKER_ID),
    ParamSpec("lookahead_id", -1, "reported instead while expected_id is out of view (-1: "
              "none); the runner sets the next gate during a pass", range=MARKER_ID),
    _ro("track", "", "optional track file (a params/tracks name or a path): per-id marker "
        "geometry and the dictionary; other ids are ignored"),
    _ro("camera_file", "", "fallback intrinsics when camera_info is missing or all zero (a "
        "params/camera name or a path; empty = params/camera/tello_960x720.yaml)"),
    _ro("tracking", True, "search windows around the predicted markers; the full frame only "
        "when lost"),
    _ro("search_scale", 0.5, "resolution of the lost-mode full-frame search; hits are "
        "re-detected at full size", range=(0.1, 1.0)),
    _ro("search_subsample", True, "downscale the search by taking every other green pixel "
        "instead of an area resize"),
    _ro("search_min_side_px", 480, "decimate the search only while the searched image keeps "
        "this long side; smaller frames (photos) are searched at full resolution",
        range=(0, 100000)),
    _ro("rescan_period", 30, "frames between full-frame searches while tracking (finds new "
        "gates)", range=(1, 10000)),
    _ro("roi_margin", 0.5, "tracking window: marker sides added on each side of the "
        "prediction", range=(0.1, 10.0)),
    _ro("roi_search_px", 32.0, "tracked markers larger than twice this are searched on every "
        "n-th pixel (0: never)", range=(0.0, 1000.0)),
    _ro("thresh_win", 5, "adaptive threshold window, px of the searched image",
        range=(3, 99)),
    _ro("edge_refine", True, "corners from lines fitted to the marker's outer edges"),
    _ro("upright_prior", True, "head-on IPPE ambiguity: weigh the two solutions by how upright "
        "the gate stands"),
    _ro("frame_cue", False, "the gate's coloured opening as a second cue: its pose where the "
        "marker is out of view or close (< frame_cue_near_m). Off by default on tracks with "
        "markers until the race matrix is measured with it; always on for a track without "
        "markers"),
    _ro("frame_cue_near_m", 1.0, "run the frame cue also while the marker's gate is nearer "
        "than this (the marker leaves the view ~0.7 m out)", range=(0.0, 10.0)),
    _ro("frame_colour", "orange", "the frames' paint without a track (a colour name or "
        "#rrggbb); `track` gives each gate's"),
    _ro("frame_hue_tolerance_deg", 14.0, "frame cue: hue either side of the paint's",
        range=(1.0, 60.0)),
    _ro("frame_min_saturation", 170, "frame cue: least saturation of the paint (of 255; the "
        "room's browns under warm light reach ~130)", range=(0, 255)),
    _ro("frame_min_value", 45, "frame cue: least value (brightness, of 255) of the paint",
        range=(0, 255)),
    _ro("frame_depth_m", 0.02, "the bars' depth: the opening's outline is their back edge",
        range=(0.0, 0.5)),
    _ro("frame_match_m", 0.3, "an opening continues a gate seen within this of it (grows by "
        "half per metre of distance)", range=(0.01, 5.0)),
    _ro("frame_keep_frames", 15, "frames a gate's last pose is kept to match openings to it",
        range=(0, 1000)),
    _ro("frame_continue_frames", 8, "close range, one side of the opening in view: frames in "
        "a row its pose may come from that side with depth, height and rotation carried on at "
        "constant velocity (source predicted; 0: off)", range=(0, 100)),
    _ro("frame_max_speed_mps", 1.0, "a track without markers: a gate seen before is taken "
        "for a new opening only when the drone could have come that near or far since, at this "
        "speed (1.0: full stick)", range=(0.05, 10.0)),
    _ro("stats_period_s", 10.0, "log the detect_ms median this often", range=(0.1, 3600.0)),
)
