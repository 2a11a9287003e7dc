"""The Tello's own velocity estimate between and at its state messages (pure: NumPy, no rclpy).

The state message carries the velocity the Tello flies on at 10 Hz in whole dm/s: held between
messages it is up to 0.1 s old while the drone weaves, and rounded by up to 0.05 m/s, as much
as the flow bias the pose filter has to learn from the sightings. The Tello holds that estimate
at the command (a command acts `dead_time_s` after it is sent; the velocity then follows
`rc_gain` x command with a first-order lag of `response_time_s`), so the commands predict it
between messages, and each message measures it (a Kalman filter per body axis: the rounding is
the measurement's noise, what the model misses its process noise). Between messages its
estimate is the last one carried on through the commands, as `carry_velocity_on` carries a raw
message; at a message it is that prediction corrected by the message, not the message itself.

It depends only on the messages and the commands, never on the pose filter's state, so the pose
filter can ask for any instant of the last `history_s` (its rewound sightings replay old steps)
and get the same answer.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

#: the simulation step of the rc response between messages, s
_STEP_S = 0.02


@dataclass
class _Posterior:
    stamp_s: float
    velocity_mps: np.ndarray     # (forward, left) after the message at stamp_s
    variance: float              # per axis, m^2/s^2
    yaw_rate_radps: float        # the turn the messages showed up to stamp_s


class TelloVelocityTracker:
    """The Tello's velocity estimate (forward, left) from its messages and the commands sent."""

    def __init__(self, measurement_noise_mps: float, model_noise_mps: float,
                 dead_time_s: float, response_time_s: float, history_s: float = 1.5) -> None:
        for name, value in (("measurement_noise_mps", measurement_noise_mps),
                            ("model_noise_mps", model_noise_mps),
                            ("response_time_s", response_time_s), ("history_s", history_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not (math.isfinite(dead_time_s) and dead_time_s >= 0.0):
            raise ValueError(f"dead_time_s must be >= 0, got {dead_time_s!r}")
        self.measurement_noise_mps = float(measurement_noise_mps)
        self.model_noise_mps = float(model_noise_mps)
        self.dead_time_s = float(dead_time_s)
        self.response_time_s = float(response_time_s)
        self.history_s = float(history_s)
        self._posteriors: deque[_Posterior] = deque()

    @property
    def started(self) -> bool:
        return bool(self._posteriors)

    def _carry(self, post: _Posterior, t: float, commands: Sequence[tuple[float, np.ndarray]],
               rc_gain: float, yaw_rate_radps: float) -> tuple[np.ndarray, float]:
        """Return (velocity, variance) at t, carried on from `post` through the commands.

        `commands`: (sent at, [forward, left, up, yaw rate]), oldest first, the first one in
        force at post.stamp_s - dead_time_s (PoseEstimator.commands_since). The Tello holds
        its velocity in the world, so while it turns at yaw_rate_radps the velocity turns the
        other way in the body (0.8 m/s at 1 rad/s: 0.08 m/s in 0.1 s).
        """
        v, var = post.velocity_mps.copy(), post.variance
        now, j = post.stamp_s, 0
        q = self.model_noise_mps ** 2
        while now < t - 1e-9:
            while j + 1 < len(commands) and commands[j + 1][0] + self.dead_time_s <= now + 1e-9:
                j += 1
            # a step ends where the next command starts to act: the response is exact there
            end = t if j + 1 >= len(commands) else min(t, commands[j + 1][0] + self.dead_time_s)
            dt = min(_STEP_S, end - now)
            keep = math.exp(-dt / self.response_time_s)
            turn = -yaw_rate_radps * dt
            c, s = math.cos(turn), math.sin(turn)
            v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])
            v += (rc_gain * commands[j][1][:2] - v) * (1.0 - keep)
            var = keep * keep * var + q * dt
            now += dt
        return v, var

    def _before(self, t: float) -> _Posterior | None:
        for post in reversed(self._posteriors):
            if post.stamp_s <= t:
                return post
        return None

    def measure(self, stamp_s: float, velocity_mps: np.ndarray,
                commands: Sequence[tuple[float, np.ndarray]], rc_gain: float,
                yaw_rate_radps: float = 0.0) -> None:
        """Take a state message's (forward, left) velocity at stamp_s.

        `commands` as for `at`, from the previous message's stamp - dead_time_s;
        yaw_rate_radps: the turn since the previous message, over its interval. A message no
        newer than the last one taken is ignored (a replay).
        """
        z = np.asarray(velocity_mps, float)[:2]
        last = self._posteriors[-1] if self._posteriors else None
        if last is not None and stamp_s <= last.stamp_s:
            return
        if last is None or stamp_s - last.stamp_s > self.history_s:
            # nothing to carry on from: the message itself, at its own noise
            post = _Posterior(stamp_s, z.copy(), self.measurement_noise_mps ** 2, yaw_rate_radps)
        else:
            v, var = self._carry(last, stamp_s, commands, rc_gain, yaw_rate_radps)
            gain = var / (var + self.measurement_noise_mps ** 2)
            post = _Posterior(stamp_s, v + gain * (z - v), (1.0 - gain) * var, yaw_rate_radps)
        self._posteriors.append(post)
        while len(self._posteriors) > 2 and self._posteriors[1].stamp_s < stamp_s - self.history_s:
            self._posteriors.popleft()

    def source_stamp(self, t: float) -> float | None:
        """Return the stamp of the message `at(t)` carries on from (None: none yet)."""
        post = self._before(t)
        return None if post is None else post.stamp_s

    def at(self, t: float, commands: Sequence[tuple[float, np.ndarray]],
           rc_gain: float) -> np.ndarray | None:
        """Return the Tello's velocity estimate (forward, left) at t; None before any message.

        `commands` from the stamp of the message it carries on from (`source_stamp(t)`)
        minus dead_time_s.
        """
        post = self._before(t)
        if post is None:
            return None
        return self._carry(post, t, commands, rc_gain, post.yaw_rate_radps)[0]
