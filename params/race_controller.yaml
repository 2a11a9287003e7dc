# race_controller: every parameter at its default (the values we fly). Generated from
# race_control.parameters by `python -m race_control.params_doc --yaml race_controller`;
# docs/parameters.md gives the type and what each accepts.
/**:
  ros__parameters:
    # the strategy flown; changeable at runtime: a switch hovers for switch_hover_s, then
    # starts the new one at its first phase keeping the gates-passed count (never in the middle
    # of a pass)
    strategy: "drone_frame"
    # cmd_vel timer (cmd_vel also goes out on every new gate_pose) [read-only]
    rate_hz: 30.0
    # passes after which the strategy is done (0 = no limit; the runner sets the track's gate
    # count)
    gates_total: 0
    # camera pitched down from the body's x axis [read-only]
    camera_pitch_rad: 0.0
    # camera ahead of base_link along body x [read-only]
    camera_offset_m: 0.035
    # hover this long when the strategy changes
    switch_hover_s: 0.5
    # the track YAML (a params/tracks name or a path): strategies that estimate their pose
    # against the gates need it (racing_line; the runner passes it); empty = none [read-only]
    track: ""
    # per gate, +1 (left) or -1 (right): where a search turn looks first for a gate not yet
    # seen (the runner derives it from the track); [0] = no prior, turn left
    search_directions: [0.0]
    # hover when the newest image (its stamp) is older than this; 0 = no check
    blind.image_timeout_s: 0.7
    # hover when no gate_pose came for this long while racing; 0 = no check
    blind.gate_timeout_s: 12.0
    # blind (hovering) this long: stop and land
    blind.land_after_s: 2.0
    # rotate_to_marker ends when the gate is within this of the nose (the paper: |z/x| > 5,
    # atan 0.2)
    drone_frame.alpha1_rad: 0.197396
    # rad/s per rad of bearing. The paper: 300 rc per unit x/z = 5.24 rad/s per rad; with
    # 0.1-0.15 s video latency and the 0.25 s yaw response that gain limit-cycles (phase margin
    # < 0); 2.0 leaves ~45 deg
    drone_frame.yaw_gain: 2.0
    # yaw-rate clamp while rotating (the paper: 40 rc)
    drone_frame.rotate_max_yaw_rate_radps: 0.69808
    # m/s per m of height error, every phase (the paper: y/16 rc per mm)
    drone_frame.up_gain: 0.625
    # climb/sink clamp (the paper: 50 rc)
    drone_frame.max_up_mps: 0.5
    # approach speed (the paper: 25 rc)
    drone_frame.approach_speed_mps: 0.25
    # the approach ends at this distance. The paper: 0.8 m; the drone coasts ~0.12 m after the
    # approach (0.5 s velocity response) and nearer than 0.67 m the corner marker leaves the
    # view; 0.95 ends near 0.8
    drone_frame.d2_m: 0.95
    # face_gate: m/s per m of lateral offset from the centre line (the paper: R02*z/15 rc)
    drone_frame.face_lateral_gain: 0.666667
    # face_gate lateral clamp (the paper: 30 rc)
    drone_frame.face_max_lateral_mps: 0.3
    # face_gate: m/s per m of distance error (the paper: z/16 rc)
    drone_frame.face_forward_gain: 0.625
    # face_gate holds this distance (the paper: 0.72 m, z/16 - 45 rc; see d2_m)
    drone_frame.face_distance_m: 0.8
    # face_gate yaw-rate clamp (40 rc; the paper left it unclamped, a bug)
    drone_frame.face_max_yaw_rate_radps: 0.69808
    # |sin(gate yaw)| below this (~5.7 deg) -> slide
    drone_frame.face_exit_sin: 0.1
    # slide_to_centre: m/s per m lateral (the paper: x/12 rc)
    drone_frame.slide_lateral_gain: 0.833333
    # slide lateral clamp (the paper: 25 rc)
    drone_frame.slide_max_lateral_mps: 0.25
    # slide: m/s per m of distance error (the paper: z/10 rc)
    drone_frame.slide_forward_gain: 1.0
    # slide holds this distance (the paper: 0.70 m; see d2_m)
    drone_frame.slide_distance_m: 0.8
    # slide: m/s per m of height error (the paper: y/10 rc)
    drone_frame.slide_up_gain: 1.0
    # |sin(gate yaw)| above this (~11.5 deg) -> face again
    drone_frame.slide_back_sin: 0.2
    # slide ends within this of the centre line
    drone_frame.slide_tolerance_lateral_m: 0.08
    # ... and within this of slide_distance_m
    drone_frame.slide_tolerance_distance_m: 0.2
    # ... and within this of the gate's height
    drone_frame.slide_tolerance_height_m: 0.08
    # fly_through speed (the paper: 30 rc)
    drone_frame.through_speed_mps: 0.3
    # fly_through: m/s per m lateral while the gate is near (the paper: x/6 rc)
    drone_frame.through_lateral_gain: 1.666667
    # fly_through lateral clamp (25 rc)
    drone_frame.through_max_lateral_mps: 0.25
    # fly_through height gain (the paper: 0, ud 0)
    drone_frame.through_up_gain: 0.0
    # fly_through corrects sideways while the gate is nearer than this
    drone_frame.through_correct_within_m: 1.0
    # fly_through: rad/s per rad of gate yaw (the paper: 0, yaw 0)
    drone_frame.through_yaw_gain: 0.0
    # fly_through lasts this long. The paper's text 5 s (its code 2 s): from 0.8 m at 0.3 m/s
    # the gate is passed after ~3.2 s; 5 s ends 0.9 m past it, where the next gate of
    # three_gates/slalom is outside the 56 deg view; 4.5 s clears the gate by ~0.4 m
    drone_frame.t5_s: 4.5
    # keep acting on the last gate pose this long (the paper reuses the last pose)
    drone_frame.hold_timeout_s: 0.5
    # after the hold: hover, or search (a slow turn toward where the gate was last seen, or to
    # the side the track gives). The paper hovers; hover deadlocks when the next gate is out of
    # view after a pass (slalom, yawed)
    drone_frame.lost_behaviour: "search"
    # yaw rate of the search turn (~20 deg/s)
    drone_frame.search_yaw_rate_radps: 0.35
    # lost while nearer than this: the marker (in a corner of the gate) left the view because
    # the drone is too near, so back off slowly until it is seen again
    drone_frame.backoff_within_m: 1.0
    # speed of that back-off
    drone_frame.backoff_speed_mps: 0.1
    # during the pass a gate farther than this is the next one (the detector is told to look
    # for it as the pass begins): kept, not steered on, and flown to after the pass; without it
    # a low or far next marker seen during the pass is out of view once the pass ends. 0 = off
    drone_frame.lookahead_min_m: 1.0
    # lost: first climb or sink by the height the gate was last seen at, at this speed (a
    # marker sits below its gate's centre, so a lower next gate leaves the view at the bottom;
    # turning at the wrong height never finds it). 0 = off
    drone_frame.search_up_mps: 0.2
    # pivot distance in front of the gate centre
    gate_frame.d1_m: 0.9
    # within this of the centre line -> fly at the gate
    gate_frame.delta2_m: 0.15
    # ... and within this of the pivot distance
    gate_frame.pivot_tolerance_m: 0.2
    # marker out of view this long -> fly through
    gate_frame.dt2_s: 0.3
    # straight flight through the gate. The paper: 2 s (its code 2.5 s); the marker leaves the
    # view ~0.5 m before the gate and the drone may still be below 0.3 m/s; 2 s ended before
    # the pass in the sim
    gate_frame.t3_s: 3.0
    # m/s per m off the centre line (the paper: x/14 rc per mm)
    gate_frame.lateral_gain: 0.714286
    # m/s per m to the pivot when farther than d1. The paper: y/35 rc per mm = 0.29 /s, a 3.5 s
    # time constant to the pivot; 0.6 halves the lap
    gate_frame.along_gain_far: 0.6
    # ... when nearer than d1, to back off quickly (the paper: y/5 rc per mm)
    gate_frame.along_gain_near: 2.0
    # the larger of lateral and along is scaled to this (the paper: 25 rc)
    gate_frame.pivot_max_speed_mps: 0.25
    # rad/s per rad of bearing to the gate centre. The paper: 5.24 (300 rc); that limit-cycles
    # with the video latency (see drone_frame.yaw_gain)
    gate_frame.yaw_gain: 2.0
    # yaw-rate clamp (the paper: 50 rc)
    gate_frame.max_yaw_rate_radps: 0.8726
    # m/s per m of height error (the paper: y/10 rc per mm)
    gate_frame.up_gain: 1.0
    # climb/sink clamp (the paper: 50 rc)
    gate_frame.max_up_mps: 0.5
    # fly_at_gate speed (the paper: 30 rc)
    gate_frame.at_gate_speed_mps: 0.3
    # fly_at_gate lateral clamp (25 rc)
    gate_frame.at_gate_max_lateral_mps: 0.25
    # fly_through speed (30 rc)
    gate_frame.through_speed_mps: 0.3
    # a pose this much farther than the last is the next gate
    gate_frame.gate_jump_m: 0.5
    # keep acting on the last gate pose this long (the paper reuses the last pose)
    gate_frame.hold_timeout_s: 0.5
    # after the hold: hover, or search (a slow turn toward where the gate was last seen, or to
    # the side the track gives). The paper hovers; hover deadlocks when the next gate is out of
    # view after a pass (slalom, yawed)
    gate_frame.lost_behaviour: "search"
    # yaw rate of the search turn (~20 deg/s)
    gate_frame.search_yaw_rate_radps: 0.35
    # lost while nearer than this: the marker (in a corner of the gate) left the view because
    # the drone is too near, so back off slowly until it is seen again
    gate_frame.backoff_within_m: 1.0
    # speed of that back-off
    gate_frame.backoff_speed_mps: 0.1
    # during the pass a gate farther than this is the next one (the detector is told to look
    # for it as the pass begins): kept, not steered on, and flown to after the pass; without it
    # a low or far next marker seen during the pass is out of view once the pass ends. 0 = off
    gate_frame.lookahead_min_m: 1.0
    # lost: first climb or sink by the height the gate was last seen at, at this speed (a
    # marker sits below its gate's centre, so a lower next gate leaves the view at the bottom;
    # turning at the wrong height never finds it). 0 = off
    gate_frame.search_up_mps: 0.2
    # cruise speed along the path, true m/s (the command is divided by the estimated rc gain)
    racing_line.max_speed_mps: 0.8
    # the slowest it flies, on curves and near a gate
    racing_line.min_speed_mps: 0.25
    # speed on a curve: at most sqrt(this x the curve's radius)
    racing_line.max_lateral_accel_mps2: 1.2
    # the sharpest curve within this much path ahead sets the speed
    racing_line.curvature_window_m: 0.6
    # steer toward the path point this far ahead ...
    racing_line.lookahead_m: 0.25
    # ... plus this times the speed
    racing_line.lookahead_time_s: 0.3
    # m/s toward the path per metre off it (1/s). The Tello holds its biased velocity estimate
    # at the command, so the drone stays off the path by the unlearned flow bias / this: 1.0
    # left 6-12 cm at the bar hits (under real, 30 seeds)
    racing_line.cross_track_gain: 2.2
    # this fraction of the estimated flow bias is added to the command (the Tello flies its
    # biased velocity estimate to the command; 0: the cross-track term alone pulls the drone
    # back, behind by bias / cross_track_gain; with the true bias, 1 gains 13 points of gates
    # in artificial light, with the filter's none)
    racing_line.bias_feedforward: 0.0
    # steer from where the drone will be this much later, when the command acts: the rc path's
    # dead time + part of its lag
    racing_line.lead_s: 0.4
    # of lead_s, the part the Tello does nothing with a new command: over it the drone is
    # predicted from the commands already sent (0 = lead_s x its velocity)
    racing_line.dead_time_s: 0.3
    # the Tello's velocity lag after the dead time (first order): the commands in flight are
    # predicted through it
    racing_line.response_time_s: 0.2
    # rad/s per rad of heading error (2.0 swung the heading +-0.3 rad with the rc delay)
    racing_line.yaw_gain: 1.2
    # yaw-rate clamp
    racing_line.yaw_rate_max_radps: 1.2
    # heading along the gate's normal for the last this before it (else at the gate)
    racing_line.align_m: 0.6
    # head for the gate's marker, not its centre: aiming at the centre from the marker's side
    # turned the marker out of the view ~0.9 m before the gate (1.7 s blind)
    racing_line.aim_at_marker: true
    # within align_m, turn no further toward the normal than leaves the marker this far off the
    # nose (the view's half-width is ~27 deg; 0: along the normal)
    racing_line.marker_bearing_max_deg: 20.0
    # ... until this far before the gate (closer, the marker is below the view)
    racing_line.marker_hold_m: 0.35
    # the path crosses each gate this far from its centre toward its marker, in height only
    # (the ToF holds the height: every pass of 30 offline races within 3 cm of the plan;
    # across, the flow bias moves the drone): the marker, below the centre, then leaves the
    # view nearer the gate
    racing_line.cross_toward_marker_m: 0.0
    # fly_through for the last this before a gate: the detector also looks for the next one,
    # and a strategy switch waits
    racing_line.pass_zone_m: 0.7
    # a gate counts when the estimate is this far past its plane
    racing_line.pass_margin_m: 0.05
    # half the drone's width: a gate's clearance is its half opening minus this
    racing_line.drone_radius_m: 0.09
    # near a gate, this many standard deviations of the estimate across it must fit the
    # clearance, else slow down
    racing_line.sigma_k: 2.0
    # ... within this of a gate
    racing_line.slow_zone_m: 1.2
    # within slow_zone_m of a gate whose marker has not been sighted for blind_after_s, fly at
    # least this fast: the uncertainty then grows with the time blind, and slowing down only
    # lengthens it (0 = off: the sigma_k rule alone)
    racing_line.blind_speed_mps: 0.0
    # ... a gate is blind this long after its last accepted sighting
    racing_line.blind_after_s: 0.3
    # the estimate's position uncertainty above this -> lost: hover, turning toward where the
    # next gate should be
    racing_line.lost_sigma_m: 0.35
    # re-plan from the estimate when a sighting moves it by more than this
    racing_line.replan_correction_m: 0.05
    # ... or when the drone is this far off the path
    racing_line.replan_offset_m: 0.25
    # height above the track's start the estimate starts at (the take-off height)
    racing_line.takeoff_height_m: 0.9
    # filter: position std at the start pose (per axis)
    racing_line.initial_position_sigma_m: 0.1
    # filter: yaw std at the start pose
    racing_line.initial_yaw_sigma_rad: 0.05
    # filter: std of the flow bias at the start
    racing_line.initial_bias_sigma_mps: 0.05
    # filter: white noise on the telemetry velocity
    racing_line.velocity_noise_mps: 0.03
    # filter: velocity noise of the prediction on the command (no telemetry)
    racing_line.command_velocity_noise_mps: 0.25
    # filter: yaw-rate noise, white (on top of the gyro bias)
    racing_line.yaw_rate_noise_radps: 0.03
    # filter: stationary std of the telemetry yaw rate's bias (the sim draws 0.3 deg/s); 0: no
    # such state
    racing_line.gyro_bias_sigma_radps: 0.0
    # filter: correlation time of that bias (the sim draws 10 s)
    racing_line.gyro_bias_correlation_s: 10.0
    # filter: stationary std of the optical-flow bias (at hover, with bias_sigma_per_mps)
    racing_line.bias_sigma_mps: 0.08
    # filter: + this per m/s of horizontal speed (optical flow errs more the faster the floor
    # moves: the sim draws 0.01 + 0.05 per m/s, x1.3 for its floor, x1.25 more in artificial
    # light; measured under real, 180 races: -7 points of gates in artificial light; so not the
    # default); 0: the same std at any speed
    racing_line.bias_sigma_per_mps: 0.0
    # filter: correlation time of that bias (the sim draws 2 s; longer learns it better)
    racing_line.bias_correlation_s: 5.0
    # filter: noise of the time-of-flight height
    racing_line.height_noise_m: 0.03
    # sighting: position noise, base (per axis)
    racing_line.gate_position_noise_m: 0.02
    # sighting: + per metre of distance along the line of sight (range: PnP's weakest)
    racing_line.gate_position_noise_per_m: 0.04
    # sighting: + per metre, across it
    racing_line.gate_lateral_noise_per_m: 0.015
    # sighting: + per metre, in height (the mount pitch is unknown: z is the weakest axis)
    racing_line.gate_height_noise_per_m: 0.12
    # sighting: gate yaw noise, base
    racing_line.gate_yaw_noise_rad: 0.06
    # sighting: + per metre of distance
    racing_line.gate_yaw_noise_per_m: 0.04
    # sighting: reject one whose squared Mahalanobis distance exceeds this (4 dof: ~0.3 % of
    # good sightings)
    racing_line.gate_chi2: 16.0
    # video latency to start from (camera capture -> sighting)
    racing_line.latency_s: 0.25
    # sighting: std of the latency about latency_s (the Tello's 0.15-0.35 s: 0.06). What the
    # drone moved and turned in that time is noise on the sighting; 0: none
    racing_line.latency_sigma_s: 0.0
    # latency search: the smallest it tries
    racing_line.latency_min_s: 0.05
    # latency search: the largest it tries
    racing_line.latency_max_s: 0.5
    # latency search: its step
    racing_line.latency_step_s: 0.025
    # latency search: per sighting, the weight of the running mean
    racing_line.latency_memory: 0.95
    # search the video latency online. Off: at a steady speed a latency error and an along-
    # track offset look the same, and the search traded one for the other
    racing_line.learn_latency: false
    # telemetry older than this: predict on the command instead
    racing_line.telemetry_timeout_s: 0.5
    # rc gain estimate: command -> its velocity (dead time + lag)
    racing_line.rc_gain_delay_s: 0.55
    # rc gain estimate: weight of its running mean
    racing_line.rc_gain_memory: 0.9
    # how much past it keeps (> latency_max_s)
    racing_line.history_s: 1.0
    # re-place the drone from the sightings when this many in a row are rejected within
    # relocate_window_s (the estimate has left the truth: a flow failure; 0: never)
    racing_line.relocate_after: 10
    # ... within this time (an outlier now and then never adds up to it)
    racing_line.relocate_window_s: 1.0
    # at each state message, turn the heading by what the Tello's yaw turned since the last,
    # not by the previous interval's rate (that lagged one interval, 0.1 s: 3 deg at 30 deg/s,
    # 10 cm across a gate 2 m away)
    racing_line.yaw_at_telemetry: true
    # between state messages (10 Hz, in whole dm/s), carry the Tello's velocity on through its
    # response to the commands sent (the controller's dead_time_s and response_time_s), not
    # hold the last message's: a held message is up to 0.1 s old while the drone weaves,
    # 0.04-0.07 m/s rms off beyond the flow bias, 0.02-0.04 carried on
    # (bench_velocity_input.py). Measured under real, 180 races: daylight +1.5, artificial -3.6
    # points of gates, inside the noise; so not the default
    racing_line.extrapolate_telemetry: false
    # filter the Tello's velocity between and at its state messages (10 Hz, whole dm/s) on the
    # commands sent (race_control.tello_velocity: the rc response predicts it, each message
    # corrects it, the rounding its noise), not hold the last message (false) or carry that
    # message on (extrapolate_telemetry): 0.02-0.025 m/s rms off, against 0.045-0.05 held and
    # 0.03 carried (bench_velocity_input.py). Measured under real, 180 races: artificial -3.8,
    # daylight +1.5 points of gates, inside the noise; so not the default
    racing_line.track_telemetry_velocity: false
    # ... the state message's velocity noise, per axis (whole dm/s: 0.029 rms)
    racing_line.telemetry_velocity_noise_mps: 0.03
    # ... what the rc response misses of the Tello's velocity, per axis, m/s per sqrt(s)
    racing_line.telemetry_model_noise_mps: 0.1
    # fuse a sighting at its capture instant: go back to the filter's state then, update, and
    # dead-reckon again on the telemetry since (exact; it learns a wandering flow bias the
    # default cannot). Off: the innovation of then corrects the state of now with the
    # covariance of now (measured under real, 20 seeds: on, the same gates within the noise and
    # slower laps; so not the default)
    racing_line.rewind_sightings: false
    # path: straight flight either side of a gate's centre
    racing_line.straight_m: 0.6
    # path: Hermite tangent length between gates, times the chord
    racing_line.tangent_scale: 0.9
    # path: distance between its samples
    racing_line.spacing_m: 0.05
    # keep acting on the last gate pose this long (the paper reuses the last pose)
    racing_line.hold_timeout_s: 0.5
    # after the hold: hover, or search (a slow turn toward where the gate was last seen, or to
    # the side the track gives). The paper hovers; hover deadlocks when the next gate is out of
    # view after a pass (slalom, yawed)
    racing_line.lost_behaviour: "hover"
    # yaw rate of the search turn (~20 deg/s)
    racing_line.search_yaw_rate_radps: 0.35
    # lost while nearer than this: the marker (in a corner of the gate) left the view because
    # the drone is too near, so back off slowly until it is seen again
    racing_line.backoff_within_m: 0.8
    # speed of that back-off
    racing_line.backoff_speed_mps: 0.1
    # during the pass a gate farther than this is the next one (the detector is told to look
    # for it as the pass begins): kept, not steered on, and flown to after the pass; without it
    # a low or far next marker seen during the pass is out of view once the pass ends. 0 = off
    racing_line.lookahead_min_m: 1.0
    # lost: first climb or sink by the height the gate was last seen at, at this speed (a
    # marker sits below its gate's centre, so a lower next gate leaves the view at the bottom;
    # turning at the wrong height never finds it). 0 = off
    racing_line.search_up_mps: 0.2
