# Slalom: five gates alternating 0.3 m left and right, each turned 10 deg toward the next;
# 1.9 m gate to gate. From 0.3 m past each gate, heading along its normal, the next gate is
# fully in view (test/unit/test_track_visibility.py).
name: slalom
gate:
  outer_size: 0.5
  bar_width: 0.05
  marker_size: 0.08
  marker_dictionary: DICT_4X4_50
  marker_offset: [0.19, -0.19]
start: {position: [0.0, 0.0, 0.0], yaw_deg: 0.0}
gates:
  - {marker_id: 0, position: [2.0, 0.3, 1.0], yaw_deg: -10.0}
  - {marker_id: 1, position: [3.8, -0.3, 1.0], yaw_deg: 10.0}
  - {marker_id: 2, position: [5.6, 0.3, 1.0], yaw_deg: -10.0}
  - {marker_id: 3, position: [7.4, -0.3, 1.0], yaw_deg: 10.0}
  - {marker_id: 4, position: [9.2, 0.3, 1.0], yaw_deg: 0.0}
