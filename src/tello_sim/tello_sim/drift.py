"""The drone's own velocity estimate and how it drifts: optical flow, height and gyro (no rclpy).

The Tello flies on its estimate; where the estimate is biased, the drone moves off by the bias.
`FlowDrift` holds four Ornstein-Uhlenbeck biases: body x and y velocity (optical flow), vertical
velocity (ToF + baro) and yaw rate (gyro). The flow and height std grow with speed, in dim light
and over a plainer floor; during a flow failure window (drawn per race, artificial light only)
they are failure_factor times larger: the drone slides off much faster than usual.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import flow_bias_std_mps
from .reality import RealismConfig


def _ou(
    value: np.ndarray, sigma: float, correlation_s: float, dt: float, rng: np.random.Generator
) -> np.ndarray:
    """Exact OU step: the stationary std is sigma whatever dt is."""
    decay = math.exp(-dt / correlation_s)
    return value * decay + sigma * math.sqrt(1.0 - decay * decay) * rng.standard_normal(
        value.shape
    )


class FlowDrift:
    """Velocity-estimate biases (estimate minus truth) of one flight."""

    def __init__(
        self,
        config: RealismConfig,
        lighting: str,
        failure_windows: tuple[tuple[float, float], ...],
        seed: int,
    ) -> None:
        self.config = config
        self.failure_windows = failure_windows
        self._rng = np.random.default_rng(seed)
        light = config.drift_artificial_factor if lighting == "artificial" else 1.0
        self.condition_factor = light * (
            1.0 + config.floor_texture_gain * (1.0 - config.floor_texture)
        )
        self.bias_body_xy = np.zeros(2)
        self.bias_vz = np.zeros(1)
        self.bias_yaw_rate = np.zeros(1)

    def failing(self, t: float) -> bool:
        """Return whether the optical flow is in a failure window at time t."""
        return any(a <= t < b for a, b in self.failure_windows)

    def sigma_xy_mps(self, speed_mps: float, t: float) -> float:
        """Stationary std of the flow bias, per axis, at a horizontal speed and time."""
        c = self.config
        failure = c.failure_factor if self.failing(t) else 1.0
        return (
            flow_bias_std_mps(c.drift_xy_hover_mps, c.drift_xy_speed_gain, speed_mps)
            * self.condition_factor
            * failure
        )

    def reset(self) -> None:
        """On the floor (takeoff): the estimate starts clean."""
        self.bias_body_xy[:] = 0.0
        self.bias_vz[:] = 0.0

    def step(self, dt: float, speed_xy_mps: float, speed_z_mps: float, t: float) -> None:
        """Advance every bias by dt."""
        c = self.config
        failure = c.failure_factor if self.failing(t) else 1.0
        self.bias_body_xy = _ou(
            self.bias_body_xy,
            self.sigma_xy_mps(speed_xy_mps, t),
            c.drift_correlation_s,
            dt,
            self._rng,
        )
        sigma_z = (
            c.drift_z_hover_mps + c.drift_z_speed_gain * abs(speed_z_mps)
        ) * self.condition_factor
        self.bias_vz = _ou(self.bias_vz, sigma_z * failure, c.drift_correlation_s, dt, self._rng)
        self.bias_yaw_rate = _ou(
            self.bias_yaw_rate,
            math.radians(c.drift_yaw_degps),
            c.drift_yaw_correlation_s,
            dt,
            self._rng,
        )
