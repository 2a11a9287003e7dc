# tello_sim: every parameter at its default (the values we fly). Generated from
# tello_sim.parameters by `python -m race_control.params_doc --yaml tello_sim`;
# docs/parameters.md gives the type and what each accepts.
/**:
  ros__parameters:
    # the track: a params/tracks file name, or a path [read-only]
    track: "three_gates.yaml"
    # daylight, or artificial (dimmer, noisier, more optical-flow drift) [read-only]
    lighting: "daylight"
    # textures, sensor noise and drift: same seed, same run [read-only]
    seed: 0
    # sim seconds per wall second (changeable at runtime)
    real_time_factor: 1.0
    # camera frame rate (the Tello streams ~30 fps) [read-only]
    image_rate_hz: 30.0
    # capture -> available; images are stamped capture + latency [read-only]
    image_latency_s: 0.1
    # camera pitched down from the body's x axis (as the controller's camera_pitch_rad) [read-
    # only]
    camera_pitch_rad: 0.0
    # camera calibration (a params/camera name or a path); empty =
    # params/camera/tello_960x720.yaml, the paper's calibration [read-only]
    camera_file: ""
    # dynamics steps per sim second [read-only]
    physics_rate_hz: 100.0
    # wall-clock ticks that advance sim time and publish /clock [read-only]
    clock_rate_hz: 100.0
    # a late tick catches up at most this much wall time: an overloaded machine slows the sim
    # down instead of making it jump [read-only]
    max_step_wall_s: 0.1
    # ground_truth publish rate (sim time) [read-only]
    ground_truth_rate_hz: 30.0
    # referee: guard disc around the drone centre [read-only]
    guard_radius_m: 0.09
    # referee: leaving the track box plus this margin is a crash [read-only]
    bounds_margin_m: 2.0
    # blur frames along the camera's motion [read-only]
    motion_blur: true
    # sensor noise on frames [read-only]
    noise: true
    # no cmd_vel this long (sim time) -> sticks zero (hover), as tello_driver's watchdog [read-
    # only]
    cmd_vel_timeout_s: 0.25
    # the world (tello_sim.reality): real (a Tello as it is; the published numbers) or ideal
    # (the kind test world). realism.<field> set to anything but its default overrides the
    # preset's value [read-only]
    realism: "real"
    # frame of battery, imu and altitude (the driver's) [read-only]
    body_frame_id: "base_link"
    # rc units per m/s of cmd_vel: 1 unit ~ 1 cm/s (Aerostack2, the paper's flights) [read-
    # only]
    rc_per_mps: 100.0
    # rc units per rad/s of cmd_vel: 1 unit ~ 1 deg/s [read-only]
    rc_per_radps: 57.3
    # first-order velocity response, horizontal (tello_gazebo: P loop Kp 2 -> tau 0.5 s) [read-
    # only]
    time_constant_xy_s: 0.5
    # first-order velocity response, vertical [read-only]
    time_constant_z_s: 0.5
    # first-order yaw-rate response [read-only]
    time_constant_yaw_s: 0.25
    # horizontal speed limit (the manual: slow mode 4 m/s) [read-only]
    max_speed_xy_mps: 4.0
    # vertical speed limit [read-only]
    max_speed_z_mps: 2.0
    # yaw-rate limit (tello_gazebo) [read-only]
    max_yaw_rate_radps: 3.141592653589793
    # horizontal acceleration limit (~ g tan 25 deg, the manual's largest tilt) [read-only]
    max_accel_xy_mps2: 4.5
    # vertical acceleration limit [read-only]
    max_accel_z_mps2: 4.0
    # takeoff climbs to this (the SDK: ~0.8-1.0 m) [read-only]
    takeoff_height_m: 0.9
    # takeoff climb rate (tello_gazebo) [read-only]
    takeoff_climb_mps: 0.5
    # landing descent rate [read-only]
    land_descent_mps: 0.5
    # lands by itself after this long without any command, as the real Tello does [read-only]
    auto_land_timeout_s: 15.0
    # speed of SDK move commands (the SDK's `speed` default; the emulator) [read-only]
    move_speed_mps: 0.5
    # an SDK move is done within this [read-only]
    move_tolerance_m: 0.02
    # yaw rate of SDK cw/ccw [read-only]
    rotate_rate_radps: 1.5707963267948966
    # an SDK rotation is done within this [read-only]
    rotate_tolerance_rad: 0.017453292519943295
    # optical-flow velocity bias std at hover (Ornstein-Uhlenbeck) [read-only]
    drift_hover_mps: 0.01
    # ... plus this per m/s of horizontal speed [read-only]
    drift_speed_gain: 0.05
    # how slowly the bias wanders (correlation time) [read-only]
    drift_correlation_s: 2.0
    # bias factor in artificial light (poor floor texture, worse flow) [read-only]
    drift_artificial_factor: 1.25
    # battery at start [read-only]
    battery_start_pct: 100.0
    # drain while flying (~13 min on a full pack) [read-only]
    battery_drain_pct_per_min: 7.5
    # drain while landed [read-only]
    battery_idle_drain_pct_per_min: 0.3
    # the Tello lands itself at this charge [read-only]
    battery_land_pct: 5.0
    # takeoff refused below this [read-only]
    battery_min_takeoff_pct: 10.0
    # frames go through libx264 and the driver's decoder (the emulator's encoder settings)
    # [read-only]
    realism.h264: true
    # encoder bit rate, bit/s (the Tello streams ~2-4 Mbit/s) [read-only]
    realism.h264_bit_rate: 2500000
    # frames per keyframe (the Tello: about one a second) [read-only]
    realism.h264_gop: 30
    # mean fraction of video datagrams lost in Gilbert-Elliott bursts (a Tello a few metres
    # away smears a few stretches a minute) [read-only]
    realism.datagram_loss: 0.001
    # mean loss burst length, datagrams (WiFi loses runs, not single packets) [read-only]
    realism.loss_burst_datagrams: 4.0
    # fraction of decoded frames the receiving side skips (load, a busy decoder) [read-only]
    realism.frame_drop: 0.02
    # per-frame capture -> decode latency is uniform in [min, max] (real streams: 0.15-0.35 s);
    # negative: the constant image_latency_s [read-only]
    realism.latency_min_s: 0.15
    # upper end of the per-frame latency; negative: the constant image_latency_s [read-only]
    realism.latency_max_s: 0.35
    # how slowly the latency wanders (buffers fill and drain; jitter is not white) [read-only]
    realism.latency_correlation_s: 1.0
    # rc sent at the driver's rc_rate_hz, each the newest command (sample and hold); 0: cmd_vel
    # acts at once [read-only]
    realism.rc_rate_hz: 30.0
    # laptop -> drone over WiFi [read-only]
    realism.uplink_delay_s: 0.02
    # rc arrived -> the response starts (state logs: ~0.3 s from rc to motion, uplink included)
    # [read-only]
    realism.dead_time_s: 0.28
    # first-order lag after the dead time (state logs: ~0.5 s to the peak); negative:
    # DynamicsConfig's [read-only]
    realism.time_constant_xy_s: 0.2
    # vertical lag; negative: DynamicsConfig's [read-only]
    realism.time_constant_z_s: 0.25
    # yaw-rate lag; negative: DynamicsConfig's [read-only]
    realism.time_constant_yaw_s: 0.15
    # true speed at a stick value, as a factor on rc 100 = 1 m/s, drawn in [low, high]: nobody
    # has measured it; our strategies are tuned at ~1 cm/s per unit (the paper's flights fit
    # that), so we assume +-30 % [read-only]
    realism.rc_gain_range: [0.7, 1.3]
    # the same ignorance for the yaw rate at full stick [read-only]
    realism.yaw_gain_range: [0.7, 1.3]
    # pitch and roll follow the acceleration, the camera with them [read-only]
    realism.attitude: true
    # attitude lag (the inner loop is much faster than the velocity loop) [read-only]
    realism.attitude_time_constant_s: 0.08
    # largest tilt (the manual's) [read-only]
    realism.max_tilt_deg: 25.0
    # camera mount pitch, deg down, drawn in [low, high] (units differ; up to ~12 deg reported)
    # [read-only]
    realism.camera_pitch_deg_range: [0.0, 12.0]
    # the renderer's camera is off the detector's calibration by up to this fraction of the
    # difference of two published Tello calibrations (0: the same) [read-only]
    realism.calibration_mismatch: 1.0
    # a bar hit is a crash (a Tello that clips a frame tumbles); false: counted only [read-
    # only]
    realism.collision_ends_race: true
    # x/y/z/yaw drift as below; false: DynamicsConfig's mild xy drift [read-only]
    realism.drift: true
    # flow bias std at hover, m/s [read-only]
    realism.drift_xy_hover_mps: 0.01
    # flow bias std per m/s of speed (the floor blurs) [read-only]
    realism.drift_xy_speed_gain: 0.05
    # height-rate bias std (ToF + baro: small, not zero) [read-only]
    realism.drift_z_hover_mps: 0.005
    # height-rate bias std per m/s of climb [read-only]
    realism.drift_z_speed_gain: 0.01
    # gyro bias std, deg/s (a few degrees a race) [read-only]
    realism.drift_yaw_degps: 0.3
    # how slowly the flow and height biases wander [read-only]
    realism.drift_correlation_s: 2.0
    # how slowly the gyro bias wanders [read-only]
    realism.drift_yaw_correlation_s: 10.0
    # drift std factor in artificial light (dim: noisier flow; 1.25: the harshest the paper's
    # Table III allows) [read-only]
    realism.drift_artificial_factor: 1.25
    # 1 = rich floor texture; a gym floor is plainer than our render [read-only]
    realism.floor_texture: 0.7
    # drift factor 1 + gain * (1 - floor_texture) [read-only]
    realism.floor_texture_gain: 1.0
    # flow failures per minute, artificial light only [read-only]
    realism.failure_rate_per_min: 0.5
    # a failure lasts a time drawn in [low, high] [read-only]
    realism.failure_duration_s: [1.0, 3.0]
    # drift std during a failure, times the usual [read-only]
    realism.failure_factor: 8.0
    # state_raw/battery/imu/altitude rate (the state string's); 0: none [read-only]
    realism.telemetry_rate_hz: 10.0
    # fault: drop this % of frames [read-only]
    realism.fault_frame_drop_pct: 0.0
    # fault: extra latency of the frames captured in the spike [read-only]
    realism.fault_latency_spike_s: 0.0
    # fault: the spike starts (sim s) [read-only]
    realism.fault_latency_spike_at_s: 0.0
    # fault: the spike lasts [read-only]
    realism.fault_latency_spike_duration_s: 1.0
    # fault: no frame captured in [at, at + this) ever arrives [read-only]
    realism.fault_freeze_stream_s: 0.0
    # fault: the freeze starts (sim s) [read-only]
    realism.fault_freeze_at_s: 0.0
    # fault: telemetry stops (sim s); < 0: never [read-only]
    realism.fault_telemetry_stop_at_s: -1.0
