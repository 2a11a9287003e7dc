"""The sim's proof of `tello-race calibrate`: a drawn Tello's true camera, recovered.

Under the realism preset `real` the renderer's camera is drawn per seed, off the calibration we
ship by up to ~30 px in the principal point. Chessboard views through that true camera and the
H.264 channel must calibrate back to it; the nominal file must be visibly wrong by the same test.
"""

import cv2
import numpy as np
import pytest

from gate_perception.calibrate import BoardConfig, calibrate
from tello_common import cv_compat
from tello_common.calibration import load_calibration
from tello_common.paths import default_camera_file
from tello_sim.chessboard import channel_views
from tello_sim.reality import draw, preset

pytest.importorskip("av")  # the H.264 channel


def _intrinsics(c) -> np.ndarray:
    return np.array([c.fx, c.fy, c.cx, c.cy])


def _model_error_px(estimate, truth) -> float:
    """Largest pixel offset over the image between where the two models put the same ray."""
    us, vs = np.meshgrid(np.linspace(0, truth.width - 1, 25), np.linspace(0, truth.height - 1, 19))
    pix = np.stack([us.ravel(), vs.ravel()], axis=1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    norm = cv_compat.undistort_points(pix, truth.camera_matrix, truth.distortion, criteria)
    rays = np.hstack([norm.reshape(-1, 2), np.ones((pix.shape[0], 1))])
    back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), estimate.camera_matrix,
                                np.asarray(estimate.distortion, float))
    return float(np.max(np.linalg.norm(back.reshape(-1, 2) - pix.reshape(-1, 2), axis=1)))


def test_a_drawn_tello_camera_is_recovered_through_h264():
    nominal = load_calibration(default_camera_file())
    config = preset("real")
    truth = draw(config, 1, nominal, preset_name="real").render_calibration
    views = channel_views(truth, config, n=20, seed=1)
    result = calibrate(views, BoardConfig())
    errors = np.abs(_intrinsics(result.calibration) - _intrinsics(truth))
    # measured on seeds 1-5: at most 0.85 px (fx fy cx cy), RMS 0.044-0.052 px
    assert np.all(errors < 2.0), errors
    assert result.rms_px < 0.15
    assert len(result.used) == 20
    # the model as a whole, distortion included, over the whole image (corners extrapolated
    # a little beyond the views): 0.46-1.46 px on seeds 1-5, the shipped file 12-32 px
    model_px = _model_error_px(result.calibration, truth)
    nominal_px = _model_error_px(nominal, truth)
    print(f"errors fx fy cx cy {np.round(errors, 2)} px, RMS {result.rms_px:.3f} px, "
          f"model {model_px:.2f} px (shipped file {nominal_px:.1f} px)")
    assert model_px < 3.0
    assert nominal_px > 10.0
