"""The estimate's error against the truth: report.json's `estimate` and the sweeps' median.

One definition (race_control/estimate_error.py) for both: the runner's samples (odom and
ground_truth, different stamps) and the offline loop's (the same stamps) give the same numbers
for the same flight.
"""

from __future__ import annotations

import math

import pytest

from race_control.estimate_error import (
    crossing_split,
    error_summary,
    median_error_m,
    position_errors_m,
    truth_at,
)
from race_control.offline import OfflineResult
from race_control.report import build_report, RaceRecord


def flight(t: float) -> tuple[float, float, float]:
    """Return a true position along a straight line at 0.8 m/s, 1 m up."""
    return 0.8 * t, 0.1 * t, 1.0


def sampled(times, offset=(0.0, 0.0, 0.0)):
    return [(t, *(p + o for p, o in zip(flight(t), offset))) for t in times]


def test_truth_is_interpolated_between_its_samples_and_not_across_a_gap():
    truth = sampled([0.0, 1 / 30, 2 / 30, 1.0])
    x, y, z = truth_at(truth, 0.05)
    assert (x, y, z) == pytest.approx(flight(0.05))
    assert truth_at(truth, 2 / 30) == pytest.approx(flight(2 / 30))  # on a sample
    assert truth_at(truth, 0.5) is None  # between samples 0.93 s apart: no truth there
    assert truth_at(truth, -0.01) is None and truth_at(truth, 1.01) is None


def test_an_estimate_off_by_5_cm_reads_5_cm_at_other_stamps():
    """The runner's case: odom at the controller's ticks, ground_truth at the sim's."""
    truth = sampled([i / 30 for i in range(300)])
    estimate = sampled([0.011 + i / 30 for i in range(290)], offset=(0.03, -0.04, 0.0))
    errors = position_errors_m(estimate, truth)
    assert len(errors) == 290
    assert errors == pytest.approx([0.05] * 290, abs=1e-9)
    summary = error_summary(estimate, truth)
    assert summary == {"samples": 290, "error_m": {"median": 0.05, "p90": 0.05, "max": 0.05}}


def test_samples_without_truth_or_not_finite_are_left_out():
    truth = sampled([i / 30 for i in range(31)])  # 0 .. 1 s
    estimate = sampled([-0.5, 0.5, 2.0]) + [(0.6, math.nan, 0.0, 1.0)]
    assert position_errors_m(estimate, truth) == pytest.approx([0.0])


def test_summary_median_p90_max_and_none_without_an_estimate():
    truth = sampled([i / 30 for i in range(100)])
    # errors 0.01 .. 0.10 m along z, one each
    estimate = [(t, x, y, z + 0.01 * (i + 1)) for i, (t, x, y, z) in
                enumerate(sampled([i / 10 for i in range(10)]))]
    s = error_summary(estimate, truth)
    assert s["samples"] == 10
    assert s["error_m"] == {"median": 0.055, "p90": 0.091, "max": 0.1}
    assert median_error_m(estimate, truth) == pytest.approx(0.055)
    assert error_summary([], truth) is None  # the paper's strategies: no estimate
    assert error_summary(estimate, []) is None  # a real drone: no truth
    assert median_error_m([], truth) is None


def test_the_offline_loop_and_the_report_give_the_same_median():
    """A sweep's estimate_error_m is report.json's estimate.error_m.median (to the mm)."""
    times = [i / 30 for i in range(200)]
    truth = sampled(times)
    estimate = [(t, x + 0.02 * math.sin(t), y + 0.07 * math.cos(3 * t), z)
                for t, x, y, z in truth]
    offline = OfflineResult(trajectory=truth, estimate=estimate)
    report = build_report(RaceRecord("racing_line", "three_gates", 3,
                                     estimate=error_summary(estimate, truth)))
    assert report["estimate"]["samples"] == 200
    assert round(offline.estimate_error_m, 3) == report["estimate"]["error_m"]["median"]
    assert offline.estimate_error_m > 0.01  # not a trivially zero case


def test_a_crossing_is_split_into_the_estimates_offset_and_its_error():
    """At the referee's instant, in the gate's right/up axes: true = estimated + error."""
    # a gate at (2, 0.1, 1) facing +x (yaw 0): its right is -y
    gates = [((2.0, 0.1, 1.0), 0.0), ((4.0, 0.0, 1.0), math.pi / 2)]
    times = [i / 30 for i in range(91)]
    truth = sampled(times)                               # y = 0.1 t, z = 1
    estimate = sampled(times, offset=(0.0, 0.03, 0.01))  # 3 cm left of the truth, 1 cm up
    t = 2.5                                              # 0.8 t = 2.0: the gate's plane
    events = [{"t": t, "type": "gate_passed", "gate": 0, "offset_m": [0.0, 0.0]},
              {"t": 0.5, "type": "takeoff"},
              {"t": 2.0, "type": "collision", "gate": 1},
              {"t": 9.0, "type": "collision", "gate": 0}]   # after the last sample: no truth
    split = crossing_split(events, estimate, truth, gates)
    assert [(s["gate"], s["event"]) for s in split] == \
        [(0, "passed"), (1, "collision"), (0, "collision")]
    first = split[0]
    true_right = -(0.1 * t - 0.1)                        # 0.15 m left of the centre
    assert first["true_m"] == pytest.approx([true_right, 0.0], abs=1e-4)
    assert first["estimated_m"] == pytest.approx([true_right - 0.03, 0.01], abs=1e-4)
    assert first["error_m"] == pytest.approx([0.03, -0.01], abs=1e-4)
    # the second gate faces +y: its right is +x
    assert split[1]["true_m"][0] == pytest.approx(0.8 * 2.0 - 4.0, abs=1e-4)
    assert split[1]["error_m"] == pytest.approx([0.0, -0.01], abs=1e-4)
    # one entry per crossing, told or not: the last is after the truth and the estimate
    assert (split[2]["true_m"], split[2]["estimated_m"], split[2]["error_m"]) == (None,) * 3
    blind = crossing_split(events, [], truth, gates)   # no estimate: where it was, no more
    assert [s["true_m"] for s in blind] == [s["true_m"] for s in split]
    assert all(s["estimated_m"] is None and s["error_m"] is None for s in blind)
    unknown = crossing_split([{"t": t, "type": "gate_passed", "gate": 7}], estimate, truth, gates)
    assert unknown[0]["gate"] == 7 and unknown[0]["true_m"] is None
