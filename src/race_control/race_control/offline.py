"""A whole race without ROS, in lock-step sim time.

SimWorld (dynamics, renderer, referee) -> GateDetector -> strategy -> rc. For tuning gains
quickly and reproducibly; the ROS graph (tello-race sim) runs the same cores, with real DDS and
processes in between.

    python -m race_control.offline --track three_gates.yaml --strategy gate_frame --seed 1
"""

from __future__ import annotations

import argparse
from collections import deque
from dataclasses import dataclass, field, replace
import hashlib
import json
import math
import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np

from .cli import _kv
from .estimate_error import crossing_split, median_error_m
from .estimator import rot2

#: sim seconds the referee gets to see the last pass once the strategy is done (as race.py)
DONE_GRACE_S = 1.0


@dataclass(frozen=True)
class ParamsSnapshot:
    """The parameter files' values (flat name -> value, as the nodes'), read once.

    A sweep reads them when it starts and hands them to every race, so an edit made while it
    runs reaches none of them.
    """

    controller: Mapping[str, Any]
    detector: Mapping[str, Any]

    @classmethod
    def read(cls) -> "ParamsSnapshot":
        """Read params/race_controller.yaml and params/gate_detector.yaml now."""
        from tello_common.paths import params_dir

        from .strategies import parameters_from_yaml

        return cls(
            controller=parameters_from_yaml(params_dir() / "race_controller.yaml"),
            detector=parameters_from_yaml(params_dir() / "gate_detector.yaml"),
        )

    @property
    def sha(self) -> str:
        """Return a short hash of both files' values."""
        text = json.dumps({"controller": self.controller, "detector": self.detector},
                          sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:12]


@dataclass
class OfflineResult:
    events: list[dict] = field(default_factory=list)
    phases: list[tuple[float, str]] = field(default_factory=list)
    trajectory: list[tuple[float, float, float, float]] = field(default_factory=list)
    gates_total: int = 0
    wall_s: float = 0.0
    sim_s: float = 0.0
    timed_out: bool = False
    reason: str | None = None
    #: the unknowns the realistic sim drew for this race (None under `ideal`)
    realism_drawn: dict[str, Any] | None = None
    #: (t, x, y, z) of the strategy's pose estimate, when it has one (racing_line)
    estimate: list[tuple[float, float, float, float]] = field(default_factory=list)
    #: (t, accepted, gate index) of every sighting the estimate judged (racing_line)
    sightings: list[tuple[float, bool, int]] = field(default_factory=list)
    #: each gate's (centre, yaw_rad) in `world`, in the track's order
    gate_poses: list[tuple[tuple[float, float, float], float]] = field(default_factory=list)
    #: (t, true bx, by, estimated bx, by): the Tello's flow bias in `world`, m/s (racing_line)
    flow_bias: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    #: (t, true yaw, estimated yaw), rad in `world` (racing_line): the heading a far sighting
    #: needs to place the drone across a gate
    heading: list[tuple[float, float, float]] = field(default_factory=list)
    #: (observation, true position (3,), true yaw) per gate handed to the strategy, the truth
    #: of the frame's capture instant (bench_sightings.py)
    observations: list[tuple[Any, np.ndarray, float]] = field(default_factory=list)

    @property
    def estimate_error_m(self) -> float | None:
        """Median distance between the estimated and the true position over the race.

        The definition report.json's `estimate.error_m.median` uses (estimate_error.py).
        """
        return median_error_m(self.estimate, self.trajectory)

    def crossings(self) -> list[dict]:
        """Return where each gate was crossed (its plane) or hit (the contact), in order.

        Each: gate, event (passed | collision), offset_m (right, up of its centre, the
        referee's) and estimated_offset_m: where the strategy's estimate put the drone then
        (racing_line; None without an estimate). Their difference is the estimate's error at
        the bar; the estimated offset is what the controller knew and did not correct.
        """
        crossed = [e for e in self.events if e["type"] in ("gate_passed", "collision")]
        split = crossing_split(crossed, self.estimate, self.trajectory, self.gate_poses)
        return [{"gate": e["gate"], "event": c["event"], "offset_m": e["offset_m"],
                 "estimated_offset_m": c["estimated_m"]} for e, c in zip(crossed, split)]

    @property
    def gates_passed(self) -> int:
        return sum(1 for e in self.events if e["type"] == "gate_passed")

    @property
    def collisions(self) -> int:
        return sum(1 for e in self.events if e["type"] == "collision")

    @property
    def lap_time_s(self) -> float | None:
        return next((e.get("lap_time_s") for e in self.events if e["type"] == "finished"), None)

    @property
    def crashed(self) -> bool:
        return any(e["type"] == "crash" for e in self.events)

    @property
    def why(self) -> str | None:
        """Return why the race did not finish, worded as report.json's `reason`; None if it did."""
        outcome = self.outcome
        if outcome == "finished":
            return None
        if outcome == "crashed":
            crash = next(e for e in self.events if e["type"] == "crash")
            return f"crash: {crash.get('reason', 'unknown')}"
        if outcome == "timeout":
            return "timeout"
        return self.reason or "the race ended before every gate was passed"

    @property
    def outcome(self) -> str:
        """Return finished, crashed, timeout or done (stopped short), as in report.json."""
        if any(e["type"] == "finished" for e in self.events):
            return "finished"
        if self.crashed:
            return "crashed"
        return "timeout" if self.timed_out else "done"


