"""Why a race hit a bar: the estimate against the truth at each collision (pure: NumPy, no rclpy).

For a race flown by race_control.offline (which records the true and estimated trajectories,
every sighting the estimate judged and the Tello's true and estimated flow bias), each
collision the referee saw gets: the estimate's error split along the gate's normal and across
it (+ right, the direction that decides which bar is hit), how long the estimate had gone
without an accepted sighting, and of which gate that sighting was, the drone's speed, and the
flow bias across the gate, true and as the filter had learned it. `python -m
race_control.offline --explain` prints them.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class CollisionReport:
    """One bar hit, and the state of the estimate when it happened."""

    t_s: float
    gate: int
    bars: tuple[str, ...]
    #: where the drone was in the opening (the referee's), + right of the centre, m
    offset_right_m: float
    #: estimate minus truth, along the gate's normal (+ past the gate), m
    error_along_m: float
    #: estimate minus truth, across the gate, + right, m
    error_right_m: float
    #: since the last accepted sighting of any gate (inf: none yet), s
    blind_s: float
    #: the gate that sighting was of (-1: none)
    last_seen_gate: int
    speed_mps: float
    #: the Tello's flow bias (its velocity estimate minus the truth) across the gate, m/s
    flow_bias_right_mps: float
    #: ... as the filter had learned it
    learned_bias_right_mps: float


def _index(rows: Sequence[Sequence[float]], t: float) -> int:
    """Return the index of the row of `rows` (time first, not empty) at or just after t."""
    times = np.fromiter((r[0] for r in rows), float, len(rows))
    return min(int(np.searchsorted(times, t)), len(rows) - 1)


def _at(rows: Sequence[Sequence[float]], t: float) -> np.ndarray | None:
    """Return the row of `rows` at or just after t, or None when empty."""
    return np.asarray(rows[_index(rows, t)], float) if rows else None


def explain_collisions(result, track) -> list[CollisionReport]:
    """Return a CollisionReport per collision event of an OfflineResult on `track`."""
    out = []
    for event in result.events:
        if event.get("type") != "collision":
            continue
        t = float(event["t"])
        gate = track.gates[int(event["gate"])]
        normal, right = gate.normal[:2], gate.right[:2]
        i = _index(result.trajectory, t)
        truth = np.asarray(result.trajectory[i], float)
        est = _at(result.estimate, t)
        error = (est[1:3] - truth[1:3]) if est is not None else np.full(2, math.nan)
        j = max(0, i - 10)  # the speed over the last third of a second (30 Hz)
        dt = result.trajectory[i][0] - result.trajectory[j][0]
        step = np.subtract(result.trajectory[i][1:3], result.trajectory[j][1:3])
        speed = float(np.linalg.norm(step) / dt) if dt > 0 else 0.0
        seen = [(st, g) for st, ok, g in result.sightings if ok and st <= t]
        last_t, last_gate = seen[-1] if seen else (-math.inf, -1)
        bias = _at(result.flow_bias, t)
        true_b = float(bias[1:3] @ right) if bias is not None else math.nan
        learned_b = float(bias[3:5] @ right) if bias is not None else math.nan
        out.append(CollisionReport(
            t_s=t,
            gate=int(event["gate"]),
            bars=tuple(event.get("bars", ())),
            offset_right_m=float(event.get("offset_m", (math.nan,))[0]),
            error_along_m=float(error @ normal),
            error_right_m=float(error @ right),
            blind_s=t - last_t,
            last_seen_gate=int(last_gate),
            speed_mps=speed,
            flow_bias_right_mps=true_b,
            learned_bias_right_mps=learned_b,
        ))
    return out


def format_collisions(reports: Sequence[CollisionReport]) -> str:
    """Return the reports as a table (one line per collision)."""
    head = ("t s", "gate", "bars", "offset right m", "est err along m", "est err right m",
            "blind s", "last seen", "speed m/s", "bias right m/s", "learned m/s")
    lines = [head]
    for r in reports:
        lines.append((
            f"{r.t_s:.2f}", str(r.gate), ",".join(r.bars), f"{r.offset_right_m:+.3f}",
            f"{r.error_along_m:+.3f}", f"{r.error_right_m:+.3f}", f"{r.blind_s:.2f}",
            str(r.last_seen_gate), f"{r.speed_mps:.2f}", f"{r.flow_bias_right_mps:+.3f}",
            f"{r.learned_bias_right_mps:+.3f}",
        ))
    widths = [max(len(row[k]) for row in lines) for k in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in lines)
