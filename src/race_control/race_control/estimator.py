"""Where the drone is in the track frame, between and at gate sightings (pure: NumPy, no rclpy).

An extended Kalman filter on the state [x, y, z, yaw, bias_forward, bias_left, bias_yaw_rate]:
- position (m) and heading (rad, CCW) in the track frame `world`;
- the bias of the Tello's own velocity estimate (optical flow, m/s, body axes), defined as the
  estimate minus the truth. The Tello holds its *estimate* at the command, so the telemetry
  velocity cannot show the bias; only a gate sighting can, and the filter learns it from them;
- the bias of the Tello's yaw rate (its gyro, rad/s, telemetry minus truth). The heading is
  what lets a sighting of a far gate place the drone across the gate it is about to fly
  through (1 deg is 3.5 cm at 2 m): between the gate sightings it follows the telemetry yaw,
  which drifts only by the gyro's slowly wandering bias, so the heading's own noise is small
  and the bias is a state the sightings learn.

Inputs:
- `predict(now_s)`: dead reckoning on the newest telemetry velocity (minus the bias) and the
  heading change the telemetry's yaw shows; without telemetry, on the command times the
  estimated rc gain (and with a larger noise);
- `on_telemetry(Telemetry)`: the Tello's velocity estimate, attitude and time-of-flight height
  (a direct measurement of z);
- `on_command(VelocityCommand, t)`: what was sent, for the rc-gain estimate (telemetry speed
  over commanded speed once the command has had time to act) and the fallback prediction;
- `on_gate(GateObservation, gates)`: a sighting. The gate's pose is known from the track, so
  the sighting measures the drone's pose. The image left the camera `latency` before its
  stamp: the filter goes back to its state and covariance of that instant (it keeps the
  steps of the last `history_s`), fuses the sighting there and dead-reckons again on the
  telemetry since (`rewind_sightings`), exactly what it would have done had the sighting
  come at once: only the flight up to the capture moved the drone from where the bias put
  it. Off (the default, what the published races flew), the innovation against the state of
  that instant corrects the present state with the present covariance, and the history
  after the capture moves with it. The gate
  seen is the one whose predicted sighting is nearest (Mahalanobis); a sighting further than
  `gate_chi2` from every gate is rejected as an outlier (a wrong detection, a wrong gate).
  A run of `relocate_after` rejections within `relocate_window_s` means the estimate is what
  is wrong (a flow failure the telemetry does not show): the drone is re-placed where the
  last of them says, and the filter learns the flow bias again (`_relocate`).
- the video latency: `learn_latency` keeps, per candidate latency, a running mean of the
  normalised innovation and uses the one that explains the sightings best. It is off by default:
  at a steady speed a latency error looks exactly like an along-track offset, and the search
  traded one for the other; the fixed `latency_s` (the middle of the Tello's 0.15-0.35 s) is
  what we fly.

Why no filter library: the update here is a dozen lines of NumPy, and what it needs around
them (out-of-sequence sightings against a state history, gating with data association, the
latency search) is what a general EKF class (e.g. filterpy's ExtendedKalmanFilter) leaves to
the caller; wrapping one would add a dependency without removing any of our code.
"""
from __future__ import annotations

from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, field
import math
from typing import Sequence, TYPE_CHECKING

import numpy as np

from tello_common.params import param

from .tello_velocity import TelloVelocityTracker

if TYPE_CHECKING:   # no import at run time: the strategies import this module
    from .strategies.base import GateObservation, VelocityCommand

_ZERO = np.zeros(4)

X, Y, Z, YAW, BF, BL, BG = range(7)
N_STATE = 7


def wrap(angle: float) -> float:
    """Return `angle` wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def rot2(yaw: float) -> np.ndarray:
    """2-D rotation, body -> world."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Telemetry:
    """One state message of the Tello, in SI and REP 103 (what the driver and sim publish)."""

    stamp_s: float
    velocity_body_mps: np.ndarray   # (3,) forward, left, up: the drone's own (biased) estimate
    yaw_rad: float                  # the Tello's heading, CCW, from its own (unknown) origin
    pitch_rad: float = 0.0          # REP 103: + nose down
    roll_rad: float = 0.0           # + right side down
    height_m: float | None = None   # time-of-flight height above the floor


