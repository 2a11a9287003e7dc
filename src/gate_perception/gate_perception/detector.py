"""Gate detection: ArUco markers -> pose of each gate's opening in the camera optical frame.

Pure (no rclpy). The pipeline of the paper (detect every full frame with OpenCV defaults, pose
per marker) lives in baseline.py for the benchmark; this one is the fast and accurate version:

- tracking: while markers are known, each is first refined straight from its predicted corners
  (last corners moved by their last image velocity) by the edge fit below, and kept when every
  side shows its edge and the refined quad still reads as that id (bits.py); that skips the
  search. Otherwise search a window around the prediction (grown by `roi_margin` marker sides)
  at full resolution, converting only that window to gray; fall back to a full-frame search in
  the same frame when a tracked marker is missed there too, and rescan the full frame every
  `rescan_period` frames to pick up gates coming into view;
- lost mode: the full-frame search runs on the green channel subsampled by `search_scale`
  (x0.5) with one tuned adaptive-threshold window (frames too small for that, e.g. 640x480
  photographs, at full resolution with a wider one); every hit is detected again in a
  full-resolution window, and every rejected quad that shows contrast inside (a far marker
  whose bits are too few pixels at half resolution, one cut by a shadow) is re-read there with
  threshold windows that follow its module size. When there are many of them (a board, a
  cluttered photo), or a found marker touches something dark at a corner (markers touching at
  their corners merge into one blob under one window and leave no quad behind), one
  full-resolution search of the region around them all with several windows replaces the
  windows. So decimation costs no recall, and the search gets past a failing window;
- corners: lines fitted to the marker's four outer edges at full resolution (refine.py), with
  cornerSubPix as the fallback; this removes the ~1 % depth bias of corner-based refinement.
  Big markers (searched on every n-th pixel, corners off by up to n px) are first pulled in by
  a fit reaching 0.4 module, so their corners stay within ~0.1 px too;
- pose: solvePnPGeneric(SOLVEPNP_IPPE_SQUARE) with the calibration's K and D. Of the two planar
  solutions the clearly better one wins; when both explain the corners within noise (a gate
  seen head-on) they are blended by likelihood times an upright prior (gates stand upright and
  the Tello flies within ~10 deg of level), instead of letting noise pick a tilt;
- gate centre = marker position + R_marker @ (-offset_right, -offset_up, 0); the gate frame is
  the marker frame (x right, y up, z out of the approach face), see the conventions;
- the frame cue (frame_cue.py): the pose of the gate's coloured opening. It runs only when it
  can help: no marker gave the gate asked for, the marker is within `frame_cue_near_m` (it
  leaves the view ~0.7 m out), or the track has no markers. An opening around a marker's gate
  centre confirms it ("fused": the marker's id and pose, the more accurate where both are
  seen); an opening alone takes the id of the gate it continues (its last pose within
  `frame_match_m`), else the expected gate's (or, while that is seen elsewhere, the
  lookahead's): "frame". On a track without markers the ids follow the flight order along
  the range: an opening beyond a gate with an id is a later gate, never the one still expected.

OpenCV >= 4.7 and 5.x: `markers_from_aruco` accepts ids as None (4.x, nothing found), an empty
array (5.x), (N, 1) (4.x) or (N,) (5.x).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
import math
import time
from typing import Mapping, Sequence

import cv2
import numpy as np

from tello_common import cv_compat
from tello_common.frames import matrix_to_quaternion, quaternion_to_matrix
from tello_common.params import ConfigError

from .bits import marker_bits_match
from .frame_cue import find_openings, FrameCueConfig, FrameGeometry, paint_mask, track_opening
from .image import GrayView
from .refine import edge_reach_px, refine_corners_by_edges

SELECTIONS = ("nearest", "expected_id")
CORNER_SIGMA_PX = 0.04  # corner noise assumed when weighing the two IPPE solutions
UPRIGHT_SIGMA_DEG = 10.0  # spread of the gate's tilt relative to the camera (upright prior)
#: a big marker's first edge fit looks this many modules either side of its coarse corners:
#: within the black border inside and the quiet zone outside
WIDE_REACH_MODULES = 0.4
#: modules up to this size (px) are read with a 3 px threshold window when the usual fails
SMALL_MODULE_PX = 4.0
#: how far out of a found marker's corners (and sides' middles: the white it should be) the
#: detector looks for a dark neighbour, in modules
TOUCH_PROBE_MODULES = 0.7
#: grey levels between the darkest and brightest pixel in the middle of a rejected quad for it
#: to be read again: a marker shows white bits there, a chessboard square or a shadow does not
UNREAD_MIN_CONTRAST = 40
#: where a gate detection comes from
SOURCES = ("marker", "frame", "fused")


@dataclass(frozen=True)
class GateGeometry:
    """What the detector needs of a gate: the marker's size and where it sits on the gate."""

    marker_size_m: float = 0.08  # black border to black border
    #: marker centre from gate centre, (+right, +up)
    marker_offset_m: tuple[float, float] = (0.19, -0.19)

    def validate(self, where: str = "geometry") -> None:
        if not (math.isfinite(self.marker_size_m) and self.marker_size_m > 0):
            raise ConfigError(
                f"{where}.marker_size_m must be a positive number, got {self.marker_size_m!r}"
            )
        if len(self.marker_offset_m) != 2 or not all(
            math.isfinite(v) for v in self.marker_offset_m
        ):
            raise ConfigError(
                f"{where}.marker_offset_m must be two finite numbers, got {self.marker_offset_m!r}"
            )

    def object_points(self) -> np.ndarray:
        """Marker corners in the marker frame, in ArUco's corner order (TL, TR, BR, BL)."""
        return self._object_points.copy()

    @cached_property
    def _object_points(self) -> np.ndarray:  # per detection otherwise: cached, never handed out
        h = self.marker_size_m / 2.0
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def centre_in_marker_frame(self) -> np.ndarray:
        return np.array([-self.marker_offset_m[0], -self.marker_offset_m[1], 0.0])


