"""Camera calibration files: the shipped one loads; broken ones give one clear error."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from tello_common.calibration import CalibrationError, load_calibration
from tello_common.paths import default_camera_file, params_dir, resolve_param_path


def test_shipped_calibration_is_the_papers():
    calib = load_calibration(default_camera_file())
    assert (calib.width, calib.height) == (960, 720)
    assert calib.fx == pytest.approx(910.9215) and calib.cy == pytest.approx(358.7842)
    np.testing.assert_allclose(
        calib.distortion, [0.021954, -0.406567, 0.004516, 0.002360, 1.030880]
    )
    assert calib.projection_matrix.shape == (3, 4)
    assert calib.is_valid()


def _write(tmp_path: Path, doc) -> Path:
    path = tmp_path / "cam.yaml"
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda d: d.pop("camera_matrix"), "camera_matrix"),
        (lambda d: d["camera_matrix"].update(data=[1, 2, 3]), "camera_matrix.data"),
        (lambda d: d["camera_matrix"].update(data=["x"] * 9), "camera_matrix.data"),
        (lambda d: d.update(image_width=-5), "image_width"),
        (lambda d: d["camera_matrix"]["data"].__setitem__(0, 0.0), "camera_matrix"),
        (lambda d: d.update(distortion_model="fisheye9"), "distortion_model"),
        (
            lambda d: d["distortion_coefficients"]["data"].__setitem__(0, float("nan")),
            "distortion_coefficients",
        ),
    ],
)
def test_bad_calibration_names_the_key(tmp_path, mutate, key):
    doc = yaml.safe_load(default_camera_file().read_text())
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(CalibrationError) as err:
        load_calibration(path)
    assert str(path) in str(err.value) and key in str(err.value)


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(CalibrationError, match="cannot read"):
        load_calibration(tmp_path / "missing.yaml")
    with pytest.raises(CalibrationError, match="not valid YAML"):
        load_calibration(_write(tmp_path, "camera_matrix: [unclosed"))
    with pytest.raises(CalibrationError, match="mapping"):
        load_calibration(_write(tmp_path, "- just a list"))


def test_param_paths_resolve_in_the_checkout(tmp_path, monkeypatch):
    assert (params_dir() / "tracks" / "three_gates.yaml").is_file()
    assert (
        resolve_param_path("three_gates.yaml", "tracks")
        == params_dir() / "tracks" / "three_gates.yaml"
    )
    # a bare track name, as in `tello-race sim --track three_gates`
    tracks = params_dir() / "tracks"
    assert resolve_param_path("three_gates", "tracks") == tracks / "three_gates.yaml"
    assert resolve_param_path("no_such_track", "tracks") == tracks / "no_such_track"
    own = tmp_path / "mine.yaml"
    own.write_text("x: 1")
    assert resolve_param_path(str(own), "tracks") == own
    monkeypatch.setenv("TELLO_RACING_PARAMS", str(tmp_path))
    assert params_dir() == tmp_path
