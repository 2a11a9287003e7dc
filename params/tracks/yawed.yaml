# Yawed: five gates each turned by up to 30 deg from the one before (a 100 deg turn overall),
# heights 0.7-1.3 m, 1.7-1.8 m gate to gate. The next marker is in view from 0.3 m past each
# gate (test/unit/test_track_visibility.py); the strategies must face each gate plane.
name: yawed
gate:
  outer_size: 0.5
  bar_width: 0.05
  marker_size: 0.08
  marker_dictionary: DICT_4X4_50
  marker_offset: [0.19, -0.19]
start: {position: [0.0, 0.0, 0.0], yaw_deg: 0.0}
gates:
  - {marker_id: 0, position: [2.0, 0.0, 1.0], yaw_deg: 15.0}
  - {marker_id: 1, position: [3.7, 0.65, 1.3], yaw_deg: 40.0}
  - {marker_id: 2, position: [4.8, 2.0, 1.1], yaw_deg: 70.0}
  - {marker_id: 3, position: [5.1, 3.7, 0.9], yaw_deg: 100.0}
  - {marker_id: 4, position: [4.5, 5.3, 0.7], yaw_deg: 70.0}
