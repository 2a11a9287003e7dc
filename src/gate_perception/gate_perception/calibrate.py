"""Calibrate a camera from chessboard images (pure: OpenCV and numpy, no rclpy).

The detector's pose is only as good as the camera model it is given: a Tello differs from the
calibration we ship by several pixels in the principal point, which moves a gate 2 m away by
centimetres. This module finds a chessboard in each image (findChessboardCornersSB refined by
cornerSubPix, the same API on OpenCV 4.6 and 5), fits the plumb_bob model (fx fy cx cy and
k1 k2 p1 p2 k3) with cv2.calibrateCamera and writes it in the camera_calibration YAML format
that tello_common.calibration.load_calibration reads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import glob
from pathlib import Path
import re
from typing import Iterable, Sequence

import cv2
import numpy as np
import yaml

from tello_common.calibration import CameraCalibration

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class CalibrateError(ValueError):
    """Input a calibration cannot be made from; the message says what is wrong."""


@dataclass(frozen=True)
class BoardConfig:
    """The printed chessboard and how many views a calibration needs."""

    cols: int = 9  # inner corners along a row (squares per row - 1)
    rows: int = 6  # inner corners along a column
    square_m: float = 0.025  # side of one square as printed, metres
    min_images: int = 8  # fewer usable views fit 9 unknowns too loosely to trust
    camera_name: str = "tello_front"

    def __post_init__(self) -> None:
        """Reject a board OpenCV cannot search for or a non-physical square."""
        if not (isinstance(self.cols, int) and isinstance(self.rows, int)):
            raise CalibrateError(f"board corners must be integers, got {self.cols}x{self.rows}")
        if self.cols < 3 or self.rows < 3:
            raise CalibrateError(
                f"board must have at least 3x3 inner corners, got {self.cols}x{self.rows}"
            )
        if not (np.isfinite(self.square_m) and 0.0 < self.square_m <= 1.0):
            raise CalibrateError(f"square size must be in (0, 1] m, got {self.square_m}")
        if self.min_images < 3:
            raise CalibrateError(f"min_images must be at least 3, got {self.min_images}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(cols, rows) as OpenCV's patternSize."""
        return (self.cols, self.rows)

    def object_points(self) -> np.ndarray:
        """Inner corners in the board frame (m, z = 0), in OpenCV's row-major corner order."""
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2)
        pts = np.zeros((grid.shape[0], 3), np.float32)
        pts[:, :2] = grid * self.square_m
        return pts


def parse_board(text: str) -> tuple[int, int]:
    """Parse 'COLSxROWS' (inner corners, e.g. '9x6') into (cols, rows)."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise CalibrateError(f"board must be COLSxROWS inner corners (e.g. 9x6), got {text!r}")
    return int(match.group(1)), int(match.group(2))


@dataclass
class CalibrationResult:
    """A fitted camera and how well it fits the views it came from."""

    calibration: CameraCalibration
    rms_px: float  # RMS reprojection error over every corner of every used view
    used: list[str]  # names of the views the board was found in
    rejected: list[str] = field(default_factory=list)  # views without a (whole) board

    def summary(self) -> str:
        """One line a user reads: views used and rejected, RMS, the intrinsics."""
        c = self.calibration
        return (
            f"{len(self.used)} views used, {len(self.rejected)} rejected (board not found); "
            f"RMS reprojection error {self.rms_px:.3f} px; fx {c.fx:.1f} fy {c.fy:.1f} "
            f"cx {c.cx:.1f} cy {c.cy:.1f} px; distortion "
            + " ".join(f"{v:.4f}" for v in np.ravel(c.distortion))
        )


def find_corners(image: np.ndarray, board: BoardConfig) -> np.ndarray | None:
    """Return the board's inner corners ((N, 1, 2) float32, sub-pixel) in `image`, or None."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    # the sector-based search: ~0.1 s a view whether the board is there or not, where the
    # classic findChessboardCorners spent 11 s a view on OpenCV 4.6 (1 s on 5) looking for a
    # board of the wrong size (a user's wrong --board)
    found, corners = cv2.findChessboardCornersSB(gray, board.pattern_size)
    if not found or corners is None:
        return None
    corners = np.ascontiguousarray(corners, dtype=np.float32).reshape(-1, 1, 2)
    # the refinement window must stay inside one square: far boards have squares of ~15 px,
    # and a window reaching the next corner pulls the estimate toward it
    pts = corners.reshape(board.rows, board.cols, 2)
    spacing = min(
        float(np.min(np.linalg.norm(np.diff(pts, axis=1), axis=2))),
        float(np.min(np.linalg.norm(np.diff(pts, axis=0), axis=2))),
    )
    half = int(max(2, min(11, spacing * 0.4)))
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    return cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), criteria)


