"""racing_line in the pure core.

The planned path, the phases flown, no stop at a gate, the lost behaviour, and a closed loop
on the kinematic drone of test_strategy_closed_loop with telemetry (a biased velocity
estimate, as the Tello's).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_strategy_closed_loop import gate_in_optical, KinematicDrone, marker_visible, PARAMS, REPO

from race_control.estimator import Telemetry
from race_control.planner import plan_path
from race_control.strategies import Course, make_strategy, observation_from_optical
from tello_common.track import load_track


@pytest.fixture(scope="module")
def track():
    return load_track(REPO / "params" / "tracks" / "three_gates.yaml")


def test_the_path_goes_through_every_gate_along_its_normal(track):
    gates = [(g.position, g.yaw_rad) for g in track.gates]
    path = plan_path([0.0, 0.0, 0.9], [1.0, 0.0, 0.0], gates, 0)
    for k, g in enumerate(track.gates):
        i = int(np.argmin(np.linalg.norm(path.points - g.position, axis=1)))
        assert np.linalg.norm(path.points[i] - g.position) < 0.03
        assert path.tangents[i] @ g.normal > 0.999
    assert list(np.unique(path.next_gate)) == [0, 1, 2, 3]
    assert np.all(np.diff(path.next_gate) >= 0)


def test_a_path_planned_near_a_gate_still_goes_through_its_centre(track):
    """Re-planned inside the straight run before a gate (a sighting moved the estimate there).

    The drone 0.4 m before gate 0 and 0.12 m to its right: the new path must still cross the
    gate at its centre along its normal. (It used to run straight from the drone to the point
    straight_m past the gate, crossing 7 cm right of the centre: with the guard's 0.09 m the
    drone then had 4 cm left to the bar, and the cross-track term held it on that line.)
    """
    g = track.gates[0]
    right = np.array([math.sin(g.yaw_rad), -math.cos(g.yaw_rad), 0.0])
    for before_m, off_m in ((0.4, 0.12), (0.2, -0.1), (0.55, 0.05)):
        start = g.position - before_m * g.normal + off_m * right
        path = plan_path(start, g.normal, [(p.position, p.yaw_rad) for p in track.gates], 0)
        assert np.linalg.norm(path.points[0] - start) < 1e-9          # from where the drone is
        along = (path.points - g.position) @ g.normal
        i = int(np.argmin(np.abs(along)))
        assert abs((path.points[i] - g.position) @ right) < 0.01, (before_m, off_m)
        assert path.tangents[i] @ g.normal > 0.99
        assert set(path.next_gate[along < -0.01]) == {0}                # gate 0 next until it
    # past the gate's plane (not yet counted): on along the normal from where it is
    start = g.position + 0.03 * g.normal + 0.05 * right
    path = plan_path(start, g.normal, [(p.position, p.yaw_rad) for p in track.gates], 0)
    assert np.linalg.norm(path.points[0] - start) < 1e-9


def fly(strategy, track, *, duration_s=30.0, latency_s=0.25, bias=(0.05, -0.05),
        blackout=None, dt=0.01, seen_at=None):
    """Fly the kinematic drone; sightings delayed by latency_s.

    10 Hz telemetry reads the truth plus a body bias. Returns passes [(gate, offset)], the
    smallest commanded speed between the first and the last pass, the phases. `seen_at`, a
    dict, gets for each gate the nearest distance before its plane its marker was in view at.
    """
    drone = KinematicDrone(position=track.start_position + np.array([0, 0, 0.9]),
                           yaw=track.start_yaw_rad)
    strategy.set_course(Course.from_track(track))
    queue, passes, speeds = [], [], []
    t, next_frame, next_tel, next_gate = 0.0, 0.0, 0.0, 0
    strategy.reset(0.0)
    while t < duration_s and not strategy.done:
        if t >= next_tel:
            next_tel += 0.1
            c, s = math.cos(drone.yaw), math.sin(drone.yaw)
            v = drone.velocity_world
            body = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])
            strategy.on_telemetry(Telemetry(t, body + [*bias, 0.0], drone.yaw,
                                            height_m=float(drone.position[2])))
        if t >= next_frame:
            next_frame += 1 / 30
            seen = [g for g in track.gates if marker_visible(g, drone.position, drone.yaw)]
            if seen_at is not None:
                for g in seen:
                    k, before_m = track.gates.index(g), -g.to_gate_frame(drone.position)[0]
                    seen_at[k] = min(seen_at.get(k, math.inf), before_m)
            if blackout and blackout[0] <= t < blackout[1]:
                seen = []
            if seen:
                g = min(seen, key=lambda g: np.linalg.norm(g.position - drone.position))
                queue.append((t + latency_s, *gate_in_optical(g, drone.position, drone.yaw)))
        obs = None
        while queue and queue[0][0] <= t + 1e-9:
            stamp, p, r = queue.pop(0)
            obs = observation_from_optical(stamp, p, r)
        cmd = strategy.step(obs, t)
        if passes and not strategy.done:
            speeds.append(math.hypot(cmd.forward_mps, cmd.left_mps))
        before = drone.position.copy()
        # the truth moves by the command minus the flow bias (the Tello holds its estimate)
        drone.step(cmd, dt)
        c, s = math.cos(drone.yaw), math.sin(drone.yaw)
        drone.position -= np.array([c * bias[0] - s * bias[1], s * bias[0] + c * bias[1], 0]) * dt
        t += dt
        if next_gate < len(track.gates):
            g = track.gates[next_gate]
            a0, a1 = g.to_gate_frame(before)[0], g.to_gate_frame(drone.position)[0]
            if a0 < 0.0 <= a1:
                cross = g.to_gate_frame(drone.position)
                passes.append((next_gate, (float(cross[1]), float(cross[2]))))
                next_gate += 1
    return passes, min(speeds) if speeds else None, [p for _, p in strategy.transitions], t


def test_flies_every_gate_in_order_without_stopping(track):
    strategy = make_strategy("racing_line", PARAMS, gates_total=len(track.gates))
    passes, min_speed, phases, t_end = fly(strategy, track)
    assert [k for k, _ in passes] == [0, 1, 2], phases
    clearance = track.gates[0].inner_half - 0.09
    assert all(abs(r) < clearance and abs(u) < clearance for _, (r, u) in passes), passes
    assert min_speed >= strategy.config.min_speed_mps * 0.9, "it stopped between gates"
    assert {"approach", "fly_through", "done"} <= set(phases)
    assert t_end < 12.0, f"lap took {t_end:.1f} s"


def test_crossing_toward_the_marker_keeps_it_in_view_nearer_the_gate(track):
    """cross_toward_marker_m: each gate crossed 7 cm below its centre, toward its marker.

    The marker sits 0.19 m below the centre and leaves the view at the bottom first; the
    height is the ToF's (held to ~1 cm in the realistic sim), so lowering the crossing costs
    little clearance while the marker stays in view nearer the gate: less of the gate flown
    blind on a flow bias the filter has not learned.
    """
    def race(cross_m: float):
        s = make_strategy("racing_line", {**PARAMS, "racing_line.cross_toward_marker_m": cross_m},
                          gates_total=3)
        seen: dict[int, float] = {}
        passes, _, _, _ = fly(s, track, bias=(0.0, 0.0), seen_at=seen)
        assert [k for k, _ in passes] == [0, 1, 2]
        return [u for _, (_, u) in passes], [seen[k] for k in range(3)]

    up_centre, seen_centre = race(0.0)
    up_low, seen_low = race(0.07)
    assert all(abs(u) < 0.02 for u in up_centre), up_centre
    assert all(abs(u + 0.07) < 0.02 for u in up_low), up_low
    clearance = track.gates[0].inner_half - 0.09
    assert all(abs(u) < clearance - 0.03 for u in up_low)     # still 4 cm from the bottom bar
    # the marker in view until at least 10 cm nearer every gate (0.43 m against 0.60 m here)
    assert all(low < centre - 0.10 for low, centre in zip(seen_low, seen_centre)), (
        seen_low, seen_centre)
    with pytest.raises(ValueError, match="cross_toward_marker_m"):
        make_strategy("racing_line", {**PARAMS, "racing_line.cross_toward_marker_m": 0.3},
                      gates_total=3)


def test_lost_without_sightings_hovers_then_recovers(track):
    strategy = make_strategy("racing_line", {**PARAMS, "racing_line.lost_sigma_m": 0.12},
                             gates_total=len(track.gates))
    passes, _, phases, _ = fly(strategy, track, blackout=(1.0, 4.0))
    assert "lost" in phases
    assert [k for k, _ in passes] == [0, 1, 2], phases


def test_lost_command_holds_position(track):
    strategy = make_strategy("racing_line", PARAMS, gates_total=3)
    strategy.set_course(Course.from_track(track))
    strategy.reset(0.0)
    strategy.estimate.P[:2, :2] *= 100.0          # the estimate has gone
    cmd = strategy.step(None, 0.01)
    assert strategy.phase == "lost"
    assert cmd.forward_mps == 0.0 and cmd.left_mps == 0.0 and cmd.up_mps == 0.0


def test_a_switch_mid_race_locates_on_the_next_gate(track):
    strategy = make_strategy("racing_line", PARAMS, gates_total=3)
    strategy.set_course(Course.from_track(track))
    strategy.reset(5.0, gates_passed=1)
    assert strategy.phase == "locate"
    assert strategy.step(None, 5.1).is_zero
    g = track.gates[1]
    at = g.position - 1.5 * g.normal
    p, r = gate_in_optical(g, at, g.yaw_rad)
    strategy.step(observation_from_optical(5.2, p, r), 5.2)
    assert np.linalg.norm(strategy.estimate.position_m - at) < 0.05


def test_without_the_track_it_refuses_to_fly():
    strategy = make_strategy("racing_line", PARAMS, gates_total=3)
    with pytest.raises(RuntimeError, match="track"):
        strategy.step(None, 0.0)


def test_the_parameter_file_lists_every_racing_line_parameter():
    from race_control.strategies import default_parameters
    names = {k for k in default_parameters() if k.startswith("racing_line.")}
    assert names <= set(PARAMS), sorted(names - set(PARAMS))


def test_every_racing_line_tunable_is_a_described_bounded_parameter_of_the_controller():
    from race_control.parameters import PARAMETERS
    from race_control.strategies import config_from_parameters
    from tello_common.params import ConfigError

    specs = {s.name: s for s in PARAMETERS if s.name.startswith("racing_line.")}
    # its own fields, the estimator's, the planner's and the lost settings, flat
    for name in ("max_speed_mps", "gate_chi2", "learn_latency", "spacing_m", "hold_timeout_s"):
        assert f"racing_line.{name}" in specs
    assert all(s.description for s in specs.values())
    assert all(s.range is not None for s in specs.values() if s.type == "float")
    # the lost settings racing_line flies, not LostConfig's own defaults
    assert specs["racing_line.lost_behaviour"].default == "hover"
    assert specs["racing_line.backoff_within_m"].default == 0.8
    config = config_from_parameters("racing_line", {"racing_line.gate_chi2": 9.0,
                                                    "racing_line.straight_m": 0.5})
    assert config.estimator.gate_chi2 == 9.0 and config.planner.straight_m == 0.5
    assert config.lost.lost_behaviour == "hover"
    with pytest.raises(ConfigError, match="racing_line.gate_chi2"):
        config_from_parameters("racing_line", {"racing_line.gate_chi2": -1.0})
    with pytest.raises(ConfigError, match="latency_min_s"):
        config_from_parameters("racing_line", {"racing_line.latency_s": 0.01})


def test_the_driver_reads_the_velocity_unit_and_frame_from_its_table():
    from tello_common.params import check_value, ConfigError
    from tello_driver.parameters import PARAMETERS

    specs = {s.name: s for s in PARAMETERS}
    assert specs["velocity_unit_mps"].default == 0.1 and specs["velocity_frame"].default == "body"
    assert check_value(specs["velocity_frame"], "takeoff") == "takeoff"
    with pytest.raises(ConfigError, match="velocity_frame"):
        check_value(specs["velocity_frame"], "world")
    with pytest.raises(ConfigError, match="velocity_unit_mps"):
        check_value(specs["velocity_unit_mps"], 0.0)


def test_the_offline_loop_flies_racing_line_through_every_gate_and_waits_for_the_referee():
    # the strategy counts the last pass on its estimate, a little before the referee sees it:
    # the loop must give the referee its moment (as the runner does), not stop at `done`
    from race_control.offline import fly_offline

    result = fly_offline("three_gates.yaml", "racing_line", realism="ideal", seed=1,
                         timeout_s=30.0)
    assert (result.outcome, result.gates_passed, result.collisions) == ("finished", 3, 0)
    assert result.reason is None and result.lap_time_s is not None
    assert result.estimate_error_m is not None and result.estimate_error_m < 0.2


def test_the_drone_is_predicted_through_the_commands_already_sent(track):
    """Steering starts from where the commands in flight put the drone, not velocity x lead.

    The realistic sim's rc path (0.3 s dead time, 0.2 s lag; no drift, exact gain): forward
    at 0.5 m/s, then 'left' for the last 0.3 s, which the drone has not yet begun to fly.
    Where it is 0.3 s later, the prediction must tell to 2 cm; velocity x 0.3 s is off by more
    than 5 cm (it does not know the turn is coming).
    """
    from race_control.strategies.base import VelocityCommand
    from tello_common.calibration import load_calibration
    from tello_common.paths import default_camera_file
    from tello_common.rc_mapping import twist_to_rc
    from tello_sim.reality import preset, with_overrides
    from tello_sim.world import SimConfig, SimWorld

    realism = with_overrides(preset("real"), {"drift": False, "rc_gain_range": [1.0, 1.0],
                                              "yaw_gain_range": [1.0, 1.0]})
    world = SimWorld(track, load_calibration(default_camera_file()),
                     SimConfig(seed=1, render=False), realism, "real")
    world.takeoff()
    dt = 1.0 / 30.0
    while world.t < 6.0 and world.state.status != "flying":
        world.step(dt)
    s = make_strategy("racing_line", {**PARAMS, "racing_line.lead_s": 0.3,
                                      "racing_line.dead_time_s": 0.3}, gates_total=3)
    s.set_course(Course.from_track(track))
    s.estimate.reset(world.t, world.state.position, world.state.yaw_rad)

    def fly(cmd: VelocityCommand, seconds: float) -> None:
        end = world.t + seconds
        while world.t < end - 1e-9:
            s.estimate.on_command(cmd, world.t)
            world.set_rc(twist_to_rc(cmd.forward_mps, cmd.left_mps, cmd.up_mps,
                                     cmd.yaw_rate_radps))
            world.step(dt)

    fly(VelocityCommand(forward_mps=0.5), 2.0)
    fly(VelocityCommand(left_mps=0.5), 0.3)
    s.estimate.reset(world.t, world.state.position, world.state.yaw_rad)   # the truth now
    p, v = world.state.position.copy(), world.state.velocity_world.copy()
    predicted = s._ahead(p, v, world.t)
    linear = p + v * 0.3
    fly(VelocityCommand(left_mps=0.5), 0.3)
    truth = world.state.position
    assert np.linalg.norm((predicted - truth)[:2]) < 0.02, (predicted, truth)
    assert np.linalg.norm((linear - truth)[:2]) > 0.05, (linear, truth)


def test_a_dead_time_longer_than_the_lead_is_refused():
    from race_control.strategies.racing_line import RacingLineConfig

    with pytest.raises(ValueError, match="dead_time_s .* must not exceed"):
        RacingLineConfig(lead_s=0.2, dead_time_s=0.3).validate()
    RacingLineConfig(lead_s=0.3, dead_time_s=0.3).validate()


def test_the_truth_arms_of_the_offline_loop():
    """fly_offline(truth_in_estimate=...): the named parts are the sim's truth, others refused."""
    from race_control.offline import fly_offline

    r = fly_offline("three_gates.yaml", "racing_line", timeout_s=4.0,
                    truth_in_estimate=("position", "heading", "flow_bias"))
    # the estimate is the truth of the step before (one 1/30 s step at < 1 m/s)
    assert r.estimate_error_m is not None and r.estimate_error_m < 0.01, r.estimate_error_m
    free = fly_offline("three_gates.yaml", "racing_line", timeout_s=4.0)
    assert free.estimate_error_m > 2 * r.estimate_error_m
    with pytest.raises(ValueError, match="each one of position, heading, flow_bias, "
                       "flow_bias_at_sightings"):
        fly_offline("three_gates.yaml", "racing_line", truth_in_estimate=("velocity",))
    with pytest.raises(ValueError, match="drone_frame keeps no pose estimate"):
        fly_offline("three_gates.yaml", "drone_frame", timeout_s=1.0,
                    truth_in_estimate=("position",))


