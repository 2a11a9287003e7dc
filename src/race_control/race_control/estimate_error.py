"""How far a pose estimate was from the truth: one definition for report.json and the sweeps.

The runner (tello-race sim: `odom` against `ground_truth`) and the offline loop (the
strategy's estimate against the sim's state) both measure it here, so the race report and a
sweep report the same quantity. Pure Python: no rclpy, no NumPy.

A sample is (t, x, y, z): its stamp in s and a position in `world`, m.
"""

from __future__ import annotations

import bisect
import math
from typing import Any, Sequence

from .report import percentile

Sample = tuple[float, float, float, float]

#: truth samples further apart than this are not interpolated between (a gap in the record:
#: the sim publishes ground_truth at 30 Hz, the offline loop has one at every step)
MAX_TRUTH_GAP_S = 0.2
#: stamps this close are the same instant (the offline loop stamps both with the same world.t)
SAME_STAMP_S = 1e-6


def truth_at(truth: Sequence[Sample], t: float, max_gap_s: float = MAX_TRUTH_GAP_S
             ) -> tuple[float, float, float] | None:
    """Return the true position at stamp t, None where the truth does not tell.

    truth: samples sorted by time. Linear between the two samples around t; None before the
    first sample, after the last, or inside a gap wider than max_gap_s.
    """
    times = [s[0] for s in truth]
    return _truth_at(truth, times, t, max_gap_s)


def _truth_at(truth: Sequence[Sample], times: Sequence[float], t: float, max_gap_s: float
              ) -> tuple[float, float, float] | None:
    i = bisect.bisect_left(times, t - SAME_STAMP_S)
    if i < len(times) and abs(times[i] - t) <= SAME_STAMP_S:
        return truth[i][1], truth[i][2], truth[i][3]
    if i == 0 or i >= len(times):
        return None
    (t0, *p0), (t1, *p1) = truth[i - 1], truth[i]
    if t1 - t0 > max_gap_s:
        return None
    a = (t - t0) / (t1 - t0)
    x, y, z = (v0 + a * (v1 - v0) for v0, v1 in zip(p0, p1))
    return x, y, z


def position_errors_m(estimate: Sequence[Sample], truth: Sequence[Sample],
                      max_gap_s: float = MAX_TRUTH_GAP_S) -> list[float]:
    """Return the distance (m) from each estimated position to the true one at its stamp.

    Estimate samples where the truth does not tell (see truth_at) or with a non-finite
    coordinate are left out. Neither sequence needs to be sorted.
    """
    ordered = sorted(truth, key=lambda s: s[0])
    times = [s[0] for s in ordered]
    errors = []
    for t, *p in estimate:
        true = _truth_at(ordered, times, t, max_gap_s)
        if true is None:
            continue
        d = math.dist(p, true)
        if math.isfinite(d):
            errors.append(d)
    return errors


def median_error_m(estimate: Sequence[Sample], truth: Sequence[Sample]) -> float | None:
    """Return the median of position_errors_m (the sweeps' `estimate_error_m`), None for none."""
    errors = sorted(position_errors_m(estimate, truth))
    if not errors:
        return None
    mid = len(errors) // 2
    return errors[mid] if len(errors) % 2 else 0.5 * (errors[mid - 1] + errors[mid])


def error_summary(estimate: Sequence[Sample], truth: Sequence[Sample]) -> dict[str, Any] | None:
    """Return report.json's `estimate`: samples and error_m median/p90/max; None for none.

    None when there was no estimate (the paper's strategies have none) or no truth to hold it
    against (a real drone). Errors in m, rounded to 0.001 (percentiles as in report.py).
    """
    errors = position_errors_m(estimate, truth)
    if not errors:
        return None
    return {
        "samples": len(errors),
        "error_m": {
            "median": percentile(errors, 50),
            "p90": percentile(errors, 90),
            "max": round(max(errors), 3),
        },
    }


def across_gate_m(dx: float, dy: float, yaw: float) -> float:
    """Return a horizontal vector's component along a gate's right axis (yaw in rad).

    tello_common.track's definition (right = (sin yaw, -cos yaw, 0)), restated here because
    this module is pure Python and no NumPy.
    """
    return dx * math.sin(yaw) - dy * math.cos(yaw)


def crossing_split(events: Sequence[dict[str, Any]], estimate: Sequence[Sample],
                   truth: Sequence[Sample], gates: Sequence[tuple[Sequence[float], float]],
                   max_gap_s: float = MAX_TRUTH_GAP_S) -> list[dict[str, Any]]:
    """Split where each gate was crossed into what the controller saw and what it did not.

    events: the referee's (`gate_passed` and `collision`, each with `t` and `gate`); gates:
    each gate's (centre, yaw_rad) in `world`. One entry per such event, in order, at its
    instant and in the gate's (right, up) axes (across_gate_m):
    - `true_m`: where the drone was, off the gate's centre (what the referee measures);
    - `estimated_m`: where the estimate put it: the controller's own offset from the centre,
      the tracking part;
    - `error_m`: true minus estimated, the estimate's part.
    A field is None where the truth or the estimate does not tell (no sample within
    max_gap_s; the estimate is interpolated like the truth, truth_at), or the event names no
    gate of `gates`.
    """
    est = sorted(estimate, key=lambda s: s[0])
    tru = sorted(truth, key=lambda s: s[0])
    est_t, tru_t = [s[0] for s in est], [s[0] for s in tru]
    out: list[dict[str, Any]] = []
    for e in events:
        if e.get("type") not in ("gate_passed", "collision"):
            continue
        t, k = float(e["t"]), int(e["gate"])
        gate = gates[k] if 0 <= k < len(gates) else None

        def offset(point: tuple[float, float, float] | None) -> tuple[float, float] | None:
            if point is None or gate is None:
                return None
            (cx, cy, cz), yaw = gate
            return across_gate_m(point[0] - cx, point[1] - cy, yaw), point[2] - cz

        true = offset(_truth_at(tru, tru_t, t, max_gap_s))
        seen = offset(_truth_at(est, est_t, t, max_gap_s))
        out.append({"gate": k, "event": "passed" if e["type"] == "gate_passed" else "collision",
                    "t": t,
                    "true_m": None if true is None else [round(v, 4) for v in true],
                    "estimated_m": None if seen is None else [round(v, 4) for v in seen],
                    "error_m": None if true is None or seen is None
                    else [round(a - b, 4) for a, b in zip(true, seen)]})
    return out
