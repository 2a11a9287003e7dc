# The paper's markers: DICT_ARUCO_ORIGINAL id 303 on every gate, 65 mm (its code's
# estimatePoseSingleMarkers size), so the detector must tell the gates apart by distance
# (the nearest wins). Four gates 2.2 m apart, small lateral and height offsets.
name: shared_id
gate:
  outer_size: 0.5
  bar_width: 0.05
  marker_size: 0.065
  marker_dictionary: DICT_ARUCO_ORIGINAL
  marker_id: 303
  marker_offset: [0.19, -0.19]
start: {position: [0.0, 0.0, 0.0], yaw_deg: 0.0}
gates:
  - {position: [2.0, 0.0, 1.0], yaw_deg: 0.0}
  - {position: [4.2, 0.4, 1.0], yaw_deg: 5.0}
  - {position: [6.4, 0.3, 1.1], yaw_deg: -10.0}
  - {position: [8.5, -0.3, 0.9], yaw_deg: -15.0}