def test_the_bias_known_at_each_sighting_lies_between_the_filter_and_the_truth():
    """flow_bias_at_sightings: the capture's bias at each gate frame, carried by the filter.

    The best a filter that learns the bias from sightings could know: closer to the truth than
    what the filter learns, and further than the truth imposed at every step (between
    sightings the bias wanders on). Artificial light, where the drift is larger.
    """
    from race_control.offline import fly_offline

    def bias_error_rms(arm: tuple[str, ...]) -> float:
        r = fly_offline("three_gates.yaml", "racing_line", timeout_s=4.0, lighting="artificial",
                        truth_in_estimate=arm)
        fb = np.array(r.flow_bias)   # t, true x, y, estimated x, y (world)
        assert len(fb) > 60
        return float(np.sqrt(((fb[:, 1:3] - fb[:, 3:5]) ** 2).sum(axis=1).mean()))

    free = bias_error_rms(())
    seen = bias_error_rms(("flow_bias_at_sightings",))
    every_step = bias_error_rms(("flow_bias",))
    assert every_step < seen < 0.75 * free, (every_step, seen, free)


def test_the_command_asks_for_the_flow_bias_too(track):
    """bias_feedforward: the Tello holds its biased flow estimate at the command.

    With a known body bias of (0.05, 0.12) m/s, full feedforward sends that much more, body
    axes, divided by the rc gain, than the same step with none; half sends half.
    """
    cmds = {}
    for ff in (0.0, 0.5, 1.0):
        s = make_strategy("racing_line", {**PARAMS, "racing_line.bias_feedforward": ff,
                                          "racing_line.max_speed_mps": 0.3},   # not clamped
                          gates_total=3)
        s.set_course(Course.from_track(track))
        s.reset(0.0)
        s.estimate.rc_gain = 0.8
        yaw = s.estimate.yaw_rad
        c, si = math.cos(yaw), math.sin(yaw)
        s.estimate.impose(flow_bias_world_mps=[c * 0.05 - si * 0.12, si * 0.05 + c * 0.12, 0])
        cmd = s.step(None, 0.0)
        cmds[ff] = np.array([cmd.forward_mps, cmd.left_mps])
    assert cmds[1.0] - cmds[0.0] == pytest.approx(np.array([0.05, 0.12]) / 0.8, abs=1e-9)
    assert cmds[0.5] - cmds[0.0] == pytest.approx(np.array([0.05, 0.12]) / 1.6, abs=1e-9)


