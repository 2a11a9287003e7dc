# The paper's setting: three gates 1.5-2.5 m apart, each next gate in view after a pass
# (the whole gate, from 0.3 m past the previous one heading along its normal:
# test/unit/test_track_visibility.py).
name: three_gates
gate:
  outer_size: 0.5
  bar_width: 0.05
  marker_size: 0.08
  marker_dictionary: DICT_4X4_50
  marker_offset: [0.19, -0.19]
start: {position: [0.0, 0.0, 0.0], yaw_deg: 0.0}
gates:
  - {marker_id: 0, position: [2.0, 0.2, 1.0], yaw_deg: 0.0}
  - {marker_id: 1, position: [4.0, -0.3, 1.0], yaw_deg: -10.0}
  - {marker_id: 2, position: [6.0, -0.2, 1.0], yaw_deg: 10.0}
