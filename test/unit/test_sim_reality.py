"""The reality model: each effect is there, with its size (tello_sim.reality and its parts)."""

from __future__ import annotations

from dataclasses import replace
import math

import cv2
import numpy as np
import pytest

from tello_common import cv_compat
from tello_common.calibration import load_calibration
from tello_common.paths import params_dir
from tello_common.rc_mapping import RcCommand
from tello_common.state_string import format_state, parse_state
from tello_common.track import load_track
from tello_sim.channel import GilbertElliottLoss, LatencyModel, VideoChannel
from tello_sim.command_path import Attitude, CommandPath
from tello_sim.reality import draw, IDEAL, preset, REAL, RealismConfig, with_overrides
from tello_sim.world import SimConfig, SimWorld

CAL = load_calibration(params_dir() / "camera" / "tello_960x720.yaml")
TRACK = load_track(params_dir() / "tracks" / "three_gates.yaml")


def flying_world(realism: RealismConfig, **config) -> SimWorld:
    world = SimWorld(TRACK, CAL, SimConfig(**config), realism, "test")
    assert world.takeoff()
    while world.state.status != "flying":
        world.step(0.05)
    world.pop_frames()
    world.pop_events()
    return world


# ----- presets and the draw ----------
def test_ideal_draws_todays_world_and_real_draws_unknowns_within_their_ranges():
    ideal = draw(IDEAL, 7, CAL, "ideal")
    assert (ideal.rc_gain, ideal.yaw_gain, ideal.camera_pitch_deg) == (1.0, 1.0, 0.0)
    assert ideal.render_calibration is CAL and ideal.failure_windows == ()
    draws = [draw(REAL, seed, CAL, "real", lighting="artificial") for seed in range(50)]
    gains = [d.rc_gain for d in draws]
    assert 0.7 <= min(gains) < 0.8 and 1.2 < max(gains) <= 1.3
    assert all(0.0 <= d.camera_pitch_deg <= 12.0 for d in draws)
    # the render camera stays within the two published calibrations' difference
    fx = [d.render_calibration.fx for d in draws]
    assert max(abs(v - CAL.fx) for v in fx) <= abs(921.17 - CAL.fx) + 1e-9
    assert np.std(fx) > 2.0
    assert sum(len(d.failure_windows) > 0 for d in draws) > 40  # ~2.5 per 300 s
    assert draw(REAL, 3, CAL).as_report() == draw(REAL, 3, CAL).as_report()
    assert draw(REAL, 3, CAL).as_report() != draw(REAL, 4, CAL).as_report()


def test_invalid_realism_is_rejected_naming_the_field():
    with pytest.raises(ValueError, match="datagram_loss"):
        RealismConfig(datagram_loss=1.5)
    with pytest.raises(ValueError, match="rc_gain_range"):
        RealismConfig(rc_gain_range=(1.2, 0.8))
    with pytest.raises(ValueError, match="unknown realism field"):
        with_overrides(REAL, {"warp_drive": 1})
    with pytest.raises(ValueError, match="ideal, real"):
        preset("kind")
    assert with_overrides(IDEAL, {"latency_min_s": -1.0, "dead_time_s": 0.5}).latency_min_s is None


