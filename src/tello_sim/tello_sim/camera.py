"""The simulator's camera: what the Tello's front camera would see of a track (no rclpy).

How a frame is made (all steps are OpenCV primitives, so a frame costs milliseconds):
1. An ideal pinhole image is painted on a canvas slightly larger than the sensor, far to near
   (painter's algorithm): ceiling, walls and floor of a room around the track as textured
   planes at half resolution (cv2.warpPerspective of a prepared texture through the plane's
   homography, only over the plane's bounding box, masked by its projected polygon), upsampled;
   then the gates far to near, each as four bars (boxes GATE_DEPTH_M deep) and the ArUco
   marker on its white quiet-zone plate, supersampled so its edges keep sub-pixel accuracy.
   Every polygon is clipped against the near plane (and a wide frustum) first, so a plane
   partly behind the camera never wraps around into the image.
2. Lens distortion: the canvas is remapped into the sensor image through maps precomputed once
   from the calibration (for each distorted sensor pixel, where its ray lands in the pinhole
   canvas), so a point projected with cv2.projectPoints(K, D) appears exactly there.
3. Motion blur: the image-space motion of the scene during the exposure (from velocity and yaw
   rate) as a directional line blur; skipped when below a pixel.
4. Lighting from a preset: brightness, colour cast and tone curve are baked into the textures
   at construction (they act on scene radiance); vignetting and Gaussian sensor noise are
   applied to each frame.
Randomness comes from the seed (one stream for the room's textures, one for the noise): same
seed and same calls, same images, also across processes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from tello_common import cv_compat
from tello_common.calibration import CameraCalibration
from tello_common.frames import body_from_optical, rot_x, rot_y, rot_z
from tello_common.track import Gate, Track

from .render_textures import (
    ceiling_texture,
    floor_texture,
    marker_cells,
    marker_plate_levels,
    plate_cells,
    wall_texture,
)


@dataclass(frozen=True)
class LightingPreset:
    """How the scene is lit and how the sensor copes with it."""

    name: str
    brightness: float  # overall gain on the albedo (1 = as textured)
    colour_gain_bgr: tuple[float, float, float]  # colour cast, per channel
    gamma: float  # tone curve exponent (>1 darkens mid-tones)
    black_level: float  # DN added after the curve (haze, flare)
    noise_sigma: float  # DN, std of the Gaussian sensor noise
    exposure_s: float  # exposure time, sets the motion-blur length
    vignetting: float  # relative brightness loss in the image corners


LIGHTING_PRESETS: dict[str, LightingPreset] = {
    # bright, neutral-to-cool light; short exposure, little noise
    "daylight": LightingPreset(
        "daylight",
        brightness=1.0,
        colour_gain_bgr=(1.03, 1.0, 0.97),
        gamma=1.0,
        black_level=4.0,
        noise_sigma=2.0,
        exposure_s=0.005,
        vignetting=0.10,
    ),
    # indoor lamps: dimmer and warmer; the sensor exposes longer and amplifies more (noisier)
    "artificial": LightingPreset(
        "artificial",
        brightness=0.62,
        colour_gain_bgr=(0.78, 0.95, 1.12),
        gamma=1.1,
        black_level=6.0,
        noise_sigma=7.0,
        exposure_s=0.012,
        vignetting=0.22,
    ),
}

NEAR_M = 0.03  # near clipping plane
ROOM_MARGIN_M = 3.0  # walls this far beyond the outermost gate / start
ROOM_HEIGHT_M = 3.0
GATE_COLOUR_BGR = (20, 110, 245)  # orange: the track's default `colour` (tello_common.track)
GATE_DEPTH_M = 0.02  # bar depth along the gate normal (behind the marker face)
GATE_SIDE_SHADE = 0.7  # bar sides are less lit than the faces
PLATE_BACK_BGR = (200, 200, 200)  # back of the marker plate, seen from the exit side
CANVAS_FILL_BGR = (40, 40, 40)  # only visible with the camera outside the room

# distortion maps depend only on the calibration and take a few hundred ms: share them
_DISTORTION_CACHE: dict[tuple, tuple] = {}


def world_to_optical(
    position: np.ndarray,
    yaw_rad: float,
    roll_rad: float = 0.0,
    pitch_rad: float = 0.0,
    camera_pitch_rad: float = 0.0,
    camera_offset_m: float = 0.035,
) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with X_opt = R @ X_world + t for a drone at `position` (base_link, world frame).

    Attitude is REP 103 yaw-pitch-roll (R_world_body = Rz(yaw) Ry(pitch) Rx(roll)); positive
    pitch is nose down, and the camera is pitched down by camera_pitch_rad about body y and
    sits camera_offset_m ahead of base_link along body x.
    """
    r_world_body = rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)
    cam_position = np.asarray(position, float) + r_world_body @ np.array(
        [camera_offset_m, 0.0, 0.0]
    )
    r_world_opt = r_world_body @ body_from_optical(camera_pitch_rad)
    r = r_world_opt.T
    return r, -r @ cam_position


