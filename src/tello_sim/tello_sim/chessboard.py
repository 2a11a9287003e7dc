"""A printed chessboard as a camera with a given calibration sees it (no rclpy).

Used to prove `tello-race calibrate` in the simulator: the views are drawn through the TRUE
camera of a simulated drone (the realism draw's render calibration, lens distortion included),
so a calibration from them can be checked against a truth a real drone never tells us.

Rendering is exact per pixel rather than by warping: each sensor pixel (supersampled) is
undistorted to its ray once per calibration, and for each pose the ray is intersected with the
board plane and the board texture is sampled there (bilinear, a white margin around the
squares, grey beyond the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import cv2
import numpy as np

from tello_common import cv_compat
from tello_common.calibration import CameraCalibration
from tello_common.frames import rot_x, rot_y, rot_z

PAPER_GREY = 110  # DN of what is around the paper (a wall)
_RAY_CACHE: dict[tuple, np.ndarray] = {}


@dataclass(frozen=True)
class BoardLook:
    """How the board is printed and rendered."""

    cols: int = 9  # inner corners along a row
    rows: int = 6
    square_m: float = 0.025
    margin_squares: float = 1.0  # white paper around the squares
    texels_per_square: int = 32
    supersample: int = 2  # per axis: a pixel is the mean of supersample^2 rays
    black: int = 30  # DN of a black square and of white paper (the print, lit)
    white: int = 220
    noise_sigma: float = 2.0  # DN, Gaussian sensor noise per frame


def board_texture(look: BoardLook) -> tuple[np.ndarray, float]:
    """(texture, texels per metre): squares with their white margin, texel (0, 0) at the corner.

    The board frame's origin is the first inner corner, x along a row, y along a column.
    """
    tps = look.texels_per_square
    squares_x, squares_y = look.cols + 1, look.rows + 1
    m = int(round(look.margin_squares * tps))
    tex = np.full((squares_y * tps + 2 * m, squares_x * tps + 2 * m), look.white, np.uint8)
    for j in range(squares_y):
        for i in range(squares_x):
            if (i + j) % 2 == 0:
                tex[m + j * tps : m + (j + 1) * tps, m + i * tps : m + (i + 1) * tps] = look.black
    return tex, tps / look.square_m


def _rays(calib: CameraCalibration, supersample: int) -> np.ndarray:
    """Normalised rays (H*s, W*s, 3) of the sub-pixels of the distorted sensor, cached."""
    k = np.asarray(calib.camera_matrix, float)
    d = np.asarray(calib.distortion, float).reshape(-1)
    key = (calib.width, calib.height, supersample, k.tobytes(), d.tobytes())
    if key not in _RAY_CACHE:
        s = supersample
        offsets = (np.arange(s) + 0.5) / s - 0.5
        us = (np.arange(calib.width)[:, None] + offsets[None, :]).ravel()
        vs = (np.arange(calib.height)[:, None] + offsets[None, :]).ravel()
        uu, vv = np.meshgrid(us, vs)
        pix = np.stack([uu.ravel(), vv.ravel()], axis=1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        norm = cv_compat.undistort_points(pix, k, d, criteria).reshape(uu.shape + (2,))
        _RAY_CACHE.clear()  # one camera at a time in practice; each costs ~60 MB at s=2
        _RAY_CACHE[key] = np.concatenate([norm, np.ones(uu.shape + (1,))], axis=2)
    return _RAY_CACHE[key]


def render_board(
    calib: CameraCalibration,
    rotation: np.ndarray,
    translation: np.ndarray,
    look: BoardLook = BoardLook(),
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Return the BGR image of the board at pose (R, t): X_camera = R @ X_board + t.

    With `rng`, Gaussian sensor noise of look.noise_sigma is added.
    """
    rays = _rays(calib, look.supersample)
    r = np.asarray(rotation, float)
    t = np.asarray(translation, float).reshape(3)
    centre = -r.T @ t  # camera centre in the board frame
    direction = rays @ r  # each ray in the board frame (r.T @ ray, row-wise)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -centre[2] / direction[..., 2]
    s = np.where(np.isfinite(s) & (s > 0), s, np.nan)  # rays that miss the plane: off paper
    tex, per_m = board_texture(look)
    margin = look.margin_squares * look.texels_per_square
    # texel centres sit at integer coordinates: the board corner (square 0's outer edge) is at
    # -0.5 texel, the first inner corner one square further in
    map_x = (centre[0] + s * direction[..., 0]) * per_m + margin + look.texels_per_square - 0.5
    map_y = (centre[1] + s * direction[..., 1]) * per_m + margin + look.texels_per_square - 0.5
    map_x = np.nan_to_num(map_x, nan=-1e4).astype(np.float32)
    map_y = np.nan_to_num(map_y, nan=-1e4).astype(np.float32)
    fine = cv2.remap(
        tex,
        map_x,
        map_y,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=PAPER_GREY,
    )
    image = cv2.resize(fine, (calib.width, calib.height), interpolation=cv2.INTER_AREA)
    if rng is not None:
        image = with_noise(image, look.noise_sigma, rng)
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)