def test_the_camera_stays_on_the_gates_marker(track):
    """aim_at_marker, marker_bearing_max_deg: the nose on the marker, not the gate's centre.

    Aiming at the centre from the marker's side of a gate turned the marker (0.19 m beside the
    centre) out of the 27 deg half-view ~0.9 m before the gate in the realistic sim, and the
    drone flew the rest blind. Gate 0 of three_gates: centre (2.0, 0.2, 1.0), yaw 0, marker
    0.19 m to its right (y = 0.01).
    """
    def yaw_rate(position, yaw_deg, **params):
        s = make_strategy("racing_line", {**PARAMS, **{f"racing_line.{k}": v
                                                         for k, v in params.items()}},
                          gates_total=3)
        s.set_course(Course.from_track(track))
        s.reset(0.0)
        s.estimate.impose(position_m=position, yaw_rad=math.radians(yaw_deg))
        return s.step(None, 0.0).yaw_rate_radps

    far = [0.8, -0.5, 1.0]                          # 1.2 m before it, 0.7 m to its right
    on_marker = math.degrees(math.atan2(0.01 + 0.5, 1.2))
    on_centre = math.degrees(math.atan2(0.2 + 0.5, 1.2))
    assert abs(yaw_rate(far, on_marker)) < 0.01
    assert yaw_rate(far, on_marker, aim_at_marker=False) == pytest.approx(
        1.2 * math.radians(on_centre - on_marker), abs=0.01)
    # within align_m (0.6 m): toward the normal, but the marker no more than 20 deg off the nose
    near = [1.5, -0.2, 1.0]                         # 0.5 m before it, the marker 22.8 deg left
    held = math.degrees(math.atan2(0.21, 0.5)) - 20.0
    assert abs(yaw_rate(near, held)) < 0.01
    assert abs(yaw_rate(near, 0.0, marker_bearing_max_deg=0.0)) < 0.01   # along the normal
    assert abs(yaw_rate([1.75, -0.2, 1.0], 0.0)) < 0.01       # past marker_hold_m: the normal
    with pytest.raises(ValueError, match="marker_bearing_max_deg"):
        make_strategy("racing_line", {**PARAMS, "racing_line.marker_bearing_max_deg": 60.0},
                      gates_total=3)


