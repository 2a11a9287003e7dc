"""SimWorld: the one simulation loop both the ROS sim node and the UDP emulator run.

It owns the dynamics, the referee and (lazily) the camera renderer, advances physics at a fixed
rate, captures a frame at every image period with the pose of that instant, and releases each
frame only once its latency has elapsed, stamped with the release time (capture + latency), as
a real driver stamps a frame when it has decoded it. No rclpy here.

Rendering is decoupled from capture: a frame holds the drone state of its capture instant and
renders on first use of `image` (or in `render_pending()`, which the ROS node calls after it
has published what is due). So a tick that releases a frame never renders one first, and the
released frame goes out when the sim clock shows its stamp, not ~10 ms of rendering later.

Realism (tello_sim.reality): the world takes a RealismConfig (default IDEAL: today's world) and
draws its unknowns from the seed (`self.draw`). With it, commands take the Tello's command path
(command_path.CommandPath), the body tilts with acceleration and the camera with it
(command_path.Attitude), frames go through H.264 and a lossy channel in capture order
(channel.VideoChannel) with a per-frame latency (channel.LatencyModel), the renderer draws with
the drawn calibration and mount pitch, a bar contact can end the race, and drift is
drift.FlowDrift's. Faults on demand (fault_*) act here too.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from functools import partial
import math
from typing import Callable

import numpy as np

from tello_common.calibration import CameraCalibration
from tello_common.rc_mapping import HOVER, RcCommand
from tello_common.track import Track

from .channel import LatencyModel, VideoChannel
from .command_path import Attitude, CommandPath
from .drift import FlowDrift
from .dynamics import DroneState, DynamicsConfig, TelloDynamics
from .reality import draw, IDEAL, RealismConfig
from .referee import Referee

LIGHTINGS = ("daylight", "artificial")
MAX_READY_FRAMES = 64


@dataclass(frozen=True)
class SimConfig:
    lighting: str = "daylight"
    seed: int = 0
    image_rate_hz: float = 30.0
    image_latency_s: float = 0.1  # the real stream lags ~0.1-0.2 s
    physics_rate_hz: float = 100.0
    camera_pitch_rad: float = 0.0
    camera_offset_m: float = 0.035
    guard_radius_m: float = 0.09
    bounds_margin_m: float = 2.0
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    render: bool = True  # False: frames carry image=None (timing only, no cost)
    motion_blur: bool = True
    noise: bool = True
    #: sticks back to zero (hover) after this long without set_rc, as tello_driver's cmd_vel
    #: watchdog does; inf = off, as on the drone itself (the UDP emulator: the driver on top
    #: brings its own watchdog)
    rc_timeout_s: float = math.inf

    def __post_init__(self) -> None:
        if self.lighting not in LIGHTINGS:
            raise ValueError(
                f"lighting must be one of {', '.join(LIGHTINGS)}, got {self.lighting!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("image_rate_hz", "physics_rate_hz"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name in ("image_latency_s", "guard_radius_m", "bounds_margin_m", "camera_offset_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {value!r}")
        timeout = self.rc_timeout_s
        if (
            isinstance(timeout, bool)
            or not isinstance(timeout, (int, float))
            or math.isnan(timeout)
            or timeout <= 0
        ):
            raise ValueError(f"rc_timeout_s must be a positive number (inf: off), got {timeout!r}")
        if not (
            math.isfinite(self.camera_pitch_rad) and abs(self.camera_pitch_rad) <= math.pi / 2
        ):
            raise ValueError(
                f"camera_pitch_rad must be within +-pi/2, got {self.camera_pitch_rad!r}"
            )


@dataclass
class Frame:
    stamp_s: float  # when the frame becomes available: capture_s + latency
    capture_s: float
    pose: tuple[np.ndarray, float]  # (position (3,), yaw_rad) at capture
    attitude: tuple[float, float] = (0.0, 0.0)  # (pitch_rad + nose down, roll_rad) at capture
    #: renders the image of the capture instant; None once rendered, or when rendering is off
    render: Callable[[], np.ndarray] | None = None
    raw_render: Callable[[], np.ndarray] | None = None  # the renderer's, before the channel
    _image: np.ndarray | None = None

    @property
    def image(self) -> np.ndarray | None:
        """720x960x3 uint8 BGR, rendered on first use; None when config.render is False."""
        if self.render is not None:
            self._image, self.render = self.render(), None
        return self._image

    @property
    def rendered(self) -> bool:
        return self.render is None


class SimWorld:
    def __init__(
        self,
        track: Track,
        calibration: CameraCalibration,
        config: SimConfig = SimConfig(),
        realism: RealismConfig = IDEAL,
        realism_name: str = "ideal",
    ) -> None:
        self.track = track
        self.calibration = calibration  # what the detector is given (camera_info)
        self.config = config
        self.realism = realism
        self.draw = draw(realism, config.seed, calibration, realism_name, lighting=config.lighting)
        self.t = 0.0
        dynamics = config.dynamics
        m = dynamics.rc_mapping
        # the true rc gain is the drawn factor on the nominal one: rc_per_mps shrinks as it grows
        mapping = type(m)(
            rc_per_mps=m.rc_per_mps / self.draw.rc_gain,
            rc_per_radps=m.rc_per_radps / self.draw.yaw_gain,
        )
        lags = {
            name: getattr(realism, name)
            for name in ("time_constant_xy_s", "time_constant_z_s", "time_constant_yaw_s")
            if getattr(realism, name) is not None
        }
        dynamics = replace(dynamics, rc_mapping=mapping, **lags)
        drift = None
        if realism.drift:
            drift = FlowDrift(
                realism, config.lighting, self.draw.failure_windows, self.draw.drift_seed
            )
        self.dynamics = TelloDynamics(
            dynamics,
            track.start_position,
            track.start_yaw_rad,
            lighting=config.lighting,
            seed=config.seed,
            drift=drift,
        )
        self.commands = CommandPath(realism.rc_rate_hz, realism.command_delay_s)
        self.attitude = Attitude(
            realism.attitude_time_constant_s, realism.max_tilt_deg, enabled=realism.attitude
        )
        self.referee = Referee(
            track,
            guard_radius_m=config.guard_radius_m,
            bounds_margin_m=config.bounds_margin_m,
            collision_ends_race=realism.collision_ends_race,
        )
        self.latency = (
            None
            if realism.latency_min_s is None
            else LatencyModel(
                realism.latency_min_s,
                realism.latency_max_s,
                realism.latency_correlation_s,
                1.0 / config.image_rate_hz,
                self.draw.latency_seed,
            )
        )
        self.channel: VideoChannel | None = None
        dropping = realism.frame_drop > 0 or realism.fault_frame_drop_pct > 0
        if config.render and (realism.h264 or dropping):
            self.channel = VideoChannel(
                realism,
                calibration.width,
                calibration.height,
                config.image_rate_hz,
                self.draw.channel_seed,
            )
        self._unsent: deque[Frame] = deque()  # captured, not yet through the channel (in order)
        self.events_pending: list[dict] = []
        self._frames_in_flight: deque[Frame] = deque()
        self._frames_ready: list[Frame] = []
        self._physics_dt = 1.0 / config.physics_rate_hz
        self._image_period = 1.0 / config.image_rate_hz
        self._frame_index = 0  # next capture at frame_index * period (no drift)
        self._renderer = None
        #: sim time at which the watchdog centres the sticks (inf: nothing to time out)
        self._rc_deadline_t = math.inf
        #: how often the watchdog centred the sticks
        self.rc_timeouts = 0
        #: the sim time the fault_* times count from (0: the start, as the ROS sim node has it;
        #: inf: not yet, no fault strikes)
        self.fault_origin_s = 0.0
        self.referee.update(self.t, self.dynamics.state, False)

    # ----- commands (all stamped with the current sim time) ----------------------------------
    @property
    def state(self) -> DroneState:
        return self.dynamics.state

    def set_rc(self, rc: RcCommand) -> None:
        """Hold the sticks at `rc` from now (they reach the motors by the command path).

        A non-zero rc times out after config.rc_timeout_s.
        """
        if self.commands.immediate:
            self.dynamics.set_rc(rc, self.t)
        else:
            self.commands.command(rc, self.t)
        self._rc_deadline_t = math.inf if rc.is_zero else self.t + self.config.rc_timeout_s

    @property
    def image_period_s(self) -> float:
        """The camera's frame period: frame n is captured at n times it."""
        return self._image_period

    @property
    def camera_pitch_rad(self) -> float:
        """The camera's true mount pitch (+ down): the configured one plus the drawn unknown."""
        return self.config.camera_pitch_rad + math.radians(self.draw.camera_pitch_deg)

    def command_received(self) -> None:
        self.dynamics.command_received(self.t)

    def takeoff(self) -> bool:
        return self.dynamics.takeoff(self.t)

    def land(self) -> bool:
        return self.dynamics.land(self.t)

    def emergency(self) -> None:
        self.dynamics.emergency(self.t)

    def move_body(self, forward_m: float, left_m: float, up_m: float, speed_mps: float) -> bool:
        return self.dynamics.move_body(forward_m, left_m, up_m, speed_mps, self.t)

    def rotate(self, yaw_rad: float) -> bool:
        return self.dynamics.rotate(yaw_rad, self.t)

    @property
    def busy(self) -> bool:
        return self.dynamics.busy

    # ----- the loop ---------------------------------------------------------------------------
    @property
    def renderer(self):
        """The camera renderer, built on first use (camera.py is imported only when rendering)."""
        if self._renderer is None:
            from .camera import CameraRenderer

            cfg = self.config
            self._renderer = CameraRenderer(
                self.track,
                self.draw.render_calibration,
                lighting=cfg.lighting,
                seed=cfg.seed,
                camera_pitch_rad=self.camera_pitch_rad,
                camera_offset_m=cfg.camera_offset_m,
                motion_blur=cfg.motion_blur,
                noise=cfg.noise,
            )
        return self._renderer

    def _next_capture_t(self) -> float:
        return self._frame_index * self._image_period

    def step(self, dt: float) -> None:
        """Advance sim time by dt.

        Physics runs in sub-steps of at most 1/physics_rate_hz, split exactly at frame capture
        times so each frame shows the pose of its instant, and at the rc watchdog's deadline so the
        sticks centre at that instant, not up to a sub-step late.
        """
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be a non-negative number, got {dt!r}")
        end = self.t + dt
        while True:
            capture_t = self._next_capture_t()
            if capture_t <= self.t + 1e-12:
                self._capture()
                continue
            if self._rc_deadline_t <= self.t + 1e-12:
                self._rc_timed_out()
            if self.t >= end - 1e-12:
                break
            h = min(
                self._physics_dt, end - self.t, capture_t - self.t, self._rc_deadline_t - self.t
            )
            self._physics(h)
        self.t = end
        self._release()

    def _rc_timed_out(self) -> None:
        """No set_rc for rc_timeout_s: the sticks go to zero.

        Not a command to the drone (the
        15 s auto-land timer keeps running from the last real one).
        """
        self._rc_deadline_t = math.inf
        self.rc_timeouts += 1
        if self.commands.immediate:
            self.dynamics.centre_sticks()
        else:
            # the driver's own watchdog sends zeros: they take the command path too
            self.commands.command(HOVER, self.t)

    def _physics(self, h: float) -> None:
        t_next = self.t + h
        for arrival_s, rc in self.commands.due(self.t):
            self.dynamics.set_rc(rc, arrival_s)
        self.dynamics.step(h, t_next)
        self.t = t_next
        state = self.dynamics.state
        self.attitude.update(
            self.dynamics.accel_world,
            state.yaw_rad,
            h,
            state.status in ("taking_off", "flying", "landing"),
        )
        # the lap starts with the first non-zero stick or SDK move after takeoff
        moving = (not self.dynamics.rc.is_zero) or (
            self.dynamics.busy and state.status == "flying"
        )
        events = self.referee.update(self.t, state, moving)
        for event in events:
            event["t"] = round(float(event["t"]), 6)
            if event["type"] == "crash" and event.get("reason") in ("out_of_bounds", "collision"):
                self.dynamics.crash(self.t)
        self.events_pending.extend(events)

    def _capture(self) -> None:
        state = self.dynamics.state
        capture_t = self._next_capture_t()
        self._frame_index += 1
        r = self.realism
        fault_t = capture_t - self.fault_origin_s  # the fault clock
        if (
            r.fault_freeze_stream_s > 0
            and r.fault_freeze_at_s <= fault_t < r.fault_freeze_at_s + r.fault_freeze_stream_s
        ):
            return  # the stream is frozen: this frame never arrives
        position, yaw = state.position.copy(), float(state.yaw_rad)
        pitch, roll = self.attitude.pitch_rad, self.attitude.roll_rad
        render = None
        if self.config.render:
            velocity, yaw_rate = state.velocity_world.copy(), float(state.yaw_rate_radps)
            render = lambda: self.renderer.render(  # noqa: E731
                position,
                yaw,
                roll_rad=roll,
                pitch_rad=pitch,
                velocity_world=velocity,
                yaw_rate_radps=yaw_rate,
            )
        spike_end = r.fault_latency_spike_at_s + r.fault_latency_spike_duration_s
        in_spike = r.fault_latency_spike_at_s <= fault_t < spike_end
        spike = r.fault_latency_spike_s if in_spike else 0.0
        if self.latency is None:
            stamp = capture_t + self.config.image_latency_s + spike
            if self._frames_in_flight:
                stamp = max(stamp, self._frames_in_flight[-1].stamp_s)  # a stream keeps its order
        else:
            stamp = self.latency.release_s(capture_t, spike)
        frame = Frame(
            stamp_s=stamp,
            capture_s=capture_t,
            pose=(position, yaw),
            attitude=(pitch, roll),
            render=render,
        )
        if render is not None and self.channel is not None and self.realism.h264:
            # H.264 needs every frame, in order: rendering one first sends the older ones
            self._unsent.append(frame)
            frame.raw_render = render
            frame.render = partial(self._send_through, frame)
        elif render is not None and self.channel is not None:
            # drops only: each frame on its own, so one never used (the emulator streams the
            # newest) is never rendered
            frame.render = partial(self._drop_or_keep, render)
        self._frames_in_flight.append(frame)

    def _send_through(self, target: Frame) -> np.ndarray | None:
        """Render and transmit every unsent frame up to `target` (capture order); its image."""
        while self._unsent:
            frame = self._unsent.popleft()
            image = self.channel.transmit(frame.raw_render(), self.realism.fault_frame_drop_pct)
            frame.raw_render = None
            if frame is target:
                return image  # Frame.image stores it
            frame._image, frame.render = image, None
        return target._image

    def _drop_or_keep(self, render: Callable[[], np.ndarray]) -> np.ndarray | None:
        """Render one frame and pass it through the channel's drops (no H.264)."""
        return self.channel.transmit(render(), self.realism.fault_frame_drop_pct)

    def next_release_t(self) -> float:
        """Return the sim time at which the next frame becomes available (its stamp).

        Without a frame in flight, the earliest the next capture can arrive.
        """
        if self._frames_in_flight:
            return self._frames_in_flight[0].stamp_s
        least = self.config.image_latency_s if self.latency is None else self.latency.min_s
        return self._next_capture_t() + least

    def render_pending(self) -> None:
        """Render the captured frames still in flight, oldest first (off the release path)."""
        for frame in self._frames_in_flight:
            frame.image  # noqa: B018 - renders on first use

    def _release(self) -> None:
        while self._frames_in_flight and self._frames_in_flight[0].stamp_s <= self.t + 1e-9:
            self._frames_ready.append(self._frames_in_flight.popleft())
        # nobody popping (a headless run): keep the newest few, not every frame ever rendered
        if len(self._frames_ready) > MAX_READY_FRAMES:
            del self._frames_ready[: len(self._frames_ready) - MAX_READY_FRAMES]

    def pop_frames(self) -> list[Frame]:
        """Frames whose latency has elapsed, oldest first."""
        frames, self._frames_ready = self._frames_ready, []
        return frames

    def tello_state(self):
        """Return the drone's own view of itself (the SDK state string's values)."""
        from .telemetry import tello_state

        return tello_state(
            self.dynamics.state,
            self.dynamics.yaw_estimate_rad,
            self.attitude.pitch_rad,
            self.attitude.roll_rad,
            self.dynamics.accel_world,
        )

    def telemetry_alive(self) -> bool:
        """Return False once the telemetry-stop fault has struck."""
        stop = self.realism.fault_telemetry_stop_at_s
        return stop < 0 or self.t - self.fault_origin_s < stop

    def start_fault_clock(self) -> None:
        """Count the fault_* times from now on (the emulator: from takeoff)."""
        self.fault_origin_s = self.t

    def pop_events(self) -> list[dict]:
        events, self.events_pending = self.events_pending, []
        return events

    def hover(self) -> None:
        self.set_rc(HOVER)

    def stop(self) -> None:
        """SDK `stop`: cancel a move/rotate in flight and hover."""
        self.dynamics.stop(self.t)
