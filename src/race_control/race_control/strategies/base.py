"""What every strategy shares.

The body-frame gate observation, the SI velocity command, the Strategy protocol, and the
conversion of a `gate_pose` (camera optical frame) to an observation.

Pure Python + NumPy: no rclpy, so strategies are unit-tested and tuned without ROS.

Frames (see docs/design.md, frames and units):
- optical: z forward, x right, y down; the camera sits `camera_offset_m` ahead of base_link
  along body x, pitched down by `camera_pitch_rad`.
- base_link: REP 103, x forward, y left, z up.
- gate frame in the optical frame (gate_pose orientation): x = gate right, y = gate up,
  z = out of the approach face toward the drone (= -normal).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Protocol

import numpy as np

from tello_common.frames import body_from_optical, quaternion_to_matrix
from tello_common.params import param

#: the Tello's stick range, in SI with the default rc mapping (rc 100 = 1 m/s, 57.3 rc = 1 rad/s)
RC_LIMIT = 100.0
RC_PER_MPS = 100.0
RC_PER_RADPS = 57.3
MAX_SPEED_MPS = RC_LIMIT / RC_PER_MPS  # 1.0 m/s
MAX_YAW_RATE_RADPS = RC_LIMIT / RC_PER_RADPS  # 1.745 rad/s

#: parameter ranges of the strategies' configs (inclusive; validate() adds what they cannot say)
GAIN = (0.0, 20.0)  # m/s per m (1/s) or rad/s per rad
SPEED = (0.0, MAX_SPEED_MPS)
YAW_RATE = (0.0, MAX_YAW_RATE_RADPS)
DISTANCE = (0.0, 10.0)
DURATION = (0.0, 60.0)
ANGLE = (0.0, math.pi / 2)


def rc_speed(rc: float) -> float:
    """Paper rc units of a linear axis -> m/s."""
    return rc / RC_PER_MPS


def rc_yaw(rc: float) -> float:
    """Paper rc units of the yaw axis -> rad/s (magnitude; sign handled by the caller)."""
    return rc / RC_PER_RADPS


def clamp(value: float, limit: float) -> float:
    limit = abs(limit)
    return max(-limit, min(limit, value))


@dataclass(frozen=True)
class GateObservation:
    """What a strategy sees, already in the body frame."""

    stamp_s: float  # image stamp (when the frame became available)
    position_m: np.ndarray  # gate centre in base_link: x forward, y left, z up
    yaw_rad: float  # gate normal (direction of flight through it) relative to the heading, CCW +
    #: when the camera took the frame, where known (a frame clock, tello_common.frame_clock);
    #: None: the estimator takes the frame as its `latency_s` old
    capture_s: float | None = None

    @property
    def distance_m(self) -> float:
        """Horizontal distance to the gate centre."""
        return float(math.hypot(self.position_m[0], self.position_m[1]))

    @property
    def bearing_rad(self) -> float:
        """Direction of the gate centre from the nose, CCW (left) positive."""
        return float(math.atan2(self.position_m[1], self.position_m[0]))

    @property
    def normal(self) -> np.ndarray:
        """Gate normal in the body's horizontal plane (x, y)."""
        return np.array([math.cos(self.yaw_rad), math.sin(self.yaw_rad)])

    @property
    def right(self) -> np.ndarray:
        """Gate 'right' axis (as seen by an approaching drone) in the body's horizontal plane."""
        return np.array([math.sin(self.yaw_rad), -math.cos(self.yaw_rad)])

    def drone_in_gate_frame(self) -> tuple[float, float]:
        """Return (along, right) of the drone relative to the gate centre.

        Along the normal (negative on the approach side) and along the gate's right axis.
        """
        d = -np.asarray(self.position_m[:2], dtype=float)
        return float(d @ self.normal), float(d @ self.right)