@dataclass(frozen=True)
class DetectorConfig:
    dictionary: str = "DICT_4X4_50"
    geometry: GateGeometry = GateGeometry()
    #: per-id geometry (from a track file); ids not listed use `geometry`, or are ignored when
    #: `only_known_ids` (then a stray marker in the room is not taken for a gate)
    geometry_by_id: Mapping[int, GateGeometry] = field(default_factory=dict)
    only_known_ids: bool = False
    selection: str = "nearest"  # "nearest" (the paper) or "expected_id"
    expected_id: int = -1
    lookahead_id: int = -1  # expected_id mode: reported when expected_id is not in view (-1: none)
    # --- speed levers (see the module docstring; the benchmark measures each) ---
    tracking: bool = True
    #: tracked markers refined from the prediction and identified by their bits, no search
    direct_tracking: bool = True
    direct_min_edge_fraction: float = 0.75  # of a side's samples that must see the edge
    roi_margin: float = 0.5  # marker sides added on each side of the predicted marker
    roi_min_px: int = 48
    #: markers larger than 2x this are searched on every n-th pixel (0: never)
    roi_search_px: float = 32.0
    rescan_period: int = 30  # frames between full-frame searches while tracking
    search_scale: float = 0.5  # lost-mode full-frame search resolution factor
    search_subsample: bool = True  # downscale by taking pixels (green channel), not by area resize
    thresh_win_min: int = 5  # adaptive threshold window(s), in pixels of the searched image
    thresh_win_max: int = 5
    thresh_win_step: int = 10
    min_marker_px: float = 8.0  # smallest marker side searched, in pixels of the searched image
    #: the decimated search runs only when the searched image keeps this many px along its
    #: long side (960x720 frames: 480); smaller frames are searched at full resolution, where
    #: their markers still have the pixels per module to be read
    search_min_side_px: int = 480
    #: the threshold window (px) of a frame too small to decimate: the decimated search's
    #: 5 px window spans 10 full-resolution px, and a 5 px one misses markers of big modules
    #: in dim light
    small_frame_thresh_win: int = 7
    #: rejected quads up to this side (full-res px) that show contrast inside are read again
    #: at full resolution with other threshold windows (blur and small modules make ArUco
    #: misread them at half size; a window too small or too large for the modules loses them)
    small_marker_px: float = 400.0
    max_verify: int = 4  # re-reads one window each, at most; more: a region search
    recheck_win_min: int = 3  # threshold windows (full-res px) of that region search
    recheck_win_max: int = 13
    recheck_win_step: int = 10
    corner_subpix: bool = True  # full-resolution cornerSubPix of every corner
    edge_refine: bool = True  # then corners from lines fitted to the 4 outer edges (refine.py)
    upright_prior: bool = True  # IPPE ambiguity: prefer the upright gate when both fit
    #: overrides of any cv2.aruco.DetectorParameters attribute, applied to every search
    aruco_parameters: Mapping[str, float] = field(default_factory=dict)
    # --- the frame cue (frame_cue.py) ---
    markers: bool = True  # search ArUco markers (False: a track without markers)
    #: the gate's coloured opening as a second cue. Off by default on tracks with markers: the
    #: published race matrix was measured without it (on for a track without markers)
    frame_cue: bool = False
    #: the frame cue runs when the marker's gate is nearer than this (or not seen at all)
    frame_cue_near_m: float = 1.0
    frame_geometry: FrameGeometry = FrameGeometry()
    #: per-id frame (from a track file); ids not listed use `frame_geometry`
    frame_geometry_by_id: Mapping[int, FrameGeometry] = field(default_factory=dict)
    frame: FrameCueConfig = FrameCueConfig()
    #: the bars' depth: the edge of the opening seen from the approach side is the back edge
    frame_depth_m: float = 0.02
    #: an opening continues a gate whose last pose (this recent) is within frame_match_m
    frame_keep_frames: int = 15
    frame_match_m: float = 0.3
    #: close range with one side of the opening in view: frames in a row its pose may come from
    #: that side with the depth and height predicted (source "predicted"); 0 = off
    frame_continue_frames: int = 8
    #: a track without markers: a gate seen before is taken for a new opening only when the
    #: drone could have come that near or far since, at this speed (1.0: full stick) and 30
    #: frames a second (frames dropped make the time shorter: the test is stricter, not looser)
    frame_max_speed_mps: float = 1.0

    def validate(self) -> None:
        if (
            not isinstance(self.dictionary, str)
            or getattr(cv2.aruco, self.dictionary, None) is None
            or not self.dictionary.startswith("DICT_")
        ):
            raise ConfigError(
                f"dictionary {self.dictionary!r} is not a cv2.aruco dictionary (e.g. DICT_4X4_50)"
            )
        self.geometry.validate("geometry")
        for marker_id, geo in self.geometry_by_id.items():
            geo.validate(f"geometry_by_id[{marker_id}]")
        if self.selection not in SELECTIONS:
            raise ConfigError(
                f"selection {self.selection!r} is not one of {', '.join(SELECTIONS)}"
            )
        if self.selection == "expected_id" and self.expected_id < 0:
            raise ConfigError("selection 'expected_id' needs expected_id >= 0")
        if not 0.1 <= self.search_scale <= 1.0:
            raise ConfigError(f"search_scale must be in [0.1, 1], got {self.search_scale}")
        if self.search_min_side_px < 0:
            raise ConfigError(
                "search_min_side_px must be >= 0 (0: always decimate), "
                f"got {self.search_min_side_px}"
            )
        if self.roi_search_px < 0:
            raise ConfigError(
                f"roi_search_px must be >= 0 (0: never subsample), got {self.roi_search_px}"
            )
        if self.roi_margin < 0.1:
            raise ConfigError(f"roi_margin must be >= 0.1 marker sides, got {self.roi_margin}")
        if not 0.0 <= self.direct_min_edge_fraction <= 1.0:
            raise ConfigError(
                f"direct_min_edge_fraction must be in [0, 1], got {self.direct_min_edge_fraction}"
            )
        if self.rescan_period < 1:
            raise ConfigError(f"rescan_period must be >= 1 frame, got {self.rescan_period}")
        if (
            self.thresh_win_min < 3
            or self.thresh_win_max < self.thresh_win_min
            or self.thresh_win_step < 1
        ):
            raise ConfigError(
                "adaptive threshold windows need 3 <= thresh_win_min <= thresh_win_max "
                "and thresh_win_step >= 1"
            )
        if self.small_frame_thresh_win < 3 or self.small_frame_thresh_win % 2 == 0:
            raise ConfigError(
                f"small_frame_thresh_win must be odd and >= 3, got {self.small_frame_thresh_win}"
            )
        if (
            self.recheck_win_min < 3
            or self.recheck_win_max < self.recheck_win_min
            or self.recheck_win_step < 1
        ):
            raise ConfigError(
                "recheck threshold windows need 3 <= recheck_win_min <= "
                "recheck_win_max and recheck_win_step >= 1"
            )
        if self.max_verify < 0:
            raise ConfigError(f"max_verify must be >= 0, got {self.max_verify}")
        if self.min_marker_px < 4:
            raise ConfigError(f"min_marker_px must be >= 4, got {self.min_marker_px}")
        self.frame_geometry.validate("frame_geometry")
        for gate_id, frame in self.frame_geometry_by_id.items():
            frame.validate(f"frame_geometry_by_id[{gate_id}]")
        self.frame.validate()
        if not self.markers and not self.frame_cue:
            raise ConfigError("with markers off (a track without markers) frame_cue must be on")
        if not (math.isfinite(self.frame_cue_near_m) and self.frame_cue_near_m >= 0):
            raise ConfigError(f"frame_cue_near_m must be >= 0, got {self.frame_cue_near_m}")
        if not 0 <= self.frame_depth_m < 1.0:
            raise ConfigError(f"frame_depth_m must be in [0, 1) m, got {self.frame_depth_m}")
        if self.frame_keep_frames < 0 or not self.frame_match_m > 0:
            raise ConfigError("frame_keep_frames must be >= 0 and frame_match_m > 0")
        if not 0 <= self.frame_continue_frames <= 100:
            raise ConfigError(
                f"frame_continue_frames must be in [0, 100], got {self.frame_continue_frames}"
            )
        if not (math.isfinite(self.frame_max_speed_mps) and self.frame_max_speed_mps > 0):
            raise ConfigError(
                f"frame_max_speed_mps must be positive, got {self.frame_max_speed_mps!r}"
            )
        probe = cv_compat.detector_parameters()
        for name in self.aruco_parameters:
            if not hasattr(probe, name):
                raise ConfigError(
                    f"aruco_parameters: {name!r} is not a cv2.aruco.DetectorParameters field"
                )

    def frame_for(self, gate_id: int) -> FrameGeometry:
        """Return the frame of gate `gate_id` (the default frame for ids not listed)."""
        return self.frame_geometry_by_id.get(gate_id, self.frame_geometry)

    def geometry_for(self, marker_id: int) -> GateGeometry | None:
        geo = self.geometry_by_id.get(marker_id)
        if geo is None and not self.only_known_ids:
            return self.geometry
        return geo


#: the one-side fit's priors (frame_cue.track_opening): the rotation, the depth (along the
#: gate's normal) held at the prediction; across (right, up) free to follow the side
ONE_SIDE_PRIOR_ROTATION_RAD = 0.003
ONE_SIDE_PRIOR_TRANSLATION_M = (0.05, 0.05, 0.003)
#: the most the gate may move in the camera between two frames for the velocity to be believed
#: (3 m/s at 30 fps)
ONE_SIDE_MAX_STEP_M = 0.1


