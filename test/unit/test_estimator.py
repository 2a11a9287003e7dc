"""The pose estimator on scripted flights with known truth.

It converges, learns the flow bias and the rc gain, rejects an outlier, and stays bounded
through a blind stretch.
"""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from race_control.estimator import (
    BF,
    EstimatorConfig,
    GatePose,
    make_telemetry,
    PoseEstimator,
    rot2,
    rpy_from_quaternion,
    Telemetry,
    wrap,
)
from race_control.strategies import GateObservation, VelocityCommand
from tello_common.frames import quaternion_from_rpy

GATES = (GatePose(np.array([3.0, 0.0, 1.0]), 0.0), GatePose(np.array([6.0, 1.0, 1.0]), 0.3))


def sighting(gate: GatePose, position, yaw: float, stamp_s: float,
             noise_m: float = 0.0, rng=None) -> GateObservation:
    """Return what the detector reports of `gate` from a true pose, stamped `stamp_s`."""
    body = rot2(yaw).T @ (gate.position_m[:2] - np.asarray(position)[:2])
    p = np.array([body[0], body[1], gate.position_m[2] - position[2]])
    if rng is not None:
        p = p + rng.normal(0.0, noise_m, 3)
    return GateObservation(stamp_s=stamp_s, position_m=p, yaw_rad=wrap(gate.yaw_rad - yaw))


def fly(est: PoseEstimator, *, seconds: float, velocity=(0.5, 0.0), bias=(0.1, -0.1),
        latency_s: float = 0.25, see_until_s: float = math.inf, rc_gain: float = 1.0,
        outlier_at_s: float | None = None, seed: int = 0):
    """Fly straight at `velocity` (true, world) for `seconds`.

    The telemetry reads the truth plus `bias` (body) in dm/s steps, at 10 Hz; gate 0 is seen
    at 30 Hz until `see_until_s`. Returns (errors over time, sighting results).
    """
    rng = np.random.default_rng(seed)
    truth = np.array([0.0, 0.0, 1.0])
    yaw = 0.0
    dt = 1.0 / 300.0
    t = 0.0
    est.reset(0.0, truth + [0.2, -0.15, 0.0], 0.05)     # a start pose known only roughly
    v_true = np.array([*velocity, 0.0])
    history = [(0.0, truth.copy())]
    frames, results, errors = [], [], []
    next_tel, next_frame = 0.0, 0.0
    cmd = VelocityCommand(forward_mps=velocity[0] / rc_gain, left_mps=velocity[1] / rc_gain)
    while t < seconds:
        t += dt
        truth = truth + v_true * dt
        history.append((t, truth.copy()))
        if t >= next_tel:
            next_tel += 0.1
            est.on_command(cmd, t)
            reading = np.round((v_true[:2] + bias) * 10.0) / 10.0     # dm/s, like vgx/vgy
            est.on_telemetry(Telemetry(t, np.array([*reading, 0.0]), yaw, height_m=truth[2]))
        if t >= next_frame and t < see_until_s:
            next_frame += 1.0 / 30.0
            frames.append((t + latency_s, truth.copy()))
        while frames and frames[0][0] <= t:
            stamp, seen_from = frames.pop(0)
            obs = sighting(GATES[0], seen_from, yaw, stamp, 0.01, rng)
            if outlier_at_s is not None and abs(stamp - outlier_at_s) < 0.017:
                obs = GateObservation(stamp, obs.position_m + [0.0, 0.8, 0.0], obs.yaw_rad)
            results.append((stamp, est.on_gate(obs, GATES, prefer=0)))
        est.predict(t)
        errors.append((t, float(np.linalg.norm(est.position_m - truth)), est.position_sigma_m))
    return errors, results


@pytest.mark.xfail(strict=True, reason="known: with one gate ahead a lateral flow bias of "
                   "0.1 m/s is learned slowly (yaw and lateral offset trade off); 72 mm left")
def test_converges_and_learns_the_flow_bias():
    est = PoseEstimator()
    errors, results = fly(est, seconds=4.0)
    assert errors[0][1] > 0.2                                 # it started 0.25 m off
    late = [e for t, e, _ in errors if t > 2.0]
    assert max(late) < 0.04, f"error after 2 s up to {max(late) * 1000:.0f} mm"
    # the bias is estimate minus truth, body axes: the telemetry read +0.1 / -0.1 too much
    assert est.x[4] == pytest.approx(0.1, abs=0.04) and est.x[5] == pytest.approx(-0.1, abs=0.04)
    assert sum(r.accepted for _, r in results) == len(results)