@dataclass(frozen=True)
class VelocityCommand:
    """REP 103 body frame, SI: what goes out as cmd_vel."""

    forward_mps: float = 0.0
    left_mps: float = 0.0
    up_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    def clamped(
        self, max_speed_mps: float = MAX_SPEED_MPS, max_yaw_rate_radps: float = MAX_YAW_RATE_RADPS
    ) -> "VelocityCommand":
        """Never beyond the rc range (and never NaN: a NaN becomes 0, i.e. hover on that axis)."""
        speed = min(abs(max_speed_mps), MAX_SPEED_MPS)
        yaw = min(abs(max_yaw_rate_radps), MAX_YAW_RATE_RADPS)
        return VelocityCommand(
            forward_mps=0.0
            if not math.isfinite(self.forward_mps)
            else clamp(self.forward_mps, speed),
            left_mps=0.0 if not math.isfinite(self.left_mps) else clamp(self.left_mps, speed),
            up_mps=0.0 if not math.isfinite(self.up_mps) else clamp(self.up_mps, speed),
            yaw_rate_radps=0.0
            if not math.isfinite(self.yaw_rate_radps)
            else clamp(self.yaw_rate_radps, yaw),
        )

    @property
    def is_zero(self) -> bool:
        return (
            self.forward_mps == 0.0
            and self.left_mps == 0.0
            and self.up_mps == 0.0
            and self.yaw_rate_radps == 0.0
        )


HOVER = VelocityCommand()


class Strategy(Protocol):
    name: str
    phase: str  # e.g. "face_gate"; "done" after the last gate
    gates_passed: int

    @property
    def done(self) -> bool: ...

    def step(self, gate: GateObservation | None, now_s: float) -> VelocityCommand:
        """`gate` is a new observation since the previous step, or None when there is none."""
        ...

    def reset(self, now_s: float, gates_passed: int = 0) -> None: ...


@dataclass(frozen=True)
class LostConfig:
    """What a strategy does when the marker drops out (outside the phases that fly blind)."""

    hold_timeout_s: float = param(
        0.5,
        "keep acting on the last gate pose this long (the paper reuses the last pose)",
        (0.0, 10.0),
    )
    lost_behaviour: str = param(
        "search",
        "after the hold: hover, or search (a slow turn toward where the gate was "
        "last seen, or to the side the track gives). The paper hovers; hover deadlocks when "
        "the next gate is out of view after a pass (slalom, yawed)",
        choices=("hover", "search"),
    )
    search_yaw_rate_radps: float = param(
        0.35, "yaw rate of the search turn (~20 deg/s)", (0.0, MAX_YAW_RATE_RADPS)
    )
    backoff_within_m: float = param(
        1.0,
        "lost while nearer than this: the marker (in a corner of the gate) left the view "
        "because the drone is too near, so back off slowly until it is seen again",
        (0.0, 5.0),
    )
    backoff_speed_mps: float = param(0.1, "speed of that back-off", (0.0, MAX_SPEED_MPS))
    lookahead_min_m: float = param(
        1.0,
        "during the pass a gate farther than this is the next one (the detector is told to "
        "look for it as the pass begins): kept, not steered on, and flown to after the pass; "
        "without it a low or far next marker seen during the pass is out of view once the pass "
        "ends. 0 = off",
        (0.0, 10.0),
    )
    search_up_mps: float = param(
        0.2,
        "lost: first climb or sink by the height the gate was last seen at, at this speed "
        "(a marker sits below its gate's centre, so a lower next gate leaves the view at the "
        "bottom; turning at the wrong height never finds it). 0 = off",
        (0.0, MAX_SPEED_MPS),
    )

    def validate(self) -> None:
        if not (math.isfinite(self.hold_timeout_s) and self.hold_timeout_s >= 0.0):
            raise ValueError(f"hold_timeout_s must be >= 0, got {self.hold_timeout_s!r}")
        if self.lost_behaviour not in ("hover", "search"):
            raise ValueError(
                f"lost_behaviour must be 'hover' or 'search', got {self.lost_behaviour!r}"
            )
        if not (math.isfinite(self.lookahead_min_m) and 0.0 <= self.lookahead_min_m <= 10.0):
            raise ValueError(
                f"lookahead_min_m must be in [0, 10] (0 = off), got {self.lookahead_min_m!r}"
            )
        for name in ("backoff_within_m", "backoff_speed_mps", "search_up_mps"):
            value = getattr(self, name)
            if not (
                math.isfinite(value)
                and 0.0 <= value <= (5.0 if name == "backoff_within_m" else MAX_SPEED_MPS)
            ):
                raise ValueError(
                    f"{name} must be in "
                    f"[0, {5.0 if name == 'backoff_within_m' else MAX_SPEED_MPS}], "
                    f"got {value!r}"
                )
        if not (
            math.isfinite(self.search_yaw_rate_radps)
            and 0.0 <= self.search_yaw_rate_radps <= MAX_YAW_RATE_RADPS
        ):
            raise ValueError(
                f"search_yaw_rate_radps must be in [0, {MAX_YAW_RATE_RADPS:.3f}], "
                f"got {self.search_yaw_rate_radps!r}"
            )