@dataclass(frozen=True)
class GatePose:
    """A gate's centre and the direction of flight through it, in the track frame."""

    position_m: np.ndarray          # (3,)
    yaw_rad: float


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise and limits of the filter (the defaults are those we fly)."""

    initial_position_sigma_m: float = param(
        0.10, "filter: position std at the start pose (per axis)", (0.0, 10.0))
    initial_yaw_sigma_rad: float = param(0.05, "filter: yaw std at the start pose",
                                         (0.0, math.pi))
    initial_bias_sigma_mps: float = param(0.05, "filter: std of the flow bias at the start",
                                          (0.0, 1.0))
    velocity_noise_mps: float = param(0.03, "filter: white noise on the telemetry velocity",
                                      (0.0, 1.0))
    command_velocity_noise_mps: float = param(
        0.25, "filter: velocity noise of the prediction on the command (no telemetry)",
        (0.0, 5.0))
    yaw_rate_noise_radps: float = param(
        0.03, "filter: yaw-rate noise, white (on top of the gyro bias)", (0.0, 5.0))
    gyro_bias_sigma_radps: float = param(
        0.0, "filter: stationary std of the telemetry yaw rate's bias (the sim draws 0.3 "
        "deg/s); 0: no such state", (0.0, 1.0))
    gyro_bias_correlation_s: float = param(
        10.0, "filter: correlation time of that bias (the sim draws 10 s)", (0.0, 600.0))
    bias_sigma_mps: float = param(
        0.08, "filter: stationary std of the optical-flow bias (at hover, with "
        "bias_sigma_per_mps)", (0.0, 1.0))
    bias_sigma_per_mps: float = param(
        0.0, "filter: + this per m/s of horizontal speed (optical flow errs more the faster "
        "the floor moves: the sim draws 0.01 + 0.05 per m/s, x1.3 for its floor, x1.25 more in "
        "artificial light; measured under real, 180 races: -7 points of gates in artificial "
        "light; so not the default); 0: the same std at any speed", (0.0, 1.0))
    bias_correlation_s: float = param(
        5.0, "filter: correlation time of that bias (the sim draws 2 s; longer learns it "
        "better)", (0.0, 600.0))
    height_noise_m: float = param(0.03, "filter: noise of the time-of-flight height",
                                  (0.0, 1.0))
    gate_position_noise_m: float = param(
        0.02, "sighting: position noise, base (per axis)", (0.0, 1.0))
    gate_position_noise_per_m: float = param(
        0.04, "sighting: + per metre of distance along the line of sight (range: PnP's "
        "weakest)", (0.0, 1.0))
    gate_lateral_noise_per_m: float = param(0.015, "sighting: + per metre, across it",
                                            (0.0, 1.0))
    gate_height_noise_per_m: float = param(
        0.12, "sighting: + per metre, in height (the mount pitch is unknown: z is the weakest "
        "axis)", (0.0, 1.0))
    gate_yaw_noise_rad: float = param(0.06, "sighting: gate yaw noise, base", (0.0, math.pi))
    gate_yaw_noise_per_m: float = param(0.04, "sighting: + per metre of distance",
                                        (0.0, math.pi))
    gate_chi2: float = param(
        16.0, "sighting: reject one whose squared Mahalanobis distance exceeds this (4 dof: "
        "~0.3 % of good sightings)", (0.0, 1000.0))
    latency_s: float = param(0.25, "video latency to start from (camera capture -> sighting)",
                             (0.0, 2.0))
    latency_sigma_s: float = param(
        0.0, "sighting: std of the latency about latency_s (the Tello's 0.15-0.35 s: 0.06). "
        "What the drone moved and turned in that time is noise on the sighting; 0: none",
        (0.0, 1.0))
    latency_min_s: float = param(0.05, "latency search: the smallest it tries", (0.0, 2.0))
    latency_max_s: float = param(0.5, "latency search: the largest it tries", (0.0, 2.0))
    latency_step_s: float = param(0.025, "latency search: its step", (0.0, 1.0))
    latency_memory: float = param(
        0.95, "latency search: per sighting, the weight of the running mean", (0.0, 1.0))
    learn_latency: bool = param(
        False, "search the video latency online. Off: at a steady speed a latency error and an "
        "along-track offset look the same, and the search traded one for the other")
    telemetry_timeout_s: float = param(
        0.5, "telemetry older than this: predict on the command instead", (0.0, 10.0))
    rc_gain_delay_s: float = param(
        0.55, "rc gain estimate: command -> its velocity (dead time + lag)", (0.0, 5.0))
    rc_gain_memory: float = param(0.9, "rc gain estimate: weight of its running mean",
                                  (0.0, 1.0))
    history_s: float = param(1.0, "how much past it keeps (> latency_max_s)", (0.0, 10.0))
    relocate_after: int = param(
        10, "re-place the drone from the sightings when this many in a row are rejected "
        "within relocate_window_s (the estimate has left the truth: a flow failure; 0: "
        "never)", (0, 1000))
    relocate_window_s: float = param(
        1.0, "... within this time (an outlier now and then never adds up to it)", (0.0, 10.0))
    yaw_at_telemetry: bool = param(
        True, "at each state message, turn the heading by what the Tello's yaw turned since the "
        "last, not by the previous interval's rate (that lagged one interval, 0.1 s: 3 deg "
        "at 30 deg/s, 10 cm across a gate 2 m away)")
    extrapolate_telemetry: bool = param(
        False, "between state messages (10 Hz, in whole dm/s), carry the Tello's velocity on "
        "through its response to the commands sent (the controller's dead_time_s and "
        "response_time_s), not hold the last message's: a held message is up to 0.1 s old "
        "while the drone weaves, 0.04-0.07 m/s rms off beyond the flow bias, 0.02-0.04 "
        "carried on (bench_velocity_input.py). Measured under real, 180 races: daylight "
        "+1.5, artificial -3.6 points of gates, inside the noise; so not the default")
    track_telemetry_velocity: bool = param(
        False, "filter the Tello's velocity between and at its state messages (10 Hz, whole "
        "dm/s) on the commands sent (race_control.tello_velocity: the rc response predicts "
        "it, each message corrects it, the rounding its noise), not hold the last message "
        "(false) or carry that message on (extrapolate_telemetry): 0.02-0.025 m/s rms off, "
        "against 0.045-0.05 held and 0.03 carried (bench_velocity_input.py). Measured under "
        "real, 180 races: artificial -3.8, daylight +1.5 points of gates, inside the noise; so "
        "not the default")
    telemetry_velocity_noise_mps: float = param(
        0.03, "... the state message's velocity noise, per axis (whole dm/s: 0.029 rms)",
        (0.0, 1.0))
    telemetry_model_noise_mps: float = param(
        0.1, "... what the rc response misses of the Tello's velocity, per axis, m/s per "
        "sqrt(s)", (0.0, 5.0))
    rewind_sightings: bool = param(
        False, "fuse a sighting at its capture instant: go back to the filter's state then, "
        "update, and dead-reckon again on the telemetry since (exact; it learns a wandering "
        "flow bias the default cannot). Off: the innovation of then corrects the state of "
        "now with the covariance of now (measured under real, 20 seeds: on, the same "
        "gates within the noise and slower laps; so not the default)")

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        for name in ("initial_position_sigma_m", "initial_yaw_sigma_rad", "velocity_noise_mps",
                     "command_velocity_noise_mps", "yaw_rate_noise_radps", "bias_sigma_mps",
                     "bias_correlation_s", "gyro_bias_correlation_s", "height_noise_m",
                     "gate_position_noise_m",
                     "gate_yaw_noise_rad", "gate_chi2", "telemetry_timeout_s", "history_s",
                     "telemetry_velocity_noise_mps", "telemetry_model_noise_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        for name in ("initial_bias_sigma_mps", "bias_sigma_per_mps", "gyro_bias_sigma_radps",
                     "latency_sigma_s",
                     "gate_position_noise_per_m",
                     "gate_lateral_noise_per_m",
                     "gate_height_noise_per_m", "gate_yaw_noise_per_m", "rc_gain_delay_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        lo, hi, step = self.latency_min_s, self.latency_max_s, self.latency_step_s
        if not (0.0 <= lo <= self.latency_s <= hi < self.history_s and step > 0.0):
            raise ValueError(f"latency_min_s <= latency_s <= latency_max_s < history_s and "
                             f"latency_step_s > 0 must hold, got {lo}, {self.latency_s}, {hi}, "
                             f"{self.history_s}, {step}")
        for name in ("latency_memory", "rc_gain_memory"):
            value = getattr(self, name)
            if not (0.0 <= value < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {value!r}")


@dataclass
class SightingResult:
    """What became of one sighting."""

    accepted: bool
    gate_index: int            # the gate it was associated with (-1: none)
    mahalanobis2: float
    correction_m: float = 0.0  # how far the update moved the position
    relocated: bool = False    # it ended a run of rejections and re-placed the drone


@dataclass
class PoseEstimator:
    """The EKF (see the module docstring). Times are the sim or ROS clock, in seconds."""

    config: EstimatorConfig = field(default_factory=EstimatorConfig)
    #: the Tello's rc response (extrapolate_telemetry): a new command does nothing for
    #: dead_time_s, then the velocity follows it with a first-order lag of response_time_s.
    #: racing_line passes its own, so the filter and the controller's lead share one model.
    dead_time_s: float = 0.3
    response_time_s: float = 0.2

    def __post_init__(self) -> None:
        self.config.validate()
        if not (math.isfinite(self.dead_time_s) and self.dead_time_s >= 0.0
                and math.isfinite(self.response_time_s) and self.response_time_s > 0.0):
            raise ValueError(f"dead_time_s >= 0 and response_time_s > 0 must hold, got "
                             f"{self.dead_time_s!r}, {self.response_time_s!r}")
        self.x = np.zeros(N_STATE)
        self.P = np.eye(N_STATE)
        self.t: float | None = None
        self.rc_gain = 1.0
        self.latency_s = self.config.latency_s
        c = self.config
        lo, hi, step = c.latency_min_s, c.latency_max_s, c.latency_step_s
        self._lags = np.arange(lo, hi + 1e-9, step)
        self._lag_cost = np.zeros(len(self._lags))
        self._history: deque[tuple[float, np.ndarray]] = deque()
        # for rewind_sightings: what moved the filter since history_s ago, each with the
        # filter as it left it (t, kind, payload, x, P, telemetry, yaw rate)
        self._timeline: deque[tuple] = deque()
        self._replaying = False
        self._telemetry: Telemetry | None = None
        self._yaw_rate = 0.0
        self._commands: deque[tuple[float, np.ndarray]] = deque()
        c = self.config
        self._velocity = (TelloVelocityTracker(c.telemetry_velocity_noise_mps,
                                               c.telemetry_model_noise_mps, self.dead_time_s,
                                               self.response_time_s)
                          if c.track_telemetry_velocity else None)
        self.accepted = 0
        self.rejected = 0
        self.relocated = 0
        #: stamps of the sightings rejected since the last accepted one
        self._rejected_run: list[float] = []

    # ----------------------------------------------------------------------- set-up
    def reset(self, t: float, position_m: Sequence[float], yaw_rad: float) -> None:
        """Start from a known pose (the track's start, or where a first sighting placed us)."""
        c = self.config
        self.x = np.array([*np.asarray(position_m, float)[:3], wrap(yaw_rad), 0.0, 0.0, 0.0])
        # a zero variance keeps the gyro bias at 0 for good (gyro_bias_sigma_radps 0: off)
        self.P = np.diag([c.initial_position_sigma_m ** 2] * 3 + [c.initial_yaw_sigma_rad ** 2]
                         + [c.initial_bias_sigma_mps ** 2] * 2 + [c.gyro_bias_sigma_radps ** 2])
        self.t = t
        self._rejected_run = []
        self._history.clear()
        self._history.append((t, self.x.copy()))
        self._timeline.clear()
        self._note("start", None)

    @property
    def initialised(self) -> bool:
        """Whether the filter has a pose at all."""
        return self.t is not None

    @property
    def position_sigma_m(self) -> float:
        """Horizontal position uncertainty: the std along its worst axis."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.P[:2, :2]))))

    def sigma_along(self, direction_xy: np.ndarray) -> float:
        """Position std along a horizontal unit direction (e.g. a gate's right axis)."""
        d = np.asarray(direction_xy, float)
        return float(math.sqrt(max(d @ self.P[:2, :2] @ d, 0.0)))

    @property
    def position_m(self) -> np.ndarray:
        """Estimated position in `world`."""
        return self.x[:3].copy()

    @property
    def yaw_rad(self) -> float:
        """Estimated heading in `world`, CCW."""
        return float(self.x[YAW])

    @property
    def flow_bias_world_mps(self) -> np.ndarray:
        """Estimated bias of the Tello's velocity (estimate minus truth), in `world` x, y."""
        return rot2(self.x[YAW]) @ self.x[BF:BL + 1]

    # ----------------------------------------------------------------------- the model
    def velocity_world_mps(self, now_s: float | None = None) -> np.ndarray:
        """Return the true velocity as the filter believes it (telemetry - bias, or command)."""
        tel = self._telemetry
        fresh = tel is not None and (now_s is None or now_s - tel.stamp_s
                                     <= self.config.telemetry_timeout_s)
        if fresh:
            vb = self._tello_velocity_body(now_s) - self.x[BF:BL + 1]
            vz = float(tel.velocity_body_mps[2])
        else:
            cmd = self._command_at(now_s if now_s is not None else (self.t or 0.0))
            vb = self.rc_gain * cmd[:2]
            vz = self.rc_gain * cmd[2]
        return np.array([*(rot2(self.x[YAW]) @ vb), vz])

    def predict(self, now_s: float) -> None:
        """Dead-reckon from the last time to now_s."""
        if self.t is None or now_s <= self.t:
            return
        c = self.config
        dt = now_s - self.t
        tel = self._telemetry
        fresh = tel is not None and now_s - tel.stamp_s <= c.telemetry_timeout_s
        yaw = self.x[YAW]
        if fresh:
            # the velocity over this step: at its middle
            vb = self._tello_velocity_body(0.5 * (self.t + now_s)) - self.x[BF:BL + 1]
            vz = float(tel.velocity_body_mps[2])
            yaw_rate = self._yaw_rate - self.x[BG]
            v_noise = c.velocity_noise_mps
        else:
            cmd = self._command_at(now_s)
            vb = self.rc_gain * cmd[:2] - self.x[BF:BL + 1]
            vz = self.rc_gain * cmd[2]
            yaw_rate = float(cmd[3])
            v_noise = c.command_velocity_noise_mps
        r = rot2(yaw)
        dr = np.array([[-math.sin(yaw), -math.cos(yaw)], [math.cos(yaw), -math.sin(yaw)]])
        self.x[:2] += r @ vb * dt
        self.x[Z] += vz * dt
        self.x[YAW] = wrap(yaw + yaw_rate * dt)
        decay = math.exp(-dt / c.bias_correlation_s)
        self.x[BF:BL + 1] *= decay
        gyro_decay = math.exp(-dt / c.gyro_bias_correlation_s)
        self.x[BG] *= gyro_decay
        f_jac = np.eye(N_STATE)
        f_jac[:2, YAW] = dr @ vb * dt
        f_jac[:2, BF:BL + 1] = -r * dt
        f_jac[BF, BF] = f_jac[BL, BL] = decay
        f_jac[BG, BG] = gyro_decay
        if fresh:
            f_jac[YAW, BG] = -dt
        q_noise = np.zeros((N_STATE, N_STATE))
        q_noise[X, X] = q_noise[Y, Y] = (v_noise ** 2) * dt
        q_noise[Z, Z] = (v_noise ** 2) * dt
        q_noise[YAW, YAW] = (c.yaw_rate_noise_radps ** 2) * dt
        # the bias's std at this speed: the sim's and a Tello's flow err more the faster it flies
        bias_sigma = c.bias_sigma_mps + c.bias_sigma_per_mps * float(np.linalg.norm(vb))
        q_noise[BF, BF] = q_noise[BL, BL] = bias_sigma ** 2 * (1.0 - decay * decay)
        q_noise[BG, BG] = c.gyro_bias_sigma_radps ** 2 * (1.0 - gyro_decay * gyro_decay)
        self.P = f_jac @ self.P @ f_jac.T + q_noise
        self.t = now_s
        if self._replaying:
            return
        self._history.append((now_s, self.x.copy()))
        while self._history and self._history[0][0] < now_s - c.history_s:
            self._history.popleft()
        self._note("predict", None)

    def _tello_velocity_body(self, t: float | None) -> np.ndarray:
        """Return the Tello's own velocity estimate (forward, left) at t, from its telemetry.

        Off (extrapolate_telemetry false): the last message's, held. On: that message's,
        carried on to t through the rc response to the commands sent (`carry_velocity_on`).
        """
        tel = self._telemetry
        if self._velocity is not None and self._velocity.started:
            t = tel.stamp_s if t is None else t
            since = self._velocity.source_stamp(t)
            if since is not None:
                return self._velocity.at(t, self.commands_since(since - self.dead_time_s),
                                         max(self.rc_gain, 0.3))
        v = tel.velocity_body_mps[:2].astype(float)
        if not self.config.extrapolate_telemetry or t is None or t <= tel.stamp_s:
            return v
        return carry_velocity_on(v, tel.stamp_s, t,
                                 self.commands_since(tel.stamp_s - self.dead_time_s),
                                 max(self.rc_gain, 0.3), self.dead_time_s, self.response_time_s)

    # ----------------------------------------------------------------------- rewinding
    def _note(self, kind: str, payload) -> None:
        """Remember one step of the filter and the state it left (rewind_sightings)."""
        if self._replaying or not self.config.rewind_sightings:
            return
        self._timeline.append((self.t, kind, payload, self.x.copy(), self.P.copy(),
                               self._telemetry, self._yaw_rate))
        while len(self._timeline) > 1 and self._timeline[1][0] < self.t - self.config.history_s:
            self._timeline.popleft()

    def _rewind_to(self, t: float) -> int | None:
        """Restore the filter as it was at the last step at or before t; return its index."""
        line = self._timeline
        if not line or line[0][0] > t:
            return None
        i = len(line) - 1
        while line[i][0] > t:
            i -= 1
        when, _, _, x, p_cov, tel, yaw_rate = line[i]
        self.t, self.x, self.P = when, x.copy(), p_cov.copy()
        self._telemetry, self._yaw_rate = tel, yaw_rate
        return i

    def _replay_from(self, i: int, now_s: float, sighting: tuple) -> None:
        """After a sighting fused at the rewound instant: dead-reckon again to now_s.

        The steps after index i (predictions, telemetry, sightings fused since) are taken
        again from the corrected state, and noted anew.
        """
        later = list(self._timeline)[i + 1:]
        for _ in range(len(later)):
            self._timeline.pop()
        self._note("gate", sighting)
        for when, kind, payload, *_ in later:
            if kind == "telemetry":
                self._take_telemetry(payload)
            elif kind == "gate":
                self._fuse_again(payload)
            else:
                self.predict(when)
        self.predict(now_s)
        self._history = deque((when, x.copy()) for when, _, _, x, *_ in self._timeline)

    def _fuse_again(self, sighting: tuple) -> None:
        """Fuse an accepted sighting again at its capture instant (no gating: it was gated)."""
        t_then, z, gate, r_gate = sighting
        self.predict(t_then)
        h, h_jac = self._sighting_model(self.x, gate)
        y = z - h
        y[3] = wrap(y[3])
        self._update(y, h_jac, r_gate)
        self._note("gate", sighting)

    def impose(self, position_m: Sequence[float] | None = None, yaw_rad: float | None = None,
               flow_bias_world_mps: Sequence[float] | None = None) -> None:
        """Set parts of the state to known values with no uncertainty left in them.

        What a perfect sensor of that part would tell: the offline loop's truth arms
        (race_control.offline `truth_in_estimate`) use it to measure what each part's error
        costs. Sightings then no longer move the imposed parts.
        """
        parts: list[int] = []
        if position_m is not None:
            self.x[:3] = np.asarray(position_m, float)[:3]
            parts += [X, Y, Z]
        if yaw_rad is not None:
            self.x[YAW] = wrap(float(yaw_rad))
            parts.append(YAW)
        if flow_bias_world_mps is not None:
            self.x[BF:BL + 1] = rot2(self.x[YAW]).T @ np.asarray(flow_bias_world_mps, float)[:2]
            parts += [BF, BL]
        for i in parts:
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
            self.P[i, i] = 1e-10
        # a rewind must not go back behind what is now known
        self._timeline.clear()
        self._note("start", None)

    def commands_since(self, t: float) -> list[tuple[float, np.ndarray]]:
        """Return the command in force at t (stamped t) and those sent after it, oldest first."""
        out = [(t, self._command_at(t))]
        out.extend((when, c) for when, c in self._commands if when > t)
        return out

    def _command_at(self, t: float) -> np.ndarray:
        """Return the command in force at t: [forward, left, up, yaw rate]."""
        cmd = _ZERO
        for when, c in self._commands:
            if when > t:
                break
            cmd = c
        return cmd

    # ----------------------------------------------------------------------- inputs
    def on_command(self, cmd: VelocityCommand, t: float) -> None:
        """Remember what was sent (the rc-gain estimate and the fallback prediction use it)."""
        self._commands.append((t, np.array([cmd.forward_mps, cmd.left_mps, cmd.up_mps,
                                            cmd.yaw_rate_radps], dtype=float)))
        while len(self._commands) > 2 and self._commands[1][0] < t - 2.0:
            self._commands.popleft()

    def on_telemetry(self, tel: Telemetry) -> None:
        """Take a state message: velocity and yaw for the prediction, the height as measured."""
        if not (math.isfinite(tel.stamp_s) and np.all(np.isfinite(tel.velocity_body_mps))
                and math.isfinite(tel.yaw_rad)):
            return
        self._take_telemetry(tel)
        self._learn_rc_gain(tel)

    def _take_telemetry(self, tel: Telemetry) -> None:
        """Predict to the message, take its yaw rate and velocity, fuse its height."""
        if self.t is not None:
            self.predict(tel.stamp_s)
        prev = self._telemetry
        if prev is not None and tel.stamp_s > prev.stamp_s:
            interval = tel.stamp_s - prev.stamp_s
            turned = wrap(tel.yaw_rad - prev.yaw_rad)
            if self.config.yaw_at_telemetry and interval <= self.config.telemetry_timeout_s:
                # the prediction since prev turned at the rate of the interval before it
                self.x[YAW] = wrap(self.x[YAW] + turned - self._yaw_rate * interval)
            self._yaw_rate = turned / interval
        if self._velocity is not None and not self._replaying:
            since = self._velocity.source_stamp(tel.stamp_s)
            self._velocity.measure(
                tel.stamp_s, tel.velocity_body_mps[:2],
                self.commands_since((since if since is not None else tel.stamp_s)
                                    - self.dead_time_s), max(self.rc_gain, 0.3),
                self._yaw_rate)
        self._telemetry = tel
        if self.t is not None and tel.height_m is not None and math.isfinite(tel.height_m):
            h_jac = np.zeros((1, N_STATE))
            h_jac[0, Z] = 1.0
            self._update(np.array([tel.height_m - self.x[Z]]), h_jac,
                         np.array([[self.config.height_noise_m ** 2]]))
        if self.t is not None:
            self._note("telemetry", tel)

    def _learn_rc_gain(self, tel: Telemetry) -> None:
        """Learn the rc gain: telemetry speed over the commanded speed.

        Only where the command held steady long enough to have acted (dead time + lag): the
        drone's speed at full stick over the nominal.
        """
        c = self.config
        t_then = tel.stamp_s - c.rc_gain_delay_s
        cmd, earlier = self._command_at(t_then), self._command_at(t_then - 0.3)
        v_cmd = cmd[:2]
        speed = float(np.linalg.norm(v_cmd))
        if speed < 0.3 or np.linalg.norm(v_cmd - earlier[:2]) > 0.05:
            return
        ratio = float(tel.velocity_body_mps[:2] @ v_cmd) / (speed * speed)
        if 0.4 < ratio < 2.0:
            m = c.rc_gain_memory
            self.rc_gain = m * self.rc_gain + (1.0 - m) * ratio

    def _state_at(self, t: float) -> np.ndarray:
        """Return the (corrected) state at time t, interpolated from the history."""
        h = self._history
        times = [s for s, _ in h]
        i = bisect_left(times, t)
        if i <= 0:
            return h[0][1].copy()
        if i >= len(h):
            return h[-1][1].copy()
        (t0, x0), (t1, x1) = h[i - 1], h[i]
        a = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        x = x0 + a * (x1 - x0)
        x[YAW] = wrap(x0[YAW] + a * wrap(x1[YAW] - x0[YAW]))
        return x

    def _sighting_model(self, x: np.ndarray, gate: GatePose) -> tuple[np.ndarray, np.ndarray]:
        """Return the predicted sighting of `gate` from state x and its Jacobian.

        The sighting is [body x, body y, z, relative yaw].
        """
        yaw = x[YAW]
        c, s = math.cos(yaw), math.sin(yaw)
        d = gate.position_m[:2] - x[:2]
        h = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], gate.position_m[2] - x[Z],
                      wrap(gate.yaw_rad - yaw)])
        h_jac = np.zeros((4, N_STATE))
        h_jac[0, X], h_jac[0, Y], h_jac[0, YAW] = -c, -s, -s * d[0] + c * d[1]
        h_jac[1, X], h_jac[1, Y], h_jac[1, YAW] = s, -c, -c * d[0] - s * d[1]
        h_jac[2, Z] = -1.0
        h_jac[3, YAW] = -1.0
        return h, h_jac

    def _sighting_noise(self, obs: GateObservation) -> np.ndarray:
        c = self.config
        p = np.asarray(obs.position_m, float)
        dist = float(np.linalg.norm(p))
        s_range = c.gate_position_noise_m + c.gate_position_noise_per_m * dist
        s_across = c.gate_position_noise_m + c.gate_lateral_noise_per_m * dist
        sz = c.gate_position_noise_m + c.gate_height_noise_per_m * dist
        sy = c.gate_yaw_noise_rad + c.gate_yaw_noise_per_m * dist
        # horizontal covariance: s_range along the line of sight, s_across across it
        bearing = math.atan2(p[1], p[0])
        r = rot2(bearing)
        horizontal = r @ np.diag([s_range ** 2, s_across ** 2]) @ r.T
        r_noise = np.diag([0.0, 0.0, sz ** 2, sy ** 2])
        r_noise[:2, :2] = horizontal
        return r_noise

    def _latency_noise(self, x: np.ndarray, h: np.ndarray, v_world: np.ndarray) -> np.ndarray:
        """Return the sighting's noise from the latency's spread (latency_sigma_s).

        A capture latency_sigma_s earlier or later sees the gate where the drone's motion
        (`v_world`) and turn in that time put it: d(sighting)/dt, times the spread, as a
        covariance. In a turn at 20 deg/s that is 1.2 deg of bearing; at 0.8 m/s, 5 cm along
        the flight.
        """
        sigma = self.config.latency_sigma_s
        vb = rot2(x[YAW]).T @ v_world[:2]
        w = self._yaw_rate - x[BG]
        # the body-frame sighting b = R(yaw)^T (gate - p): db/dt = -w S b - R^T v
        rate = np.array([w * h[1] - vb[0], -w * h[0] - vb[1], -v_world[2], -w])
        return sigma * sigma * np.outer(rate, rate)

    @staticmethod
    def _measurement(obs: GateObservation, tel: Telemetry | None) -> np.ndarray:
        """Return the sighting as [body x, body y, z, relative yaw], levelled.

        The telemetry's tilt levels it (the camera tilts with the body when the drone
        accelerates).
        """
        p = np.asarray(obs.position_m, float)
        if tel is not None:
            cp, sp = math.cos(tel.pitch_rad), math.sin(tel.pitch_rad)
            cr, sr = math.cos(tel.roll_rad), math.sin(tel.roll_rad)
            # body -> level: R_y(pitch) R_x(roll); REP 103 pitch + = nose down
            rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
            ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            p = ry @ rx @ p
        return np.array([p[0], p[1], p[2], obs.yaw_rad])

    def on_gate(self, obs: GateObservation, gates: Sequence[GatePose],
                prefer: int | None = None) -> SightingResult:
        """Fuse one sighting and return what became of it.

        `prefer` is the gate the detector was told to look for (it wins a near tie).
        """
        if self.t is None or not gates:
            return SightingResult(False, -1, math.inf)
        self.predict(max(self.t, obs.stamp_s))
        now = self.t
        t_then = (obs.capture_s if obs.capture_s is not None and math.isfinite(obs.capture_s)
                  else obs.stamp_s - self.latency_s)
        before = self.x[:2].copy()
        saved = (self.t, self.x.copy(), self.P.copy(), self._telemetry, self._yaw_rate)
        rewound = self._rewind_to(t_then) if self.config.rewind_sightings else None
        if rewound is not None:
            self._replaying = True          # the steps from here are noted by _replay_from
            self.predict(t_then)
            self._replaying = False
            x_then = self.x
        else:
            x_then = self._state_at(t_then)
        z = self._measurement(obs, self._telemetry)
        r_noise = self._sighting_noise(obs)
        # the velocity is the same for every candidate gate
        v_world = self.velocity_world_mps(self.t) if self.config.latency_sigma_s > 0.0 else None
        best = (math.inf, -1, None, None, None, None)
        for i, gate in enumerate(gates):
            h, h_jac = self._sighting_model(x_then, gate)
            y = z - h
            y[3] = wrap(y[3])
            r_gate = r_noise if v_world is None else (
                r_noise + self._latency_noise(x_then, h, v_world))
            s_innov = h_jac @ self.P @ h_jac.T + r_gate
            d2 = float(y @ np.linalg.solve(s_innov, y))
            if prefer is not None and i == prefer:
                d2 *= 0.5
            if d2 < best[0]:
                best = (d2, i, y, h_jac, s_innov, r_gate)
        d2, index, y, h_jac, s_innov, r_gate = best
        if d2 > self.config.gate_chi2:
            self.t, self.x, self.P, self._telemetry, self._yaw_rate = saved
            self.rejected += 1
            if self._rejected_in_a_row(obs.stamp_s):
                return self._relocate(obs, gates, t_then, before, d2)
            return SightingResult(False, index, d2)
        self._rejected_run.clear()
        if self.config.learn_latency and float(
                np.linalg.norm(self.velocity_world_mps(self.t)[:2])) > 0.25:
            self._learn_latency(z, gates[index], r_noise, now)   # at a hover every latency fits
        dx = self._update(y, h_jac, r_gate, s_innov)
        if rewound is not None:
            self._replay_from(rewound, now, (t_then, z, gates[index], r_gate))
        else:
            # the history after the capture instant moves with the correction
            for when, x in self._history:
                if when >= t_then:
                    x += dx
                    x[YAW] = wrap(x[YAW])
        self.accepted += 1
        return SightingResult(True, index, d2, float(np.linalg.norm(self.x[:2] - before)))

    def _rejected_in_a_row(self, stamp_s: float) -> bool:
        """Note a rejection; tell whether relocate_after of them came in a row, in the window."""
        c = self.config
        run = self._rejected_run
        run.append(stamp_s)
        while run and stamp_s - run[0] > c.relocate_window_s:
            run.pop(0)
        return c.relocate_after > 0 and len(run) >= c.relocate_after

    def _relocate(self, obs: GateObservation, gates: Sequence[GatePose], t_then: float,
                  before: np.ndarray, d2: float) -> SightingResult:
        """Move the estimate to where this sighting places the drone; forget the flow bias.

        A run of rejections means the estimate, not the detector, is wrong (a Tello whose
        optical flow failed flies off while its filter stays confident, and then rejects
        every sighting that would bring it back). The heading is kept (the gyro's, good to a
        fraction of a degree a second), and so is the height (the time-of-flight sensor's; a
        sighting's height is its weakest axis); of the gates, the one that places the drone
        nearest the estimate is taken. The horizontal position and flow-bias covariances go
        back to their start values, so the next sightings refine the new place and learn the
        bias again.
        """
        c = self.config
        x_then = self._state_at(t_then)
        p = np.asarray(obs.position_m, float)
        body_to_world = rot2(x_then[YAW])
        placed = [g.position_m[:2] - body_to_world @ p[:2] for g in gates]
        index = int(np.argmin([np.linalg.norm(q - x_then[:2]) for q in placed]))
        dx = np.zeros(N_STATE)
        dx[:2] = placed[index] - x_then[:2]
        self.x += dx
        for when, x in self._history:
            if when >= t_then:
                x += dx
        sigma_p = c.initial_position_sigma_m + c.gate_position_noise_per_m * float(
            np.linalg.norm(p))
        for k, var in ((X, sigma_p ** 2), (Y, sigma_p ** 2),
                       (BF, c.bias_sigma_mps ** 2), (BL, c.bias_sigma_mps ** 2)):
            self.P[k, :] = 0.0
            self.P[:, k] = 0.0
            self.P[k, k] = var
        self.x[BF:BL + 1] = 0.0
        self._rejected_run.clear()
        self.relocated += 1
        # a rewind must not go back past the jump: the filter starts afresh from here
        self._timeline.clear()
        self._note("start", None)
        return SightingResult(True, index, d2, float(np.linalg.norm(self.x[:2] - before)),
                              relocated=True)

    def _learn_latency(self, z: np.ndarray, gate: GatePose, r_noise: np.ndarray,
                       now_s: float) -> None:
        m = self.config.latency_memory
        costs = np.empty(len(self._lags))
        for k, lag in enumerate(self._lags):
            h, _ = self._sighting_model(self._state_at(now_s - lag), gate)
            e = (z - h)[:2]
            costs[k] = float(e @ np.linalg.solve(r_noise[:2, :2], e))
        self._lag_cost = m * self._lag_cost + (1.0 - m) * costs
        self.latency_s = float(self._lags[int(np.argmin(self._lag_cost))])

    def _update(self, y: np.ndarray, h_jac: np.ndarray, r_noise: np.ndarray,
                s_innov: np.ndarray | None = None) -> np.ndarray:
        """Kalman update in Joseph form; returns the state correction."""
        if s_innov is None:
            s_innov = h_jac @ self.P @ h_jac.T + r_noise
        gain = self.P @ h_jac.T @ np.linalg.inv(s_innov)
        dx = gain @ y
        self.x += dx
        self.x[YAW] = wrap(self.x[YAW])
        ikh = np.eye(N_STATE) - gain @ h_jac
        self.P = ikh @ self.P @ ikh.T + gain @ r_noise @ gain.T
        return dx

    def place_from_sighting(self, obs: GateObservation, gate: GatePose) -> None:
        """Place the drone from the sighting of a known gate (no prior pose).

        Yaw first, then the position the gate's body-frame offset implies.
        """
        t = obs.stamp_s
        yaw = wrap(gate.yaw_rad - obs.yaw_rad)
        p = np.asarray(obs.position_m, float)
        xy = gate.position_m[:2] - rot2(yaw) @ p[:2]
        self.reset(t, [xy[0], xy[1], gate.position_m[2] - p[2]], yaw)
        dist = float(np.linalg.norm(p))
        self.P[:3, :3] *= (1.0 + dist) ** 2