def gate_frame_in_world(gate: Gate) -> np.ndarray:
    """Columns: gate x = right, y = up, z = -normal (out of the approach face)."""
    return np.column_stack([gate.right, gate.up, -gate.normal])


def gate_pose_in_optical(
    gate: Gate,
    position: np.ndarray,
    yaw_rad: float,
    roll_rad: float = 0.0,
    pitch_rad: float = 0.0,
    camera_pitch_rad: float = 0.0,
    camera_offset_m: float = 0.035,
) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth of `gate_pose`: (gate centre in the optical frame, R_gate_to_opt)."""
    r, t = world_to_optical(
        position, yaw_rad, roll_rad, pitch_rad, camera_pitch_rad, camera_offset_m
    )
    return r @ gate.position + t, r @ gate_frame_in_world(gate)


@dataclass
class _GateBars:
    fronts: list[np.ndarray]  # approach faces, in the gate plane
    backs: list[np.ndarray]  # exit faces, GATE_DEPTH_M behind
    sides: list[tuple[np.ndarray, np.ndarray, np.ndarray]]  # (corners, point, outward normal)


@dataclass
class _TexturedQuad:
    """A planar textured rectangle.

    Texture column u runs along axis_u, row v along axis_v from origin (the texture's top-left
    corner). levels: mip levels, finest first.
    """

    origin: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    size_u_m: float
    size_v_m: float
    levels: list[np.ndarray]

    def corners(self) -> np.ndarray:
        u = self.axis_u * self.size_u_m
        v = self.axis_v * self.size_v_m
        return np.array([self.origin, self.origin + u, self.origin + u + v, self.origin + v])


def _clip_polygon(points: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Clip a convex polygon (N,3) to half-spaces (Sutherland-Hodgman).

    Keep the part with n.p + d >= 0 for each plane row (nx, ny, nz, d).
    """
    if np.all(points @ planes[:, :3].T + planes[:, 3] >= 0):
        return points  # the common case: wholly inside, one matrix product
    poly = points
    for plane in planes:
        if len(poly) == 0:
            break
        dist = poly @ plane[:3] + plane[3]
        if np.all(dist >= 0):
            continue
        out = []
        n = len(poly)
        for i in range(n):
            a, b = poly[i], poly[(i + 1) % n]
            da, db = dist[i], dist[(i + 1) % n]
            if da >= 0:
                out.append(a)
            if (da >= 0) != (db >= 0):
                out.append(a + (b - a) * (da / (da - db)))
        poly = np.array(out) if out else np.zeros((0, 3))
    return poly