def lost_command(
    cfg: LostConfig,
    last: GateObservation | None,
    prior_direction: float = 1.0,
    now_s: float | None = None,
) -> VelocityCommand:
    """Return the safe behaviour once the held pose has expired.

    A search turns toward where the gate
    was last seen, or (no sighting of this gate yet) toward `prior_direction` (+1 left, -1 right:
    where the track says the next gate lies); with `now_s`, it first makes up the height
    difference the last sighting showed (cfg.search_up_mps).
    """
    up = 0.0
    if last is not None and now_s is not None and cfg.search_up_mps > 0.0:
        dz = float(last.position_m[2])
        lost_for_s = now_s - (last.stamp_s + cfg.hold_timeout_s)
        if lost_for_s < abs(dz) / cfg.search_up_mps:
            up = math.copysign(cfg.search_up_mps, dz)
    if last is not None and last.distance_m < cfg.backoff_within_m:
        return VelocityCommand(forward_mps=-cfg.backoff_speed_mps, up_mps=up)
    if cfg.lost_behaviour == "search":
        if last is None:
            direction = 1.0 if prior_direction >= 0.0 else -1.0
        else:
            direction = 1.0 if last.bearing_rad >= 0.0 else -1.0
        return VelocityCommand(yaw_rate_radps=direction * cfg.search_yaw_rate_radps, up_mps=up)
    return VelocityCommand(up_mps=up)


def require_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")


# --------------------------------------------------------------------------- frame conversion