TRUTH_PARTS = ("position", "heading", "flow_bias", "flow_bias_at_sightings")
# flow_bias_at_sightings: the body flow bias of the capture instant, imposed when a frame that
# shows a gate arrives, the filter carrying it on its own between: the best any filter that
# learns the bias from sightings could know (flow_bias is the truth at every step, which no
# filter can know in a blind stretch)


def _impose_truth(strategy, world, parts: tuple[str, ...],
                  seen_bias_body: np.ndarray | None = None) -> None:
    """Replace `parts` of the strategy's pose estimate by the sim's truth of this instant.

    seen_bias_body: for flow_bias_at_sightings, the body bias at the capture of a frame that
    showed a gate and arrived this step (None: none did).
    """
    est = getattr(strategy, "estimate", None)
    if est is None:
        raise ValueError(f"truth_in_estimate: {strategy.name} keeps no pose estimate")
    if not est.initialised:
        return
    bias = world.dynamics.velocity_bias_world if "flow_bias" in parts else None
    if bias is None and seen_bias_body is not None:
        # the bias belongs to the body: in the world it points where the body does now
        bias = rot2(world.state.yaw_rad) @ seen_bias_body
    if bias is None and "position" not in parts and "heading" not in parts:
        return
    est.predict(world.t)
    est.impose(
        position_m=world.state.position if "position" in parts else None,
        yaw_rad=world.state.yaw_rad if "heading" in parts else None,
        flow_bias_world_mps=bias,
    )


def _body_bias(world) -> np.ndarray:
    """Return the sim's flow bias (estimate minus truth) of this instant in body axes."""
    return rot2(world.state.yaw_rad).T @ world.dynamics.velocity_bias_world[:2]