def calibrate(
    views: Iterable[tuple[str, np.ndarray]], board: BoardConfig = BoardConfig()
) -> CalibrationResult:
    """Fit plumb_bob intrinsics to the chessboard views ((name, image) pairs).

    Views without a whole board are rejected (listed in the result); every view must have the
    same size. Raises CalibrateError for mixed sizes or fewer than board.min_images usable views.
    """
    size: tuple[int, int] | None = None
    first = ""
    image_points, used, rejected = [], [], []
    for name, image in views:
        h, w = image.shape[:2]
        if size is None:
            size, first = (w, h), name
        elif (w, h) != size:
            raise CalibrateError(
                f"{name}: image is {w}x{h}, but {first} is {size[0]}x{size[1]}: one "
                "calibration is for one image size (calibrate each mode separately)"
            )
        corners = find_corners(image, board)
        if corners is None:
            rejected.append(name)
        else:
            image_points.append(corners)
            used.append(name)
    if size is None:
        raise CalibrateError("no images given")
    if len(used) < board.min_images:
        raise CalibrateError(
            f"the {board.cols}x{board.rows} board was found in {len(used)} of "
            f"{len(used) + len(rejected)} images, need at least {board.min_images} (check "
            "--board counts inner corners, and that the whole board is in view)"
        )
    objp = board.object_points()
    rms, k, dist, _, _ = cv2.calibrateCamera(
        [objp] * len(image_points), image_points, size, None, None
    )
    dist = np.ravel(dist)[:5].astype(float)
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(dist)) and k[0, 0] > 0):
        raise CalibrateError("calibration did not converge (vary the board's poses more)")
    calib = CameraCalibration(
        width=size[0],
        height=size[1],
        camera_matrix=np.asarray(k, float),
        distortion=dist,
        camera_name=board.camera_name,
    )
    return CalibrationResult(calib, float(rms), used, rejected)


def image_paths(spec: str) -> list[Path]:
    """List the image files a DIR or a glob names, sorted; CalibrateError if there are none."""
    path = Path(spec)
    if path.is_dir():
        files = [p for p in sorted(path.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES]
        where = f"directory {spec}"
    else:
        files = [Path(p) for p in sorted(glob.glob(spec)) if Path(p).is_file()]
        where = f"pattern {spec!r}"
    if not files:
        raise CalibrateError(f"no images in {where} (looked for {', '.join(IMAGE_SUFFIXES)})")
    return files


def read_images(paths: Sequence[Path]) -> Iterable[tuple[str, np.ndarray]]:
    """Yield (name, BGR image) for each file; CalibrateError names a file that cannot be read."""
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrateError(f"{path}: cannot be read as an image")
        yield str(path), image


def _matrix(rows: int, cols: int, data: np.ndarray) -> dict:
    return {"rows": rows, "cols": cols, "data": [round(float(v), 6) for v in np.ravel(data)]}


def calibration_yaml(calib: CameraCalibration, comment: str = "") -> str:
    """Return the calibration as camera_calibration YAML (what load_calibration reads)."""
    k = np.asarray(calib.camera_matrix, float)
    doc = {
        "image_width": int(calib.width),
        "image_height": int(calib.height),
        "camera_name": calib.camera_name,
        "camera_matrix": _matrix(3, 3, k),
        "distortion_model": "plumb_bob",
        "distortion_coefficients": _matrix(1, 5, np.ravel(calib.distortion)[:5]),
        "rectification_matrix": _matrix(3, 3, np.eye(3)),
        # monocular, unrectified: P = [K | 0], as camera_calibration writes it
        "projection_matrix": _matrix(3, 4, np.hstack([k, np.zeros((3, 1))])),
    }
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def write_calibration(path: str | Path, calib: CameraCalibration, comment: str = "") -> Path:
    """Write `calib` to `path` (parent folders created); CalibrateError if it cannot."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(calibration_yaml(calib, comment))
    except OSError as exc:
        raise CalibrateError(f"{path}: cannot write: {exc.strerror or exc}") from exc
    return path
