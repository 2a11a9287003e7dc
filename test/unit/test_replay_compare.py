"""The replay's comparison of gate poses: from the detector's reset on, the rest apart."""
from __future__ import annotations

from race_control.graph import DETECTOR_RESET
from race_control.replay import compare_gate_poses, reset_stamp_ns


def test_poses_before_the_reset_are_counted_apart():
    recorded = {1: (0.0, 0.0, 1.0), 2: (0.0, 0.0, 1.0), 3: (0.0, 0.0, 1.0), 4: (0.0, 0.0, 1.0)}
    replayed = {2: (0.0, 0.002, 1.0), 3: (0.0, 0.0, 1.0), 4: (0.0, 0.0, 1.0005)}
    g = compare_gate_poses(recorded, replayed, after_ns=2)
    assert (g["recorded"], g["replayed"], g["matched"]) == (2, 2, 2)
    assert g["diff_mm_max"] == 0.5 and g["compared_after_stamp_ns"] == 2
    before = g["before_reset"]
    assert (before["recorded"], before["replayed"], before["matched"]) == (2, 1, 1)
    assert before["only_recorded"] == 1 and before["diff_mm_max"] == 2.0


def test_without_a_reset_every_frame_is_compared():
    g = compare_gate_poses({1: (0.0, 0.0, 1.0)}, {1: (0.0, 0.0, 1.001)})
    assert g["matched"] == 1 and g["diff_mm_max"] == 1.0
    assert g["compared_after_stamp_ns"] is None and "before_reset" not in g


def test_the_reset_note_names_the_frame():
    notes = [{"node": "race_controller", "service": "start", "after_stamp_ns": 9},
             {"node": "gate_detector", "service": DETECTOR_RESET, "after_stamp_ns": 7}]
    assert reset_stamp_ns(notes) == 7
    # a reset before the detector answered anything: every frame counts
    assert reset_stamp_ns([{"service": DETECTOR_RESET, "after_stamp_ns": None}]) == 0
    assert reset_stamp_ns(notes[:1]) is None