@dataclass(frozen=True)
class GateDetection:
    marker_id: int
    corners_px: np.ndarray  # (4, 2) full-resolution marker corners, TL TR BR BL
    position_m: np.ndarray  # (3,) gate centre, optical frame
    rotation: np.ndarray  # (3, 3) gate frame -> optical frame
    marker_position_m: np.ndarray  # (3,) marker centre, optical frame
    reprojection_error_px: float
    #: "marker", "frame" (the opening alone; corners_px are the opening's inner corners),
    #: "fused" (the opening around a marker: its pose, the marker's id and corners) or
    #: "predicted" (close range, one side of the opening in view: where the gate is across that
    #: side is measured, its depth, height and rotation carried on from the last poses at
    #: constant velocity; for at most frame_continue_frames frames in a row)
    source: str = "marker"

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.position_m))

    def quaternion_xyzw(self) -> np.ndarray:
        return matrix_to_quaternion(self.rotation)


@dataclass(frozen=True)
class DetectionResult:
    gates: tuple[GateDetection, ...]  # every gate seen, nearest first
    chosen: GateDetection | None  # by the selection mode; None when no (matching) gate
    detect_ms: float  # wall time of detect(), conversion to gray included
    #: "roi" (tracked windows only), "full" (a full-frame search ran) or "none" (no marker
    #: search: a track without markers)
    mode: str
    frame_cue: bool = False  # the frame cue ran on this image


def markers_from_aruco(
    corners: Sequence[np.ndarray] | None, ids: np.ndarray | None
) -> list[tuple[int, np.ndarray]]:
    """Return (id, (4, 2) float corners) per marker from detectMarkers' output.

    Any OpenCV version: ids None (4.x, nothing found), empty (5.x), shape (N, 1) (4.x) or (N,)
    (5.x).
    """
    if ids is None or corners is None:
        return []
    flat = np.asarray(ids).reshape(-1)
    if flat.size == 0:
        return []
    if len(corners) != flat.size:
        raise ValueError(f"detectMarkers returned {len(corners)} corner sets for {flat.size} ids")
    return [(int(i), np.asarray(c, dtype=np.float64).reshape(4, 2)) for i, c in zip(flat, corners)]


