# three_gates.yaml without markers: the same gates, bare orange frames. No id to read, so the
# gates are flown in list order and the detector sees each one by its frame alone (the frame
# cue: its colour and size from here).
name: three_gates_markerless
gate:
  outer_size: 0.5
  bar_width: 0.05
  marker_dictionary: none
  colour: orange
start: {position: [0.0, 0.0, 0.0], yaw_deg: 0.0}
gates:
  - {position: [2.0, 0.2, 1.0], yaw_deg: 0.0}
  - {position: [4.0, -0.3, 1.0], yaw_deg: -10.0}
  - {position: [6.0, -0.2, 1.0], yaw_deg: 10.0}