def fly_offline(
    track_file: str,
    strategy: str,
    params: Mapping[str, Any] | None = None,
    *,
    lighting: str = "daylight",
    seed: int = 1,
    timeout_s: float = 90.0,
    rate_hz: float = 30.0,
    render: bool = True,
    gate_order: bool = True,
    realism: str = "ideal",
    realism_set: Mapping[str, Any] | None = None,
    detector_params: Mapping[str, Any] | None = None,
    files: ParamsSnapshot | None = None,
    record_observations: bool = False,
    truth_in_estimate: Sequence[str] = (),
    frame_clock_min_latency_s: float | None = None,
) -> OfflineResult:
    """Fly one race in lock step (see the module docstring).

    `truth_in_estimate` (racing_line, sim only): parts of the pose estimate replaced by the
    sim's truth before every control step, with no uncertainty left (TRUTH_PARTS:
    position, heading, flow_bias): what the race would be with that part known exactly.

    `frame_clock_min_latency_s` (not None): every sighting carries its capture instant as a
    frame clock (tello_common.frame_clock) puts it, from the frames' arrivals and their numbers
    in the stream (the sim's capture grid: what an H.264 frame_num would count), the smallest
    latency taken as this. What a driver that numbers its frames would give the estimator.
    """
    from gate_perception.config import config_for_track
    from gate_perception.detector import GateDetector
    from tello_common.calibration import load_calibration
    from tello_common.frames import quaternion_to_matrix
    from tello_common.paths import default_camera_file, resolve_param_path
    from tello_common.rc_mapping import twist_to_rc
    from tello_common.track import load_track
    from tello_sim.reality import preset, PRESETS, with_overrides
    from tello_sim.world import SimConfig, SimWorld

    from .estimator import telemetry_from_state
    from .strategies import Course, make_strategy, observation_from_optical

    if realism not in PRESETS:
        raise ValueError(f"realism {realism!r}: one of {', '.join(PRESETS)}")
    truth = tuple(truth_in_estimate)
    unknown = [t for t in truth if t not in TRUTH_PARTS]
    if unknown:
        raise ValueError(f"truth_in_estimate {unknown}: each one of {', '.join(TRUTH_PARTS)}")
    from .overrides import check_override
    for key, value in (params or {}).items():
        reason = check_override("race_controller", key, value)
        if reason:     # a misspelt key must not fly the defaults unnoticed
            raise ValueError(f"parameter {key}={value!r}: {reason}")
    # the parameter files' values (a sweep reads them once and passes them), then `params`
    files = files or ParamsSnapshot.read()
    values = {**files.controller, **(params or {})}
    track_path = resolve_param_path(track_file, "tracks")
    track = load_track(track_path)
    calib = load_calibration(default_camera_file())
    world = SimWorld(
        track,
        calib,
        SimConfig(lighting=lighting, seed=seed, render=render),
        with_overrides(preset(realism), dict(realism_set or {})),
        realism,
    )
    if realism != "ideal":
        out_drawn = world.draw.as_report()
    else:
        out_drawn = None
    from .course import expected_ids, GateOrder, search_directions

    ids = expected_ids(track) if gate_order else None
    # the node's parameter file and the runner's selection, as the graph starts gate_detector;
    # then --detector-set (DetectorConfig fields, some not node parameters)
    config = config_for_track(track_path, {
        **files.detector,
        **({"selection": "expected_id", "expected_id": ids[0]} if ids else {}),
    })
    config = replace(config, **dict(detector_params or {}))
    config.validate()
    detector = GateDetector(config, calib.camera_matrix, calib.distortion)
    s = make_strategy(strategy, values, gates_total=len(track.gates))
    s.search_directions = tuple(search_directions(track))
    s.set_course(Course.from_track(track))
    order = GateOrder(ids) if ids else None
    out = OfflineResult(gates_total=len(track.gates), realism_drawn=out_drawn,
                        gate_poses=[(tuple(float(v) for v in g.position), float(g.yaw_rad))
                                    for g in track.gates])
    # telemetry as the sim node publishes it (its rate, the driver's unit and frame parameters)
    telemetry_rate = world.realism.telemetry_rate_hz
    telemetry_period = 1.0 / telemetry_rate if telemetry_rate > 0 else math.inf
    next_telemetry_t = 0.0
    pitch, offset = float(values["camera_pitch_rad"]), float(values["camera_offset_m"])
    wall0 = time.monotonic()
    bias_log: deque[tuple[float, np.ndarray]] = deque()  # flow_bias_at_sightings: (t, body bias)
    clock = None
    if frame_clock_min_latency_s is not None:
        from tello_common.frame_clock import FrameClock
        clock = FrameClock(world.image_period_s, frame_clock_min_latency_s)

    def clocked(frames):
        """Return the frames that arrived, each with its capture instant by the clock or None."""
        out_frames = []
        for frame in frames:
            if frame.image is None:
                continue   # lost on the way: it never arrives
            when = None
            if clock is not None:
                number = round(frame.capture_s / world.image_period_s)
                when = clock.capture_s(number, frame.stamp_s)
            out_frames.append((frame, when))
        return out_frames

    world.takeoff()
    dt = 1.0 / rate_hz
    while world.t < 6.0 and world.state.status != "flying":
        world.step(dt)
        frames = world.pop_frames()
        if clock is not None:
            clocked(frames)     # the clock learns from every frame that arrives
    t_start = world.t
    done_at: float | None = None
    s.reset(world.t)
    while world.t - t_start < timeout_s:
        if world.t >= next_telemetry_t and world.telemetry_alive():
            next_telemetry_t = world.t + telemetry_period
            s.on_telemetry(telemetry_from_state(world.tello_state(), world.t))
        gate = None
        seen_bias = None
        if "flow_bias_at_sightings" in truth:
            bias_log.append((world.t, _body_bias(world)))
            while len(bias_log) > 2 and bias_log[1][0] <= world.t - 2.0:
                bias_log.popleft()
        for frame, captured in clocked(world.pop_frames()):
            result = detector.detect(frame.image)
            if result.chosen is not None:
                q = result.chosen.quaternion_xyzw()
                gate = observation_from_optical(
                    frame.stamp_s,
                    np.asarray(result.chosen.position_m),
                    quaternion_to_matrix(*q),
                    pitch,
                    offset,
                )
                if captured is not None:
                    gate = replace(gate, capture_s=captured)
                if "flow_bias_at_sightings" in truth:
                    seen_bias = next((b for t, b in reversed(bias_log)
                                      if t <= frame.capture_s), bias_log[0][1])
                if record_observations:
                    out.observations.append((gate, np.array(frame.pose[0], float),
                                             float(frame.pose[1])))
        judged = getattr(s, "last_sighting", None)
        if truth:
            _impose_truth(s, world, truth, seen_bias)
        cmd = s.step(gate, world.t)
        seen = getattr(s, "last_sighting", None)
        if seen is not None and seen is not judged:
            out.sightings.append((world.t, bool(seen.accepted), int(seen.gate_index)))
        if order is not None and order.update(s.gates_passed, f"{s.name}:{s.phase}"):
            expected, ahead = order.told
            detector.set_selection("expected_id", order.marker(expected), order.marker(ahead))
        world.set_rc(twist_to_rc(cmd.forward_mps, cmd.left_mps, cmd.up_mps, cmd.yaw_rate_radps))
        world.step(dt)
        p = world.state.position
        out.trajectory.append((world.t, float(p[0]), float(p[1]), float(p[2])))
        est = s.estimate
        if est is not None and est.initialised:
            est.predict(world.t)
            e = est.position_m
            out.estimate.append((world.t, float(e[0]), float(e[1]), float(e[2])))
            b, eb = world.dynamics.velocity_bias_world, est.flow_bias_world_mps
            out.flow_bias.append((world.t, float(b[0]), float(b[1]), float(eb[0]), float(eb[1])))
            out.heading.append((world.t, float(world.state.yaw_rad), est.yaw_rad))
        out.events.extend(world.pop_events())
        if any(e["type"] in ("finished", "crash") for e in out.events):
            break
        if s.done:
            # the referee judges the pass the strategy counted: give its event a moment, as
            # the runner does (race.py); racing_line counts on its estimate, ~0.1 s early
            if done_at is None:
                done_at = world.t
            elif world.t - done_at >= DONE_GRACE_S:
                out.reason = "the strategy is done but the referee has not seen every gate"
                break
    else:
        out.timed_out = True
    out.phases = list(s.transitions)
    out.wall_s = time.monotonic() - wall0
    out.sim_s = world.t - t_start
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--track", default="three_gates.yaml")
    p.add_argument("--strategy", default="drone_frame")
    p.add_argument("--lighting", default="daylight")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--timeout", type=float, default=90.0)
    p.add_argument("--realism", default="real")
    p.add_argument("--param", action="append", type=_kv, default=[],
                   help="controller parameter k=v (YAML value)")
    p.add_argument("--realism-set", action="append", type=_kv, default=[],
                   help="realism field=v (YAML value)")
    p.add_argument("--detector-set", action="append", type=_kv, default=[],
                   help="DetectorConfig field=v (YAML value), as tello-race sweep's")
    p.add_argument("--explain", action="store_true",
                   help="after the result, a line per bar hit: the estimate's error along and "
                   "across the gate, the time since the last accepted sighting, the flow bias "
                   "(racing_line)")
    p.add_argument("--truth-in-estimate", default="",
                   help="comma-separated parts of racing_line's estimate the sim's truth "
                   f"replaces every step: {', '.join(TRUTH_PARTS)} (what each costs; "
                   "flow_bias_at_sightings: the bias of a gate frame's capture, when it "
                   "arrives)")
    a = p.parse_args(argv)
    truth = tuple(t for t in a.truth_in_estimate.split(",") if t)
    try:
        r = fly_offline(a.track, a.strategy, dict(a.param), lighting=a.lighting, seed=a.seed,
                        timeout_s=a.timeout, realism=a.realism,
                        realism_set=dict(a.realism_set), detector_params=dict(a.detector_set),
                        truth_in_estimate=truth)
    except (ValueError, OSError) as exc:
        print(f"race_control.offline: {exc}", file=sys.stderr)
        return 2
    err = r.estimate_error_m
    print(
        json.dumps(
            {
                "gates": f"{r.gates_passed}/{r.gates_total}",
                "collisions": r.collisions,
                "estimate_error_m": None if err is None else round(err, 3),
                "lap_time_s": r.lap_time_s,
                "crashed": r.crashed,
                "sim_s": round(r.sim_s, 1),
                "wall_s": round(r.wall_s, 1),
                "passes": [
                    (e["gate"], e["offset_m"]) for e in r.events if e["type"] == "gate_passed"
                ],
                "phases": [ph for _, ph in r.phases][:40],
            }
        )
    )
    if a.explain:
        from tello_common.paths import resolve_param_path
        from tello_common.track import load_track

        from .explain import explain_collisions, format_collisions

        reports = explain_collisions(r, load_track(resolve_param_path(a.track, "tracks")))
        print(format_collisions(reports) if reports else "no collision")
    return 0


if __name__ == "__main__":
    sys.exit(main())