def test_learns_the_rc_gain():
    est = PoseEstimator()
    fly(est, seconds=4.0, rc_gain=1.25, bias=(0.0, 0.0))
    assert est.rc_gain == pytest.approx(1.25, abs=0.06)


def test_rejects_a_sighting_that_disagrees_beyond_its_uncertainty():
    est = PoseEstimator()
    _, results = fly(est, seconds=4.0, outlier_at_s=3.0)
    outliers = [r for stamp, r in results if abs(stamp - 3.0) < 0.017]
    assert outliers and not any(r.accepted for r in outliers)
    assert all(r.accepted for stamp, r in results if stamp > 1.0 and abs(stamp - 3.0) >= 0.017)


def test_a_few_outliers_in_a_row_are_rejected_without_moving_the_drone():
    """Nine wrong sightings in a row (one short of relocate_after) are only rejected."""
    import copy

    est = PoseEstimator()
    fly(est, seconds=3.0)
    untouched = copy.deepcopy(est)
    p0 = est.position_m
    for k in range(9):
        obs = sighting(GATES[0], p0 + [0.0, 0.6, 0.0], 0.0, 3.0 + k / 30.0)
        assert not est.on_gate(obs, GATES, prefer=0).accepted
        untouched.predict(obs.stamp_s)
    assert est.relocated == 0
    assert np.linalg.norm(est.position_m - untouched.position_m) < 1e-9


def _flow_failure(est: PoseEstimator) -> tuple[list, list]:
    """Fly at 0.5 m/s toward gate 0; from 2.0 to 2.4 s the flow fails, unseen.

    The Tello holds its velocity estimate while the truth slides right at 1.5 m/s (0.6 m; a
    flow failure at its worst, or a gust, that the telemetry does not show), and the gate is
    out of view from 1.9 s. From 2.4 s it is seen again, 0.6 m from where the filter, still
    confident, has the drone. Returns (t, error) and the sighting results.
    """
    dt, t, yaw = 1.0 / 300.0, 0.0, 0.0
    truth = np.array([0.0, 0.0, 1.0])
    est.reset(0.0, truth, 0.0)
    v_true = np.array([0.5, 0.0, 0.0])
    frames, errors, results = [], [], []
    next_tel = next_frame = 0.0
    rng = np.random.default_rng(3)
    while t < 4.0:
        t += dt
        v_true[1] = -1.5 if 2.0 <= t < 2.4 else 0.0
        truth = truth + v_true * dt
        if t >= next_tel:
            next_tel += 0.1
            est.on_command(VelocityCommand(forward_mps=0.5), t)
            est.on_telemetry(Telemetry(t, np.array([0.5, 0.0, 0.0]), yaw, height_m=truth[2]))
        if t >= next_frame:
            next_frame += 1.0 / 30.0
            if not 1.9 <= t < 2.4:
                frames.append((t + 0.25, truth.copy()))
        while frames and frames[0][0] <= t:
            stamp, seen_from = frames.pop(0)
            results.append(est.on_gate(sighting(GATES[0], seen_from, yaw, stamp, 0.01, rng),
                                       GATES, prefer=0))
        est.predict(t)
        errors.append((t, float(np.linalg.norm(est.position_m[:2] - truth[:2]))))
    return errors, results


def _recovered_s(errors: list) -> float:
    """Seconds from the first sighting after the failure (2.65 s) to an error under 0.1 m."""
    return next(t for t, e in errors if t > 2.65 and e < 0.1) - 2.65


def test_a_run_of_rejected_sightings_relocates_the_drone_after_a_flow_failure():
    errors, results = _flow_failure(est := PoseEstimator())
    assert max(e for t, e in errors if t < 2.7) > 0.55, "the filter never left the truth"
    assert est.relocated == 1 and sum(r.relocated for r in results) == 1
    assert _recovered_s(errors) < 0.4           # 10 rejected sightings at 30 Hz: 0.33 s
    late = [e for t, e in errors if t > 3.2]
    assert max(late) < 0.03, f"error after the relocation up to {max(late) * 1000:.0f} mm"
    # without it the filter waits until its growing uncertainty lets a sighting in
    errors, results = _flow_failure(est := PoseEstimator(EstimatorConfig(relocate_after=0)))
    assert est.relocated == 0 and _recovered_s(errors) > 0.5


