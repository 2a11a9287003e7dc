"""racing_line: fly a planned path through every gate on a pose estimate; never stop at a gate.

The paper's strategies stop in front of each gate, line up and fly the last stretch blind on a
timer. This one knows where it is between sightings (race_control.estimator: gate sightings
against the track, the Tello's own velocity, yaw and height in between), plans a path that
enters and leaves every gate along its normal (race_control.planner) and tracks it:

- speed: `max_speed_mps` (true speed: the command is divided by the estimated rc gain), lower
  on curves (`max_lateral_accel_mps2`) and near a gate when the estimate's uncertainty across
  the gate leaves less than the gate's clearance (`sigma_k` standard deviations must fit);
- direction: toward a point `lookahead_m` (+ `lookahead_time_s` x speed) along the path from
  where the drone will be when the command acts (`lead_s` ahead: over its first `dead_time_s`
  the drone flies the commands already sent, through a `response_time_s` lag; the rest at
  the velocity that leaves it with),
  plus `cross_track_gain` times the distance off the path, toward it;
- heading: at the next gate's marker (`aim_at_marker`; what keeps the estimate fresh), along
  the gate's normal for the last `align_m` before it, but not so far off the marker that it
  leaves the view (`marker_bearing_max_deg`) until `marker_hold_m` before the gate;
- re-planned from the estimate when a sighting moves it by more than `replan_correction_m`
  or the drone is `replan_offset_m` off the path;
- a gate counts when the estimate is `pass_margin_m` past its plane.

Phases: `locate` (no pose yet: hover until a sighting of the next gate places the drone; the
race starts with the track's start pose, so this is only after a switch mid-race), `approach`,
`fly_through` (the last `pass_zone_m` before a gate: the detector then also looks for the next
one, and a strategy switch waits), `lost` (the estimate's uncertainty exceeds `lost_sigma_m`:
hover, turning toward where the next gate should be; the controller's blind guard lands if no
gate is seen), `done`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

import numpy as np

from tello_common.params import param

from ..estimator import BF, BL, EstimatorConfig, GatePose, PoseEstimator, rot2, Telemetry, wrap
from ..planner import gate_normal, Path, plan_path, PlannerConfig
from .base import (
    DISTANCE,
    DURATION,
    GAIN,
    GateObservation,
    HOVER,
    LostConfig,
    MAX_SPEED_MPS,
    MAX_YAW_RATE_RADPS,
    PhasedStrategy,
    require_positive,
    VelocityCommand,
    YAW_RATE,
)


@dataclass(frozen=True)
class RacingLineConfig:
    """Tunables of racing_line (the registry flattens the nested configs)."""

    max_speed_mps: float = param(
        0.8, "cruise speed along the path, true m/s (the command is divided by the estimated "
        "rc gain)", (0.0, MAX_SPEED_MPS * 1.5))
    min_speed_mps: float = param(0.25, "the slowest it flies, on curves and near a gate",
                                 (0.0, MAX_SPEED_MPS * 1.5))
    max_lateral_accel_mps2: float = param(
        1.2, "speed on a curve: at most sqrt(this x the curve's radius)", (0.0, 10.0))
    curvature_window_m: float = param(
        0.6, "the sharpest curve within this much path ahead sets the speed", DISTANCE)
    lookahead_m: float = param(0.25, "steer toward the path point this far ahead ...", DISTANCE)
    lookahead_time_s: float = param(0.3, "... plus this times the speed", DURATION)
    cross_track_gain: float = param(
        2.2, "m/s toward the path per metre off it (1/s). The Tello holds its biased velocity "
        "estimate at the command, so the drone stays off the path by the unlearned flow bias / "
        "this: 1.0 left 6-12 cm at the bar hits (under real, 30 seeds)", GAIN)
    bias_feedforward: float = param(
        0.0, "this fraction of the estimated flow bias is added to the command (the Tello "
        "flies its biased velocity estimate to the command; 0: the cross-track term alone "
        "pulls the drone back, behind by bias / cross_track_gain; with the true bias, 1 "
        "gains 13 points of gates in artificial light, with the filter's none)", (0.0, 1.0))
    lead_s: float = param(
        0.4, "steer from where the drone will be this much later, when the command acts: the "
        "rc path's dead time + part of its lag", (0.0, 5.0))
    dead_time_s: float = param(
        0.3, "of lead_s, the part the Tello does nothing with a new command: over it the "
        "drone is predicted from the commands already sent (0 = lead_s x its velocity)",
        (0.0, 5.0))
    response_time_s: float = param(
        0.2, "the Tello's velocity lag after the dead time (first order): the commands "
        "in flight are predicted through it", (0.01, 5.0))
    yaw_gain: float = param(1.2, "rad/s per rad of heading error (2.0 swung the heading "
                            "+-0.3 rad with the rc delay)", GAIN)
    yaw_rate_max_radps: float = param(1.2, "yaw-rate clamp", YAW_RATE)
    align_m: float = param(
        0.6, "heading along the gate's normal for the last this before it (else at the gate)",
        DISTANCE)
    aim_at_marker: bool = param(
        True, "head for the gate's marker, not its centre: aiming at the centre from the "
        "marker's side turned the marker out of the view ~0.9 m before the gate (1.7 s blind)")
    marker_bearing_max_deg: float = param(
        20.0, "within align_m, turn no further toward the normal than leaves the marker this "
        "far off the nose (the view's half-width is ~27 deg; 0: along the normal)", (0.0, 45.0))
    marker_hold_m: float = param(
        0.35, "... until this far before the gate (closer, the marker is below the view)",
        DISTANCE)
    cross_toward_marker_m: float = param(
        0.0, "the path crosses each gate this far from its centre toward its marker, in "
        "height only (the ToF holds the height: every pass of 30 offline races within 3 cm of "
        "the plan; across, the flow bias moves the drone): the marker, below the centre, "
        "then leaves the view nearer the gate",
        (0.0, 0.15))
    pass_zone_m: float = param(
        0.7, "fly_through for the last this before a gate: the detector also looks for the "
        "next one, and a strategy switch waits", DISTANCE)
    pass_margin_m: float = param(0.05, "a gate counts when the estimate is this far past its "
                                 "plane", (0.0, 1.0))
    drone_radius_m: float = param(0.09, "half the drone's width: a gate's clearance is its half "
                                  "opening minus this", (0.0, 0.5))
    sigma_k: float = param(
        2.0, "near a gate, this many standard deviations of the estimate across it must fit "
        "the clearance, else slow down", (0.0, 10.0))
    slow_zone_m: float = param(1.2, "... within this of a gate", DISTANCE)
    blind_speed_mps: float = param(
        0.0, "within slow_zone_m of a gate whose marker has not been sighted for blind_after_s, "
        "fly at least this fast: the uncertainty then grows with the time blind, and slowing "
        "down only lengthens it (0 = off: the sigma_k rule alone)", (0.0, 2.0))
    blind_after_s: float = param(0.3, "... a gate is blind this long after its last accepted "
                                 "sighting", (0.0, 10.0))
    lost_sigma_m: float = param(
        0.35, "the estimate's position uncertainty above this -> lost: hover, turning toward "
        "where the next gate should be", DISTANCE)
    replan_correction_m: float = param(
        0.05, "re-plan from the estimate when a sighting moves it by more than this", DISTANCE)
    replan_offset_m: float = param(0.25, "... or when the drone is this far off the path",
                                   DISTANCE)
    takeoff_height_m: float = param(
        0.9, "height above the track's start the estimate starts at (the take-off height)",
        (0.0, 5.0))
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    # hover, not search: racing_line's lost turn is its own (toward where the estimate puts
    # the next gate); 0.8 m: the back-off the race was flown with
    lost: LostConfig = field(default_factory=lambda: LostConfig(lost_behaviour="hover",
                                                                backoff_within_m=0.8))

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        for name in ("max_speed_mps", "min_speed_mps", "max_lateral_accel_mps2",
                     "curvature_window_m", "lookahead_m", "yaw_gain", "yaw_rate_max_radps",
                     "pass_zone_m", "drone_radius_m", "sigma_k", "slow_zone_m", "lost_sigma_m",
                     "replan_offset_m", "takeoff_height_m", "response_time_s"):
            require_positive(name, getattr(self, name))
        if self.dead_time_s > self.lead_s:
            raise ValueError(f"dead_time_s ({self.dead_time_s}) is part of lead_s "
                             f"({self.lead_s}) and must not exceed it")
        for name in ("lookahead_time_s", "lead_s", "dead_time_s", "align_m", "pass_margin_m",
                     "cross_track_gain", "replan_correction_m", "marker_bearing_max_deg",
                     "marker_hold_m", "cross_toward_marker_m"):
            require_positive(name, getattr(self, name), allow_zero=True)
        if self.max_speed_mps > MAX_SPEED_MPS * 1.5:
            raise ValueError(f"max_speed_mps must be <= {MAX_SPEED_MPS * 1.5}, "
                             f"got {self.max_speed_mps!r}")
        if self.min_speed_mps > self.max_speed_mps:
            raise ValueError(f"min_speed_mps ({self.min_speed_mps}) must not exceed "
                             f"max_speed_mps ({self.max_speed_mps})")
        if self.yaw_rate_max_radps > MAX_YAW_RATE_RADPS:
            raise ValueError(f"yaw_rate_max_radps must be <= {MAX_YAW_RATE_RADPS:.3f}, "
                             f"got {self.yaw_rate_max_radps!r}")
        self.estimator.validate()
        self.planner.validate()
        self.lost.validate()


@dataclass(frozen=True)
class Course:
    """What racing_line needs of the track: the start pose and every gate's pose and size."""

    start_position_m: np.ndarray
    start_yaw_rad: float
    gates: tuple[GatePose, ...]
    inner_half_m: tuple[float, ...]     # half the opening of each gate
    #: each gate's marker centre (world), None for a gate without one
    markers_m: tuple[np.ndarray | None, ...]

    @classmethod
    def from_track(cls, track) -> "Course":
        """From a tello_common.track.Track."""
        return cls(np.asarray(track.start_position, float), float(track.start_yaw_rad),
                   tuple(GatePose(np.asarray(g.position, float), float(g.yaw_rad))
                         for g in track.gates),
                   tuple(float(g.inner_half) for g in track.gates),
                   tuple(np.asarray(g.marker_center, float) if g.has_marker else None
                         for g in track.gates))


