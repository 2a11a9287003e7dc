"""Marker corners from the marker's four outer edges: sub-pixel edge points along each side,
a straight line through them in undistorted coordinates, corners where the lines meet.

Why: a corner found by cornerSubPix rests on the few pixels around it, where the blur of the
neighbouring bit cells pulls it inwards (the marker looks smaller, so farther away: a depth bias
of ~1 % on the 30-60 px markers a Tello sees at 1-2.5 m). An edge line rests on every pixel of a
side, and the outer edge of the black border always has the white quiet zone outside it and the
black border module inside, so its profile does not depend on the marker's bits. Each edge
point is the centroid of the rising (dark -> light) intensity gradient across the edge within
half a module: unbiased for a symmetric blur, and robust to sensor noise where a single
gradient peak is not.

Vectorised over the four sides (a per-frame cost of a few hundred microseconds in Python).
"""
from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

STEP_PX = 0.25        # finest sampling step across the edge
MAX_OFFSETS = 24      # samples across an edge at most
MAX_SAMPLES = 40      # samples along a side at most


@lru_cache(maxsize=1024)
def _grid(n_samples: int, n_offsets: int, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ts = np.linspace(0.15, 0.85, n_samples)
    offsets = (np.arange(n_offsets) - (n_offsets - 1) / 2.0) * step
    mids = offsets[:-1] + step / 2
    return ts, offsets, mids


def _fit_lines(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(4, 3) lines a x + b y = c, total least squares through each side's weighted points."""
    wsum = weights.sum(axis=1, keepdims=True)
    mean = (points * weights[..., None]).sum(axis=1) / wsum
    q = (points - mean[:, None, :]) * np.sqrt(weights)[..., None]
    cxx = np.einsum("ij,ij->i", q[..., 0], q[..., 0])
    cxy = np.einsum("ij,ij->i", q[..., 0], q[..., 1])
    cyy = np.einsum("ij,ij->i", q[..., 1], q[..., 1])
    theta = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)     # direction of each side
    a, b = -np.sin(theta), np.cos(theta)
    return np.column_stack([a, b, a * mean[:, 0] + b * mean[:, 1]])


def refine_corners_by_edges(gray: np.ndarray, origin: np.ndarray, corners: np.ndarray, camera_matrix: np.ndarray,
                            distortion: np.ndarray, modules: int) -> np.ndarray | None:
    """Refined (4, 2) distorted-pixel corners (TL TR BR BL) of the full image, or None when a
    side shows too little edge (occluded, blurred away): the caller keeps its corners.

    `gray` is a window of the full image whose top-left pixel is at `origin` (x, y); it must
    hold the marker plus a few pixels (samples beyond it repeat the border)."""
    corners = np.asarray(corners, dtype=np.float64).reshape(4, 2) - origin
    nxt = corners[[1, 2, 3, 0]]
    side = nxt - corners
    lengths = np.sqrt((side * side).sum(axis=1))
    if lengths.min() < 4.0:
        return None
    module = float(lengths.mean()) / modules
    normals = np.column_stack([side[:, 1], -side[:, 0]]) / lengths[:, None]
    # outward: ArUco orders corners clockwise in the image, but do not rely on it
    if float(((corners + nxt) / 2 - corners.mean(axis=0)).ravel() @ normals.ravel()) < 0:
        normals = -normals

    # enough samples for a sub-pixel line, few enough to stay cheap on big markers
    n_s = int(min(MAX_SAMPLES, max(6, lengths.min() / 1.5)))
    reach = min(6.0, max(1.5, 0.5 * module))
    step = max(STEP_PX, 2 * reach / MAX_OFFSETS)
    ts, offsets, mids = _grid(n_s, int(round(2 * reach / step)) + 1, step)
    base = corners[:, None, :] + ts[None, :, None] * side[:, None, :]                       # (4, S, 2)
    pts = (base[:, :, None, :] + offsets[None, None, :, None] * normals[:, None, None, :]).astype(np.float32)
    prof = cv2.remap(gray.astype(np.float32), pts[..., 0].reshape(1, -1), pts[..., 1].reshape(1, -1),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(4, n_s, len(offsets))
    grad = np.maximum(prof[..., 1:] - prof[..., :-1], 0.0)                                   # rising only
    weight = grad.sum(axis=2)                                                               # (4, S)
    off = (grad @ mids) / np.maximum(weight, 1e-9)
    # a sample without a clear rising edge (glare, blur, the bar behind) does not vote
    good = (weight > 5.0) & (weight > 0.4 * weight.mean(axis=1, keepdims=True))
    if good.sum(axis=1).min() < 4:
        return None
    edge = base + off[..., None] * normals[:, None, :] + origin                              # (4, S, 2)
    # straight in undistorted (normalised) coordinates: lens distortion bends long edges
    und = cv2.undistortPoints(edge.reshape(-1, 1, 2), camera_matrix, distortion).reshape(4, n_s, 2)
    lines = _fit_lines(und, good.astype(np.float64))
    # corner i is where side i-1 (corner i-1 -> i) meets side i (corner i -> i+1)
    prev = lines[[3, 0, 1, 2]]
    a1, b1, c1 = prev[:, 0], prev[:, 1], prev[:, 2]
    a2, b2, c2 = lines[:, 0], lines[:, 1], lines[:, 2]
    det = a1 * b2 - a2 * b1
    if np.abs(det).min() < 1e-6:
        return None
    xy = np.column_stack([(c1 * b2 - c2 * b1) / det, (a1 * c2 - a2 * c1) / det, np.ones(4)])
    pix, _ = cv2.projectPoints(xy, np.zeros(3), np.zeros(3), camera_matrix, distortion)
    return pix.reshape(4, 2)