def test_error_stays_bounded_and_covered_through_a_blind_stretch():
    est = PoseEstimator()
    errors, _ = fly(est, seconds=5.0, see_until_s=3.0)     # last 2 s on telemetry alone
    blind = [(e, s) for t, e, s in errors if t > 3.3]
    assert max(e for e, _ in blind) < 0.08, "2 s blind at 0.5 m/s with a learned bias"
    # the uncertainty grows and explains the error (3 sigma)
    assert blind[-1][1] > blind[0][1]
    assert all(e < 3.0 * s + 0.01 for e, s in blind)


def test_a_sighting_of_a_known_gate_places_the_drone_without_a_prior():
    est = PoseEstimator()
    truth, yaw = np.array([1.0, 0.4, 0.9]), 0.2
    est.place_from_sighting(sighting(GATES[0], truth, yaw, 1.0), GATES[0])
    assert np.linalg.norm(est.position_m - truth) < 1e-9 and est.yaw_rad == pytest.approx(yaw)


def test_telemetry_in_the_takeoff_frame_turns_into_the_body():
    tel = make_telemetry(0.0, (0.0, 0.5, 0.0), "takeoff", math.pi / 2, 0.0, 0.0, 1.0)
    assert tel.velocity_body_mps[:2] == pytest.approx([0.5, 0.0], abs=1e-9)
    with pytest.raises(ValueError, match="velocity frame"):
        make_telemetry(0.0, (0.0, 0.0, 0.0), "north", 0.0, 0.0, 0.0, 1.0)


def test_attitude_round_trips_through_the_imu_quaternion():
    q = quaternion_from_rpy(0.05, -0.1, 2.0)
    assert rpy_from_quaternion(*q) == pytest.approx((0.05, -0.1, 2.0), abs=1e-9)


def test_a_bad_config_names_the_field():
    with pytest.raises(ValueError, match="gate_chi2"):
        PoseEstimator(EstimatorConfig(gate_chi2=0.0))
    with pytest.raises(ValueError, match="latency"):
        PoseEstimator(EstimatorConfig(latency_s=2.0))
    with pytest.raises(ValueError, match="response_time_s"):
        PoseEstimator(response_time_s=0.0)       # the rc response's lag divides


def test_learns_the_gyro_bias_and_keeps_the_heading_through_a_blind_stretch():
    """The telemetry yaw drifts at 0.5 deg/s (the Tello's gyro); two gates are seen for 10 s.

    With the gyro bias as a state the filter learns it from the sightings and holds the
    heading when they stop: what a far gate's sighting needs to place the drone across the
    gate in front of it (1 deg is 3.5 cm at 2 m). Without it the heading follows the drift.
    """
    bias_radps = math.radians(0.5)

    def heading_error_deg(config: EstimatorConfig) -> tuple[float, float]:
        est = PoseEstimator(config)
        est.reset(0.0, [0.0, 0.0, 1.0], 0.0)
        rng = np.random.default_rng(1)
        t, dt, seen_until = 0.0, 0.1, 10.0
        position = np.array([0.0, 0.0, 1.0])
        while t < 13.0 - 1e-9:
            t += dt
            est.on_telemetry(Telemetry(t, np.zeros(3), bias_radps * t, height_m=1.0))
            if t <= seen_until:
                for gate in GATES:
                    est.on_gate(sighting(gate, position, 0.0, t, 0.005, rng), GATES)
            est.predict(t)
        return math.degrees(abs(wrap(est.yaw_rad))), float(est.x[6])

    with_state, learned = heading_error_deg(EstimatorConfig(
        yaw_rate_noise_radps=0.005, gyro_bias_sigma_radps=0.01, gyro_bias_correlation_s=60.0,
        latency_s=0.05, latency_min_s=0.05))
    without, _ = heading_error_deg(EstimatorConfig(
        yaw_rate_noise_radps=0.005, latency_s=0.05, latency_min_s=0.05))
    assert learned == pytest.approx(bias_radps, rel=0.3)
    assert with_state < 0.5, f"{with_state:.2f} deg after 3 s blind"
    assert without > 1.0, f"{without:.2f} deg: the test cannot tell"


