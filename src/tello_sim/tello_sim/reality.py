"""The reality model: every way a real Tello is less kind than the ideal sim, in one place.

`RealismConfig` holds the parameters of every effect; its defaults are the `real` preset, the
world we fly and publish numbers in. `IDEAL` switches every effect off and is today's kind
world exactly (frames raw and never lost, constant latency, cmd_vel acting at once, no tilt,
one calibration, bar contacts counted only, mild xy drift) for unit and integration tests.
`draw(config, seed)` picks the unknowns of one race (rc gain, yaw rate at full stick, camera
mount pitch, the render calibration, the drift failure windows, the seeds of every random
stream); `RealityDraw.as_report()` is what report.json records. No rclpy here.

Faults (`fault_*`) are not part of either preset: tests switch them on to check that the stack
hovers and lands when its eyes fail.

Where a number is not measured anywhere, the docstring of the field says what we assume.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
import math
from typing import Any

import numpy as np

from tello_common.calibration import CameraCalibration
from tello_common.params import check_values, ConfigError, param, specs_from_dataclass

from .dynamics import DIM_LIGHT_DRIFT_FACTOR, FLOW_BIAS_HOVER_MPS, FLOW_BIAS_PER_MPS

PRESETS = ("ideal", "real")

#: the second published Tello 960x720 calibration (the tello_ros driver's), beside the paper's
#: one we give the detector: how far two real calibrations of this camera differ
OTHER_CALIBRATION_K = (921.17, 919.02, 459.90, 351.24)  # fx, fy, cx, cy
OTHER_CALIBRATION_D = (-0.0335, 0.1052, 0.0013, -0.0066, 0.0)  # k1 k2 p1 p2 k3


@dataclass(frozen=True)
class RealismConfig:
    """Parameters of every effect; the defaults are the `real` preset (one-line reason each)."""

    # Each field: param(default = the real preset, what it is and why that value, range).
    # ROS parameters cannot be None: for the None-able fields a negative value means None.
    # --- video as the Tello sends it -------------------------------------------------------
    h264: bool = param(True, "frames go through libx264 and the driver's decoder (the "
                       "emulator's encoder settings)")
    h264_bit_rate: int = param(2_500_000, "encoder bit rate, bit/s (the Tello streams ~2-4 "
                               "Mbit/s)", (100_000, 50_000_000))
    h264_gop: int = param(30, "frames per keyframe (the Tello: about one a second)", (1, 600))
    datagram_loss: float = param(0.001, "mean fraction of video datagrams lost in "
                                 "Gilbert-Elliott bursts (a Tello a few metres away smears a "
                                 "few stretches a minute)", (0.0, 0.99))
    loss_burst_datagrams: float = param(4.0, "mean loss burst length, datagrams (WiFi loses "
                                        "runs, not single packets)", (1.0, 1000.0))
    frame_drop: float = param(0.02, "fraction of decoded frames the receiving side skips "
                              "(load, a busy decoder)", (0.0, 1.0))
    # --- latency per frame -------------------------------------------------------------------
    latency_min_s: float | None = param(0.15, "per-frame capture -> decode latency is uniform "
                                        "in [min, max] (real streams: 0.15-0.35 s); negative: "
                                        "the constant image_latency_s", (-1.0, 5.0))
    latency_max_s: float | None = param(0.35, "upper end of the per-frame latency; negative: "
                                        "the constant image_latency_s", (-1.0, 5.0))
    latency_correlation_s: float = param(1.0, "how slowly the latency wanders (buffers fill "
                                         "and drain; jitter is not white)", (0.001, 100.0))
    # --- the command path --------------------------------------------------------------------
    rc_rate_hz: float = param(30.0, "rc sent at the driver's rc_rate_hz, each the newest "
                              "command (sample and hold); 0: cmd_vel acts at once", (0.0, 1000.0))
    uplink_delay_s: float = param(0.02, "laptop -> drone over WiFi", (0.0, 2.0))
    dead_time_s: float = param(0.28, "rc arrived -> the response starts (state logs: ~0.3 s "
                               "from rc to motion, uplink included)", (0.0, 2.0))
    time_constant_xy_s: float | None = param(0.2, "first-order lag after the dead time (state "
                                             "logs: ~0.5 s to the peak); negative: "
                                             "DynamicsConfig's", (-1.0, 10.0))
    time_constant_z_s: float | None = param(0.25, "vertical lag; negative: DynamicsConfig's",
                                            (-1.0, 10.0))
    time_constant_yaw_s: float | None = param(0.15, "yaw-rate lag; negative: DynamicsConfig's",
                                              (-1.0, 10.0))
    rc_gain_range: tuple[float, float] = param((0.7, 1.3), "true speed at a stick value, as a "
                                               "factor on rc 100 = 1 m/s, drawn in [low, high]: "
                                               "nobody has measured it; our strategies are "
                                               "tuned at ~1 cm/s per unit (the paper's flights "
                                               "fit that), so we assume +-30 %", (0.05, 20.0),
                                               length=2)
    yaw_gain_range: tuple[float, float] = param((0.7, 1.3), "the same ignorance for the yaw "
                                                "rate at full stick", (0.05, 20.0), length=2)
    # --- attitude ----------------------------------------------------------------------------
    attitude: bool = param(True, "pitch and roll follow the acceleration, the camera with them")
    attitude_time_constant_s: float = param(0.08, "attitude lag (the inner loop is much "
                                            "faster than the velocity loop)", (0.001, 5.0))
    max_tilt_deg: float = param(25.0, "largest tilt (the manual's)", (0.0, 89.0))
    camera_pitch_deg_range: tuple[float, float] = param((0.0, 12.0), "camera mount pitch, deg "
                                                        "down, drawn in [low, high] (units "
                                                        "differ; up to ~12 deg reported)",
                                                        (-45.0, 45.0), length=2)
    # --- calibration mismatch ----------------------------------------------------------------
    calibration_mismatch: float = param(1.0, "the renderer's camera is off the detector's "
                                        "calibration by up to this fraction of the difference "
                                        "of two published Tello calibrations (0: the same)",
                                        (0.0, 3.0))
    # --- collisions --------------------------------------------------------------------------
    collision_ends_race: bool = param(True, "a bar hit is a crash (a Tello that clips a frame "
                                      "tumbles); false: counted only")
    # --- drift (optical flow, gyro, height) --------------------------------------------------
    drift: bool = param(True, "x/y/z/yaw drift as below; false: DynamicsConfig's mild xy drift")
    drift_xy_hover_mps: float = param(FLOW_BIAS_HOVER_MPS, "flow bias std at hover, m/s",
                                      (0.0, 5.0))
    drift_xy_speed_gain: float = param(FLOW_BIAS_PER_MPS, "flow bias std per m/s of speed "
                                       "(the floor blurs)", (0.0, 5.0))
    drift_z_hover_mps: float = param(0.005, "height-rate bias std (ToF + baro: small, not "
                                     "zero)", (0.0, 5.0))
    drift_z_speed_gain: float = param(0.01, "height-rate bias std per m/s of climb",
                                      (0.0, 5.0))
    drift_yaw_degps: float = param(0.3, "gyro bias std, deg/s (a few degrees a race)",
                                   (0.0, 90.0))
    drift_correlation_s: float = param(2.0, "how slowly the flow and height biases wander",
                                       (0.001, 1000.0))
    drift_yaw_correlation_s: float = param(10.0, "how slowly the gyro bias wanders",
                                           (0.001, 10000.0))
    # 1.25, not the 2.5 first assumed, from the paper's Table III: dim light cost its two
    # strategies 6 points of gates on average (drone_frame +8, gate_frame -21; 95 % CI about -17
    # to +4). Our ports under real lose 27 points at 2.5 (drone_frame -37, gate_frame -17),
    # 13 at 1.25 and 3 at 1.0 (README, "The dim-light drift"); 1.25 is the harshest value the
    # paper allows. At 2.5 the paper's 24 of 24 drone_frame gates had a 0.2 % chance from the
    # flow bias alone (test_drift_calibration.py).
    drift_artificial_factor: float = param(
        DIM_LIGHT_DRIFT_FACTOR, "drift std factor in artificial light (dim: noisier flow; "
        "1.25: the harshest the paper's Table III allows)", (0.0, 100.0))
    floor_texture: float = param(0.7, "1 = rich floor texture; a gym floor is plainer than "
                                 "our render", (0.0, 1.0))
    floor_texture_gain: float = param(1.0, "drift factor 1 + gain * (1 - floor_texture)",
                                      (0.0, 100.0))
    failure_rate_per_min: float = param(0.5, "flow failures per minute, artificial light "
                                        "only", (0.0, 60.0))
    failure_duration_s: tuple[float, float] = param((1.0, 3.0), "a failure lasts a time drawn "
                                                    "in [low, high]", (0.0, 600.0), length=2)
    failure_factor: float = param(8.0, "drift std during a failure, times the usual",
                                  (0.0, 1000.0))
    # --- telemetry ---------------------------------------------------------------------------
    telemetry_rate_hz: float = param(10.0, "state_raw/battery/imu/altitude rate (the state "
                                     "string's); 0: none", (0.0, 100.0))
    # --- faults on demand (off in both presets) ----------------------------------------------
    fault_frame_drop_pct: float = param(0.0, "fault: drop this % of frames", (0.0, 100.0))
    fault_latency_spike_s: float = param(0.0, "fault: extra latency of the frames captured in "
                                         "the spike", (0.0, 60.0))
    fault_latency_spike_at_s: float = param(0.0, "fault: the spike starts (sim s)",
                                            (0.0, 1e6))
    fault_latency_spike_duration_s: float = param(1.0, "fault: the spike lasts", (0.0, 1e6))
    fault_freeze_stream_s: float = param(0.0, "fault: no frame captured in [at, at + this) "
                                         "ever arrives", (0.0, 1e6))
    fault_freeze_at_s: float = param(0.0, "fault: the freeze starts (sim s)", (0.0, 1e6))
    fault_telemetry_stop_at_s: float = param(-1.0, "fault: telemetry stops (sim s); < 0: "
                                             "never", (-1.0, 1e6))

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or value is None:
                continue
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"realism.{f.name} must be finite number(s), got {value!r}")
            if isinstance(value, tuple):
                if len(value) != 2 or value[0] > value[1]:
                    raise ValueError(
                        f"realism.{f.name} must be a (low, high) pair with low <= high, "
                        f"got {value!r}"
                    )
            elif value < 0 and f.name != "fault_telemetry_stop_at_s":
                raise ValueError(f"realism.{f.name} must not be negative, got {value!r}")
        for name in ("datagram_loss", "frame_drop", "floor_texture"):
            if getattr(self, name) > 1:
                raise ValueError(
                    f"realism.{name} is a fraction in [0, 1], got {getattr(self, name)!r}"
                )
        if self.fault_frame_drop_pct > 100:
            raise ValueError(
                f"realism.fault_frame_drop_pct must be in [0, 100], got "
                f"{self.fault_frame_drop_pct!r}"
            )
        if (self.latency_min_s is None) != (self.latency_max_s is None):
            raise ValueError(
                "realism.latency_min_s and latency_max_s are set together (both None: "
                "the constant image_latency_s)"
            )
        if self.latency_min_s is not None and self.latency_min_s > self.latency_max_s:
            raise ValueError(
                f"realism.latency_min_s ({self.latency_min_s}) must not exceed "
                f"latency_max_s ({self.latency_max_s})"
            )
        if self.rc_gain_range[0] <= 0 or self.yaw_gain_range[0] <= 0:
            raise ValueError("realism.rc_gain_range and yaw_gain_range must be positive")
        if self.h264 and (self.h264_bit_rate <= 0 or self.h264_gop < 1):
            raise ValueError("realism.h264_bit_rate must be positive and h264_gop >= 1")
        if self.loss_burst_datagrams < 1 and self.datagram_loss > 0:
            raise ValueError(
                f"realism.loss_burst_datagrams must be >= 1, got {self.loss_burst_datagrams!r}"
            )
        if self.datagram_loss >= 1 and self.loss_burst_datagrams > 0:
            raise ValueError(
                "realism.datagram_loss must be below 1 (a stream that never arrives "
                "is fault_freeze_stream_s)"
            )
        for name in (
            "attitude_time_constant_s",
            "drift_correlation_s",
            "drift_yaw_correlation_s",
            "latency_correlation_s",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"realism.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("time_constant_xy_s", "time_constant_z_s", "time_constant_yaw_s"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ValueError(f"realism.{name} must be positive or None, got {value!r}")
        if (
            not 0 <= self.max_tilt_deg < 90
            or abs(self.camera_pitch_deg_range[0]) > 45
            or abs(self.camera_pitch_deg_range[1]) > 45
        ):
            raise ValueError(
                "realism.max_tilt_deg must be in [0, 90) and camera_pitch_deg_range "
                "within +-45 deg"
            )

    @property
    def command_delay_s(self) -> float:
        """Rc sent -> the drone starts to respond (uplink + dead time)."""
        return self.uplink_delay_s + self.dead_time_s


#: today's kind world, exactly: every effect off
IDEAL = RealismConfig(
    h264=False,
    datagram_loss=0.0,
    frame_drop=0.0,
    latency_min_s=None,
    latency_max_s=None,
    rc_rate_hz=0.0,
    uplink_delay_s=0.0,
    dead_time_s=0.0,
    time_constant_xy_s=None,
    time_constant_z_s=None,
    time_constant_yaw_s=None,
    rc_gain_range=(1.0, 1.0),
    yaw_gain_range=(1.0, 1.0),
    attitude=False,
    camera_pitch_deg_range=(0.0, 0.0),
    calibration_mismatch=0.0,
    collision_ends_race=False,
    drift=False,
    telemetry_rate_hz=10.0,
)
REAL = RealismConfig()


def preset(name: str) -> RealismConfig:
    """Return the named preset; ValueError names the choices."""
    if name == "ideal":
        return IDEAL
    if name == "real":
        return REAL
    raise ValueError(f"realism must be one of {', '.join(PRESETS)}, got {name!r}")


#: override value types per field, for parameters given as text or ROS values
FIELD_NAMES = tuple(f.name for f in fields(RealismConfig))


def with_overrides(base: RealismConfig, overrides: dict[str, Any]) -> RealismConfig:
    """Return `base` with some fields replaced; errors name the field.

    Pairs may be given as [low, high] lists, None-able fields as a negative number (ROS
    parameters cannot be None).
    """
    unknown = sorted(set(overrides) - set(FIELD_NAMES))
    if unknown:
        raise ValueError(
            f"unknown realism field(s) {', '.join(unknown)}; known: {', '.join(FIELD_NAMES)}"
        )
    values = {}
    for name, value in overrides.items():
        current = getattr(REAL, name)
        if isinstance(current, tuple):
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
                raise ValueError(f"realism.{name} must be [low, high], got {value!r}")
            value = (float(value[0]), float(value[1]))
        elif isinstance(current, bool):
            if not isinstance(value, bool):
                raise ValueError(f"realism.{name} must be true or false, got {value!r}")
        elif (
            name
            in (
                "latency_min_s",
                "latency_max_s",
                "time_constant_xy_s",
                "time_constant_z_s",
                "time_constant_yaw_s",
            )
            and isinstance(value, (int, float))
            and value < 0
        ):
            value = None
        values[name] = value
    return replace(base, **values)


def realism_from_values(values: dict[str, Any]) -> RealismConfig:
    """Return the config of the sim's flat parameters.

    The preset named by `realism`, with every `realism.<field>` that differs from its table
    default (the real preset's value) applied.
    """
    table = parameter_defaults(REAL)
    overrides = {}
    for name in FIELD_NAMES:
        key = f"realism.{name}"
        if key in values:
            value = values[key]
            given = list(value) if isinstance(value, (list, tuple)) else value
            if given != table[name]:
                overrides[name] = value
    return with_overrides(preset(str(values.get("realism", "real"))), overrides)


def overrides_from_text(pairs: list[str]) -> dict[str, Any]:
    """Return `KEY=VALUE` texts (the emulator's --realism-set) as checked field overrides.

    KEY is a field name (with or without the `realism.` prefix the sim node's parameters
    carry); VALUE is read as YAML (`0.5`, `true`, `[0.9, 1.1]`). Each value is checked against
    the same table as the sim node's `realism.<field>` parameters (type, range), so a bad one
    is refused with the same reason; cross-field checks are RealismConfig's, in
    `with_overrides`. Raises ConfigError naming every bad pair.
    """
    import yaml

    values: dict[str, Any] = {}
    errors: list[str] = []
    for text in pairs:
        key, sep, raw = text.partition("=")
        key = key.strip()
        if not sep or not key:
            errors.append(f"realism override must be KEY=VALUE, got {text!r}")
            continue
        name = key if key.startswith("realism.") else f"realism.{key}"
        try:
            values[name] = yaml.safe_load(raw) if raw.strip() else raw
        except yaml.YAMLError:
            values[name] = raw  # the table's check names it as a value of the wrong type
    if errors:
        raise ConfigError("; ".join(errors))
    specs = specs_from_dataclass(RealismConfig, "realism.")
    checked = check_values(specs, values)  # the sim node's path: type, range, unknown names
    return {name.removeprefix("realism."): checked[name] for name in values}


def parameter_defaults(config: RealismConfig) -> dict[str, Any]:
    """Field -> a ROS-parameter-friendly value (None -> -1.0, pairs -> lists of floats)."""
    out: dict[str, Any] = {}
    for name, value in asdict(config).items():
        if value is None:
            out[name] = -1.0
        elif isinstance(value, tuple):
            out[name] = [float(v) for v in value]
        elif isinstance(value, bool):
            out[name] = value
        elif isinstance(value, int) and name != "h264_gop" and name != "h264_bit_rate":
            out[name] = float(value)
        else:
            out[name] = value
    return out


@dataclass(frozen=True)
class RealityDraw:
    """The unknowns of one race, drawn from a RealismConfig and a seed."""

    preset: str
    seed: int
    rc_gain: float  # true speed / nominal speed at a stick value
    yaw_gain: float
    camera_pitch_deg: float  # mount pitch, + down
    render_calibration: CameraCalibration  # the camera the renderer draws with
    failure_windows: tuple[tuple[float, float], ...]  # (start_s, end_s) of flow failures
    channel_seed: int
    latency_seed: int
    drift_seed: int
    config: RealismConfig = field(repr=False, default=REAL)

    def as_report(self) -> dict[str, Any]:
        """Return the dict report.json carries under `realism`."""
        k = self.render_calibration.camera_matrix
        return {
            "preset": self.preset,
            "seed": self.seed,
            "rc_full_stick_mps": round(self.rc_gain, 4),  # rc 100 -> this speed
            "yaw_full_stick_degps": round(100.0 * self.yaw_gain, 3),
            "camera_pitch_deg": round(self.camera_pitch_deg, 3),
            "render_calibration": {
                "fx": round(float(k[0, 0]), 3),
                "fy": round(float(k[1, 1]), 3),
                "cx": round(float(k[0, 2]), 3),
                "cy": round(float(k[1, 2]), 3),
                "distortion": [
                    round(float(v), 6) for v in np.ravel(self.render_calibration.distortion)
                ],
            },
            "flow_failure_windows_s": [
                [round(a, 3), round(b, 3)] for a, b in self.failure_windows
            ],
            "config": parameter_defaults(self.config),
        }


def _render_calibration(
    nominal: CameraCalibration, mismatch: float, rng: np.random.Generator
) -> CameraCalibration:
    """Return the render camera: the nominal calibration, moved.

    Each intrinsic moves by up to `mismatch` times its difference to the other published
    calibration (either way), and the distortion part-way toward the other's (a blend of two
    real lenses keeps the model invertible, which a random walk need not).
    """
    if mismatch <= 0:
        return nominal
    k = np.array(nominal.camera_matrix, dtype=float)
    sizes = np.abs(np.array(OTHER_CALIBRATION_K) - [k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
    dk = rng.uniform(-1.0, 1.0, 4) * mismatch * sizes
    k[0, 0] += dk[0]
    k[1, 1] += dk[1]
    k[0, 2] += dk[2]
    k[1, 2] += dk[3]
    d = np.ravel(np.array(nominal.distortion, dtype=float)).copy()
    other = np.zeros_like(d)
    other[: min(5, d.size)] = OTHER_CALIBRATION_D[: min(5, d.size)]
    w = float(rng.uniform(0.0, min(1.0, mismatch)))
    d = d + w * (other - d)
    return replace(
        nominal,
        camera_matrix=k,
        distortion=d.reshape(np.shape(nominal.distortion)),
        projection=None,
    )


def draw(
    config: RealismConfig,
    seed: int,
    nominal_calibration: CameraCalibration,
    preset_name: str = "custom",
    horizon_s: float = 300.0,
    lighting: str = "daylight",
) -> RealityDraw:
    """Draw every unknown of one race; the same (config, seed) draws the same race."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    streams = np.random.SeedSequence([seed, 0x7E110]).spawn(5)
    rng = np.random.default_rng(streams[0])
    rc_gain = float(rng.uniform(*config.rc_gain_range))
    yaw_gain = float(rng.uniform(*config.yaw_gain_range))
    pitch = float(rng.uniform(*config.camera_pitch_deg_range))
    calibration = _render_calibration(
        nominal_calibration, config.calibration_mismatch, np.random.default_rng(streams[1])
    )
    windows: list[tuple[float, float]] = []
    if config.drift and lighting == "artificial" and config.failure_rate_per_min > 0:
        frng = np.random.default_rng(streams[2])
        t = 0.0
        while True:
            t += float(frng.exponential(60.0 / config.failure_rate_per_min))
            if t >= horizon_s:
                break
            length = float(frng.uniform(*config.failure_duration_s))
            windows.append((t, t + length))
            t += length
    seeds = [int(s.generate_state(1)[0]) for s in streams[3:]]
    return RealityDraw(
        preset=preset_name,
        seed=seed,
        rc_gain=rc_gain,
        yaw_gain=yaw_gain,
        camera_pitch_deg=pitch,
        render_calibration=calibration,
        failure_windows=tuple(windows),
        channel_seed=seeds[0],
        latency_seed=seeds[1],
        drift_seed=seeds[0] ^ seeds[1],
        config=config,
    )
