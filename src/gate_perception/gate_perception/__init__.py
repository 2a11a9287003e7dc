"""ArUco gate detection and PnP: the nearest gate's pose from the camera image."""