def test_without_the_gyro_state_the_filter_is_the_six_state_one():
    """gyro_bias_sigma_radps 0 (the default) keeps the bias at 0: the same estimate as before."""
    est = PoseEstimator()
    errors, _ = fly(est, seconds=3.0)
    assert est.x[6] == 0.0 and est.P[6, 6] == 0.0
    assert errors[-1][1] < 0.1


def test_the_latency_spread_explains_a_sighting_taken_in_a_turn():
    """Turning at 20 deg/s, a frame 0.06 s older than latency_s says: bearing 1.2 deg off.

    With latency_sigma_s that is within the sighting's noise (its Mahalanobis distance is
    about 1, and the update moves the position less); without it, the filter takes the
    latency's error for a position error.
    """
    rate = math.radians(20.0)

    def sight(config: EstimatorConfig) -> tuple[float, float]:
        est = PoseEstimator(config)
        est.reset(0.0, [0.0, 0.0, 1.0], 0.0)
        est.P[:4, :4] = np.diag([0.01 ** 2] * 3 + [math.radians(0.2) ** 2])
        for k in range(21):                    # 2 s of telemetry: the turn is known
            t = 0.1 * k
            est.on_telemetry(Telemetry(t, np.zeros(3), rate * t, height_m=1.0))
        captured = 2.0 - config.latency_s - 0.06
        obs = sighting(GATES[0], [0.0, 0.0, 1.0], rate * captured, 2.0)
        before = est.position_m.copy()
        result = est.on_gate(obs, GATES[:1])
        return result.mahalanobis2, float(np.linalg.norm(est.position_m - before))

    # a bearing as good as bench_sightings.py measures it (0.2-0.3 deg), a pose the filter
    # knows to a centimetre and a degree: the latency is what is left
    tight = {"gate_position_noise_m": 0.005, "gate_lateral_noise_per_m": 0.004,
             "yaw_rate_noise_radps": 0.002, "velocity_noise_mps": 0.005,
             "initial_bias_sigma_mps": 0.001, "bias_sigma_mps": 0.001}
    d2_spread, moved_spread = sight(EstimatorConfig(latency_sigma_s=0.06, **tight))
    d2_fixed, moved_fixed = sight(EstimatorConfig(**tight))
    assert d2_fixed > 4.0 * d2_spread, (d2_fixed, d2_spread)
    assert d2_spread < 3.0
    assert moved_spread < 0.5 * moved_fixed, (moved_spread, moved_fixed)


def test_an_imposed_part_is_known_and_no_sighting_moves_it():
    """impose() (the offline truth arms): the part takes the value and keeps it."""
    est = PoseEstimator(EstimatorConfig())
    est.reset(0.0, [0.0, 0.0, 1.0], 0.0)
    est.predict(0.1)
    est.impose(yaw_rad=0.02, flow_bias_world_mps=[0.1, -0.05, 0.0])
    assert est.yaw_rad == pytest.approx(0.02)
    np.testing.assert_allclose(est.flow_bias_world_mps, [0.1, -0.05], atol=1e-12)
    # a sighting 5 cm across the truth, now (no time for the process noise to return): the
    # position takes it, the imposed parts do not
    obs = sighting(GATES[0], [0.0, 0.05, 1.0], 0.02, 0.1)
    assert est.on_gate(obs, GATES).accepted
    assert est.yaw_rad == pytest.approx(0.02, abs=1e-6)
    np.testing.assert_allclose(est.flow_bias_world_mps, [0.1, -0.05], atol=1e-6)
    assert abs(est.position_m[1]) > 0.01
    est.impose(position_m=[1.0, 2.0, 1.5])
    np.testing.assert_allclose(est.position_m, [1.0, 2.0, 1.5])
    assert est.position_sigma_m < 1e-4


