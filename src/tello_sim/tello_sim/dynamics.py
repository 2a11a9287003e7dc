"""Kinematic Tello: what the drone does with `rc a b c d`, takeoff, land, emergency and moves.

The model is deliberately the one that decides whether the paper's strategies succeed:
- rc values (integers, +-100) are turned into body velocities by the rc mapping of docs/design.md
  (tello_common.rc_mapping.rc_to_twist), rotated to the world by the current yaw and followed
  by a first-order response per axis with speed and acceleration limits;
- takeoff climbs to ~0.9 m, land descends, emergency stops the motors (the drone falls), and
  the drone lands by itself after 15 s without any command, as the real one does;
- SDK moves (`forward 50`, `cw 90`) are flown by a position loop through the same response;
- the Tello flies on its own velocity estimate (optical flow over the floor). That estimate
  carries a slowly drifting bias (an Ornstein-Uhlenbeck process, seeded) whose size grows with
  speed and in poor light, so the drone holds the *estimated* velocity at the command and the
  *true* velocity is off by the bias: in the world it drifts, exactly what a vision-only
  controller has to correct.
The dynamics are yaw-only; tilt (tello_sim.command_path.Attitude) follows `accel_world`.
An optional `drift` (tello_sim.drift.FlowDrift, the real preset) replaces the built-in xy bias
with x, y, z and yaw-rate biases. No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np

from tello_common.frames import rot_2d, wrap_angle
from tello_common.params import param
from tello_common.rc_mapping import HOVER, rc_to_twist, RcCommand, RcMapping

# The optical-flow bias both worlds draw (tello_sim.reality's realistic preset takes these as
# its defaults too, so the kind world is never harsher than the real one): its std at hover,
# per m/s of speed, and the factor in artificial light (1.25: calibrated against the paper's
# Table III, see reality.RealismConfig.drift_artificial_factor)
FLOW_BIAS_HOVER_MPS = 0.01
FLOW_BIAS_PER_MPS = 0.05
DIM_LIGHT_DRIFT_FACTOR = 1.25


def flow_bias_std_mps(hover_mps: float, per_mps: float, speed_mps: float) -> float:
    """Return the flow bias's stationary std per axis at a horizontal speed.

    Before the condition factors (light, floor texture, a failure): the one formula of both
    worlds, the kind one's DynamicsConfig and the realistic one's FlowDrift.
    """
    return hover_mps + per_mps * speed_mps

GRAVITY_MPS2 = 9.81
TAU = (0.01, 10.0)  # parameter range of the response time constants, s
STATUSES = ("landed", "taking_off", "flying", "landing", "emergency", "crashed")
AIRBORNE = ("taking_off", "flying", "landing")


@dataclass(frozen=True)
class DynamicsConfig:
    """Defaults from docs/reference.md (tello_gazebo's per-axis loop, the manual's limits).

    They are defaults to calibrate on a real drone, not measurements.
    """

    rc_mapping: RcMapping = RcMapping()  # rc 100 ~ 1 m/s, 1 unit ~ 1 deg/s
    time_constant_xy_s: float = param(
        0.5,
        "first-order velocity response, horizontal (tello_gazebo: P loop Kp 2 -> tau 0.5 s)",
        TAU,
    )
    time_constant_z_s: float = param(0.5, "first-order velocity response, vertical", TAU)
    time_constant_yaw_s: float = param(0.25, "first-order yaw-rate response", TAU)
    max_speed_xy_mps: float = param(
        4.0, "horizontal speed limit (the manual: slow mode 4 m/s)", (0.1, 20.0)
    )
    max_speed_z_mps: float = param(2.0, "vertical speed limit", (0.1, 20.0))
    max_yaw_rate_radps: float = param(math.pi, "yaw-rate limit (tello_gazebo)", (0.1, 10.0))
    max_accel_xy_mps2: float = param(
        4.5,
        "horizontal acceleration limit (~ g tan 25 deg, the manual's largest tilt)",
        (0.1, 50.0),
    )
    max_accel_z_mps2: float = param(4.0, "vertical acceleration limit", (0.1, 50.0))
    takeoff_height_m: float = param(
        0.9, "takeoff climbs to this (the SDK: ~0.8-1.0 m)", (0.1, 5.0)
    )
    takeoff_climb_mps: float = param(0.5, "takeoff climb rate (tello_gazebo)", (0.05, 5.0))
    land_descent_mps: float = param(0.5, "landing descent rate", (0.05, 5.0))
    auto_land_timeout_s: float = param(
        15.0,
        "lands by itself after this long without any command, as the real Tello does",
        (0.1, 3600.0),
    )
    move_speed_mps: float = param(
        0.5, "speed of SDK move commands (the SDK's `speed` default; the emulator)", (0.05, 5.0)
    )
    move_tolerance_m: float = param(0.02, "an SDK move is done within this", (0.001, 1.0))
    rotate_rate_radps: float = param(math.radians(90.0), "yaw rate of SDK cw/ccw", (0.01, 10.0))
    rotate_tolerance_rad: float = param(
        math.radians(1.0), "an SDK rotation is done within this", (0.0001, 1.0)
    )
    # optical-flow velocity-estimate bias: stationary std = (hover + gain * speed) * light factor
    drift_hover_mps: float = param(
        FLOW_BIAS_HOVER_MPS, "optical-flow velocity bias std at hover (Ornstein-Uhlenbeck)",
        (0.0, 1.0)
    )
    drift_speed_gain: float = param(FLOW_BIAS_PER_MPS, "... plus this per m/s of horizontal "
                                    "speed", (0.0, 1.0))
    drift_correlation_s: float = param(
        2.0, "how slowly the bias wanders (correlation time)", (0.01, 600.0)
    )
    drift_artificial_factor: float = param(
        DIM_LIGHT_DRIFT_FACTOR, "bias factor in artificial light (poor floor texture, worse "
        "flow)", (1.0, 100.0)
    )
    battery_start_pct: float = param(100.0, "battery at start", (1.0, 100.0))
    battery_drain_pct_per_min: float = param(
        7.5, "drain while flying (~13 min on a full pack)", (0.0, 100.0)
    )
    battery_idle_drain_pct_per_min: float = param(0.3, "drain while landed", (0.0, 100.0))
    battery_land_pct: float = param(5.0, "the Tello lands itself at this charge", (0.0, 100.0))
    battery_min_takeoff_pct: float = param(10.0, "takeoff refused below this", (0.0, 100.0))

    def __post_init__(self) -> None:
        positive = (
            "time_constant_xy_s",
            "time_constant_z_s",
            "time_constant_yaw_s",
            "max_speed_xy_mps",
            "max_speed_z_mps",
            "max_yaw_rate_radps",
            "max_accel_xy_mps2",
            "max_accel_z_mps2",
            "takeoff_height_m",
            "takeoff_climb_mps",
            "land_descent_mps",
            "auto_land_timeout_s",
            "move_speed_mps",
            "move_tolerance_m",
            "rotate_rate_radps",
            "rotate_tolerance_rad",
            "drift_correlation_s",
            "drift_artificial_factor",
        )
        non_negative = (
            "drift_hover_mps",
            "drift_speed_gain",
            "battery_drain_pct_per_min",
            "battery_idle_drain_pct_per_min",
            "battery_land_pct",
            "battery_min_takeoff_pct",
        )
        for name in positive + non_negative:
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if name in positive and value <= 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
            if name in non_negative and value < 0:
                raise ValueError(f"{name} must not be negative, got {value!r}")
        if not 0.0 < self.battery_start_pct <= 100.0:
            raise ValueError(
                f"battery_start_pct must be in (0, 100], got {self.battery_start_pct!r}"
            )

    def drift_sigma_mps(self, speed_mps: float, lighting: str) -> float:
        """Stationary std of the velocity-estimate bias at a horizontal speed, per axis."""
        light = self.drift_artificial_factor if lighting == "artificial" else 1.0
        return flow_bias_std_mps(self.drift_hover_mps, self.drift_speed_gain, speed_mps) * light


@dataclass
class DroneState:
    position: np.ndarray  # (3,) world, m; z = height above the floor
    yaw_rad: float
    velocity_world: np.ndarray  # (3,) true velocity, m/s
    yaw_rate_radps: float  # +counter-clockwise (REP 103)
    status: str = "landed"  # one of STATUSES
    battery_pct: float = 100.0
    flight_time_s: float = 0.0  # motors-on time (the SDK's `time?`)
    # what the drone itself believes (its optical-flow estimate): reported in the SDK state
    velocity_estimate_world: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def airborne(self) -> bool:
        return self.status in AIRBORNE or (
            self.status in ("emergency", "crashed") and self.position[2] > 0.0
        )

    def copy(self) -> "DroneState":
        return replace(
            self,
            position=self.position.copy(),
            velocity_world=self.velocity_world.copy(),
            velocity_estimate_world=self.velocity_estimate_world.copy(),
        )


def _first_order(
    current: np.ndarray, target: np.ndarray, tau: float, dt: float, max_accel: float
) -> np.ndarray:
    """Exact first-order step toward target, the change limited to max_accel * dt (vector norm)."""
    change = (target - current) * (1.0 - math.exp(-dt / tau))
    norm = float(np.linalg.norm(change))
    limit = max_accel * dt
    if norm > limit:
        change *= limit / norm
    return current + change


class TelloDynamics:
    """One simulated Tello. `t` arguments are sim seconds; call `step(dt, t)` at a fixed rate."""

    def __init__(
        self,
        config: DynamicsConfig = DynamicsConfig(),
        start_position=(0.0, 0.0, 0.0),
        start_yaw_rad: float = 0.0,
        lighting: str = "daylight",
        seed: int = 0,
        drift=None,
    ) -> None:
        self.config = config
        self.lighting = lighting
        self._rng = np.random.default_rng(seed)
        pos = np.array(start_position, dtype=float).reshape(3)
        pos[2] = max(pos[2], 0.0)
        self._state = DroneState(
            position=pos,
            yaw_rad=float(start_yaw_rad),
            velocity_world=np.zeros(3),
            yaw_rate_radps=0.0,
            battery_pct=config.battery_start_pct,
        )
        # what the drone's own controller tracks: its estimated velocity (world) and yaw rate
        self._v_est = np.zeros(3)
        self._bias_body = np.zeros(2)  # optical-flow bias, body x/y (flow is body-fixed)
        self._drift = drift  # FlowDrift or None (the built-in xy bias)
        self._yaw_rate_est = 0.0  # what the gyro says; truth = estimate - gyro bias
        #: the drone's acceleration (its own velocity loop), world, m/s^2: the tilt follows it
        self.accel_world = np.zeros(3)
        self._rc: RcCommand = HOVER
        self._last_command_t = 0.0
        self._move_target: np.ndarray | None = None  # in the drone's own estimated frame
        self._move_speed = config.move_speed_mps
        self._rotate_target: float | None = None
        self._p_est = pos.copy()  # the drone's dead-reckoned position
        self._yaw_est = float(start_yaw_rad)
        self.last_status_change_t = 0.0

    # ----- inputs -----------------------------------------------------------------------------
    @property
    def state(self) -> DroneState:
        """A snapshot (copies), safe to keep."""
        return self._state.copy()

    @property
    def status(self) -> str:
        return self._state.status

    @property
    def busy(self) -> bool:
        """Flying an SDK move/rotate, or taking off/landing (the SDK answers `ok` when done)."""
        return (
            self._move_target is not None
            or self._rotate_target is not None
            or self._state.status in ("taking_off", "landing")
        )

    @property
    def rc(self) -> RcCommand:
        return self._rc

    @property
    def velocity_bias_world(self) -> np.ndarray:
        """The current optical-flow bias in the world frame (estimate minus truth), m/s."""
        if self._drift is not None:
            b = rot_2d(self._state.yaw_rad) @ self._drift.bias_body_xy
            return np.array([b[0], b[1], float(self._drift.bias_vz[0])])
        b = rot_2d(self._state.yaw_rad) @ self._bias_body
        return np.array([b[0], b[1], 0.0])

    @property
    def yaw_estimate_rad(self) -> float:
        """The drone's own heading (integrated gyro), wrapped to +-pi."""
        return wrap_angle(self._yaw_est)

    def command_received(self, t: float) -> None:
        """Any SDK command (rc included) resets the 15 s auto-land timer."""
        self._last_command_t = t

    def set_rc(self, rc: RcCommand, t: float) -> None:
        self.command_received(t)
        self._rc = rc

    def centre_sticks(self) -> None:
        """Sticks to zero (hover) without it counting as a command.

        A watchdog's doing, so the auto-land timer runs on from the last real command.
        """
        self._rc = HOVER

    def _set_status(self, status: str, t: float) -> None:
        if status != self._state.status:
            self._state.status = status
            self.last_status_change_t = t

    def takeoff(self, t: float) -> bool:
        self.command_received(t)
        s = self._state
        on_floor = s.position[2] <= 1e-6 and s.status in ("landed", "emergency")
        if not on_floor or s.battery_pct < self.config.battery_min_takeoff_pct:
            return False
        self._rc = HOVER
        self._v_est[:] = 0.0
        self._bias_body[:] = 0.0
        if self._drift is not None:
            self._drift.reset()
        self._p_est = s.position.copy()
        self._yaw_est = s.yaw_rad
        self._set_status("taking_off", t)
        return True

    def land(self, t: float) -> bool:
        self.command_received(t)
        if self._state.status not in ("flying", "taking_off"):
            return False
        self._cancel_moves()
        self._set_status("landing", t)
        return True

    def emergency(self, t: float) -> None:
        """Motors off at once: an airborne drone falls; on the floor nothing happens."""
        self.command_received(t)
        self._cancel_moves()
        if self._state.airborne:
            self._set_status("emergency", t)

    def crash(self, t: float) -> None:
        """End the flight as the referee says (hit a wall / left the bounds): motors off, fall."""
        self._cancel_moves()
        self._set_status("crashed", t)

    def move_body(
        self, forward_m: float, left_m: float, up_m: float, speed_mps: float, t: float
    ) -> bool:
        """SDK forward/back/left/right/up/down/go: fly to a body-relative point at speed_mps."""
        self.command_received(t)
        values = (forward_m, left_m, up_m, speed_mps)
        if (
            self._state.status != "flying"
            or self.busy
            or not all(math.isfinite(v) for v in values)
            or speed_mps <= 0
        ):
            return False
        offset = rot_2d(self._yaw_est) @ np.array([forward_m, left_m])
        self._move_target = self._p_est + np.array([offset[0], offset[1], up_m])
        self._move_speed = min(speed_mps, self.config.max_speed_xy_mps)
        return True

    def rotate(self, yaw_rad: float, t: float) -> bool:
        """SDK cw/ccw: turn by yaw_rad (+counter-clockwise, REP 103)."""
        self.command_received(t)
        if self._state.status != "flying" or self.busy or not math.isfinite(yaw_rad):
            return False
        self._rotate_target = self._yaw_est + yaw_rad  # unwrapped: `cw 360` turns once around
        return True

    def stop(self, t: float) -> None:
        """SDK `stop`: abandon a move/rotate in flight and hover (sticks centred)."""
        self.command_received(t)
        self._cancel_moves()
        self._rc = HOVER

    def _cancel_moves(self) -> None:
        self._move_target = None
        self._rotate_target = None

    # ----- the model --------------------------------------------------------------------------
    def _commanded(self) -> tuple[np.ndarray, float]:
        """World-frame velocity and yaw rate the drone's controller is asked to hold (estimate)."""
        cfg = self.config
        s = self._state
        if s.status == "taking_off":
            return np.array([0.0, 0.0, cfg.takeoff_climb_mps]), 0.0
        if s.status == "landing":
            return np.array([0.0, 0.0, -cfg.land_descent_mps]), 0.0
        if self._move_target is not None or self._rotate_target is not None:
            v = np.zeros(3)
            yaw_rate = 0.0
            if self._move_target is not None:
                err = self._move_target - self._p_est
                dist = float(np.linalg.norm(err))
                # a position loop with gain 1/(2 tau) over the first-order velocity response
                # is damped at 0.7: it stops at the point with ~4 % overshoot, as the SDK does
                speed = min(self._move_speed, dist / (2.0 * cfg.time_constant_xy_s))
                v = err / dist * speed if dist > 1e-9 else v
            if self._rotate_target is not None:
                err = self._rotate_target - self._yaw_est
                yaw_rate = float(
                    np.clip(
                        err / (2.0 * cfg.time_constant_yaw_s),
                        -cfg.rotate_rate_radps,
                        cfg.rotate_rate_radps,
                    )
                )
            return v, yaw_rate
        forward, left, up, yaw_rate = rc_to_twist(self._rc, cfg.rc_mapping)
        horizontal = rot_2d(s.yaw_rad) @ np.array([forward, left])
        return np.array([horizontal[0], horizontal[1], up]), yaw_rate

    def _limit_command(self, v: np.ndarray, yaw_rate: float) -> tuple[np.ndarray, float]:
        cfg = self.config
        v = v.copy()
        speed_xy = float(np.hypot(v[0], v[1]))
        if speed_xy > cfg.max_speed_xy_mps:
            v[:2] *= cfg.max_speed_xy_mps / speed_xy
        v[2] = float(np.clip(v[2], -cfg.max_speed_z_mps, cfg.max_speed_z_mps))
        return v, float(np.clip(yaw_rate, -cfg.max_yaw_rate_radps, cfg.max_yaw_rate_radps))

    def _update_drift(self, dt: float, t: float) -> None:
        cfg = self.config
        speed = float(np.hypot(self._v_est[0], self._v_est[1]))
        if self._drift is not None:
            self._drift.step(dt, speed, abs(float(self._v_est[2])), t)
            return
        sigma = cfg.drift_sigma_mps(speed, self.lighting)
        decay = math.exp(-dt / cfg.drift_correlation_s)
        # exact OU discretisation: the stationary std is sigma whatever dt is
        self._bias_body = self._bias_body * decay + sigma * math.sqrt(
            1.0 - decay * decay
        ) * self._rng.standard_normal(2)

    def _fall(self, dt: float) -> None:
        """Motors off: free fall; horizontal motion dies on the floor."""
        s = self._state
        if s.position[2] > 0.0:
            s.velocity_world[2] -= GRAVITY_MPS2 * dt
            s.position += s.velocity_world * dt
        if s.position[2] <= 0.0:
            s.position[2] = 0.0
            s.velocity_world[:] = 0.0
        s.yaw_rate_radps = 0.0
        self._yaw_rate_est = 0.0
        s.velocity_estimate_world[:] = 0.0
        self._v_est[:] = 0.0
        self.accel_world = np.zeros(3)

    def step(self, dt: float, t: float) -> None:
        """Advance by dt seconds; t is the sim time at the end of the step."""
        if dt <= 0.0:
            return
        cfg = self.config
        s = self._state
        motors_on = s.status in AIRBORNE
        self._drain_battery(dt, motors_on)
        if not motors_on:
            if s.status in ("emergency", "crashed"):
                self._fall(dt)
            return
        s.flight_time_s += dt
        if s.status == "flying" and (
            t - self._last_command_t >= cfg.auto_land_timeout_s
            or s.battery_pct <= cfg.battery_land_pct
        ):
            # the drone decides by itself: not a command, so the silence timer is not reset
            self._cancel_moves()
            self._set_status("landing", t)

        v_cmd, yaw_rate_cmd = self._limit_command(*self._commanded())
        tau_xy, tau_z = cfg.time_constant_xy_s, cfg.time_constant_z_s
        v_before = self._v_est.copy()
        self._v_est[:2] = _first_order(
            self._v_est[:2], v_cmd[:2], tau_xy, dt, cfg.max_accel_xy_mps2
        )
        self._v_est[2:] = _first_order(self._v_est[2:], v_cmd[2:], tau_z, dt, cfg.max_accel_z_mps2)
        self.accel_world = (self._v_est - v_before) / dt
        k_yaw = 1.0 - math.exp(-dt / cfg.time_constant_yaw_s)
        self._yaw_rate_est += (yaw_rate_cmd - self._yaw_rate_est) * k_yaw

        # the drone holds its *estimate* at the command; the truth is off by the flow bias
        self._update_drift(dt, t)
        bias_world = self.velocity_bias_world
        s.velocity_estimate_world = self._v_est.copy()
        s.velocity_world = self._v_est - bias_world
        s.position = s.position + s.velocity_world * dt
        # the drone turns at its gyro's rate; the truth is off by the gyro bias (0 without drift)
        gyro_bias = float(self._drift.bias_yaw_rate[0]) if self._drift is not None else 0.0
        s.yaw_rate_radps = self._yaw_rate_est - gyro_bias
        s.yaw_rad = wrap_angle(s.yaw_rad + s.yaw_rate_radps * dt)
        self._p_est = self._p_est + self._v_est * dt
        self._yaw_est += self._yaw_rate_est * dt
        self._finish_manoeuvres(t)

    def _finish_manoeuvres(self, t: float) -> None:
        cfg = self.config
        s = self._state
        if s.status == "taking_off" and s.position[2] >= cfg.takeoff_height_m:
            s.position[2] = cfg.takeoff_height_m
            self._v_est[2] = 0.0
            s.velocity_world[2] = 0.0
            self._set_status("flying", t)
        elif s.status == "landing" and s.position[2] <= 0.0:
            s.position[2] = 0.0
            self._rest()
            self._set_status("landed", t)
        elif s.status == "flying" and s.position[2] <= 0.0:
            # flown into the floor: not a landing
            s.position[2] = 0.0
            self._rest()
            self._set_status("crashed", t)
        if self._move_target is not None:
            settled = float(np.linalg.norm(self._v_est)) < 0.05
            if (
                settled
                and float(np.linalg.norm(self._move_target - self._p_est)) <= cfg.move_tolerance_m
            ):
                self._move_target = None
        if (
            self._rotate_target is not None
            and abs(self._rotate_target - self._yaw_est) <= cfg.rotate_tolerance_rad
            and abs(s.yaw_rate_radps) < 0.05
        ):
            self._rotate_target = None

    def _rest(self) -> None:
        s = self._state
        s.velocity_world[:] = 0.0
        s.velocity_estimate_world[:] = 0.0
        s.yaw_rate_radps = 0.0
        self._yaw_rate_est = 0.0
        self._v_est[:] = 0.0
        self.accel_world = np.zeros(3)
        self._rc = HOVER
        self._cancel_moves()

    def _drain_battery(self, dt: float, motors_on: bool) -> None:
        rate = (
            self.config.battery_drain_pct_per_min
            if motors_on
            else self.config.battery_idle_drain_pct_per_min
        )
        self._state.battery_pct = max(0.0, self._state.battery_pct - rate * dt / 60.0)
