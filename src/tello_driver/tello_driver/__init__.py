"""DJI Tello SDK 2.0 driver over UDP: H.264 camera, state, cmd_vel to rc, failsafes."""