def observation_from_optical(
    stamp_s: float,
    position_opt: np.ndarray,
    r_gate_to_opt: np.ndarray,
    camera_pitch_rad: float = 0.0,
    camera_offset_m: float = 0.035,
) -> GateObservation:
    """Convert a gate_pose (centre and gate-frame axes, optical frame) to a body-frame observation.

    Raises ValueError on non-finite input (a NaN pose is ignored by the caller).
    """
    p = np.asarray(position_opt, dtype=float).reshape(3)
    r = np.asarray(r_gate_to_opt, dtype=float).reshape(3, 3)
    if not (math.isfinite(stamp_s) and np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
        raise ValueError("non-finite gate pose")
    rb = body_from_optical(camera_pitch_rad)
    position_b = rb @ p + np.array([camera_offset_m, 0.0, 0.0])
    normal_b = rb @ (-r[:, 2])  # gate z points toward the approaching drone: normal = -z
    yaw = math.atan2(normal_b[1], normal_b[0])
    return GateObservation(stamp_s=float(stamp_s), position_m=position_b, yaw_rad=float(yaw))


def observation_from_pose(
    stamp_s: float,
    position_xyz: tuple[float, float, float],
    quaternion_xyzw: tuple[float, float, float, float],
    camera_pitch_rad: float = 0.0,
    camera_offset_m: float = 0.035,
) -> GateObservation:
    if not all(math.isfinite(v) for v in (*position_xyz, *quaternion_xyzw)):
        raise ValueError("non-finite gate pose")
    return observation_from_optical(
        stamp_s,
        np.array(position_xyz, dtype=float),
        quaternion_to_matrix(*quaternion_xyzw),
        camera_pitch_rad,
        camera_offset_m,
    )


class PhasedStrategy:
    """The machinery both paper strategies share.

    Phase bookkeeping with entry times, the held last gate pose, the lost-marker behaviour,
    gate counting and `done` after the last gate.

    Subclasses implement `_act(gate, now_s) -> VelocityCommand`, where `gate` is the newest
    observation still within the hold timeout (or None), and call `_enter(phase, now_s)`.
    Timers are measured from `now_s` on every step, whether a marker is seen or not.
    """

    name = "base"
    first_phase = "idle"
    final_phase = "fly_through"  # the pass itself: flown (mostly) blind, then the gate counts
    #: whether the strategy needs the track (set_course) before it can fly
    needs_course = False
    #: the pose estimate (race_control.estimator.PoseEstimator) and planned path, if it has one
    estimate = None
    path = None

    def __init__(self, lost: LostConfig, gates_total: int = 0) -> None:
        lost.validate()
        if gates_total < 0:
            raise ValueError(f"gates_total must be >= 0 (0 = no limit), got {gates_total!r}")
        self.lost = lost
        self.gates_total = int(gates_total)
        self.gates_passed = 0
        self.phase = self.first_phase
        self.phase_since_s = 0.0
        self.last_gate: GateObservation | None = None
        #: the next gate as seen during the pass of this one (see LostConfig.lookahead_min_m)
        self.upcoming: GateObservation | None = None
        self._started = False
        #: per gate, the side (+1 left, -1 right) a search turns to before that gate was ever seen
        self.search_directions: tuple[float, ...] = ()
        #: every phase change as (now_s, phase), also those within one step; the node drains it
        self.transitions: list[tuple[float, str]] = []

    @property
    def done(self) -> bool:
        return self.gates_total > 0 and self.gates_passed >= self.gates_total

    def set_course(self, course) -> None:
        """Take the track (racing_line.Course); the paper's strategies do without."""

    def on_telemetry(self, telemetry) -> None:
        """Take the Tello's own state (estimator.Telemetry); the paper's strategies ignore it."""

    def reset(self, now_s: float, gates_passed: int = 0) -> None:
        self.gates_passed = int(gates_passed)
        self.last_gate = None
        self.upcoming = None
        self._started = True
        self._enter("done" if self.done else self.first_phase, now_s)

    def _enter(self, phase: str, now_s: float) -> None:
        if phase != self.phase or not self.transitions:
            self.transitions.append((now_s, phase))
            del self.transitions[:-1000]
            self.phase = phase
            self.phase_since_s = now_s
            self._on_enter(phase, now_s)

    def _on_enter(self, phase: str, now_s: float) -> None:
        """Reset per-phase state (a hook for subclasses)."""

    def _in_phase_s(self, now_s: float) -> float:
        return now_s - self.phase_since_s

    def _gate_passed(self, now_s: float) -> None:
        self.gates_passed += 1
        # the next gate is a new target: never steer on the old pose; but what was seen of the
        # next gate during the pass is its pose (held for hold_timeout_s like any other)
        self.last_gate, self.upcoming = self.upcoming, None
        self._enter("done" if self.done else self.first_phase, now_s)

    def _accept(self, gate: GateObservation) -> bool:
        """Whether a new observation is of the gate being flown (subclasses filter jumps)."""
        return True

    def fresh_gate(self, now_s: float) -> GateObservation | None:
        g = self.last_gate
        if g is None or now_s - g.stamp_s > self.lost.hold_timeout_s:
            return None
        return g

    def step(self, gate: GateObservation | None, now_s: float) -> VelocityCommand:
        if not self._started:
            self.reset(now_s, self.gates_passed)
        if (
            gate is not None
            and self.phase == self.final_phase
            and self.lost.lookahead_min_m > 0
            and gate.distance_m > self.lost.lookahead_min_m
        ):
            if self.upcoming is None or gate.stamp_s > self.upcoming.stamp_s:
                self.upcoming = gate
            gate = None
        # an observation older than the one held is stale news (reordered or late): never step back
        if (
            gate is not None
            and (self.last_gate is None or gate.stamp_s > self.last_gate.stamp_s)
            and self._accept(gate)
        ):
            self.last_gate = gate
        if self.done:
            self._enter("done", now_s)
            return HOVER
        return self._act(self.fresh_gate(now_s), now_s).clamped()

    def _act(self, gate: GateObservation | None, now_s: float) -> VelocityCommand:
        raise NotImplementedError

    def _lost(self, now_s: float | None = None) -> VelocityCommand:
        dirs = self.search_directions
        prior = dirs[self.gates_passed] if self.gates_passed < len(dirs) else 1.0
        return lost_command(self.lost, self.last_gate, prior, now_s)
