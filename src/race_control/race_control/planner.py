"""A path through the remaining gates, and where on it to fly next (pure: NumPy, no rclpy).

The path enters and leaves every gate along its normal: a straight piece `straight_m` either
side of the gate's centre, joined by cubic Hermite curves whose end tangents are the gate
normals (the first curve starts at the drone, along its velocity or heading). It is sampled
every `spacing_m`; each sample knows which gate comes next along the path.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from tello_common.params import param


@dataclass(frozen=True)
class PlannerConfig:
    """Shape of the path."""

    straight_m: float = param(0.6, "path: straight flight either side of a gate's centre",
                              (0.0, 5.0))
    tangent_scale: float = param(0.9, "path: Hermite tangent length between gates, times the "
                                 "chord", (0.0, 5.0))
    spacing_m: float = param(0.05, "path: distance between its samples", (0.001, 1.0))

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        for name in ("straight_m", "tangent_scale", "spacing_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"planner {name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class Path:
    """A sampled path in `world`.

    Points (N, 3), arc length s (N,), the index of the next gate at each sample (N,) and the
    unit tangent (N, 3).
    """

    points: np.ndarray
    s: np.ndarray
    next_gate: np.ndarray
    tangents: np.ndarray

    @property
    def length_m(self) -> float:
        """Total arc length."""
        return float(self.s[-1]) if len(self.s) else 0.0

    def nearest(self, position: np.ndarray, start: int = 0, window: int = 80) -> int:
        """Index of the sample nearest to `position` in [start, start + window)."""
        end = min(len(self.points), start + window)
        seg = self.points[start:end]
        if len(seg) == 0:
            return len(self.points) - 1
        return start + int(np.argmin(np.sum((seg - position) ** 2, axis=1)))

    def at_distance(self, index: int, ahead_m: float) -> int:
        """Return the sample `ahead_m` further along the path from `index`."""
        target = self.s[index] + ahead_m
        return min(int(np.searchsorted(self.s, target)), len(self.s) - 1)

    def curvature(self, index: int, ahead_m: float) -> float:
        """Mean curvature (1/m) over the next `ahead_m` of path: turned angle over length."""
        j = self.at_distance(index, ahead_m)
        if j <= index:
            return 0.0
        t0, t1 = self.tangents[index], self.tangents[j]
        angle = math.acos(max(-1.0, min(1.0, float(t0 @ t1))))
        return angle / max(self.s[j] - self.s[index], 1e-6)


def _hermite(p0, p1, m0, m1, spacing: float) -> np.ndarray:
    chord = float(np.linalg.norm(p1 - p0))
    n = max(2, int(math.ceil(chord * 1.3 / spacing)) + 1)
    u = np.linspace(0.0, 1.0, n)[:, None]
    h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
    h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _line(p0, p1, spacing: float) -> np.ndarray:
    n = max(2, int(math.ceil(float(np.linalg.norm(p1 - p0)) / spacing)) + 1)
    u = np.linspace(0.0, 1.0, n)[:, None]
    return p0 + u * (p1 - p0)


def gate_normal(yaw_rad: float) -> np.ndarray:
    """Return the horizontal unit normal of a gate (direction of flight through it)."""
    return np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])


def plan_path(start_m: Sequence[float], start_direction: Sequence[float],
              gates: Sequence[tuple[np.ndarray, float]], first_gate: int,
              config: PlannerConfig = PlannerConfig()) -> Path:
    """Plan the path from `start_m` through gates[first_gate:] (each (centre, yaw)).

    It starts along `start_direction` (need not be unit) and ends `straight_m` past the last
    gate.
    """
    sp = config.spacing_m
    pieces: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    pos = np.asarray(start_m, float).copy()
    d = np.asarray(start_direction, float).copy()
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else np.array([1.0, 0.0, 0.0])
    for k in range(first_gate, len(gates)):
        centre, yaw = np.asarray(gates[k][0], float), float(gates[k][1])
        n = gate_normal(yaw)
        a = config.straight_m
        # along-normal position of where we are: already inside the straight piece?
        along = float((pos - centre) @ n)
        inside = -a < along < a and k == first_gate
        if inside and along >= 0.0:
            entry = pos             # past its plane, not yet counted: on along the normal
        else:
            # curve to where the straight piece starts, or, already inside it, to the centre:
            # a straight line from there to the piece's end crossed the gate off centre by
            # offset x straight_m / (straight_m + distance), 7 cm for 12 cm at 0.4 m
            entry = centre if inside else centre - a * n
            chord = float(np.linalg.norm(entry - pos))
            if chord > 1e-6:
                m = config.tangent_scale * chord
                curve = _hermite(pos, entry, d * m, n * m, sp)
                pieces.append(curve[:-1])
                labels.append(np.full(len(curve) - 1, k))
        straight = _line(entry, centre + a * n, sp)
        pieces.append(straight[:-1])
        # the gate counts as next until its centre is behind
        lab = np.where((straight[:-1] - centre) @ n < 0.0, k, k + 1)
        labels.append(lab)
        pos, d = centre + a * n, n
    pieces.append(pos[None, :])
    labels.append(np.array([len(gates)]))
    points = np.vstack(pieces)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    tangents = np.zeros_like(points)
    if len(points) > 1:
        diff = np.gradient(points, axis=0)
        norms = np.linalg.norm(diff, axis=1, keepdims=True)
        tangents = diff / np.where(norms > 1e-9, norms, 1.0)
    return Path(points=points, s=s, next_gate=np.concatenate(labels), tangents=tangents)
