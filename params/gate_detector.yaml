# gate_detector: every parameter at its default (the values we fly). Generated from
# gate_perception.parameters by `python -m race_control.params_doc --yaml gate_detector`;
# docs/parameters.md gives the type and what each accepts.
/**:
  ros__parameters:
    # cv2.aruco dictionary name of the gates' markers (the paper's gates: DICT_ARUCO_ORIGINAL);
    # `track` overrides it [read-only]
    dictionary: "DICT_4X4_50"
    # marker side, black border to black border (the paper: 0.065 m) [read-only]
    marker_size_m: 0.08
    # marker centre from the gate centre, [+right, +up] as seen approaching [read-only]
    marker_offset_m: [0.19, -0.19]
    # which gate gate_pose reports: nearest (the paper) or expected_id
    selection: "nearest"
    # marker id of the gate to report when selection = expected_id (-1: none)
    expected_id: -1
    # reported instead while expected_id is out of view (-1: none); the runner sets the next
    # gate during a pass
    lookahead_id: -1
    # optional track file (a params/tracks name or a path): per-id marker geometry and the
    # dictionary; other ids are ignored [read-only]
    track: ""
    # fallback intrinsics when camera_info is missing or all zero (a params/camera name or a
    # path; empty = params/camera/tello_960x720.yaml) [read-only]
    camera_file: ""
    # search windows around the predicted markers; the full frame only when lost [read-only]
    tracking: true
    # resolution of the lost-mode full-frame search; hits are re-detected at full size [read-
    # only]
    search_scale: 0.5
    # downscale the search by taking every other green pixel instead of an area resize [read-
    # only]
    search_subsample: true
    # decimate the search only while the searched image keeps this long side; smaller frames
    # (photos) are searched at full resolution [read-only]
    search_min_side_px: 480
    # frames between full-frame searches while tracking (finds new gates) [read-only]
    rescan_period: 30
    # tracking window: marker sides added on each side of the prediction [read-only]
    roi_margin: 0.5
    # tracked markers larger than twice this are searched on every n-th pixel (0: never) [read-
    # only]
    roi_search_px: 32.0
    # adaptive threshold window, px of the searched image [read-only]
    thresh_win: 5
    # corners from lines fitted to the marker's outer edges [read-only]
    edge_refine: true
    # head-on IPPE ambiguity: weigh the two solutions by how upright the gate stands [read-
    # only]
    upright_prior: true
    # the gate's coloured opening as a second cue: its pose where the marker is out of view or
    # close (< frame_cue_near_m). Off by default on tracks with markers until the race matrix
    # is measured with it; always on for a track without markers [read-only]
    frame_cue: false
    # run the frame cue also while the marker's gate is nearer than this (the marker leaves the
    # view ~0.7 m out) [read-only]
    frame_cue_near_m: 1.0
    # the frames' paint without a track (a colour name or #rrggbb); `track` gives each gate's
    # [read-only]
    frame_colour: "orange"
    # frame cue: hue either side of the paint's [read-only]
    frame_hue_tolerance_deg: 14.0
    # frame cue: least saturation of the paint (of 255; the room's browns under warm light
    # reach ~130) [read-only]
    frame_min_saturation: 170
    # frame cue: least value (brightness, of 255) of the paint [read-only]
    frame_min_value: 45
    # the bars' depth: the opening's outline is their back edge [read-only]
    frame_depth_m: 0.02
    # an opening continues a gate seen within this of it (grows by half per metre of distance)
    # [read-only]
    frame_match_m: 0.3
    # frames a gate's last pose is kept to match openings to it [read-only]
    frame_keep_frames: 15
    # close range, one side of the opening in view: frames in a row its pose may come from that
    # side with depth, height and rotation carried on at constant velocity (source predicted;
    # 0: off) [read-only]
    frame_continue_frames: 8
    # a track without markers: a gate seen before is taken for a new opening only when the
    # drone could have come that near or far since, at this speed (1.0: full stick) [read-only]
    frame_max_speed_mps: 1.0
    # log the detect_ms median this often [read-only]
    stats_period_s: 10.0