def test_blind_near_a_gate_it_flies_through_rather_than_slowing(track):
    """blind_speed_mps: once the gate's marker has been out of sight for blind_after_s.

    0.6 m before gate 0 with 0.1 m of uncertainty across it, the sigma_k rule slows to
    min_speed_mps (0.25 m/s). While sightings of the gate come in that is right: slower means
    more of them. Blind, the drift grows with the time, so slowing only adds to it.
    """
    g = track.gates[0]
    at = g.position - 0.6 * g.normal

    def forward(now_s: float, sighted_s: float | None, blind_speed: float) -> float:
        s = make_strategy("racing_line", {**PARAMS, "racing_line.blind_speed_mps": blind_speed},
                          gates_total=3)
        s.set_course(Course.from_track(track))
        s.reset(0.0)
        s.estimate.rc_gain = 1.0
        s.estimate.impose(position_m=at, yaw_rad=g.yaw_rad)
        if sighted_s is not None:
            p, r = gate_in_optical(g, at, g.yaw_rad)
            s.step(observation_from_optical(sighted_s, p, r), sighted_s)
            assert s.last_sighting.accepted and s.last_sighting.gate_index == 0
            s.estimate.impose(position_m=at, yaw_rad=g.yaw_rad)
            # the sighting re-planned from where it put the drone (0.38 m on and 5 cm aside,
            # dead-reckoned 0.9 s on the command): plan again from where the test puts it
            s.path = None
        s.estimate.P[:3, :3] = np.diag([0.02, 0.1, 0.02]) ** 2   # 0.1 m across the gate
        return s.step(None, now_s).forward_mps

    slow = forward(1.0, None, 0.0)
    assert slow == pytest.approx(0.25, abs=0.03)                   # the sigma_k rule alone
    assert forward(1.0, None, 0.6) == pytest.approx(0.6, abs=0.05)    # never sighted: blind
    assert forward(1.0, 0.5, 0.6) == pytest.approx(0.6, abs=0.05)     # 0.5 s > blind_after_s
    assert forward(1.0, 0.9, 0.6) == pytest.approx(slow, abs=0.01)    # 0.1 s ago: in view