def carry_velocity_on(velocity_mps: np.ndarray, stamp_s: float, t: float,
                      commands: Sequence[tuple[float, np.ndarray]], rc_gain: float,
                      dead_time_s: float, response_time_s: float) -> np.ndarray:
    """Return the Tello's velocity estimate (forward, left) at t, from a message at stamp_s.

    What the Tello's controller does with its estimate between two state messages, since it
    holds the estimate at the command: a command acts dead_time_s after it was sent, and the
    velocity follows rc_gain x command with a first-order lag of response_time_s. `commands`:
    (sent at, [forward, left, up, yaw rate]), oldest first, the first one in force at
    stamp_s - dead_time_s (PoseEstimator.commands_since).
    """
    v = np.asarray(velocity_mps, float)[:2].copy()
    now, j = stamp_s, 0
    while now < t - 1e-9:
        dt = min(0.02, t - now)
        while j + 1 < len(commands) and commands[j + 1][0] <= now - dead_time_s:
            j += 1
        v += (rc_gain * commands[j][1][:2] - v) * (1.0 - math.exp(-dt / response_time_s))
        now += dt
    return v


def make_telemetry(stamp_s: float, velocity_flu_mps: Sequence[float], velocity_frame: str,
                   yaw_rad: float, pitch_rad: float, roll_rad: float,
                   height_m: float | None) -> Telemetry:
    """Build a Telemetry from the published values.

    The velocity is in REP 103 axes of `velocity_frame` ("body", or "takeoff": the heading at
    take-off, turned into the body by the Tello's yaw), the attitude in REP 103 (yaw CCW from
    the Tello's own origin, pitch + nose down).
    """
    v = np.asarray(velocity_flu_mps, float).reshape(3).copy()
    if velocity_frame == "takeoff":
        v[:2] = rot2(yaw_rad).T @ v[:2]
    elif velocity_frame != "body":
        raise ValueError(f"velocity frame must be 'body' or 'takeoff', got {velocity_frame!r}")
    return Telemetry(float(stamp_s), v, float(yaw_rad), float(pitch_rad), float(roll_rad),
                     height_m)


def telemetry_from_state(state, stamp_s: float, unit_mps: float = 0.1,
                         velocity_frame: str = "body") -> Telemetry:
    """Build a Telemetry from a tello_common TelloState.

    As the driver's and sim's messages carry it (the ROS-free loop feeds the strategy this
    way).
    """
    from tello_common.state_string import velocity_flu_mps

    return make_telemetry(stamp_s, velocity_flu_mps(state, unit_mps), velocity_frame,
                          -math.radians(state.yaw_deg), -math.radians(state.pitch_deg),
                          math.radians(state.roll_deg), state.tof_cm / 100.0)


def rpy_from_quaternion(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a unit quaternion, REP 103 (the inverse of quaternion_from_rpy)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
