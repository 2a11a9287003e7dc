"""The gate's frame as a second cue: the pose of a gate from its coloured square opening.

Pure (no rclpy). Why: the marker sits in a corner of the gate and leaves the view ~0.7 m before
the gate, while the opening (0.4 m of a 0.5 m frame) stays in view down to ~0.5 m, and its sides
stay in view closer still. A track may also have no markers at all.

- segmentation: the frame's paint (the track's `colour`) by hue, saturation and value at half
  resolution (`FrameCueConfig.scale`), so the lighting presets' brightness and colour cast move
  it little;
- opening: a hole of the mask (a child contour) whose outline, straightened in undistorted
  pixels, has four long sides (the marker's plate cuts one corner: the four longest sides win);
- corners: lines fitted to the opening's four sides at full resolution on a colour score
  (the pixel's chroma along the paint's: linear in the pixel, so anti-aliased and blurred
  edges give their true position), by the marker's edge fit (refine.py) with the score in place
  of the grey level: the hole is "dark", the bar around it "light";
- pose: IPPE on the four inner corners, with the upright prior (as for markers). The square
  looks the same turned by 90 deg; the corners are ordered as the image shows them (top-left
  first), which is the gate's own order while the drone flies within 45 deg of level.

Which gate an opening is, the opening does not say: the detector (detector.py) gives it the id
of the marker it surrounds, or the id of the gate it continues, or the expected gate's.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from tello_common.params import ConfigError

from .refine import refine_corners_by_edges

#: the default paint (orange, as tello_common.track's default colour), BGR
DEFAULT_COLOUR_BGR = (20, 110, 245)


@dataclass(frozen=True)
class FrameGeometry:
    """A gate's frame: its size and paint."""

    outer_size_m: float = 0.5  # outside edge to outside edge
    bar_width_m: float = 0.05
    colour_bgr: tuple[int, int, int] = DEFAULT_COLOUR_BGR

    @property
    def opening_m(self) -> float:
        """Return the side of the square opening."""
        return self.outer_size_m - 2.0 * self.bar_width_m

    def validate(self, where: str = "frame_geometry") -> None:
        """Raise ConfigError naming what is wrong."""
        if not (math.isfinite(self.outer_size_m) and self.outer_size_m > 0):
            raise ConfigError(f"{where}.outer_size_m must be positive, got {self.outer_size_m!r}")
        if not (math.isfinite(self.bar_width_m) and 0 < 2 * self.bar_width_m < self.outer_size_m):
            raise ConfigError(
                f"{where}.bar_width_m must be positive and leave an opening, "
                f"got {self.bar_width_m!r}"
            )
        if len(self.colour_bgr) != 3 or not all(0 <= int(c) <= 255 for c in self.colour_bgr):
            raise ConfigError(f"{where}.colour_bgr must be 3 values 0-255, got {self.colour_bgr}")


@dataclass(frozen=True)
class FrameCueConfig:
    """How the frame is segmented and which openings count."""

    hue_tolerance_deg: float = 14.0  # either side of the paint's hue
    min_saturation: int = 170  # of 255: the room's greys and browns (warm light) stay out
    min_value: int = 45  # of 255: a dark shadow of the paint is not paint
    scale: float = 0.5  # segmentation resolution (corners are fitted at full resolution)
    min_opening_px: float = 14.0  # smallest opening side found, full-resolution px

    def validate(self) -> None:
        """Raise ConfigError naming what is wrong."""
        if not 1.0 <= self.hue_tolerance_deg <= 60.0:
            raise ConfigError(
                f"frame_hue_tolerance_deg must be in [1, 60], got {self.hue_tolerance_deg}"
            )
        if not 0 <= self.min_saturation <= 255 or not 0 <= self.min_value <= 255:
            raise ConfigError("frame_min_saturation and frame_min_value must be in [0, 255]")
        if not 0.2 <= self.scale <= 1.0:
            raise ConfigError(f"frame cue scale must be in [0.2, 1], got {self.scale}")
        if self.min_opening_px < 6:
            raise ConfigError(f"min_opening_px must be >= 6, got {self.min_opening_px}")