class RacingLineStrategy(PhasedStrategy):
    """See the module docstring."""

    name = "racing_line"
    first_phase = "approach"
    final_phase = "fly_through"
    needs_course = True

    def __init__(self, config: RacingLineConfig, gates_total: int = 0) -> None:
        config.validate()
        super().__init__(config.lost, gates_total)
        self.config = config
        self.course: Course | None = None
        self.estimate = PoseEstimator(config.estimator, dead_time_s=config.dead_time_s,
                                      response_time_s=config.response_time_s)
        self.path: Path | None = None
        self.path_version = 0
        self._index = 0
        self._replan = True
        self._prev_along: float | None = None
        self.last_sighting = None
        self._sighted_s: dict[int, float] = {}  # gate index -> its last accepted sighting

    # ----------------------------------------------------------------------- inputs
    def set_course(self, course: Course) -> None:
        """Take the track's start and gates (the estimate places the drone against them)."""
        self.course = course
        if self.gates_total == 0:
            self.gates_total = len(course.gates)

    def on_telemetry(self, telemetry: Telemetry) -> None:
        """Take the Tello's state message (velocity, attitude, height)."""
        self.estimate.on_telemetry(telemetry)

    def reset(self, now_s: float, gates_passed: int = 0) -> None:
        """Start (or restart after a switch) at `gates_passed`."""
        super().reset(now_s, gates_passed)
        c = self.course
        if c is not None and gates_passed == 0 and not self.estimate.initialised:
            start = c.start_position_m + np.array([0.0, 0.0, self.config.takeoff_height_m])
            self.estimate.reset(now_s, start, c.start_yaw_rad)
            self.estimate.P[2, 2] = 0.3 ** 2       # the takeoff height is the ToF's to tell
        if not self.estimate.initialised and not self.done:
            self._enter("locate", now_s)
        self._replan = True
        self._prev_along = None

    # ----------------------------------------------------------------------- the loop
    def step(self, gate: GateObservation | None, now_s: float) -> VelocityCommand:
        """One control step; `gate` is a new sighting or None."""
        if not self._started:
            self.reset(now_s, self.gates_passed)
        if self.course is None:
            raise RuntimeError("racing_line needs the track (set_course) before it can fly")
        est = self.estimate
        if gate is not None:
            self.last_gate = gate
            self._sighting(gate, now_s)
        if self.done:
            self._enter("done", now_s)
            return self._sent(HOVER, now_s)
        if not est.initialised:
            return self._sent(HOVER, now_s)
        est.predict(now_s)
        self._count_pass(now_s)
        if self.done:
            self._enter("done", now_s)
            return self._sent(HOVER, now_s)
        sigma = est.position_sigma_m
        if sigma > self.config.lost_sigma_m:
            self._enter("lost", now_s)
            return self._sent(self._lost_turn(), now_s)
        if self.phase == "lost":
            if sigma > 0.7 * self.config.lost_sigma_m:
                return self._sent(self._lost_turn(), now_s)
            self._replan = True
        return self._sent(self._track(now_s), now_s)

    def _sent(self, cmd: VelocityCommand, now_s: float) -> VelocityCommand:
        cmd = cmd.clamped()
        self.estimate.on_command(cmd, now_s)
        return cmd

    def _sighting(self, gate: GateObservation, now_s: float) -> None:
        est = self.estimate
        gates = self.course.gates
        expected = min(self.gates_passed, len(gates) - 1)
        if not est.initialised:
            # no pose (a switch mid-race): the next gate's sighting places the drone
            est.place_from_sighting(gate, gates[expected])
            self._replan = True
            self._enter("approach", now_s)
            return
        result = est.on_gate(gate, gates, prefer=expected)
        self.last_sighting = result
        if result.accepted and result.gate_index >= 0:
            self._sighted_s[result.gate_index] = now_s
        if result.accepted and result.correction_m > self.config.replan_correction_m:
            self._replan = True

    def _count_pass(self, now_s: float) -> None:
        k = self.gates_passed
        if k >= len(self.course.gates):
            return
        g = self.course.gates[k]
        along = float((self.estimate.position_m - g.position_m) @ gate_normal(g.yaw_rad))
        prev, self._prev_along = self._prev_along, along
        if prev is not None and prev < self.config.pass_margin_m <= along:
            self.gates_passed += 1
            self._prev_along = None
            self._replan = True
            self._enter("done" if self.done else self.first_phase, now_s)

    def _lost_turn(self) -> VelocityCommand:
        k = min(self.gates_passed, len(self.course.gates) - 1)
        est = self.estimate
        to_gate = self.course.gates[k].position_m[:2] - est.position_m[:2]
        err = wrap(math.atan2(to_gate[1], to_gate[0]) - est.yaw_rad)
        rate = max(-self.lost.search_yaw_rate_radps,
                   min(self.lost.search_yaw_rate_radps, self.config.yaw_gain * err))
        return VelocityCommand(yaw_rate_radps=rate)

    def _plan(self, position: np.ndarray, velocity: np.ndarray) -> None:
        est = self.estimate
        direction = velocity if np.linalg.norm(velocity[:2]) > 0.2 else np.array(
            [math.cos(est.yaw_rad), math.sin(est.yaw_rad), 0.0])
        gates = [(self._crossing(k), g.yaw_rad) for k, g in enumerate(self.course.gates)]
        self.path = plan_path(position, direction, gates, self.gates_passed, self.config.planner)
        self.path_version += 1
        self._index = 0
        self._replan = False

    def _crossing(self, k: int) -> np.ndarray:
        """Return where the path crosses gate k: its centre, moved toward its marker in height."""
        g, marker = self.course.gates[k], self.course.markers_m[k]
        point = g.position_m.astype(float).copy()
        if marker is not None and self.config.cross_toward_marker_m > 0.0:
            dz = float(marker[2] - point[2])
            point[2] += math.copysign(min(self.config.cross_toward_marker_m, abs(dz)), dz)
        return point

    def _track(self, now_s: float) -> VelocityCommand:
        cfg, est = self.config, self.estimate
        p = est.position_m
        v = est.velocity_world_mps(now_s)
        if self._replan or self.path is None:
            self._plan(p, v)
        path = self.path
        ahead = self._ahead(p, v, now_s)
        i = path.nearest(ahead, max(0, self._index - 10))
        if float(np.linalg.norm(path.points[i] - ahead)) > cfg.replan_offset_m:
            self._plan(p, v)
            path = self.path
            i = path.nearest(ahead, 0)
        self._index = i
        k = min(self.gates_passed, len(self.course.gates) - 1)
        g = self.course.gates[k]
        n = gate_normal(g.yaw_rad)
        along = float((p - g.position_m) @ n)        # negative before the gate
        speed = self._speed(path, i, k, along, now_s)
        target = path.points[path.at_distance(i, cfg.lookahead_m + cfg.lookahead_time_s * speed)]
        d = target - ahead
        if float(np.linalg.norm(d)) < 1e-6:
            d = path.tangents[i]
        v_world = speed * d / float(np.linalg.norm(d))
        # and back onto the path: what pure pursuit alone corrects too slowly for a gate
        off = path.points[i] - ahead
        off -= (off @ path.tangents[i]) * path.tangents[i]
        v_world = v_world + cfg.cross_track_gain * off
        self._enter("fly_through" if -cfg.pass_zone_m <= along < cfg.pass_margin_m
                    else "approach", now_s)
        want = self._heading(k, p, along)
        yaw_rate = cfg.yaw_gain * wrap(want - est.yaw_rad)
        yaw_rate = max(-cfg.yaw_rate_max_radps, min(cfg.yaw_rate_max_radps, yaw_rate))
        # the Tello holds its flow estimate (true + bias) at the command: ask for the bias too
        body = rot2(est.yaw_rad).T @ v_world[:2] + cfg.bias_feedforward * est.x[BF:BL + 1]
        gain = max(est.rc_gain, 0.3)
        return VelocityCommand(forward_mps=float(body[0]) / gain, left_mps=float(body[1]) / gain,
                               up_mps=float(v_world[2]) / gain, yaw_rate_radps=yaw_rate)

    def _heading(self, k: int, p: np.ndarray, along: float) -> float:
        """Return the yaw to hold: the camera on gate k's marker, its normal near it."""
        cfg = self.config
        g = self.course.gates[k]
        marker = self.course.markers_m[k]
        aim = marker if cfg.aim_at_marker and marker is not None else g.position_m
        to_aim = aim[:2] - p[:2]
        at_aim = math.atan2(to_aim[1], to_aim[0])
        if along < -cfg.align_m:
            return at_aim
        want = g.yaw_rad
        keep = cfg.marker_bearing_max_deg > 0 and along < -cfg.marker_hold_m
        if marker is not None and keep:
            # the Tello flies sideways as well as forward: the nose can stay on the marker
            limit = math.radians(cfg.marker_bearing_max_deg)
            off = wrap(want - at_aim)
            if abs(off) > limit:
                want = at_aim + math.copysign(limit, off)
        return want

    def _ahead(self, p: np.ndarray, v: np.ndarray, now_s: float) -> np.ndarray:
        """Where the drone will be `lead_s` from now, when a command sent now acts.

        Over the dead time the drone still flies the commands already sent: their effect
        is predicted through a first-order lag (on a curve, velocity x lead points outside
        it). The rest of lead_s, the lag of the new command itself, at the predicted velocity.
        """
        cfg, est = self.config, self.estimate
        if cfg.dead_time_s <= 0.0:
            return p + v * cfg.lead_s
        p, v = p.astype(float).copy(), v.astype(float).copy()
        yaw = est.yaw_rad
        bias = est.x[BF:BL + 1]
        gain = max(est.rc_gain, 0.3)
        commands = est.commands_since(now_s - cfg.dead_time_s)
        dt = 1.0 / 50.0
        alpha = 1.0 - math.exp(-dt / cfg.response_time_s)
        t, j = now_s - cfg.dead_time_s, 0
        while t < now_s - 1e-9:
            while j + 1 < len(commands) and commands[j + 1][0] <= t:
                j += 1
            cmd = commands[j][1]
            step = min(dt, now_s - t)
            target = np.array([*(rot2(yaw) @ (gain * cmd[:2] - bias)), gain * cmd[2]])
            v += (target - v) * (alpha if step == dt else 1.0 - math.exp(
                -step / cfg.response_time_s))
            p += v * step
            yaw += float(cmd[3]) * step
            t += step
        return p + v * (cfg.lead_s - cfg.dead_time_s)

    def _speed(self, path: Path, i: int, k: int, along: float, now_s: float) -> float:
        cfg, est = self.config, self.estimate
        speed = cfg.max_speed_mps
        kappa = path.curvature(i, cfg.curvature_window_m)
        if kappa > 1e-6:
            speed = min(speed, math.sqrt(cfg.max_lateral_accel_mps2 / kappa))
        # near a gate: as fast as the uncertainty across it allows
        if -cfg.slow_zone_m < along < 0.0:
            g = self.course.gates[k]
            right = np.array([math.sin(g.yaw_rad), -math.cos(g.yaw_rad)])
            clearance = self.course.inner_half_m[k] - cfg.drone_radius_m
            room = (clearance - cfg.sigma_k * est.sigma_along(right)) / max(clearance, 1e-3)
            uncertain = (cfg.min_speed_mps + max(0.0, min(1.0, room))
                         * (cfg.max_speed_mps - cfg.min_speed_mps))
            blind = now_s - self._sighted_s.get(k, -math.inf) > cfg.blind_after_s
            if cfg.blind_speed_mps > 0.0 and blind:
                uncertain = max(uncertain, cfg.blind_speed_mps)
            speed = min(speed, uncertain)
        return max(cfg.min_speed_mps, speed)


def gate_poses(track) -> Sequence[GatePose]:
    """Return the gates of a tello_common.track.Track as the estimator takes them."""
    return Course.from_track(track).gates
