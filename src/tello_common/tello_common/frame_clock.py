"""When a video frame was captured, from when it arrived and its number in the stream (pure).

The Tello's video carries no capture time, and its latency wanders (0.15-0.35 s, buffers
filling and draining); a filter that takes every frame as `latency_s` old misplaces a sighting
by what the drone moved and turned in the difference. The camera, though, captures at a fixed
rate: frame n is captured at c0 + n x frame_period_s, and arrives at that plus its latency,
which is never below `min_latency_s`. So arrival - n x period, at its smallest so far, is
c0 + min_latency_s: the capture instant of every frame follows, up to how far the smallest
latency seen so far is above the true smallest.

The frame number must count the frames the camera took, dropped ones included (an H.264
stream's frame_num does; a count of decoded frames does not).
"""
from __future__ import annotations

import math


class FrameClock:
    """Capture instants of numbered frames from their arrival instants."""

    def __init__(self, frame_period_s: float, min_latency_s: float) -> None:
        if not (math.isfinite(frame_period_s) and frame_period_s > 0.0):
            raise ValueError(f"frame_period_s must be > 0, got {frame_period_s!r}")
        if not (math.isfinite(min_latency_s) and min_latency_s >= 0.0):
            raise ValueError(f"min_latency_s must be >= 0, got {min_latency_s!r}")
        self.frame_period_s = float(frame_period_s)
        self.min_latency_s = float(min_latency_s)
        self._floor: float | None = None     # min over frames of arrival - n x period

    def capture_s(self, frame_number: int, arrival_s: float) -> float:
        """Take one frame's arrival; return its estimated capture instant."""
        if not math.isfinite(arrival_s):
            raise ValueError(f"arrival_s must be finite, got {arrival_s!r}")
        offset = arrival_s - frame_number * self.frame_period_s
        if self._floor is None or offset < self._floor:
            self._floor = offset
        return self._floor - self.min_latency_s + frame_number * self.frame_period_s

    def latency_s(self, frame_number: int, arrival_s: float) -> float:
        """Return the estimated latency of a frame already taken by `capture_s`."""
        return arrival_s - (self._floor - self.min_latency_s
                            + frame_number * self.frame_period_s)