@dataclass(frozen=True)
class Opening:
    """One square opening in the image: its inner corners TL TR BR BL (full-res px)."""

    corners_px: np.ndarray  # (4, 2)
    colour_bgr: tuple[int, int, int]

    @property
    def side_px(self) -> float:
        """Return the mean side length in pixels."""
        c = self.corners_px
        return float(np.mean(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)))


def colour_mask(image: np.ndarray, colour_bgr, cfg: FrameCueConfig) -> np.ndarray:
    """Return the uint8 mask (255 = paint) of `image` (BGR) at its own resolution."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    key = cv2.cvtColor(np.uint8([[colour_bgr]]), cv2.COLOR_BGR2HSV)[0, 0]
    tol = cfg.hue_tolerance_deg / 2.0  # OpenCV hue: 0-180 for 0-360 deg
    lo_h, hi_h = float(key[0]) - tol, float(key[0]) + tol
    lo_s, lo_v = cfg.min_saturation, cfg.min_value
    ranges = [(lo_h, hi_h)]
    if lo_h < 0:  # hue wraps around (reds)
        ranges = [(0, hi_h), (lo_h + 180, 180)]
    elif hi_h > 179:
        ranges = [(lo_h, 180), (0, hi_h - 180)]
    mask = None
    for a, b in ranges:
        m = cv2.inRange(
            hsv,
            np.array([max(0, math.floor(a)), lo_s, lo_v], np.uint8),
            np.array([min(179, math.ceil(b)), 255, 255], np.uint8),
        )
        mask = m if mask is None else cv2.bitwise_or(mask, m)
    return mask


def colour_score(image: np.ndarray, colour_bgr) -> np.ndarray:
    """Return a float32 image of each pixel's chroma along the paint's (the paint: high).

    Linear in the pixel (pixel minus its grey, projected on the paint minus its grey), so an
    anti-aliased or blurred edge crosses it at its true position.
    """
    key = np.asarray(colour_bgr, dtype=np.float64)
    w = key - key.mean()
    w = w / max(float(np.linalg.norm(w)), 1e-9)
    w = w - w.mean()  # p . (w - mean w) = (p - mean p) . w
    return cv2.transform(image, w.reshape(1, 3).astype(np.float32))


def _four_sides(poly: np.ndarray) -> np.ndarray | None:
    """Return the 4 corners (TL TR BR BL) where the 4 longest sides of `poly` meet, or None.

    The longest sides of the opening's outline are its true sides; the marker's plate, cutting a
    corner, adds two short ones.
    """
    n = len(poly)
    if n < 4:
        return None
    a, b = poly, np.roll(poly, -1, axis=0)
    lengths = np.linalg.norm(b - a, axis=1)
    keep = np.sort(np.argsort(lengths)[-4:])
    lines = []
    for i in keep:
        d = b[i] - a[i]
        normal = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
        lines.append((normal, float(normal @ a[i])))
    corners = []
    for k in range(4):
        (n1, c1), (n2, c2) = lines[k - 1], lines[k]
        m = np.array([n1, n2])
        if abs(float(np.linalg.det(m))) < 0.2:  # neighbouring sides must be far from parallel
            return None
        corners.append(np.linalg.solve(m, [c1, c2]))
    quad = np.array(corners)
    # order: top-left first, then clockwise in the image (y down)
    centre = quad.mean(axis=0)
    angles = np.arctan2(quad[:, 1] - centre[1], quad[:, 0] - centre[0])
    quad = quad[np.argsort(angles)]  # from -pi: top-left ... clockwise in y-down pixels
    start = int(np.argmin(quad[:, 0] + quad[:, 1]))
    return np.roll(quad, -start, axis=0)


def paint_mask(image: np.ndarray, colour_bgr, cfg: FrameCueConfig) -> np.ndarray:
    """Return the paint's mask at the segmentation scale (cfg.scale), sensor noise removed."""
    h, w = image.shape[:2]
    scale = cfg.scale
    small = image if scale >= 1.0 else cv2.resize(
        image, (int(round(w * scale)), int(round(h * scale))), interpolation=cv2.INTER_AREA
    )
    # a 3x3 median drops the sensor noise's lone pixels (each would be a contour to look at)
    return cv2.medianBlur(colour_mask(small, colour_bgr, cfg), 3)