def with_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Return `image` (uint8) with Gaussian sensor noise of `sigma` DN added."""
    if sigma <= 0:
        return image
    noisy = image.astype(np.float32) + rng.normal(0.0, sigma, image.shape).astype(np.float32)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def board_corners_px(
    calib: CameraCalibration, rotation: np.ndarray, translation: np.ndarray, look: BoardLook
) -> np.ndarray:
    """Project the paper's four outer corners through `calib` ((4, 2) px)."""
    m = look.margin_squares + 1.0
    x0, y0 = -m * look.square_m, -m * look.square_m
    x1, y1 = (look.cols - 1 + m) * look.square_m, (look.rows - 1 + m) * look.square_m
    pts = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
    rvec = cv2.Rodrigues(np.asarray(rotation, float))[0]
    px, _ = cv2.projectPoints(pts, rvec, np.asarray(translation, float), calib.camera_matrix,
                              np.asarray(calib.distortion, float))
    return px.reshape(4, 2)


def board_poses(
    calib: CameraCalibration,
    n: int,
    rng: np.random.Generator,
    look: BoardLook = BoardLook(),
    distance_m: tuple[float, float] = (0.4, 1.2),
    tilt_deg: float = 30.0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`n` varied board poses (R, t) whose whole paper is in view, spread over the image.

    The board centre is aimed at the cells of a 4x3 grid over the image in turn (corners
    included: that is where distortion is strongest and best constrained); tilts about both
    board axes up to `tilt_deg`, a roll up to 20 deg.
    """
    grid = [(gx, gy) for gy in (0.12, 0.4, 0.6, 0.88) for gx in (0.1, 0.37, 0.63, 0.9)]
    half = np.array([(look.cols - 1) / 2.0, (look.rows - 1) / 2.0, 0.0]) * look.square_m
    k = np.asarray(calib.camera_matrix, float)
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    tries = 0
    while len(poses) < n:
        tries += 1
        if tries > 200 * n:
            raise RuntimeError("no board pose fits the image; is the board too large?")
        gx, gy = grid[len(poses) % len(grid)]
        target = np.array([gx * calib.width, gy * calib.height]) + rng.normal(0, 15, 2)
        dist = rng.uniform(*distance_m)
        r = (
            rot_z(math.radians(rng.uniform(-20, 20)))
            @ rot_x(math.radians(rng.uniform(-tilt_deg, tilt_deg)))
            @ rot_y(math.radians(rng.uniform(-tilt_deg, tilt_deg)))
        )
        # aim, then slide the board back into the image until the paper touches its edge: a
        # board aimed at a corner ends up filling that corner
        for _ in range(4):
            ray = np.r_[(target - k[:2, 2]) / np.diag(k)[:2], 1.0]
            t = dist * ray / np.linalg.norm(ray) - r @ half
            px = board_corners_px(calib, r, t, look)
            lo, hi = px.min(axis=0), px.max(axis=0)
            size = np.array([calib.width, calib.height], float)
            if np.any(hi - lo > size - 8):
                break  # larger than the image at this distance and tilt: draw again
            shift = np.maximum(0.0, 4 - lo) - np.maximum(0.0, hi - (size - 5))
            if not np.any(shift):
                poses.append((r, t))
                break
            target = target + shift * 1.05
    return poses


def channel_views(
    calib: CameraCalibration,
    config,
    n: int = 20,
    seed: int = 0,
    look: BoardLook = BoardLook(),
    burst_frames: int = 5,
    fps: float = 30.0,
) -> list[tuple[str, np.ndarray]]:
    """Board views as the driver would publish them: `n` poses through the video channel.

    `config` is a tello_sim.reality.RealismConfig. Each pose is a static burst of
    `burst_frames` renders (own sensor noise each) through a fresh lossless channel (H.264
    when the config has it), the last decoded frame kept: a P-frame, as a user holding the
    board in front of a hovering drone records mostly.
    """
    from .channel import VideoChannel  # PyAV, only when the channel is used

    rng = np.random.default_rng(seed)
    lossless = replace(config, datagram_loss=0.0, frame_drop=0.0)
    views = []
    for i, (r, t) in enumerate(board_poses(calib, n, rng, look)):
        channel = VideoChannel(lossless, calib.width, calib.height, fps, seed=i)
        clean = render_board(calib, r, t, look)  # a static scene: render once, noise per frame
        image = None
        for _ in range(burst_frames):
            image = channel.transmit(with_noise(clean, look.noise_sigma, rng))
        if image is None:
            raise RuntimeError("the video channel delivered nothing for a lossless static burst")
        views.append((f"view{i:02d}", image))
    return views
