# gate_detector integration test: one gate 1.5 m ahead of the start, at take-off height, so a
# hovering drone sees its marker at 1-2 m.
name: perception_gate_ahead
gate:
  outer_size: 0.5
  bar_width: 0.05
  marker_size: 0.08
  marker_dictionary: DICT_4X4_50
  marker_offset: [0.19, -0.19]
start: {position: [0.0, 0.0, 0.0], yaw_deg: 0.0}
gates:
  - {marker_id: 0, position: [1.5, 0.1, 1.0], yaw_deg: 0.0}