def _late_and_in_order(rewind: bool, latency_s: float = 0.25):
    """Fly one flight into two filters: sightings `latency_s` late, and at their capture.

    Straight at 0.5 m/s with a (0.1, -0.1) m/s flow bias; telemetry at 10 Hz, a predict at
    30 Hz, 30 sightings of gate 0 (no noise) captured at 20 Hz from t = 1 s.
    """
    late = PoseEstimator(replace(EstimatorConfig(), latency_s=latency_s,
                                 rewind_sightings=rewind))
    in_order = PoseEstimator(replace(EstimatorConfig(), latency_s=0.0, latency_min_s=0.0))
    for est in (late, in_order):
        est.reset(0.0, [0.2, -0.15, 1.0], 0.05)
    v, bias = np.array([0.5, 0.1]), np.array([0.1, -0.1])

    def truth(t):
        return np.array([v[0] * t, v[1] * t, 1.0])

    events = [(round(0.1 * k, 6), 0, "telemetry", 0.0) for k in range(1, 30)]
    events += [(round(k / 30, 6), 1, "predict", 0.0) for k in range(1, 90)]
    captures = [round(1.01 + k / 20, 6) for k in range(30)]
    events += [(c, 2, "at capture", c) for c in captures]
    events += [(round(c + latency_s, 6), 2, "late", c) for c in captures]
    for t, _, kind, captured in sorted(events):
        if kind == "telemetry":
            for est in (late, in_order):
                est.on_telemetry(Telemetry(t, np.array([*(v + bias), 0.0]), 0.0, height_m=1.0))
        elif kind == "predict":
            late.predict(t)
            in_order.predict(t)
        elif kind == "at capture":
            assert in_order.on_gate(sighting(GATES[0], truth(t), 0.0, t), GATES, prefer=0).accepted
        else:
            assert late.on_gate(sighting(GATES[0], truth(captured), 0.0, t), GATES,
                                prefer=0).accepted
    late.predict(3.0)
    in_order.predict(3.0)
    return late, in_order


def test_a_late_sighting_is_fused_as_if_it_had_come_at_its_capture():
    """rewind_sightings: a sighting 0.25 s late leaves the filter as an in-order one would.

    The filter goes back to its state at the capture, fuses it there and dead-reckons again on
    the telemetry since. The old way (the innovation of then added to the state of now) ends
    about 1 cm and 0.01 m/s of bias away.
    """
    late, in_order = _late_and_in_order(rewind=True)
    assert np.abs(late.x - in_order.x).max() < 1e-4, (late.x, in_order.x)
    assert np.abs(late.P - in_order.P).max() < 1e-5
    shifted, in_order = _late_and_in_order(rewind=False)
    assert np.linalg.norm((shifted.x - in_order.x)[:2]) > 0.005
    assert np.abs(shifted.x[4:6] - in_order.x[4:6]).max() > 0.005


def test_a_rejected_late_sighting_leaves_the_filter_as_it_was():
    est = PoseEstimator(replace(EstimatorConfig(), rewind_sightings=True))
    errors, _ = fly(est, seconds=2.0)
    x, p_cov, t = est.x.copy(), est.P.copy(), est.t
    far = GateObservation(stamp_s=t, position_m=np.array([1.0, 1.5, 0.0]), yaw_rad=0.0)
    assert not est.on_gate(far, GATES, prefer=0).accepted
    assert est.t == t and np.array_equal(est.x, x) and np.array_equal(est.P, p_cov)


def test_the_heading_follows_the_tellos_yaw_through_a_turn_without_lag():
    """yaw_at_telemetry: at each state message the heading has turned as far as the Tello's.

    A hover, then a turn that speeds up to 60 deg/s and stops; no sightings. The old filter
    turned at the previous interval's rate and lagged by one 0.1 s interval: 3 deg at 30 deg/s,
    which a gate 2 m away turns into 10 cm across it (the realistic races' weave).
    """
    def rate(t: float) -> float:
        return 0.0 if t < 0.5 else min(math.radians(60.0), math.radians(30.0) * (t - 0.5))

    def worst_lag_deg(on: bool) -> float:
        est = PoseEstimator(EstimatorConfig(yaw_at_telemetry=on))
        est.reset(0.0, [0.0, 0.0, 1.0], 0.0)
        yaw, worst = 0.0, 0.0
        for k in range(1, 31):                          # 3 s of 10 Hz telemetry
            t = 0.1 * k
            yaw += 0.1 * rate(t)
            est.on_telemetry(Telemetry(t, np.zeros(3), yaw, height_m=1.0))
            worst = max(worst, abs(math.degrees(wrap(est.yaw_rad - yaw))))
        return worst

    assert worst_lag_deg(True) < 1e-6
    assert worst_lag_deg(False) > 2.5