# ----- video ----------
def moving_texture(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = cv2.resize(
        rng.integers(0, 255, (90, 120, 3), dtype=np.uint8),
        (960, 720),
        interpolation=cv2.INTER_LINEAR,
    )
    # sensor noise on every frame, as the renderer adds: P-frames of several datagrams
    return [
        np.clip(np.roll(base, 6 * i, axis=1) + rng.normal(0, 6, base.shape), 0, 255).astype(
            np.uint8
        )
        for i in range(n)
    ]


class ScriptedLoss(GilbertElliottLoss):
    """Loses the datagrams whose (frame, index) are listed."""

    def __init__(self, lost: set[tuple[int, int]]) -> None:
        super().__init__(0.0, 1.0, np.random.default_rng(0))
        self.lost_set, self.frame, self.index = lost, -1, 0

    def lose(self) -> bool:
        hit = (self.frame, self.index) in self.lost_set
        self.index += 1
        return hit


def through(channel: VideoChannel, frames: list[np.ndarray], loss: ScriptedLoss | None = None):
    out = []
    for i, image in enumerate(frames):
        if loss is not None:
            loss.frame, loss.index = i, 0
        out.append(channel.transmit(image))
    return out


def test_a_frame_through_h264_differs_from_the_raw_one_but_not_by_much():
    config = replace(IDEAL, h264=True, h264_gop=10)
    frames = moving_texture(12)
    decoded = through(VideoChannel(config, 960, 720, 30.0, seed=1), frames)
    assert all(d is not None for d in decoded)
    errors = [
        float(np.mean(np.abs(d.astype(int) - f.astype(int)))) for d, f in zip(decoded, frames)
    ]
    assert all(e > 1.0 for e in errors)  # coded, not raw
    assert all(e < 25.0 for e in errors)  # but the same picture


def test_a_lost_datagram_corrupts_frames_until_the_next_keyframe():
    config = replace(IDEAL, h264=True, h264_gop=10)
    frames = moving_texture(14)
    clean = through(VideoChannel(config, 960, 720, 30.0, seed=1), frames)
    lossy_channel = VideoChannel(config, 960, 720, 30.0, seed=1)
    loss = ScriptedLoss({(3, 0)})  # the first datagram of frame 3 (a P-frame)
    lossy_channel.loss = loss
    lossy = through(lossy_channel, frames, loss)
    diff = [
        math.inf if b is None else float(np.mean(np.abs(a.astype(int) - b.astype(int))))
        for a, b in zip(clean, lossy)
    ]
    assert diff[:3] == [0.0, 0.0, 0.0]
    assert all(d > 0.5 for d in diff[3:10]), diff  # damaged, and damage carried by reference
    assert diff[10:] == [0.0] * 4, diff  # the keyframe at 10 heals the stream
    assert lossy_channel.frames_damaged == 1


def test_burst_loss_has_its_mean_rate_and_burst_length():
    loss = GilbertElliottLoss(0.01, 4.0, np.random.default_rng(3))
    lost = np.array([loss.lose() for _ in range(400_000)])
    assert lost.mean() == pytest.approx(0.01, rel=0.15)
    starts = np.flatnonzero(lost[1:] & ~lost[:-1])
    assert lost.sum() / len(starts) == pytest.approx(4.0, rel=0.15)


def test_frame_drops_have_their_rate():
    channel = VideoChannel(replace(IDEAL, frame_drop=0.0), 96, 72, 30.0, seed=2)
    image = np.zeros((72, 96, 3), np.uint8)
    out = [channel.transmit(image, extra_drop_pct=20.0) for _ in range(5000)]
    assert sum(o is None for o in out) / 5000 == pytest.approx(0.20, abs=0.02)


# ----- latency ----------
def test_latency_histogram_matches_its_distribution_and_frames_keep_their_order():
    model = LatencyModel(0.15, 0.35, 1.0, 1 / 30, seed=4)
    captures = np.arange(60_000) / 30.0
    releases = np.array([model.release_s(c) for c in captures])
    latency = releases - captures
    assert np.all(np.diff(releases) >= 0)
    assert latency.min() >= 0.15 - 1e-9 and latency.max() <= 0.35 + 0.05
    hist, _ = np.histogram(latency, bins=10, range=(0.15, 0.35))
    assert np.all(np.abs(hist / len(latency) - 0.1) < 0.025), hist / len(latency)
    assert np.median(latency) == pytest.approx(0.25, abs=0.01)
    jitter = np.std(np.diff(latency))
    assert 0.002 < jitter < 0.04  # it jitters frame to frame, and wanders


def test_the_world_stamps_frames_capture_plus_the_drawn_latency():
    realism = replace(IDEAL, latency_min_s=0.15, latency_max_s=0.35)
    world = SimWorld(TRACK, CAL, SimConfig(render=False), realism)
    frames = []
    for _ in range(30 * 40):
        world.step(1 / 30)
        frames += world.pop_frames()
    latency = np.array([f.stamp_s - f.capture_s for f in frames])
    assert latency.min() >= 0.15 - 1e-9 and np.percentile(latency, 99) <= 0.36
    assert np.ptp(latency) > 0.1


# ----- command path ----------
def speed_after_step(realism: RealismConfig, rc: RcCommand, seconds: float, dt: float = 0.01):
    world = flying_world(realism, render=False)
    t0 = world.t
    times, speeds = [], []
    for _ in range(int(seconds / dt)):
        world.set_rc(rc)
        world.step(dt)
        times.append(world.t - t0)
        speeds.append(float(world.state.velocity_estimate_world[0]))  # no drift in it
    return np.array(times), np.array(speeds)


def test_velocity_after_an_rc_step_shows_the_dead_time_and_the_lag():
    realism = replace(
        IDEAL, rc_rate_hz=30.0, uplink_delay_s=0.02, dead_time_s=0.28, time_constant_xy_s=0.2
    )
    t, v = speed_after_step(realism, RcCommand(0, 50, 0, 0), 2.0)
    target = 0.5  # rc 50 at the nominal gain: 0.5 m/s
    assert np.all(np.abs(v[t < 0.295]) < 1e-9)  # nothing moves for 0.3 s
    moving = t[np.argmax(np.abs(v) > 1e-6)]
    assert moving == pytest.approx(0.30, abs=0.035)  # the rc tick (33 ms) + 0.3 s
    t63 = t[np.argmax(v > 0.632 * target)]
    assert t63 - moving == pytest.approx(0.2, abs=0.03)  # tau
    assert v[-1] == pytest.approx(target, rel=0.02)
    t_ideal, v_ideal = speed_after_step(IDEAL, RcCommand(0, 50, 0, 0), 0.2)
    assert v_ideal[0] > 0  # the ideal sim: at once


def test_the_rc_gain_is_the_drawn_one():
    realism = replace(IDEAL, rc_gain_range=(1.25, 1.25))
    _, v = speed_after_step(realism, RcCommand(0, 40, 0, 0), 4.0)
    assert v[-1] == pytest.approx(0.4 * 1.25, rel=0.02)


def test_command_path_samples_and_holds_at_the_rc_rate():
    path = CommandPath(rc_rate_hz=20.0, delay_s=0.1)
    path.command(RcCommand(0, 10, 0, 0), 0.0)
    path.command(RcCommand(0, 20, 0, 0), 0.01)  # replaces the first before the next tick
    arrivals = path.due(0.26)
    assert [(round(a, 6), rc.b) for a, rc in arrivals] == [
        (0.1, 10),
        (0.15, 20),
        (0.2, 20),
        (0.25, 20),
    ]


# ----- attitude ----------
def marker_centre_row(image: np.ndarray) -> float:
    det = cv_compat.aruco_detector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    corners, ids, _ = det.detectMarkers(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    assert ids is not None and 0 in ids.ravel()
    return float(corners[list(ids.ravel()).index(0)][0][:, 1].mean())


def test_pitch_follows_acceleration_in_the_rendered_horizon():
    world = flying_world(replace(IDEAL, attitude=True), noise=False, motion_blur=False)
    world.step(1.0)
    level = world.pop_frames()[-1]
    assert abs(level.attitude[0]) < 1e-6
    for _ in range(20):  # full stick forward: the nose goes down
        world.set_rc(RcCommand(0, 100, 0, 0))
        world.step(0.01)
    expected = math.atan(world.dynamics.accel_world[0] / 9.81)
    assert world.attitude.pitch_rad == pytest.approx(expected, rel=0.15)
    assert math.degrees(world.attitude.pitch_rad) > 6
    world.step(world.next_release_t() - world.t + 0.2)
    frame = world.pop_frames()[-1]
    pitch = frame.attitude[0]
    assert pitch > math.radians(5)
    # the same pose rendered level and with the frame's pitch: the marker moves up by f tan(pitch)
    flat = world.renderer.render(frame.pose[0], frame.pose[1])
    shift = marker_centre_row(flat) - marker_centre_row(frame.image)
    assert shift == pytest.approx(CAL.fy * math.tan(pitch), rel=0.2)


def test_attitude_target_signs():
    pitch, roll = Attitude.target(np.array([0.0, 2.0, 0.0]), math.pi / 2, math.radians(25))
    assert pitch == pytest.approx(math.atan(2 / 9.81)) and abs(roll) < 1e-12  # forward at yaw 90
    _, roll = Attitude.target(np.array([0.0, 2.0, 0.0]), 0.0, math.radians(25))
    assert roll < 0  # left: left side down


# ----- collisions ----------
def fly_into_the_top_bar(realism: RealismConfig) -> SimWorld:
    world = flying_world(realism, render=False)
    gate = TRACK.gates[0]
    top = gate.position[2] + gate.outer_size / 2 - gate.bar_width / 2
    while world.state.position[2] < top - 0.06 and world.state.status == "flying":
        world.set_rc(RcCommand(0, 0, 10, 0))  # slowly: the lag overshoots ~5 cm
        world.step(0.02)
    for _ in range(400):
        if world.state.status != "flying":
            break
        world.set_rc(RcCommand(0, 40, 0, 0))
        world.step(0.02)
    return world


def test_a_bar_hit_ends_the_race():
    world = fly_into_the_top_bar(replace(IDEAL, collision_ends_race=True))
    events = world.pop_events()
    assert [e["type"] for e in events if e["type"] in ("collision", "crash")][:2] == [
        "collision",
        "crash",
    ]
    crash = next(e for e in events if e["type"] == "crash")
    assert crash["reason"] == "collision"
    assert world.state.status == "crashed"
    assert abs(world.state.position[0] - TRACK.gates[0].position[0]) < 0.2  # it fell at the gate
    counted = fly_into_the_top_bar(IDEAL)  # the test world: counted, flies on
    assert any(e["type"] == "collision" for e in counted.pop_events())
    assert counted.state.status == "flying" and counted.state.position[0] > 3.0


# ----- drift ----------
def hover_drift(realism: RealismConfig, lighting: str, seconds: float = 60.0, seed: int = 1):
    world = flying_world(realism, render=False, lighting=lighting, seed=seed)
    p0, yaw0 = world.state.position.copy(), world.state.yaw_rad
    for _ in range(int(seconds / 0.05)):
        world.set_rc(RcCommand())
        world.step(0.05)
    return world, world.state.position - p0, world.state.yaw_rad - yaw0


def test_drift_in_x_y_z_and_yaw_worse_in_artificial_light():
    realism = replace(IDEAL, drift=True)
    day, dark = [], []
    for seed in range(4):
        _, dp, dyaw = hover_drift(realism, "daylight", seed=seed)
        day.append((np.hypot(dp[0], dp[1]), abs(dp[2]), abs(dyaw)))
        world, dp, _ = hover_drift(
            replace(realism, failure_rate_per_min=0.0), "artificial", seed=seed
        )
        dark.append(np.hypot(dp[0], dp[1]))
    day = np.array(day)
    assert np.all(day[:, 1] > 1e-4) and np.all(day[:, 2] > 1e-4)  # z and yaw drift now
    # the same draws, the dim light's std factor (calibrated against the paper's Table III)
    assert realism.drift_artificial_factor > 1.2
    assert np.mean(dark) / np.mean(day[:, 0]) == pytest.approx(
        realism.drift_artificial_factor, rel=0.1
    )
    _, dp, dyaw = hover_drift(IDEAL, "daylight")
    assert dp[2] == 0.0 and dyaw == 0.0  # the ideal world: none


def test_a_flow_failure_window_drifts_much_faster():
    realism = replace(IDEAL, drift=True)
    world = flying_world(realism, render=False, lighting="artificial")
    drift = world.dynamics._drift
    t = world.t
    assert drift.sigma_xy_mps(0.5, t + 1.5) == pytest.approx(drift.sigma_xy_mps(0.5, t + 1.5))
    drift.failure_windows = ((t + 1.0, t + 4.0),)
    assert drift.sigma_xy_mps(0.5, t + 2.0) == pytest.approx(
        8.0 * drift.sigma_xy_mps(0.5, t + 0.5)
    )


# ----- telemetry ----------
def test_telemetry_is_the_state_string_of_the_drones_own_estimate():
    world = flying_world(REAL, render=False, seed=2)
    for _ in range(100):
        world.set_rc(RcCommand(0, 50, 0, 0))
        world.step(0.02)
    state = world.tello_state()
    assert parse_state(format_state(state)) == state  # the driver's quantisation, exactly
    truth = world.state.velocity_world
    assert state.vgx == round(
        world.state.velocity_estimate_world[0] * 10 * math.cos(world.dynamics.yaw_estimate_rad)
    )
    assert world.state.velocity_estimate_world[0] != pytest.approx(truth[0], abs=1e-6)
    assert state.height_cm == round(world.state.position[2] * 100)
    rest = SimWorld(TRACK, CAL, SimConfig(render=False), REAL).tello_state()
    assert (rest.agx_mg, rest.agy_mg, rest.agz_mg, rest.pitch_deg) == (0.0, 0.0, -1000.0, 0)