class CameraRenderer:
    """Renders 720x960 (per calibration) BGR frames of a track as the Tello would see them."""

    def __init__(
        self,
        track: Track,
        calibration: CameraCalibration,
        lighting: str = "daylight",
        seed: int = 0,
        camera_pitch_rad: float = 0.0,
        camera_offset_m: float = 0.035,
        motion_blur: bool = True,
        noise: bool = True,
    ) -> None:
        if lighting not in LIGHTING_PRESETS:
            raise ValueError(
                f"unknown lighting preset {lighting!r} (known: {', '.join(LIGHTING_PRESETS)})"
            )
        if not calibration.is_valid():
            raise ValueError("camera calibration is not valid (focal length, size or distortion)")
        for name, value in (
            ("camera_pitch_rad", camera_pitch_rad),
            ("camera_offset_m", camera_offset_m),
        ):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        self.track = track
        self.calibration = calibration
        self.lighting = LIGHTING_PRESETS[lighting]
        self.camera_pitch_rad = float(camera_pitch_rad)
        self.camera_offset_m = float(camera_offset_m)
        self.motion_blur = motion_blur
        self.noise = noise
        self.width, self.height = int(calibration.width), int(calibration.height)
        # independent streams, so switching noise off does not change the room's textures
        self._scene_rng = np.random.default_rng([int(seed), 0])
        self._rng = np.random.default_rng([int(seed), 1])
        self._build_distortion_maps()
        self._build_photometry()
        self._build_scene()

    # ---- construction -------------------------------------------------------------------

    def _build_distortion_maps(self) -> None:
        key = (
            self.width,
            self.height,
            np.asarray(self.calibration.camera_matrix, float).tobytes(),
            np.asarray(self.calibration.distortion, float).tobytes(),
        )
        if key not in _DISTORTION_CACHE:
            _DISTORTION_CACHE.clear()  # one calibration per process in practice
            _DISTORTION_CACHE[key] = self._compute_distortion_maps()
        (
            self.distortion_residual_px,
            self.canvas_size,
            self.canvas_k,
            self.room_size,
            self.room_k,
            self._map1,
            self._map2,
            self._clip_planes,
        ) = _DISTORTION_CACHE[key]

    def _compute_distortion_maps(self) -> tuple:
        """Map each sensor pixel to the pinhole-canvas pixel its ray lands on.

        This is the inverse of the lens distortion, found by iterative undistortion and checked
        by re-projection.
        """
        k = np.asarray(self.calibration.camera_matrix, float)
        d = np.asarray(self.calibration.distortion, float).reshape(-1)
        w, h = self.width, self.height
        us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pix = np.stack([us.ravel(), vs.ravel()], axis=1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        norm = cv_compat.undistort_points(pix, k, d, criteria).reshape(-1, 2)
        # the iteration can fail to converge for strong distortion; check it did, on a grid
        # every 4 px plus the image border (where distortion is strongest)
        check = (
            ((vs % 4 == 0) & (us % 4 == 0)) | (us == 0) | (vs == 0) | (us == w - 1) | (vs == h - 1)
        )
        idx = np.flatnonzero(check.ravel())
        rays = np.hstack([norm[idx], np.ones((len(idx), 1))])
        back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k, d)
        self.distortion_residual_px = float(
            np.max(np.abs(back.reshape(-1, 2) - pix.reshape(-1, 2)[idx]))
        )
        if not self.distortion_residual_px < 0.05:
            raise ValueError(
                f"lens distortion of the calibration cannot be inverted over the image "
                f"(re-projection error {self.distortion_residual_px:.3f} px)"
            )
        ideal_u = norm[:, 0] * k[0, 0] + k[0, 2]
        ideal_v = norm[:, 1] * k[1, 1] + k[1, 2]
        # canvas big enough for every pixel the sensor needs, plus a border for interpolation
        pad_l = max(0, int(math.ceil(-ideal_u.min())) + 2)
        pad_t = max(0, int(math.ceil(-ideal_v.min())) + 2)
        pad_r = max(0, int(math.ceil(ideal_u.max() - (w - 1))) + 2)
        pad_b = max(0, int(math.ceil(ideal_v.max() - (h - 1))) + 2)
        if max(pad_l, pad_r) > w or max(pad_t, pad_b) > h:
            raise ValueError(
                "lens distortion of the calibration is too strong for a pinhole canvas "
                f"(needs {pad_l}+{pad_r} x {pad_t}+{pad_b} px of margin)"
            )
        pad_r += (w + pad_l + pad_r) % 2  # even canvas: the half-resolution room layer
        pad_b += (h + pad_t + pad_b) % 2  # upsamples onto it exactly 2x
        self.canvas_size = (w + pad_l + pad_r, h + pad_t + pad_b)
        self.canvas_k = k.copy()
        self.canvas_k[0, 2] += pad_l
        self.canvas_k[1, 2] += pad_t
        # the room (floor, walls, ceiling) is painted at half resolution: it is background,
        # its textures carry no finer detail at flight distances, and it is most of the pixels
        self.room_size = (self.canvas_size[0] // 2, self.canvas_size[1] // 2)
        self.room_k = self.canvas_k.copy()
        self.room_k[:2, :2] /= 2.0
        self.room_k[:2, 2] = (self.canvas_k[:2, 2] + 0.5) / 2.0 - 0.5
        map_x = (ideal_u + pad_l).reshape(h, w).astype(np.float32)
        map_y = (ideal_v + pad_t).reshape(h, w).astype(np.float32)
        self._map1, self._map2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
        # clip planes (camera frame) : near, and a frustum a little wider than the canvas so
        # projected coordinates stay bounded (fillConvexPoly works in fixed point)
        cw, ch = self.canvas_size
        fx, fy = self.canvas_k[0, 0], self.canvas_k[1, 1]
        cx, cy = self.canvas_k[0, 2], self.canvas_k[1, 2]
        m = 0.5  # extra fraction of the canvas
        left, right = (cx + m * cw) / fx, (cw - cx + m * cw) / fx
        top, bottom = (cy + m * ch) / fy, (ch - cy + m * ch) / fy
        self._clip_planes = np.array(
            [
                [0.0, 0.0, 1.0, -NEAR_M],
                [1.0, 0.0, left, 0.0],  # x >= -left * z
                [-1.0, 0.0, right, 0.0],  # x <= right * z
                [0.0, 1.0, top, 0.0],
                [0.0, -1.0, bottom, 0.0],
            ]
        )
        return (
            self.distortion_residual_px,
            self.canvas_size,
            self.canvas_k,
            self.room_size,
            self.room_k,
            self._map1,
            self._map2,
            self._clip_planes,
        )

    def _build_scene(self) -> None:
        rng = self._scene_rng
        lit = self._apply_lighting
        pts = np.array(
            [g.position[:2] for g in self.track.gates] + [self.track.start_position[:2]]
        )
        lo = pts.min(axis=0) - ROOM_MARGIN_M
        hi = pts.max(axis=0) + ROOM_MARGIN_M
        self.room_min, self.room_max = lo, hi
        size = hi - lo
        # texture resolution: fine enough close up, bounded for huge tracks
        floor_res = max(0.005, float(size.max()) / 4096)
        wall_res = max(0.02, float(size.max()) / 4096)
        z_top = ROOM_HEIGHT_M
        x0, y0 = lo
        x1, y1 = hi
        ex, ey, ez = np.eye(3)
        quads: list[_TexturedQuad] = []
        # floor: texture top-left at (x0, y1) so columns run +x and rows run -y (seen from above)
        quads.append(
            _TexturedQuad(
                np.array([x0, y1, 0.0]),
                ex,
                -ey,
                size[0],
                size[1],
                _mip_levels(lit(floor_texture(rng, (size[0], size[1]), floor_res)), 3),
            )
        )
        quads.append(
            _TexturedQuad(
                np.array([x0, y0, z_top]),
                ex,
                ey,
                size[0],
                size[1],
                [lit(ceiling_texture(rng, (size[0], size[1]), wall_res))],
            )
        )
        # four walls, textures seen from inside, row 0 at the top
        walls = [
            (np.array([x1, y1, z_top]), -ey, size[1]),  # far wall (x = x1), seen looking +x
            (np.array([x0, y0, z_top]), ey, size[1]),  # back wall (x = x0)
            (np.array([x0, y1, z_top]), ex, size[0]),  # left wall (y = y1)
            (np.array([x1, y0, z_top]), -ex, size[0]),  # right wall (y = y0)
        ]
        for origin, axis_u, length in walls:
            quads.append(
                _TexturedQuad(
                    origin,
                    axis_u,
                    -ez,
                    length,
                    z_top,
                    [lit(wall_texture(rng, length, z_top, wall_res))],
                )
            )
        self._room = quads
        # gates: four bars, each a box from the gate plane (its approach face, where the marker
        # sits, so the marker pose is the gate pose) GATE_DEPTH_M toward the exit side; the
        # plate is a textured quad in the gate plane
        plates: dict[tuple[str, int], list[np.ndarray]] = {}
        self._gates = []
        for gate in self.track.gates:
            key = (gate.marker_dictionary, gate.marker_id)
            if gate.has_marker and key not in plates:
                plates[key] = [lit(level) for level in marker_plate_levels(*key)]
            h = gate.outer_size / 2.0
            bw = gate.bar_width
            r, u = gate.right, gate.up
            c = gate.position

            def rect(r0: float, r1: float, u0: float, u1: float) -> np.ndarray:
                return np.array(
                    [
                        c + r0 * r + u0 * u,
                        c + r1 * r + u0 * u,
                        c + r1 * r + u1 * u,
                        c + r0 * r + u1 * u,
                    ]
                )

            fronts = [
                rect(-h, h, h - bw, h),
                rect(-h, h, -h, -h + bw),
                rect(-h, -h + bw, -h + bw, h - bw),
                rect(h - bw, h, -h + bw, h - bw),
            ]
            depth = gate.normal * GATE_DEPTH_M
            sides = []  # (corners, a point on the face, outward normal)
            for front in fronts:
                centre = front.mean(axis=0)
                for i in range(4):
                    a, b = front[i], front[(i + 1) % 4]
                    mid = (a + b) / 2
                    outward = (mid - centre) / np.linalg.norm(mid - centre)
                    sides.append((np.array([a, b, b + depth, a + depth]), mid, outward))
            bars = _GateBars(fronts=fronts, backs=[f + depth for f in fronts], sides=sides)
            plate = None  # a gate without a marker is its bare frame
            if gate.has_marker:
                plate_m = (
                    gate.marker_size
                    * plate_cells(gate.marker_dictionary)
                    / marker_cells(gate.marker_dictionary)
                )
                origin = gate.marker_center - r * plate_m / 2 + u * plate_m / 2
                plate = _TexturedQuad(origin, r, -u, plate_m, plate_m, plates[key])
            # the frame's paint (the track's colour key), lit like everything else
            face_colour = tuple(
                int(v) for v in lit(np.array([[gate.colour_bgr]], np.uint8))[0, 0]
            )
            side = tuple(int(round(c * GATE_SIDE_SHADE)) for c in gate.colour_bgr)
            side_colour = tuple(int(v) for v in lit(np.array([[side]], np.uint8))[0, 0])
            self._gates.append((gate, bars, plate, face_colour, side_colour))
        if self._gates:  # the first gate's, for tests that look for the frame's pixels
            self._gate_colour, self._gate_side_colour = self._gates[0][3], self._gates[0][4]
        self._plate_back_colour = tuple(
            int(v) for v in lit(np.array([[PLATE_BACK_BGR]], np.uint8))[0, 0]
        )
        self._room_template = np.empty((self.room_size[1], self.room_size[0], 3), np.uint8)
        self._room_template[:] = CANVAS_FILL_BGR

    def _build_photometry(self) -> None:
        p = self.lighting
        x = np.arange(256, dtype=np.float64) / 255.0
        lut = np.empty((256, 1, 3), np.uint8)
        for ch in range(3):
            y = 255.0 * p.brightness * p.colour_gain_bgr[ch] * np.power(x, p.gamma) + p.black_level
            lut[:, 0, ch] = np.clip(np.round(y), 0, 255).astype(np.uint8)
        self._lut = lut
        # the preset's brightness, colour cast and tone curve act on the scene radiance, so they
        # are baked into the textures once instead of costing a LUT pass per frame
        w, h = self.width, self.height
        k = self.calibration.camera_matrix
        us, vs = np.meshgrid(
            (np.arange(w) - k[0, 2]) / k[0, 0], (np.arange(h) - k[1, 2]) / k[1, 1]
        )
        r2 = us**2 + vs**2
        r2_corner = float(r2.max())
        vig = 1.0 - p.vignetting * (r2 / r2_corner)
        self._vignette = np.repeat(np.round(vig * 255.0).astype(np.uint8)[..., None], 3, axis=2)
        # a small bank of noise fields, cropped at a random offset each frame: independent-looking
        # noise per frame for the price of an addition
        self._noise_pad = 32
        self._noise_bank = []
        if self.noise and p.noise_sigma > 0:
            for _ in range(3):
                field = np.empty((h + self._noise_pad, w + self._noise_pad, 3), np.int16)
                # OpenCV's generator is ~10x faster than numpy's normal; seed it from ours
                cv2.setRNGSeed(int(self._rng.integers(1, 2**31)))
                cv2.randn(field, 0.0, p.noise_sigma)
                self._noise_bank.append(field)

    def _apply_lighting(self, texture: np.ndarray) -> np.ndarray:
        return cv2.LUT(texture, self._lut)

    # ---- rendering ---------------------------------------------------------------------

    def render(
        self,
        position: np.ndarray,
        yaw_rad: float,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        velocity_world: np.ndarray = np.zeros(3),
        yaw_rate_radps: float = 0.0,
    ) -> np.ndarray:
        """Render the camera image of a drone.

        The image is height x width x 3 uint8 BGR, lens distortion applied. The drone has
        base_link at `position` (world, m) and attitude yaw/roll/pitch, moving with
        velocity_world (m/s) and yaw_rate_radps during the exposure.
        """
        position = np.asarray(position, dtype=float).reshape(-1)
        velocity = np.asarray(velocity_world, dtype=float).reshape(-1)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be 3 finite numbers, got {position!r}")
        if velocity.shape != (3,) or not np.all(np.isfinite(velocity)):
            raise ValueError(f"velocity_world must be 3 finite numbers, got {velocity!r}")
        for name, value in (
            ("yaw_rad", yaw_rad),
            ("roll_rad", roll_rad),
            ("pitch_rad", pitch_rad),
            ("yaw_rate_radps", yaw_rate_radps),
        ):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        r, t = world_to_optical(
            position, yaw_rad, roll_rad, pitch_rad, self.camera_pitch_rad, self.camera_offset_m
        )
        room = self._room_template.copy()
        for quad in self._room:
            self._draw_textured(room, self.room_k, quad, r, t)
        canvas = cv2.resize(room, self.canvas_size, interpolation=cv2.INTER_LINEAR)
        k = self.canvas_k
        cam_world = -r.T @ t
        order = sorted(
            self._gates, key=lambda g: -float(np.linalg.norm(g[0].position - cam_world))
        )
        for gate, bars, plate, face_colour, side_colour in order:
            # painter's order within a gate: from the approach side the bars' sides lie behind
            # their front faces, which the plate covers; from the exit side the plate lies
            # behind the sides, which lie behind the back faces. Sides facing away are culled.
            approach = (cam_world - gate.position) @ gate.normal < 0
            if not approach and plate is not None:
                self._draw_solid(canvas, k, plate.corners(), r, t, self._plate_back_colour)
            for corners, point, outward in bars.sides:
                if (cam_world - point) @ outward > 0:
                    self._draw_solid(canvas, k, corners, r, t, side_colour)
            for face in bars.fronts if approach else bars.backs:
                self._draw_solid(canvas, k, face, r, t, face_colour)
            if approach and plate is not None:
                self._draw_textured(canvas, k, plate, r, t, antialias=True)
        image = cv2.remap(
            canvas, self._map1, self._map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        if self.motion_blur:
            blur = self.blur_vector_px(
                position, yaw_rad, roll_rad, pitch_rad, velocity, yaw_rate_radps
            )
            image = _directional_blur(image, blur)
        image = cv2.multiply(image, self._vignette, scale=1.0 / 255.0)
        if self._noise_bank:
            i = int(self._rng.integers(len(self._noise_bank)))
            oy, ox = (int(v) for v in self._rng.integers(0, self._noise_pad + 1, 2))
            noise = self._noise_bank[i][oy : oy + self.height, ox : ox + self.width]
            image = cv2.add(image, noise, dtype=cv2.CV_8U)
        return image

    def blur_vector_px(
        self,
        position: np.ndarray,
        yaw_rad: float,
        roll_rad: float,
        pitch_rad: float,
        velocity_world: np.ndarray,
        yaw_rate_radps: float,
    ) -> np.ndarray:
        """Return the image-space motion (du, dv) in px during the exposure.

        The motion is that of the scene point at the image centre, at the depth of the nearest
        gate in view (what the detector cares about) or 3 m.
        """
        exposure = self.lighting.exposure_s
        if exposure <= 0:
            return np.zeros(2)
        r, t = world_to_optical(
            position, yaw_rad, roll_rad, pitch_rad, self.camera_pitch_rad, self.camera_offset_m
        )
        depth = 3.0
        for gate in self.track.gates:
            p = r @ gate.position + t
            if p[2] > 0.2 and abs(p[0]) < 0.6 * p[2] and abs(p[1]) < 0.5 * p[2]:
                depth = min(depth, float(p[2]))
        depth = max(depth, 0.3)
        point = r.T @ (np.array([0.0, 0.0, depth]) - t)
        half = 0.5 * exposure
        ends = []
        for sign in (-1.0, 1.0):
            rs, ts = world_to_optical(
                position + sign * half * np.asarray(velocity_world, float),
                yaw_rad + sign * half * yaw_rate_radps,
                roll_rad,
                pitch_rad,
                self.camera_pitch_rad,
                self.camera_offset_m,
            )
            q = rs @ point + ts
            ends.append(
                np.array([self.canvas_k[0, 0] * q[0] / q[2], self.canvas_k[1, 1] * q[1] / q[2]])
            )
        return ends[1] - ends[0]

    @staticmethod
    def _level_for_footprint(
        k: np.ndarray, quad: _TexturedQuad, r: np.ndarray, t: np.ndarray
    ) -> np.ndarray:
        """Pick the mip level for a large plane.

        Texels no finer than 1.5x the footprint of a pixel at the plane's nearest visible point
        (there the texture matters most; farther away a coarser level would do, but a plane gets
        one level).
        """
        normal = np.cross(quad.axis_u, quad.axis_v)
        cam_world = -r.T @ t
        plane_dist = abs(float((cam_world - quad.origin) @ normal))
        foot = (
            r @ (cam_world - plane_dist * normal * np.sign((cam_world - quad.origin) @ normal)) + t
        )
        cam = quad.corners() @ r.T + t
        nearest = float(np.min(np.linalg.norm(cam, axis=1)))
        if foot[2] > NEAR_M and abs(foot[0]) < foot[2] and abs(foot[1]) < foot[2]:
            nearest = plane_dist  # looking at the plane's closest point
        footprint = max(nearest, NEAR_M) / k[0, 0]
        chosen = quad.levels[0]
        for level in quad.levels:
            if quad.size_u_m / level.shape[1] <= 1.5 * footprint:
                chosen = level
        return chosen

    @staticmethod
    def _project(k: np.ndarray, cam_points: np.ndarray) -> np.ndarray:
        return np.stack(
            [
                k[0, 0] * cam_points[:, 0] / cam_points[:, 2] + k[0, 2],
                k[1, 1] * cam_points[:, 1] / cam_points[:, 2] + k[1, 2],
            ],
            axis=1,
        )

    def _clip_project(
        self, k: np.ndarray, world_points: np.ndarray, r: np.ndarray, t: np.ndarray
    ) -> np.ndarray | None:
        cam = world_points @ r.T + t
        poly = _clip_polygon(cam, self._clip_planes)
        if len(poly) < 3:
            return None
        return self._project(k, poly)

    def _draw_solid(
        self,
        canvas: np.ndarray,
        k: np.ndarray,
        corners: np.ndarray,
        r: np.ndarray,
        t: np.ndarray,
        colour: tuple[int, int, int],
    ) -> None:
        pix = self._clip_project(k, corners, r, t)
        if pix is None:
            return
        cv2.fillConvexPoly(canvas, np.round(pix * 16).astype(np.int32), colour, cv2.LINE_AA, 4)

    def _draw_textured(
        self,
        canvas: np.ndarray,
        k: np.ndarray,
        quad: _TexturedQuad,
        r: np.ndarray,
        t: np.ndarray,
        antialias: bool = False,
    ) -> None:
        """Paint a textured quad.

        antialias (for markers): pick the mip level and supersample so edges get
        coverage-weighted values, which keeps sub-pixel corner positions exact (plain bilinear
        sampling of a minified texture snaps edges to whole pixels).
        """
        corners = quad.corners()
        pix = self._clip_project(k, corners, r, t)
        if pix is None:
            return
        ch, cw = canvas.shape[:2]
        x0 = max(0, int(math.floor(pix[:, 0].min())))
        y0 = max(0, int(math.floor(pix[:, 1].min())))
        x1 = min(cw, int(math.ceil(pix[:, 0].max())) + 1)
        y1 = min(ch, int(math.ceil(pix[:, 1].max())) + 1)
        if x1 <= x0 or y1 <= y0:
            return
        w, h = x1 - x0, y1 - y0
        ss = 1
        texture = quad.levels[0]
        if not antialias and len(quad.levels) > 1:
            texture = self._level_for_footprint(k, quad, r, t)
        if antialias:
            ss = 4 if max(w, h) < 100 else 2
            cam = corners @ r.T + t
            if np.all(cam[:, 2] > NEAR_M):
                full = self._project(k, cam)
                edge = max(float(np.linalg.norm(full[i] - full[(i + 1) % 4])) for i in range(4))
                # finest level that is magnified on the supersampled grid (<= 1 texel per sample)
                texture = quad.levels[-1]
                for level in quad.levels:
                    if level.shape[1] <= edge * ss:
                        texture = level
                        break
        th, tw = texture.shape[:2]
        su, sv = quad.size_u_m / tw, quad.size_v_m / th
        # texel (s, v) centre sits at origin + axis_u * (s + 0.5) * su + axis_v * (v + 0.5) * sv
        a = quad.axis_u * su
        b = quad.axis_v * sv
        o = quad.origin + 0.5 * (a + b)
        plane = np.column_stack([r @ a, r @ b, r @ o + t])
        # canvas pixel (x, y) -> supersampled ROI pixel ((x - x0 + 0.5) * ss - 0.5, ...)
        to_roi = np.array(
            [[ss, 0.0, (0.5 - x0) * ss - 0.5], [0.0, ss, (0.5 - y0) * ss - 0.5], [0.0, 0.0, 1.0]]
        )
        hom = to_roi @ k @ plane
        if abs(np.linalg.det(hom)) < 1e-12 * np.abs(hom).max() ** 3:
            return  # plane seen edge-on
        warped = cv2.warpPerspective(
            texture, hom, (w * ss, h * ss), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        mask = np.zeros((h * ss, w * ss), np.uint8)
        local = (pix - [x0, y0] + 0.5) * ss - 0.5
        cv2.fillConvexPoly(mask, np.round(local * 16).astype(np.int32), 255, cv2.LINE_8, 4)
        roi = canvas[y0:y1, x0:x1]
        if ss == 1:
            cv2.copyTo(warped, mask, roi)  # writes into the canvas view
            return
        warped = cv2.resize(warped, (w, h), interpolation=cv2.INTER_AREA)
        alpha = cv2.resize(mask, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)[
            ..., None
        ]
        blend = roi.astype(np.float32) + (warped.astype(np.float32) - roi) * (alpha / 255.0)
        roi[:] = np.round(blend).astype(np.uint8)


def _mip_levels(texture: np.ndarray, count: int) -> list[np.ndarray]:
    levels = [texture]
    for _ in range(count - 1):
        h, w = levels[-1].shape[:2]
        if min(h, w) < 4:
            break
        levels.append(cv2.resize(levels[-1], (w // 2, h // 2), interpolation=cv2.INTER_AREA))
    return levels


def _box_blur(image: np.ndarray, n: int, horizontal: bool) -> np.ndarray:
    """Apply a 1-D box filter of n px.

    OpenCV 5.0.0's blur/boxFilter with a size of 2 add 1 DN to every pixel (a black frame comes
    back all 1s), so that size goes through a two-tap separable filter.
    """
    if n <= 1:
        return image
    if n == 2:
        half = np.array([0.5, 0.5], np.float32)
        one = np.array([1.0], np.float32)
        return cv2.sepFilter2D(image, -1, half if horizontal else one, one if horizontal else half)
    return cv2.blur(image, (n, 1) if horizontal else (1, n))


def _directional_blur(image: np.ndarray, motion_px: np.ndarray, max_taps: int = 8) -> np.ndarray:
    """Blur along the motion vector (dx, dy) px.

    A box filter of the segment's length along its major axis when the motion is (near)
    axis-aligned; otherwise a staircase approximation of the line, i.e. a box of length major/n
    along the major axis averaged over n copies shifted along the segment (n ~ |minor| + 1).
    Only box filters and shifted additions, so an oblique blur costs a few ms where a line
    kernel through filter2D costs tens.
    """
    dx, dy = float(motion_px[0]), float(motion_px[1])
    length = math.hypot(dx, dy)
    if length < 1.0:
        return image
    horizontal = abs(dx) >= abs(dy)
    major, minor = (abs(dx), abs(dy)) if horizontal else (abs(dy), abs(dx))
    taps = min(max_taps, int(round(minor)) + 1)
    box = max(1, int(round(major / taps)))
    blurred = _box_blur(image, box, horizontal)
    if taps == 1:
        return blurred
    h, w = image.shape[:2]
    shifts = [
        (int(round(((k + 0.5) / taps - 0.5) * dx)), int(round(((k + 0.5) / taps - 0.5) * dy)))
        for k in range(taps)
    ]
    px = max(abs(sx) for sx, _ in shifts)
    py = max(abs(sy) for _, sy in shifts)
    padded = cv2.copyMakeBorder(blurred, py, py, px, px, cv2.BORDER_REPLICATE)
    acc = np.zeros((h, w, image.shape[2]), np.uint16)
    for sx, sy in shifts:
        # the value at p is the average of the image at p - shift over the exposure
        view = padded[py - sy : py - sy + h, px - sx : px - sx + w]
        cv2.add(acc, view, dst=acc, dtype=cv2.CV_16U)
    return cv2.convertScaleAbs(acc, alpha=1.0 / taps)
