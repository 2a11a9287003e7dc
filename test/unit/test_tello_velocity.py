"""The Tello's velocity estimate filtered between its 10 Hz, whole-dm/s state messages."""
from __future__ import annotations

import math

import numpy as np
import pytest

from race_control.tello_velocity import TelloVelocityTracker

DEAD, LAG = 0.3, 0.2


def _tello(commands, gain: float, yaw_rate: float, until: float, dt: float = 0.001):
    """Return the Tello's own estimate (times, body velocity (n, 2)) every dt.

    Its world velocity follows gain x the body command (first order) while the body turns at
    yaw_rate.
    """
    t, yaw, v = 0.0, 0.0, np.zeros(2)
    times, body = [], []
    while t < until:
        cmd = next((c for when, c in reversed(commands) if when <= t - DEAD), np.zeros(4))
        c, s = math.cos(yaw), math.sin(yaw)
        target = gain * np.array([c * cmd[0] - s * cmd[1], s * cmd[0] + c * cmd[1]])
        v += (target - v) * (1.0 - math.exp(-dt / LAG))
        yaw += yaw_rate * dt
        t += dt
        c, s = math.cos(yaw), math.sin(yaw)
        times.append(t)
        body.append(np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]]))
    return np.array(times), np.array(body)


def _fly(tracker: TelloVelocityTracker, commands, gain: float, yaw_rate: float,
         tracker_yaw_rate: float, until: float = 3.0) -> tuple[float, float]:
    """Feed 10 Hz rounded messages; return the worst error (tracked, held) after 0.5 s."""
    times, body = _tello(commands, gain, yaw_rate, until)
    held = None
    worst_tracked = worst_held = 0.0
    next_message = 0.1
    for t, v in zip(times[::10], body[::10]):     # checked every 0.01 s
        if t >= next_message - 1e-9:
            next_message += 0.1
            held = np.round(v * 10.0) / 10.0
            tracker.measure(t, held, commands, gain, tracker_yaw_rate)
        if t < 0.5 or held is None:
            continue
        worst_tracked = max(worst_tracked,
                            float(np.linalg.norm(tracker.at(t, commands, gain) - v)))
        worst_held = max(worst_held, float(np.linalg.norm(held - v)))
    return worst_tracked, worst_held


def _tracker(**kw) -> TelloVelocityTracker:
    args = {"measurement_noise_mps": 0.03, "model_noise_mps": 0.1, "dead_time_s": DEAD,
            "response_time_s": LAG}
    args.update(kw)
    return TelloVelocityTracker(**args)


def test_a_step_in_the_command_is_followed_between_messages_not_held():
    """0.8 / -0.4 m/s from 1 s: held, a message is up to 0.1 s old in the steepest part."""
    commands = [(0.0, np.zeros(4)), (1.0, np.array([0.8, -0.4, 0.0, 0.0]))]
    tracked, held = _fly(_tracker(), commands, 1.0, 0.0, 0.0)
    assert held > 0.3
    assert tracked < 0.06


def test_at_a_steady_speed_the_commands_take_out_part_of_the_rounding():
    """0.64 m/s reads 0.6 in every message: the rc response (gain known) says 0.64."""
    commands = [(0.0, np.array([0.8, 0.0, 0.0, 0.0]))]
    tracker = _tracker()
    _fly(tracker, commands, 0.8, 0.0, 0.0, until=3.0)
    v = tracker.at(3.0, commands, 0.8)
    assert abs(v[0] - 0.64) < 0.03        # the message alone: 0.04 off, for good
    assert abs(v[1]) < 1e-9


def test_while_the_tello_turns_its_velocity_turns_the_other_way_in_the_body():
    """Forward 0.8 m/s held in the world while the body yaws at 1 rad/s (a gate's turn)."""
    commands = [(0.0, np.array([0.8, 0.0, 0.0, 0.0]))]
    turned, _ = _fly(_tracker(), commands, 1.0, 1.0, tracker_yaw_rate=1.0)
    unturned, _ = _fly(_tracker(), commands, 1.0, 1.0, tracker_yaw_rate=0.0)
    assert turned < 0.06
    assert unturned > turned + 0.02


def test_an_old_instant_reads_the_same_after_newer_messages_and_a_replay_is_ignored():
    """The pose filter's rewound sightings ask for past instants: the answer must not move."""
    commands = [(0.0, np.zeros(4)), (0.5, np.array([0.6, 0.2, 0.0, 0.0]))]
    tracker = _tracker()
    for k in range(1, 11):
        tracker.measure(0.1 * k, np.array([0.1 * k, 0.0]), commands, 1.0)
    before = tracker.at(0.75, commands, 1.0)
    for k in range(11, 15):
        tracker.measure(0.1 * k, np.array([0.6, 0.2]), commands, 1.0)
    tracker.measure(0.9, np.array([5.0, 5.0]), commands, 1.0)      # older than the last
    assert np.allclose(tracker.at(0.75, commands, 1.0), before)
    assert tracker.source_stamp(0.75) == pytest.approx(0.7)
    assert tracker.at(0.05, commands, 1.0) is None


@pytest.mark.parametrize("field, value", [("measurement_noise_mps", 0.0),
                                          ("model_noise_mps", float("nan")),
                                          ("response_time_s", -1.0),
                                          ("dead_time_s", -0.1)])
def test_a_bad_noise_or_response_is_rejected_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        _tracker(**{field: value})