def aruco_dictionary(name: str):
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def solve_marker_pose(
    corners_px: np.ndarray,
    geometry: GateGeometry,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    upright_prior: bool = True,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(R marker->optical, t marker centre, reprojection error px) or None when PnP fails."""
    obj = geometry._object_points
    img = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
    try:
        n, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            obj, img, camera_matrix, distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
    except cv2.error:
        return None
    if not n:
        return None
    errors = np.asarray(errors, dtype=float).reshape(-1)
    candidates = []
    for rvec, tvec, err in zip(rvecs, tvecs, errors):
        t = np.asarray(tvec, dtype=float).reshape(3)
        if not (t[2] > 0 and math.isfinite(t[0] + t[1] + t[2])):
            continue
        if not (math.isfinite(float(err)) and np.all(np.isfinite(rvec))):
            continue  # IPPE's second solution comes back NaN for some exactly square quads
        r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float))
        candidates.append((float(err), r, t))
    if not candidates:
        return None
    candidates.sort(key=lambda c: c[0])
    if len(candidates) == 1:
        return candidates[0][1], candidates[0][2], candidates[0][0]
    # IPPE's two planar solutions mirror each other about the line of sight. Seen obliquely
    # one fits clearly better; seen head-on both fit within the corner noise and picking
    # either makes a tilt of several degrees out of noise. So blend them by their likelihood
    # (corner noise ~CORNER_SIGMA_PX over 8 residuals), times, with the upright prior, a
    # Gaussian prior on the gate's up axis versus the camera's up (gates stand upright, the
    # Tello flies within ~UPRIGHT_SIGMA_DEG of level).
    (e1, r1, t1), (e2, r2, t2) = candidates[:2]
    log_w = [-(8 * e * e) / (2 * CORNER_SIGMA_PX**2) for e in (e1, e2)]
    if upright_prior:
        for k, r in enumerate((r1, r2)):
            tilt = math.acos(min(1.0, max(-1.0, -float(r[1, 1]))))
            log_w[k] -= tilt * tilt / (2 * math.radians(UPRIGHT_SIGMA_DEG) ** 2)
    top = max(log_w)
    w = [math.exp(v - top) for v in log_w]
    w = [v / (w[0] + w[1]) for v in w]
    if min(w) < 1e-4:  # one solution clearly wins: no blending
        return (r1, t1, e1) if w[0] > w[1] else (r2, t2, e2)
    q1, q2 = matrix_to_quaternion(r1), matrix_to_quaternion(r2)
    if q1 @ q2 < 0:
        q2 = -q2
    q = w[0] * q1 + w[1] * q2
    r = quaternion_to_matrix(*(q / np.linalg.norm(q)))
    t = w[0] * t1 + w[1] * t2
    return r, t, float(w[0] * e1 + w[1] * e2)


def gate_from_marker(
    marker_id: int,
    corners_px: np.ndarray,
    geometry: GateGeometry,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    upright_prior: bool = True,
) -> GateDetection | None:
    pose = solve_marker_pose(corners_px, geometry, camera_matrix, distortion, upright_prior)
    if pose is None:
        return None
    r, t, err = pose
    centre = t + r @ geometry.centre_in_marker_frame()
    return GateDetection(
        marker_id=marker_id,
        corners_px=np.asarray(corners_px, dtype=np.float64).reshape(4, 2),
        position_m=centre,
        rotation=r,
        marker_position_m=t,
        reprojection_error_px=err,
    )


def select_gate(
    gates: Sequence[GateDetection], selection: str, expected_id: int, lookahead_id: int = -1
) -> GateDetection | None:
    """Choose the gate the selection mode asks for, or None.

    `nearest`: the gate centre closest to the camera (what the paper meant to do: its code
    let the last marker win). `expected_id`: the nearest gate carrying that id; when none does,
    the nearest carrying `lookahead_id` (>= 0: the next gate, set while the expected one is
    being passed), else none.
    """
    if selection == "nearest":
        pool = list(gates)
    else:
        pool = [g for g in gates if g.marker_id == expected_id]
        if not pool and lookahead_id >= 0:
            pool = [g for g in gates if g.marker_id == lookahead_id]
    return min(pool, key=lambda g: g.distance_m) if pool else None


@dataclass
class _Track:
    marker_id: int
    corners: np.ndarray  # (4, 2) last full-resolution corners
    velocity: np.ndarray  # (4, 2) px per frame of each corner


def _near(corners: np.ndarray, markers: Sequence[tuple[int, np.ndarray]], px: float = 4.0) -> bool:
    """Tell whether a marker of `markers` is centred within `px` of the quad `corners`."""
    centre = corners.mean(axis=0)
    return any(float(np.linalg.norm(c.mean(axis=0) - centre)) < px for _, c in markers)


def _unit(v: np.ndarray) -> np.ndarray:
    """Scale each row of `v` to length 1."""
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)


def _odd(n: float) -> int:
    k = max(3, int(round(n)))
    return k if k % 2 else k + 1


class GateDetector:
    """Stateful (tracking) detector. Not thread-safe: one per image stream."""

    def __init__(
        self, config: DetectorConfig, camera_matrix: np.ndarray, distortion: np.ndarray
    ) -> None:
        config.validate()
        self.config = config
        self.set_intrinsics(camera_matrix, distortion)
        self._dictionary = aruco_dictionary(config.dictionary)
        # modules across a marker, black border included (6 for 4x4, 7 for 5x5 / ARUCO_ORIGINAL)
        self._modules = int(self._dictionary.markerSize) + 2
        # threshold window -> (full-frame detector, its perimeter rate)
        self._full_by_window: dict[int, tuple[object, float]] = {}
        self._bits: dict[int, np.ndarray] = {}  # id -> its inner bits (1 = white), on demand
        self._roi_detectors: dict[int, object] = {}
        self._region = cv_compat.aruco_detector(self._dictionary, self._base_parameters())
        self._tracks: list[_Track] = []
        self._frames_since_full = 0
        self._shape: tuple[int, int] | None = None
        self._frame_no = 0
        self._nearer_unseen = False  # the frame cue's: see _with_frames
        #: gate id -> (its last centre in the optical frame, frame number, rotation): the frame
        #: cue's ids, and where the close-range fit starts
        self._last_seen: dict[int, tuple[np.ndarray, int, np.ndarray]] = {}
        #: gate id -> (the centre before the last, its frame number): the velocity of the
        #: one-side continuation
        self._before_last: dict[int, tuple[np.ndarray, int]] = {}
        self._continued = 0  # "predicted" poses in a row

    # --- configuration ---------------------------------------------------------------------
    def set_intrinsics(self, camera_matrix: np.ndarray, distortion: np.ndarray) -> None:
        k = np.asarray(camera_matrix, dtype=np.float64).reshape(3, 3)
        if not (np.all(np.isfinite(k)) and k[0, 0] > 0 and k[1, 1] > 0):
            raise ConfigError(f"camera matrix has no positive focal length: {k.tolist()}")
        self.camera_matrix = k
        self.distortion = np.asarray(distortion, dtype=np.float64).reshape(-1)

    def set_selection(self, selection: str, expected_id: int, lookahead_id: int = -1) -> None:
        cfg = replace(
            self.config, selection=selection, expected_id=expected_id, lookahead_id=lookahead_id
        )
        cfg.validate()
        self.config = cfg

    def _base_parameters(self):
        p = cv_compat.detector_parameters()
        # corners are refined by our own full-resolution cornerSubPix (same in every mode)
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
        p.adaptiveThreshWinSizeMin = self.config.thresh_win_min
        p.adaptiveThreshWinSizeMax = self.config.thresh_win_max
        p.adaptiveThreshWinSizeStep = self.config.thresh_win_step
        for name, value in self.config.aruco_parameters.items():
            setattr(p, name, type(getattr(p, name))(value))
        return p

    def _full_detector(self, searched_shape: tuple[int, int], window_px: int):
        """Return the full-frame detector for this threshold window.

        Its smallest marker is set for the searched image's size (one detector per window: no
        parameter copy per frame).
        """
        rate = 4.0 * self.config.min_marker_px / max(searched_shape)
        entry = self._full_by_window.get(window_px)
        if entry is None or abs(entry[1] - rate) > 1e-9:
            p = self._base_parameters()
            p.adaptiveThreshWinSizeMin = p.adaptiveThreshWinSizeMax = window_px
            if window_px == self.config.thresh_win_min:
                p.adaptiveThreshWinSizeMax = self.config.thresh_win_max
            if "minMarkerPerimeterRate" not in self.config.aruco_parameters:
                p.minMarkerPerimeterRate = rate
            if entry is None:
                entry = (cv_compat.aruco_detector(self._dictionary, p), rate)
            else:
                entry[0].setDetectorParameters(p)
                entry = (entry[0], rate)
            self._full_by_window[window_px] = entry
        return entry[0]

    def reset(self) -> None:
        """Forget the tracks (e.g. after a gap in the stream): the next frame is as the first."""
        self._tracks = []
        self._frames_since_full = 0
        self._last_seen = {}
        self._before_last = {}
        self._continued = 0
        self._nearer_unseen = False

    # --- detection -------------------------------------------------------------------------
    def detect(self, image: np.ndarray) -> DetectionResult:
        start = time.perf_counter()
        gray = GrayView(image)
        if self._shape != gray.shape:
            self.reset()
            self._shape = gray.shape
        markers: list[tuple[int, np.ndarray]] | None = None
        mode = "full"
        cfg = self.config
        self._frame_no += 1
        if not cfg.markers:
            markers, mode = [], "none"
        elif (cfg.tracking and self._tracks and self._frames_since_full < cfg.rescan_period
                and not self._wanted_untracked()):
            markers = self._search_tracks(gray)
            mode = "roi"
        if markers is None:
            markers = self._search_full(gray)
            mode = "full"
            self._frames_since_full = 0
        elif cfg.markers:
            self._frames_since_full += 1
        gates = []
        for marker_id, corners in markers:
            geo = cfg.geometry_for(marker_id)
            if geo is None:
                continue
            g = gate_from_marker(
                marker_id, corners, geo, self.camera_matrix, self.distortion, cfg.upright_prior
            )
            if g is not None:
                gates.append(g)
        gates.sort(key=lambda g: g.distance_m)
        self._update_tracks(markers)
        chosen = select_gate(gates, cfg.selection, cfg.expected_id, cfg.lookahead_id)
        frame_ran = False
        if cfg.frame_cue and image.ndim == 3 and (
            chosen is None or chosen.distance_m < cfg.frame_cue_near_m
        ):
            gates = self._with_frames(image, gates)
            chosen = select_gate(gates, cfg.selection, cfg.expected_id, cfg.lookahead_id)
            frame_ran = True
        for g in gates:
            if g.marker_id in self._last_seen:
                last = self._last_seen[g.marker_id]
                self._before_last[g.marker_id] = (last[0], last[1])
            self._last_seen[g.marker_id] = (g.position_m, self._frame_no, g.rotation)
        if not any(g.source == "predicted" for g in gates):
            self._continued = 0
        return DetectionResult(
            gates=tuple(gates),
            chosen=chosen,
            detect_ms=(time.perf_counter() - start) * 1e3,
            mode=mode,
            frame_cue=frame_ran,
        )

    # --- the frame cue ------------------------------------------------------------------------
    def _with_frames(
        self, image: np.ndarray, gates: list[GateDetection]
    ) -> list[GateDetection]:
        """Return `gates` with the openings found: fused into a marker's gate, or added.

        Nearest first, as `gates`.
        """
        cfg = self.config
        frames: list[GateDetection] = []
        paint_px, explained_px = 0.0, 0.0
        colours = {cfg.frame_for(i).colour_bgr: cfg.frame_for(i) for i in self._frame_ids()}
        for colour, frame in colours.items():
            mask = paint_mask(image, colour, cfg.frame)
            self._fill_plates(mask, gates)
            for opening in find_openings(
                image, colour, cfg.frame, self.camera_matrix, self.distortion, mask
            ):
                g = self._gate_from_opening(opening.corners_px, frame)
                if g is not None:
                    frames.append(g)
                    ratio = frame.outer_size_m / frame.opening_m
                    explained_px += (ratio * ratio - 1.0) * opening.side_px**2
            paint_px += cv2.countNonZero(mask) / cfg.frame.scale**2
            near = self._close_range(image.shape[:2], mask, colour, gates + frames)
            if near is not None:
                gates = gates + [near]
        if not frames:
            return gates
        # much more paint than the openings found account for: a nearer gate, not whole in
        # view, and the openings found are gates beyond it (not the expected one)
        area = image.shape[0] * image.shape[1]
        self._nearer_unseen = paint_px > 2.0 * explained_px + 0.02 * area
        frames.sort(key=lambda g: g.distance_m)
        out = list(gates)
        if self._in_flight_order():
            for f, gate_id in zip(frames, self._ids_in_order(frames, out)):
                if gate_id is not None:
                    out.append(replace(f, marker_id=gate_id))
            out.sort(key=lambda g: g.distance_m)
            return out
        taken: set[int] = set()
        for f in frames:
            # an opening around a marker's gate centre is that gate: its pose, the marker's id
            k = next(
                (
                    k for k, g in enumerate(out)
                    if g.source == "marker" and k not in taken
                    and float(np.linalg.norm(g.position_m - f.position_m)) < self._match_m(g)
                ),
                None,
            )
            if k is not None:
                # the marker's pose stays: where both are seen (>= 0.5 m) it is the more
                # accurate (bench_frame_cue.py: <= 1 mm against the opening's <= 8 mm at
                # 0.7-1 m); the opening confirms it, and carries on when the marker leaves
                taken.add(k)
                out[k] = replace(out[k], source="fused")
                continue
            gate_id = self._frame_id(f, {g.marker_id for g in out})
            if gate_id is not None:
                out.append(GateDetection(
                    gate_id, f.corners_px, f.position_m, f.rotation, f.marker_position_m,
                    f.reprojection_error_px, "frame",
                ))
        out.sort(key=lambda g: g.distance_m)
        return out

    def _fill_plates(self, mask: np.ndarray, gates: list[GateDetection]) -> None:
        """Paint the markers' white plates into the mask.

        A plate covers the frame's corner from the opening to beyond the bars, so the frame
        around it is no closed ring (no hole) until it is filled in.
        """
        # the quiet zone (a module each side), and a module and a half for its blended edge
        grow = (self._modules + 5.0) / self._modules
        scale = self.config.frame.scale
        for g in gates:
            if g.source != "marker" or len(g.corners_px) != 4:
                continue
            centre = g.corners_px.mean(axis=0)
            plate = (centre + (g.corners_px - centre) * grow + 0.5) * scale - 0.5
            cv2.fillConvexPoly(mask, np.round(plate).astype(np.int32), 255)

    def _close_range(
        self,
        shape: tuple[int, int],
        mask: np.ndarray,
        colour: tuple[int, int, int],
        found: list[GateDetection],
    ) -> GateDetection | None:
        """Return the gate asked for from the sides of its opening in view, or None.

        When it was seen in the last frame, is not found whole now, and is close (its opening
        was over half the image's height): the opening no longer fits in the view, and its
        sides in view continue the last pose (frame_cue.track_opening).
        """
        cfg = self.config
        wanted = cfg.expected_id if cfg.selection == "expected_id" else None
        if wanted is None:
            recent = [i for i, (_, n, _) in self._last_seen.items() if n == self._frame_no - 1]
            if not recent:
                return None
            wanted = min(recent, key=lambda i: float(np.linalg.norm(self._last_seen[i][0])))
        last = self._last_seen.get(wanted)
        frame = cfg.frame_for(wanted)
        if last is None or last[1] != self._frame_no - 1 or frame.colour_bgr != colour:
            return None
        position, _, rotation = last
        if any(
            float(np.linalg.norm(g.position_m - position)) < self._match_m(g) for g in found
        ):
            return None  # seen whole (or by its marker) this frame
        side_px = frame.opening_m * float(self.camera_matrix[1, 1]) / max(position[2], 1e-3)
        if side_px < 0.5 * shape[0]:
            return None  # not close: a gate lost at range is not guessed at
        back = position - rotation @ np.array([0.0, 0.0, cfg.frame_depth_m])
        fit = track_opening(
            mask, cfg.frame, frame.opening_m / 2.0, frame.outer_size_m / 2.0,
            cfg.frame_depth_m, rotation, back,
            self.camera_matrix, self.distortion, shape,
        )
        source = "frame"
        if fit is None:
            fit = self._one_side(shape, mask, wanted, frame)
            source = "predicted"
        if fit is None:
            return None
        r, t, rms, _ = fit
        if rms > 3.0:
            return None  # the sides did not fit: better no pose than a wrong one
        if source == "predicted":
            self._continued += 1
        centre = t + r @ np.array([0.0, 0.0, cfg.frame_depth_m])
        h = frame.opening_m / 2.0
        inner = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
        corners, _ = cv2.projectPoints(
            inner, cv2.Rodrigues(r)[0], t, self.camera_matrix, self.distortion
        )
        return GateDetection(wanted, corners.reshape(4, 2), centre, r, centre, rms, source)

    def _one_side(
        self, shape: tuple[int, int], mask: np.ndarray, wanted: int, frame: FrameGeometry
    ) -> tuple[np.ndarray, np.ndarray, float, int] | None:
        """Return the close-range fit to the one side of the opening in view, or None.

        Closer than ~0.45 m (5 cm off the centre line) only one bar's inner edge is in view: it
        says where the gate is across it, not how far or at which height. Those, and the
        rotation, are predicted at constant velocity from the last two poses (a frame or two
        apart) and held; at most `frame_continue_frames` frames in a row, so a continuation
        gone wrong (the drone turning, a gate beyond taken for this one) ends soon.
        """
        cfg = self.config
        if self._continued >= cfg.frame_continue_frames or wanted not in self._before_last:
            return None
        position, n_last, rotation = self._last_seen[wanted]
        before, n_before = self._before_last[wanted]
        if not 0 < n_last - n_before <= 2:
            return None  # no recent velocity to carry on with
        step = (position - before) / (n_last - n_before)
        if float(np.linalg.norm(step)) > ONE_SIDE_MAX_STEP_M:
            return None  # faster than a Tello flies: the last poses disagree, not the drone
        predicted = position + step
        if predicted[2] < 0.1:
            return None  # at the gate (or past it): nothing left to continue
        back = predicted - rotation @ np.array([0.0, 0.0, cfg.frame_depth_m])
        return track_opening(
            mask, cfg.frame, frame.opening_m / 2.0, frame.outer_size_m / 2.0,
            cfg.frame_depth_m, rotation, back, self.camera_matrix, self.distortion, shape,
            prior_rotation_rad=ONE_SIDE_PRIOR_ROTATION_RAD,
            prior_translation_m=ONE_SIDE_PRIOR_TRANSLATION_M, min_sides=1,
        )

    def _frame_ids(self) -> list[int]:
        """Return the gate ids whose frames are looked for (-1: the default frame)."""
        return list(self.config.frame_geometry_by_id) or [-1]

    def _match_m(self, g: GateDetection) -> float:
        """How far an opening's centre may lie from a gate's to be that gate, m."""
        return self.config.frame_match_m * (1.0 + 0.5 * g.distance_m)

    def _frame_id(self, f: GateDetection, used: set[int]) -> int | None:
        """Return the id of the gate an opening without a marker is, or None (not reported).

        The gate it continues (last seen within frame_keep_frames, within frame_match_m; in
        expected_id mode only the expected or lookahead gate); else the expected gate, unless
        that one was seen elsewhere just now (then the opening is the lookahead gate, when one
        is set); with one id for every gate, that id.
        """
        cfg = self.config
        recent = {
            i: p for i, (p, n, _) in self._last_seen.items()
            if self._frame_no - n <= cfg.frame_keep_frames and i not in used
        }
        if cfg.selection == "expected_id":
            # only the gates asked for: a gate passed (the runner moved on) is not continued,
            # or the next one, seen where it was, would keep its id
            recent = {i: p for i, p in recent.items() if i in (cfg.expected_id, cfg.lookahead_id)}
        near = [
            (float(np.linalg.norm(p - f.position_m)), i) for i, p in recent.items()
            if float(np.linalg.norm(p - f.position_m)) < self._match_m(f)
        ]
        if near:
            return min(near)[1]
        if self._nearer_unseen:
            return None
        if cfg.selection == "expected_id":
            if cfg.expected_id not in used and cfg.expected_id not in recent:
                return cfg.expected_id
            if cfg.lookahead_id >= 0 and cfg.lookahead_id not in used:
                return cfg.lookahead_id
            return None
        ids = set(cfg.geometry_by_id) | set(cfg.frame_geometry_by_id)
        if len(ids) == 1:
            return next(iter(ids))
        return None

    def _in_flight_order(self) -> bool:
        """Tell whether the gates' ids are their places in flight order (no markers).

        A track without markers is flown in list order and its ids are the gates' indices:
        in expected_id mode the openings are then told apart by that order (`_ids_in_order`).
        """
        cfg = self.config
        return (cfg.selection == "expected_id" and not cfg.markers
                and bool(cfg.frame_geometry_by_id))

    def _ids_in_order(
        self, openings: list[GateDetection], found: list[GateDetection]
    ) -> list[int | None]:
        """Return the id of each opening (nearest first) on a track without markers, or None.

        `found`: the gates told already this frame (the close-range fit of the expected one).
        The gates are flown in list order and, seen from where the drone flies, each one is
        nearer than those after it: along the range the ids rise. An opening continues the gate
        it is found at (last seen within frame_keep_frames, within frame_match_m; a gate
        already flown, before the expected one, is not continued); a continued id that is no
        longer above the ids nearer to it (an opening came into view between) is told anew.
        An opening not continued is the first gate after the ones nearer to it (the expected
        gate when none is), skipping a gate seen elsewhere just now and one last seen at a range
        the drone could not have left since (`_reachable`). So after the pass of gate k, with
        gate k+1 in view, the opening beyond is k+2, not the gate still expected (k, flown
        through and out of view): it keeps id k+2 when the runner moves on to k+1 late, or
        gate k+1 leaves the view at the side. Beyond a nearer gate not whole in view
        (`_nearer_unseen`) an opening not continued gets no id.
        """
        cfg = self.config
        ids = sorted(self._frame_ids())
        used = {g.marker_id for g in found}
        recent = {
            i: p for i, (p, n, _) in self._last_seen.items()
            if self._frame_no - n <= cfg.frame_keep_frames and i not in used
            and i >= cfg.expected_id
        }
        labels: list[int | None] = []
        for f in openings:
            near = [
                (float(np.linalg.norm(p - f.position_m)), i) for i, p in recent.items()
                if i not in labels and float(np.linalg.norm(p - f.position_m)) < self._match_m(f)
            ]
            labels.append(min(near)[1] if near else None)
        # an id continued this frame is no evidence against a nearer opening being that gate
        # (the farther one was told it while the nearer was not in view): see below
        continued = {i for i in labels if i is not None}
        for k, f in enumerate(openings):
            before = [g.marker_id for g in found if g.distance_m < f.distance_m]
            before += [i for i in labels[:k] if i is not None]
            floor = max([cfg.expected_id] + [i + 1 for i in before])
            if labels[k] is not None:
                if labels[k] < floor:
                    labels[k] = None  # out of order: told anew below
                else:
                    continue
            if self._nearer_unseen:
                continue
            taken = used | {i for i in labels[:k] if i is not None}
            labels[k] = next(
                (
                    i for i in ids
                    if i >= floor and i not in taken
                    and (i in continued or (i not in recent and self._reachable(i, f))
                         or (i in recent and self._seen_beyond(i, f)))
                ),
                None,
            )
            # a farther opening that continued an id this one needs is told anew after it
            for j in range(k + 1, len(openings)):
                if labels[k] is not None and labels[j] is not None and labels[j] <= labels[k]:
                    labels[j] = None
        return labels

    def _reachable(self, gate_id: int, f: GateDetection) -> bool:
        """Tell whether gate `gate_id`, where last seen, could be at opening `f`'s range now.

        Range, not position: a turn moves a gate across the view, a flight only changes its
        range by the distance flown (at most frame_max_speed_mps, 30 frames a second). A gate
        never seen is reachable.
        """
        if gate_id not in self._last_seen:
            return True
        closer_m, reach_m = self._range_since_seen(gate_id, f)
        return abs(closer_m) <= reach_m

    def _seen_beyond(self, gate_id: int, f: GateDetection) -> bool:
        """Tell whether gate `gate_id` was last seen farther than opening `f` could have been.

        Along the range the ids rise, so the farther opening told `gate_id` was a later gate
        (the nearer one hidden then: two gates nearly in line), and `f` takes the id.
        """
        closer_m, reach_m = self._range_since_seen(gate_id, f)
        return closer_m > reach_m

    def _range_since_seen(self, gate_id: int, f: GateDetection) -> tuple[float, float]:
        """Return (how much nearer `f` is than gate `gate_id` last was, the most it could be)."""
        position, frame_no, _ = self._last_seen[gate_id]
        flown_m = self.config.frame_max_speed_mps * (self._frame_no - frame_no) / 30.0
        now_m = float(np.linalg.norm(f.position_m))
        # the openings' ranges are good to ~2 % (bench_frame_cue.py): 5 % and 0.1 m spare
        return float(np.linalg.norm(position)) - now_m, flown_m + 0.1 + 0.05 * now_m

    def _gate_from_opening(
        self, corners_px: np.ndarray, frame: FrameGeometry
    ) -> GateDetection | None:
        """Return the gate whose opening has these inner corners (TL TR BR BL), or None."""
        cfg = self.config
        square = GateGeometry(marker_size_m=frame.opening_m, marker_offset_m=(0.0, 0.0))
        pose = solve_marker_pose(
            corners_px, square, self.camera_matrix, self.distortion, cfg.upright_prior
        )
        if pose is None:
            return None
        r, t, err = pose
        # the opening's outline seen from the approach side is the bars' back edge
        centre = t + r @ np.array([0.0, 0.0, cfg.frame_depth_m])
        return GateDetection(-1, corners_px, centre, r, centre, err, "frame")

    def _wanted_untracked(self) -> bool:
        """Tell whether the gate asked for (expected or lookahead id) is not among the tracks.

        Then the tracked markers are not what the controller needs: the frame is searched
        whole, as with nothing tracked, instead of waiting up to rescan_period frames while
        the wanted gate may already be in view (after a pass, the next gate's marker).
        """
        cfg = self.config
        if cfg.selection != "expected_id" or cfg.expected_id < 0:
            return False
        wanted = {cfg.expected_id, cfg.lookahead_id}
        return not any(track.marker_id in wanted for track in self._tracks)

    def _search_full(self, gray: GrayView) -> list[tuple[int, np.ndarray]]:
        cfg = self.config
        scale = cfg.search_scale
        window = cfg.thresh_win_min
        if scale < 1.0 and max(gray.shape) * scale < cfg.search_min_side_px:
            scale, window = 1.0, cfg.small_frame_thresh_win
        searched = (
            (window,)
            if window != cfg.thresh_win_min
            else tuple(range(cfg.thresh_win_min, cfg.thresh_win_max + 1, cfg.thresh_win_step))
        )
        if scale < 1.0:
            small = gray.downscaled(scale, cfg.search_subsample)
        else:
            small = gray.full()
        corners, ids, rejected = self._full_detector(small.shape, window).detectMarkers(small)
        found = markers_from_aruco(corners, ids)
        quads = [
            np.asarray(q, dtype=np.float64).reshape(4, 2)
            for q in (() if rejected is None else rejected)
        ]
        if scale < 1.0:
            # pixel centres: full = (small + 0.5) / scale - 0.5
            found = [(i, (c + 0.5) / scale - 0.5) for i, c in found]
            quads = [(q + 0.5) / scale - 0.5 for q in quads]
        quads = self._unread_quads(gray, quads, found, scale)
        board = self._touches_dark(gray, found)
        if scale < 1.0 or quads or board:
            found = self._reread(
                gray, found, quads, decimated=scale < 1.0, board=board, searched_windows=searched
            )
        return [(i, self._refine(gray, c)) for i, c in found]

    def _unread_quads(
        self,
        gray: GrayView,
        quads: list[np.ndarray],
        found: list[tuple[int, np.ndarray]],
        scale: float,
    ) -> list[np.ndarray]:
        """Return the rejected quads worth reading again at full resolution.

        Those small enough that the searched image had too few pixels per module to read them
        (`small_marker_px`), neither a found marker nor a blob inside one (its bits), and not of
        one shade inside (a square of a chessboard, a dark patch: no bits to read).
        """
        limit = self.config.small_marker_px
        boxes = [(c.min(axis=0) - 2.0, c.max(axis=0) + 2.0) for _, c in found]
        h, w = gray.shape
        out = []
        for q in quads:
            lo, hi = q.min(axis=0), q.max(axis=0)
            if float(np.max(hi - lo)) > limit:
                continue
            centre = q.mean(axis=0)
            if any(bool(np.all(centre >= a) and np.all(centre <= b)) for a, b in boxes):
                continue
            # the middle half of the quad's box: a marker's bits, white and black
            qx0, qy0 = (int(v) for v in 0.75 * lo + 0.25 * hi)
            qx1, qy1 = (int(math.ceil(v)) + 1 for v in 0.25 * lo + 0.75 * hi)
            inner = gray.crop(qx0, qy0, qx1, qy1)
            if inner.size == 0 or int(inner.max()) - int(inner.min()) < UNREAD_MIN_CONTRAST:
                continue
            out.append(q)
        out.sort(key=lambda q: float(np.max(np.ptp(q, axis=0))))
        return out

    def _touches_dark(self, gray: GrayView, found: list[tuple[int, np.ndarray]]) -> bool:
        """Tell whether a found marker touches something dark at a corner.

        Something dark: a chequer of markers, a chessboard. There, one threshold window merges a
        marker's black border with its neighbour's into a blob that is no quad, and the
        neighbour goes unseen without a trace.
        """
        for _, c in found:
            centre = c.mean(axis=0)
            sides = np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)
            reach = TOUCH_PROBE_MODULES * float(np.mean(sides)) / self._modules
            corners_out = c + _unit(c - centre) * reach
            mids = 0.5 * (c + np.roll(c, -1, axis=0))
            mids_out = mids + _unit(mids - centre) * reach
            border = c + (centre - c) * (0.5 / self._modules)  # inside each corner: black
            probes = np.rint(np.vstack([corners_out, mids_out, border])).astype(np.intp)
            h, w = gray.shape
            if probes.min() < 0 or probes[:, 0].max() >= w or probes[:, 1].max() >= h:
                continue
            values = gray.values(probes[:, 0], probes[:, 1])
            dark, white = float(np.mean(values[8:])), float(np.median(values[4:8]))
            if white - dark < UNREAD_MIN_CONTRAST:
                continue
            if float(values[:4].min()) < 0.5 * (dark + white):
                return True
        return False

    def _reread(
        self,
        gray: GrayView,
        found: list[tuple[int, np.ndarray]],
        quads: list[np.ndarray],
        decimated: bool,
        board: bool = False,
        searched_windows: Sequence[int] = (),
    ) -> list[tuple[int, np.ndarray]]:
        """Return full-resolution corners of the markers found and of those in unread quads.

        The markers a decimated search found, and the markers among the quads it could not read
        (far markers, markers merged with their neighbours or cut by a shadow at the searched
        resolution). Up to `max_verify` of them are searched one window each; more (a board, a
        cluttered scene) in one full-resolution search of the region holding them all, with the
        threshold windows `recheck_win_*`: as many markers are found as by the windows, at the
        cost of one search. So is a `board` of markers touching at their corners.
        """
        cfg = self.config
        windows = (len(found) if decimated else 0) + len(quads)
        out: list[tuple[int, np.ndarray]] = []
        if windows > cfg.max_verify or board:
            out = self._search_region(gray, [c for _, c in found] + quads)
        for i, c in found:
            if _near(c, out):
                continue
            # the decimated corners are off by up to ~2 px, too far for the edge refinement
            # to start from: detect again in a full-resolution window
            out.append((self._search_window(gray, c, i) or (i, c)) if decimated else (i, c))
        # what the region search did not read either gets a window of its own (whose
        # threshold window follows the quad's module size), the smallest first
        left = [q for q in quads if not _near(q, out)][: cfg.max_verify]
        # (after a full-resolution search, not its own window again)
        searched = () if decimated else searched_windows
        for q in left:
            hit = self._search_window(gray, q, None, skip_windows=searched)
            if hit is not None and not _near(hit[1], out):
                out.append(hit)
        return out

    def _search_region(
        self, gray: GrayView, quads: list[np.ndarray]
    ) -> list[tuple[int, np.ndarray]]:
        """Find every marker in the full-resolution box around `quads`.

        The box is grown by `roi_margin` of the largest quad, and searched with the
        `recheck_win_*` threshold windows.
        """
        h, w = gray.shape
        pts = np.vstack(quads)
        side = max(float(np.max(np.ptp(q, axis=0))) for q in quads)
        smallest = min(float(np.min(np.ptp(q, axis=0))) for q in quads)
        grow = max(self.config.roi_margin * side, self.config.roi_min_px / 2.0)
        x0, y0 = (int(max(0, math.floor(v - grow))) for v in pts.min(axis=0))
        x1 = int(min(w, math.ceil(pts[:, 0].max() + grow) + 1))
        y1 = int(min(h, math.ceil(pts[:, 1].max() + grow) + 1))
        if x1 - x0 < 16 or y1 - y0 < 16:
            return []
        p = self._base_parameters()
        p.adaptiveThreshWinSizeMin = self.config.recheck_win_min
        p.adaptiveThreshWinSizeMax = self.config.recheck_win_max
        p.adaptiveThreshWinSizeStep = self.config.recheck_win_step
        if "minMarkerPerimeterRate" not in self.config.aruco_parameters:
            # down to a little below the smallest quad that sent us here
            smallest_px = max(self.config.min_marker_px, 0.7 * smallest)
            p.minMarkerPerimeterRate = 4.0 * smallest_px / max(x1 - x0, y1 - y0)
        self._region.setDetectorParameters(p)
        corners, ids, _ = self._region.detectMarkers(gray.crop(x0, y0, x1, y1))
        return [(i, c + (x0, y0)) for i, c in markers_from_aruco(corners, ids)]

    def _search_window(
        self,
        gray: GrayView,
        predicted: np.ndarray,
        marker_id: int | None,
        retry: bool = True,
        skip_windows: Sequence[int] = (),
    ) -> tuple[int, np.ndarray] | None:
        """Search at full resolution in a window around predicted corners.

        Returns the hit (of that id, if given) nearest the prediction, in full-image coordinates;
        full-resolution attempts with a threshold window in `skip_windows` (px) are left out.
        """
        h, w = gray.shape
        lo = predicted.min(axis=0)
        hi = predicted.max(axis=0)
        side = float(np.max(hi - lo))
        grow = max(self.config.roi_margin * side, self.config.roi_min_px / 2.0)
        x0, y0 = int(max(0, math.floor(lo[0] - grow))), int(max(0, math.floor(lo[1] - grow)))
        x1, y1 = int(min(w, math.ceil(hi[0] + grow) + 1)), int(min(h, math.ceil(hi[1] + grow) + 1))
        if x1 - x0 < 16 or y1 - y0 < 16:
            return None
        # a big marker is found as well on every n-th pixel (its corners are refined at full
        # resolution afterwards), at 1/n^2 of the cost; a miss there (motion blur smears the
        # bits) is retried at full resolution, then with a wider threshold window, and a small
        # marker (modules of a few px, which a 5 px window blurs into each other) with the
        # smallest window, before the caller falls back to the full frame. The threshold
        # window follows the marker's module size.
        n = max(1, int(side // self.config.roi_search_px)) if self.config.roi_search_px > 0 else 1
        module = side / self._modules
        attempts = [(n, _odd(min(max(module / n * 1.5, 5), 41)))]
        if retry:
            attempts += [
                (1, _odd(min(max(module * k, 5), 41))) for k in ((1.5, 2.2) if n > 1 else (2.2,))
            ]
            if module < SMALL_MODULE_PX:
                attempts.append((1, 3))
        if skip_windows and module < SMALL_MODULE_PX:
            # a full-resolution search missed it already: its modules are few px, which only
            # the smallest window keeps apart
            attempts = [(1, 3)]
        centre = predicted.mean(axis=0)
        for step, win in attempts:
            if step == 1 and win in skip_windows:
                continue
            detector = self._roi_detector(win)
            corners, ids, _ = detector.detectMarkers(gray.crop(x0, y0, x1, y1, step=step))
            hits = [
                (i, c * step + (x0, y0))
                for i, c in markers_from_aruco(corners, ids)
                if marker_id is None or i == marker_id
            ]
            if hits:
                return min(hits, key=lambda m: float(np.linalg.norm(m[1].mean(axis=0) - centre)))
        return None

    def _roi_detector(self, win: int):
        detector = self._roi_detectors.get(win)
        if detector is None:  # one detector per window size: no parameter copy per call
            p = self._base_parameters()
            p.minMarkerPerimeterRate = 0.2
            p.maxMarkerPerimeterRate = 4.0
            p.adaptiveThreshWinSizeMin = p.adaptiveThreshWinSizeMax = win
            detector = self._roi_detectors[win] = cv_compat.aruco_detector(self._dictionary, p)
        return detector

    def _search_tracks(self, gray: GrayView) -> list[tuple[int, np.ndarray]] | None:
        """Find the markers in the tracked windows, or None when one was missed.

        Then the caller searches the full frame, so losing the track costs no detection.
        """
        h, w = gray.shape
        found: list[tuple[int, np.ndarray]] = []
        for track in self._tracks:
            predicted = track.corners + track.velocity
            extent = np.ptp(predicted, axis=0) * (1 + 2 * self.config.roi_margin)
            if extent[0] * extent[1] > 0.5 * w * h:
                return None  # a huge marker: the (decimated) full search is cheaper
            direct = (
                self._track_direct(gray, predicted, track.marker_id)
                if self.config.direct_tracking
                else None
            )
            if direct is not None:
                if not any(np.allclose(direct, c, atol=2.0) for _, c in found):
                    found.append((track.marker_id, direct))
                continue
            # the hit nearest the prediction (another gate with the same id may be in the window)
            hit = self._search_window(gray, predicted, track.marker_id)
            if hit is None:
                return None
            if any(np.allclose(hit[1], c, atol=2.0) for _, c in found):
                continue  # two tracks converged onto one marker
            found.append((hit[0], self._refine(gray, hit[1])))
        return found

    def _track_direct(
        self, gray: GrayView, predicted: np.ndarray, marker_id: int
    ) -> np.ndarray | None:
        """Refine the corners of a tracked marker from its prediction, or return None.

        On None the window search runs. Every side must show its edge, a prediction that was off
        by more than a quarter module is refined again and must then have settled, and the quad
        must read as `marker_id`.
        """
        h, w = gray.shape
        xs, ys = predicted[:, 0].tolist(), predicted[:, 1].tolist()
        lo_x, lo_y, hi_x, hi_y = min(xs), min(ys), max(xs), max(ys)
        side = max(hi_x - lo_x, hi_y - lo_y)
        module = side / self._modules
        reach = edge_reach_px(module)
        pad = int(math.ceil(reach)) + 3
        if (
            side < 3 * self._modules
            or lo_x < pad
            or lo_y < pad
            or hi_x > w - 1 - pad
            or hi_y > h - 1 - pad
        ):
            return None  # tiny, or at the image border: leave it to the search
        x0, y0 = int(lo_x) - pad, int(lo_y) - pad
        crop = gray.crop(x0, y0, int(hi_x) + pad + 2, int(hi_y) + pad + 2)
        origin = np.array([x0, y0], dtype=np.float64)
        refine = lambda c: refine_corners_by_edges(  # noqa: E731
            crop,
            origin,
            c,
            self.camera_matrix,
            self.distortion,
            self._modules,
            min_edge_fraction=self.config.direct_min_edge_fraction,
        )
        corners = refine(predicted)
        if corners is None:
            return None
        # the edge fit reads the edge within +-reach of the predicted side; a prediction off by
        # a third of that cuts the edge's profile and biases the fit toward the prediction, so
        # fit again from the first result, which must then have settled
        if float(np.abs(corners - predicted).max()) > reach / 3.0:
            again = refine(corners)
            if again is None or float(np.abs(again - corners).max()) > reach / 3.0:
                return None
            corners = again
        bits = self._bits.get(marker_id)
        if bits is None:
            bits = self._bits[marker_id] = cv2.aruco.Dictionary.getBitsFromByteList(
                self._dictionary.bytesList[marker_id : marker_id + 1], self._dictionary.markerSize
            ).astype(bool)
        if not marker_bits_match(
            crop, origin, corners, bits, int(self._dictionary.maxCorrectionBits)
        ):
            return None
        return corners

    def _refine(self, gray: GrayView, corners: np.ndarray) -> np.ndarray:
        """Return full-resolution corners from lines fitted to the four outer edges.

        The lines (refine.py) start from the detector's corners; cornerSubPix runs first only
        when that fails (it costs as much again).
        """
        if not (self.config.corner_subpix or self.config.edge_refine):
            return corners
        side = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
        module = side / self._modules
        # half window ~ 40% of a module: big enough to see the corner's two edges, small enough
        # to keep the neighbouring bit corners out
        half = int(min(6, max(2, round(0.4 * module))))
        h, w = gray.shape
        # a big marker's corners come from a search on every n-th pixel (or a decimated frame)
        # and may be off by more than the fine edge fit reaches (edge_reach_px: <= 6 px),
        # which then stops halfway: first a fit reaching out to WIDE_REACH_MODULES
        wide = WIDE_REACH_MODULES * module if self.config.edge_refine else 0.0
        wide = wide if wide > edge_reach_px(module) + 1.0 else 0.0
        pad = max(half + 8, int(math.ceil(wide)) + 3)
        x0, y0 = (max(0, int(np.floor(v)) - pad) for v in corners.min(axis=0))
        x1, y1 = (int(np.ceil(v)) + pad + 1 for v in corners.max(axis=0))
        crop = gray.crop(x0, y0, x1, y1)
        origin = np.array([x0, y0], dtype=np.float64)
        if wide:
            pulled = self._edges(crop, origin, corners, module, reach_px=wide)
            if pulled is not None:
                corners = pulled
        if self.config.edge_refine:
            edged = self._edges(crop, origin, corners, module)
            if edged is not None:
                return edged
        if (
            not self.config.corner_subpix
            or np.any(corners < half + 1)
            or np.any(corners[:, 0] > w - half - 2)
            or np.any(corners[:, 1] > h - half - 2)
        ):
            return corners
        pts = np.ascontiguousarray(corners - origin, dtype=np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(
            crop,
            pts,
            (half, half),
            (-1, -1),
            (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01),
        )
        refined = pts.reshape(4, 2).astype(np.float64) + origin
        # a refinement that ran away (blur, occlusion) is worse than the raw corner
        if np.max(np.linalg.norm(refined - corners, axis=1)) > max(2.0, 0.5 * module + 1.0):
            return corners
        if self.config.edge_refine:
            edged = self._edges(crop, origin, refined, module)
            if edged is not None:
                return edged
        return refined

    def _edges(
        self,
        crop: np.ndarray,
        origin: np.ndarray,
        corners: np.ndarray,
        module: float,
        reach_px: float | None = None,
    ) -> np.ndarray | None:
        edged = refine_corners_by_edges(
            crop,
            origin,
            corners,
            self.camera_matrix,
            self.distortion,
            self._modules,
            reach_px=reach_px,
        )
        if edged is None or np.max(np.linalg.norm(edged - corners, axis=1)) > max(
            1.5, 0.3 * module
        ):
            return None
        return edged

    def _update_tracks(self, markers: list[tuple[int, np.ndarray]]) -> None:
        if not self.config.tracking:
            return
        new: list[_Track] = []
        for marker_id, corners in markers:
            cx, cy = (float(v) for v in corners.mean(axis=0))
            velocity = _ZERO_VELOCITY
            prev = [t for t in self._tracks if t.marker_id == marker_id]
            if prev:

                def gap(t: _Track) -> float:
                    c = t.corners.mean(axis=0)
                    return math.hypot(float(c[0]) - cx, float(c[1]) - cy)

                nearest = min(prev, key=gap)
                xs, ys = corners[:, 0], corners[:, 1]
                side = max(float(xs.max() - xs.min()), float(ys.max() - ys.min()))
                if gap(nearest) < 2.0 * side:
                    # per corner, so the prediction follows the marker growing on the approach
                    # and turning in the image, not only its centre moving
                    velocity = corners - nearest.corners
            new.append(_Track(marker_id, corners.copy(), velocity))
        self._tracks = new


_ZERO_VELOCITY = np.zeros((4, 2))