def find_openings(
    image: np.ndarray,
    colour_bgr,
    cfg: FrameCueConfig,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    mask: np.ndarray | None = None,
) -> list[Opening]:
    """Return the square openings of the paint `colour_bgr` in `image`, largest first.

    Only openings wholly in view; `mask` is paint_mask's (computed when not given).
    """
    h, w = image.shape[:2]
    scale = cfg.scale
    if mask is None:
        mask = paint_mask(image, colour_bgr, cfg)
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return []
    min_area = (cfg.min_opening_px * scale) ** 2
    out = []
    for i, info in enumerate(hierarchy[0]):
        parent = int(info[3])
        if parent < 0:
            continue  # an outer outline: the holes are what we want
        hole = contours[i]
        area = cv2.contourArea(hole)
        if area < min_area or cv2.contourArea(contours[parent]) < 1.3 * area:
            continue  # tiny, or a hole in a thin ring (a frame's bars are ~1/8 of its side)
        pts = (hole.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5
        if np.any(pts[:, 0] < 2) or np.any(pts[:, 1] < 2) or np.any(pts[:, 0] > w - 3) or np.any(
            pts[:, 1] > h - 3
        ):
            continue  # cut by the image border: its sides are not all there
        und = cv2.undistortPoints(
            pts.reshape(-1, 1, 2), camera_matrix, distortion, P=camera_matrix
        )
        # the hull: gates further on, seen through the opening and touching its bars, and the
        # marker's plate in its corner make the hole concave; its hull is the square again
        hull = cv2.convexHull(und.reshape(-1, 2).astype(np.float32))
        peri = cv2.arcLength(hull, True)
        poly = cv2.approxPolyDP(hull, 0.02 * peri, True).reshape(-1, 2).astype(np.float64)
        if not 4 <= len(poly) <= 10:
            continue
        quad_u = _four_sides(poly)
        if quad_u is None:
            continue
        sides = np.linalg.norm(quad_u - np.roll(quad_u, 1, axis=0), axis=1)
        if sides.min() < 0.4 * sides.max():
            continue  # far from a square seen in perspective
        # back to distorted pixels, then the edge fit on the colour score at full resolution
        rays = cv2.undistortPoints(quad_u.reshape(-1, 1, 2), camera_matrix, np.zeros(5))
        rays3 = np.concatenate([rays.reshape(-1, 2), np.ones((4, 1))], axis=1)
        quad, _ = cv2.projectPoints(rays3, np.zeros(3), np.zeros(3), camera_matrix, distortion)
        quad = quad.reshape(4, 2)
        refined = _refine(image, quad, colour_bgr, camera_matrix, distortion)
        if refined is None:
            continue
        out.append(Opening(refined, tuple(int(c) for c in colour_bgr)))
    out.sort(key=lambda o: -o.side_px)
    return out


def _refine(image, quad, colour_bgr, camera_matrix, distortion) -> np.ndarray | None:
    """Return the opening's corners from lines fitted to its four sides (refine.py)."""
    h, w = image.shape[:2]
    side = float(np.max(np.ptp(quad, axis=0)))
    pad = 12
    x0, y0 = (max(0, int(math.floor(v)) - pad) for v in quad.min(axis=0))
    x1 = min(w, int(math.ceil(quad[:, 0].max())) + pad + 1)
    y1 = min(h, int(math.ceil(quad[:, 1].max())) + pad + 1)
    # the score only around the opening's sides would do; the box is cheap enough (a few ms
    # for an opening filling the view) and keeps this simple
    crop = colour_score(image[y0:y1, x0:x1], colour_bgr)
    origin = np.array([x0, y0], dtype=np.float64)
    # "modules": the edge fit looks half a module either side of the side: ~3 % of the side,
    # 1.5-6 px (the half-resolution outline is within ~1.5 px)
    modules = max(4, int(side / 8.0))
    refined = refine_corners_by_edges(crop, origin, quad, camera_matrix, distortion, modules)
    if refined is None or float(np.abs(refined - quad).max()) > max(3.0, 0.05 * side):
        return None
    return refined


#: the opening's sides in the gate frame (x right, y up), TL TR BR BL order: top, right, ...
_SIDE_ENDS = np.array(
    [[[-1, 1], [1, 1]], [[1, 1], [1, -1]], [[1, -1], [-1, -1]], [[-1, -1], [-1, 1]]], float
)
#: pose prior of the close-range fit: how far the pose may move from the last one
PRIOR_ROTATION_RAD = 0.1
PRIOR_TRANSLATION_M = 0.15


def _side_points(
    mask: np.ndarray, scale: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Return the paint's outline points (full-res px) and their unit normals toward no paint."""
    contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    pts = [c.reshape(-1, 2) for c in contours if len(c) >= 20]
    if not pts:
        return np.empty((0, 2)), np.empty((0, 2))
    p = np.vstack(pts).astype(np.float64)
    # the paint's gradient: from paint (255) toward no paint along the blurred mask's slope
    blur = cv2.GaussianBlur(mask, (5, 5), 0).astype(np.float32)
    gx = cv2.Sobel(blur, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(blur, cv2.CV_32F, 0, 1, ksize=3)
    xi, yi = p[:, 0].astype(int), p[:, 1].astype(int)
    g = -np.stack([gx[yi, xi], gy[yi, xi]], axis=1).astype(np.float64)
    n = np.linalg.norm(g, axis=1)
    h, w = mask.shape
    ok = (n > 1e-3) & (xi > 1) & (yi > 1) & (xi < w - 2) & (yi < h - 2)  # not the border
    full = (p[ok] + 0.5) / scale - 0.5
    return full, g[ok] / n[ok, None]


def _project_sides(r: np.ndarray, t: np.ndarray, half: float) -> np.ndarray:
    """Return the 4 sides' ends (4, 2, 2) in normalised (undistorted) image coordinates."""
    ends = np.concatenate([_SIDE_ENDS * half, np.zeros((4, 2, 1))], axis=2)
    cam = ends @ r.T + t
    return cam[..., :2] / cam[..., 2:3]


def _model_sides(half: float, outer_half: float, depth: float) -> np.ndarray:
    """Return the 8 edges of the frame seen from the approach side, (8, 2, 3), gate frame.

    The opening's 4 sides (in the back plane: the bars' back edge) and the frame's 4 outer
    sides (the front face's outer edge, `depth` toward the camera), from the back plane's centre.
    """
    inner = np.concatenate([_SIDE_ENDS * half, np.zeros((4, 2, 1))], axis=2)
    outer = np.concatenate([_SIDE_ENDS * outer_half, np.full((4, 2, 1), depth)], axis=2)
    return np.concatenate([inner, outer])


def track_opening(
    mask: np.ndarray,
    cfg: FrameCueConfig,
    half_m: float,
    outer_half_m: float,
    depth_m: float,
    rotation: np.ndarray,
    translation: np.ndarray,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    shape: tuple[int, int],
    prior_rotation_rad: float = PRIOR_ROTATION_RAD,
    prior_translation_m: tuple[float, float, float] = (PRIOR_TRANSLATION_M,) * 3,
    min_sides: int = 2,
) -> tuple[np.ndarray, np.ndarray, float, int] | None:
    """Fit the opening's pose to its sides in view, from the last pose; or return None.

    For an opening too close to be wholly in view (below ~0.55 m on the Tello): the sides still
    in view (the opening's and the frame's outer ones: a bar's two edges give its distance)
    hold the pose where they can, and the last pose, as a weak prior (PRIOR_*), holds what they
    cannot (the height when no top or bottom side is in view). `rotation`, `translation`: the
    last pose of the opening's back plane (gate frame -> optical). Returns (R, t, rms px, sides
    used), needing at least `min_sides` sides.

    `prior_rotation_rad`, `prior_translation_m` (per gate axis: right, up, out of the approach
    face): how far the pose may move from (`rotation`, `translation`). One side alone (a
    vertical one: 0.35-0.45 m out) says only where the gate is across it: then the caller
    holds the rotation and the other axes at a prediction with small priors.
    """
    model = _model_sides(half_m, outer_half_m, depth_m)
    n_sides = len(model)

    def rot(xv: np.ndarray) -> np.ndarray:
        return rotation @ cv2.Rodrigues(xv[:3])[0]

    def project(xv: np.ndarray) -> np.ndarray:
        cam = model @ rot(xv).T + xv[3:]
        return cam[..., :2] / np.maximum(cam[..., 2:3], 1e-6)

    pts, normals = _side_points(mask, cfg.scale, shape)
    if len(pts) < 20:
        return None
    f = float(camera_matrix[0, 0])
    und = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera_matrix, distortion).reshape(-1, 2)
    # the rotation as a turn from the last one (the gate's is ~180 deg about x in the optical
    # frame, where a rotation vector wraps around: a tight prior there would not converge)
    x = np.concatenate([np.zeros(3), translation])
    r_prior, t_prior = rotation, translation
    sigma_t = np.asarray(prior_translation_m, dtype=np.float64)
    # the paint lies outside the opening: a side's points have their "no paint" normal
    # pointing into the opening (`agree` below)

    def assign(xv: np.ndarray, tol_px: float) -> list[np.ndarray]:
        r = rot(xv)
        ends = project(xv)
        centre = _project_sides(r, xv[3:], 0.0)[0, 0]
        groups = []
        for k in range(n_sides):
            a, b = ends[k]
            d = b - a
            length = float(np.linalg.norm(d))
            if length < 1e-9:
                groups.append(np.empty((0, 2)))
                continue
            u = d / length
            rel = und - a
            along = rel @ u
            across = rel[:, 0] * u[1] - rel[:, 1] * u[0]
            # no paint: into the opening from its sides, away from the frame at its outer sides
            mid = 0.5 * (a + b)
            into = (centre - mid) * (1.0 if k < 4 else -1.0)
            into = into / max(float(np.linalg.norm(into)), 1e-9)
            # normals are in distorted pixels; close to undistorted directions near the edge
            agree = normals @ into > 0.7
            near = (np.abs(across) * f < tol_px) & (along > 0.03 * length) & (
                along < 0.97 * length
            )
            groups.append(und[near & agree])
        return groups

    def residuals(xv: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
        ends = project(xv)
        res = []
        for k in range(n_sides):
            q = groups[k]
            if not len(q):
                continue
            a, b = ends[k]
            d = b - a
            n = np.array([d[1], -d[0]]) / max(float(np.linalg.norm(d)), 1e-12)
            res.append(((q - a) @ n) * f / math.sqrt(len(q)) * 4.0)  # each side weighs alike
        res.append(xv[:3] / prior_rotation_rad)
        res.append((r_prior.T @ (xv[3:] - t_prior)) / sigma_t)  # along the gate's axes
        return np.concatenate(res)

    groups: list[np.ndarray] = []
    for tol in (60.0, 25.0, 10.0, 6.0):  # px: reassign as the pose settles
        groups = assign(x, tol)
        for _ in range(6):  # Gauss-Newton, numerical Jacobian
            r0 = residuals(x, groups)
            jac = np.empty((len(r0), 6))
            for j in range(6):
                dx = np.zeros(6)
                dx[j] = 1e-6
                jac[:, j] = (residuals(x + dx, groups) - r0) / 1e-6
            try:
                step = np.linalg.lstsq(jac, -r0, rcond=None)[0]
            except np.linalg.LinAlgError:
                return None
            x = x + step
            if float(np.abs(step).max()) < 1e-6:
                break
    used = sum(1 for g in groups if len(g) >= 10)
    if used < max(1, min_sides) or not x[5] > 0:
        return None
    r = rot(x)
    ends = project(x)
    errs = []
    for k in range(n_sides):
        if len(groups[k]):
            a, b = ends[k]
            d = b - a
            n = np.array([d[1], -d[0]]) / max(float(np.linalg.norm(d)), 1e-12)
            errs.append(((groups[k] - a) @ n) * f)
    rms = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    return r, x[3:].copy(), rms, used
