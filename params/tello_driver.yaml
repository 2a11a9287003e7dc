# tello_driver: every parameter at its default (the values we fly). Generated from
# tello_driver.parameters by `python -m race_control.params_doc --yaml tello_driver`;
# docs/parameters.md gives the type and what each accepts.
/**:
  ros__parameters:
    # the Tello's IPv4 address; datagrams from any other are ignored [read-only]
    drone_ip: "192.168.10.1"
    # the Tello's command port [read-only]
    command_port: 8889
    # local IPv4 bind address of all three sockets [read-only]
    local_ip: "0.0.0.0"
    # local command port, 0 = any free port [read-only]
    local_command_port: 0
    # local port the Tello pushes its state string to [read-only]
    state_port: 8890
    # local port the Tello streams H.264 to [read-only]
    video_port: 11111
    # send streamon and publish image_raw [read-only]
    video: true
    # camera calibration YAML (a params/camera name or a path); empty =
    # params/camera/tello_960x720.yaml [read-only]
    camera_file: ""
    # frame_id of image_raw and camera_info [read-only]
    frame_id: "camera_optical_frame"
    # frame_id of imu and altitude [read-only]
    body_frame_id: "base_link"
    # rate of `rc a b c d` while flying: >= 20 Hz for smooth control and as the keep-alive; the
    # SDK takes at most ~100 commands/s [read-only]
    rc_rate_hz: 30.0
    # no cmd_vel this long -> rc 0 0 0 0 (hover) [read-only]
    cmd_vel_timeout_s: 0.25
    # SCHED_RR priority of the rc stream thread, so it keeps its rate on a busy machine (needs
    # CAP_SYS_NICE, else a warning); 0 = normal priority [read-only]
    rc_realtime_priority: 1
    # run the rc stream in a child process with its own GIL, so no thread of the driver (video,
    # a cmd_vel flood) can delay a tick, and the child lands the drone if the driver dies;
    # false = a thread in the driver [read-only]
    rc_own_process: true
    # no cmd_vel this long while flying -> land; 0 = off [read-only]
    controller_timeout_s: 5.0
    # battery at or below this while flying -> land; 0 = off [read-only]
    low_battery_pct: 10
    # nothing from the drone (no state, no reply) this long -> link lost: no rc, `land` and
    # `command` until it answers, then it lands [read-only]
    link_lost_timeout_s: 2.0
    # period of the `battery?` keep-alive (the Tello lands by itself after 15 s without a
    # command) [read-only]
    keepalive_period_s: 5.0
    # connected but no video frame this long -> streamon again [read-only]
    video_retry_s: 5.0
    # period of `command` while the drone is missing [read-only]
    connect_retry_s: 1.0
    # reply timeout of each connect attempt [read-only]
    connect_timeout_s: 0.5
    # reply timeout of ordinary commands [read-only]
    reply_timeout_s: 3.0
    # extra attempts of a command after a timeout [read-only]
    command_retries: 2
    # minimum spacing of commands (the SDK needs >= 0.1 s) [read-only]
    command_interval_s: 0.1
    # how long takeoff waits for its reply [read-only]
    takeoff_timeout_s: 20.0
    # how long land waits for its reply [read-only]
    land_timeout_s: 15.0
    # rc units per m/s of cmd_vel (the shared rc mapping: 1 unit ~ 1 cm/s) [read-only]
    rc_per_mps: 100.0
    # rc units per rad/s of cmd_vel (1 unit ~ 1 deg/s) [read-only]
    rc_per_radps: 57.3
    # m/s per unit of the state string's vgx/vgy/vgz (the SDK does not say; logs of real
    # flights read dm/s) [read-only]
    velocity_unit_mps: 0.1
    # what vgx/vgy follow: body, or takeoff (the heading at take-off; velocity then has
    # frame_id odom) [read-only]
    velocity_frame: "body"