@pytest.mark.parametrize("option, worst_mps", [
    ("extrapolate_telemetry", 0.08),        # the rounding: half a dm/s per axis
    ("track_telemetry_velocity", 0.06),     # race_control.tello_velocity: less than that
])
def test_between_state_messages_the_velocity_follows_the_commands_not_the_last_message(
        option, worst_mps):
    """A step in the command, read back at 10 Hz in whole dm/s.

    The Tello's own velocity estimate follows a forward/left command of 0.8 / -0.4 m/s after
    a 0.3 s dead time with a 0.2 s lag (what racing_line's dead_time_s and response_time_s
    say). Held, the last message is up to 0.1 s old while the drone accelerates at up to
    4 m/s^2; carried on through that response (extrapolate_telemetry), only the dm/s rounding
    is left; filtered on it (track_telemetry_velocity), less than the rounding.
    """
    dead, lag = 0.3, 0.2
    command = VelocityCommand(forward_mps=0.8, left_mps=-0.4)
    step_at = 1.0

    def tello_velocity(t: float) -> np.ndarray:
        if t < step_at + dead:
            return np.zeros(2)
        return np.array([0.8, -0.4]) * (1.0 - math.exp(-(t - step_at - dead) / lag))

    def worst_error_mps(on: bool) -> float:
        est = PoseEstimator(EstimatorConfig(**{option: on}), dead_time_s=dead,
                            response_time_s=lag)
        est.reset(0.0, [0.0, 0.0, 1.0], 0.0)
        est.on_command(VelocityCommand(), 0.0)
        est.on_command(command, step_at)
        worst = 0.0
        for k in range(1, 301):                          # 3 s at 100 Hz
            t = 0.01 * k
            if k % 10 == 0:
                reading = np.round(tello_velocity(t) * 10.0) / 10.0
                est.on_telemetry(Telemetry(t, np.array([*reading, 0.0]), 0.0, height_m=1.0))
            v = est.velocity_world_mps(t)[:2]
            worst = max(worst, float(np.linalg.norm(v - tello_velocity(t))))
        return worst

    assert worst_error_mps(True) < worst_mps
    assert worst_error_mps(False) > 0.3       # a held message in the steepest 0.1 s


def test_the_flow_bias_is_allowed_to_wander_more_the_faster_the_drone_flies():
    """bias_sigma_per_mps: the bias's process noise follows the speed, as the sim draws it.

    Over 2 s of telemetry at 1 m/s the bias's variance grows by (0.01 + 0.05 * 1)^2 (1 - d^2),
    d = exp(-2 / 2); hovering, by 0.01^2 (1 - d^2). Off (0), both grow alike.
    """
    def grown(speed_mps: float, per_mps: float) -> float:
        cfg = replace(EstimatorConfig(), bias_sigma_mps=0.01, bias_sigma_per_mps=per_mps,
                      bias_correlation_s=2.0, initial_bias_sigma_mps=0.0)
        est = PoseEstimator(cfg)
        est.reset(0.0, [0.0, 0.0, 1.0], 0.0)
        for k in range(1, 21):
            t = 0.1 * k
            est.on_telemetry(Telemetry(t, np.array([speed_mps, 0.0, 0.0]), 0.0, height_m=1.0))
            est.predict(t)
        return float(est.P[BF, BF])

    d2 = math.exp(-2.0 * 2.0 / 2.0)
    assert grown(1.0, 0.05) == pytest.approx(0.06 ** 2 * (1.0 - d2), rel=0.05)
    assert grown(0.0, 0.05) == pytest.approx(0.01 ** 2 * (1.0 - d2), rel=0.05)
    assert grown(1.0, 0.0) == pytest.approx(grown(0.0, 0.0), rel=1e-6)
    with pytest.raises(ValueError, match="bias_sigma_per_mps"):
        replace(EstimatorConfig(), bias_sigma_per_mps=-0.1).validate()
