"""The replay's comparison of gate poses, and its wait for each frame's best-effort answer.

Poses from the detector's reset on are compared; the rest are counted apart.
"""
from __future__ import annotations

import time

import pytest

from race_control.graph import DETECTOR_RESET
from race_control.replay import compare_gate_poses, reset_stamp_ns, wait_for_answer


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


def _until(predicate, timeout_s: float) -> bool:
    """Poll the predicate until it holds or the time is up, as the monitor's wait does."""
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= end:
            return False
        time.sleep(0.005)
    return True


def test_a_frame_without_an_answer_is_sent_again_until_answered():
    """The first send and its first resend are lost; the second resend is answered."""
    sends: list[float] = []
    t0 = time.monotonic()

    def send_again() -> None:
        sends.append(time.monotonic() - t0)

    answered, resent = wait_for_answer(_until, lambda: len(sends) >= 2, send_again,
                                       timeout_s=1.0, resend_after_s=0.1)
    assert (answered, resent) == (True, 2)
    assert 0.09 <= sends[0] <= 0.2 and 0.18 <= sends[1] <= 0.35


def test_a_frame_never_answered_gives_up_at_the_timeout():
    sends: list[float] = []
    t0 = time.monotonic()
    answered, resent = wait_for_answer(_until, lambda: False, lambda: sends.append(0.0),
                                       timeout_s=0.5, resend_after_s=0.1)
    took = time.monotonic() - t0
    assert not answered and resent == 4 and 0.45 <= took <= 0.7


def test_an_answer_at_once_sends_nothing_again():
    assert wait_for_answer(_until, lambda: True, lambda: pytest.fail("sent again")) == (True, 0)
