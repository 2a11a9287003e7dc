"""Chessboard calibration core: what it recovers, what it rejects, the file it writes."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from gate_perception.calibrate import (
    BoardConfig,
    calibrate,
    CalibrateError,
    image_paths,
    parse_board,
    read_images,
    write_calibration,
)
from tello_common.calibration import load_calibration
from tello_common.paths import default_camera_file
from tello_sim.chessboard import board_poses, BoardLook, render_board


@pytest.fixture(scope="module")
def shipped():
    return load_calibration(default_camera_file())


@pytest.fixture(scope="module")
def raw_views(shipped):
    """Twelve raw (no codec) views of the default 9x6 board through the shipped camera."""
    rng = np.random.default_rng(7)
    return [
        (f"v{i}", render_board(shipped, r, t, BoardLook(), rng))
        for i, (r, t) in enumerate(board_poses(shipped, 12, rng))
    ]


def test_raw_views_recover_the_camera_to_a_pixel(shipped, raw_views):
    result = calibrate(raw_views, BoardConfig(min_images=8))
    c = result.calibration
    assert (c.width, c.height) == (960, 720)
    errors = np.abs(np.array([c.fx, c.fy, c.cx, c.cy]) - [shipped.fx, shipped.fy, shipped.cx,
                                                         shipped.cy])
    assert np.all(errors < 2.0), errors
    assert result.rms_px < 0.2
    assert len(result.used) == 12 and result.rejected == []


def test_a_view_without_the_board_is_rejected_and_counted(raw_views):
    blank = np.full_like(raw_views[0][1], 128)
    result = calibrate(raw_views[:8] + [("blank", blank)], BoardConfig(min_images=8))
    assert result.rejected == ["blank"] and len(result.used) == 8
    assert "8 views used, 1 rejected" in result.summary()


def test_a_board_with_other_corner_counts_is_not_found(raw_views):
    with pytest.raises(CalibrateError, match=r"7x5 board was found in 0 of 4 images"):
        calibrate(raw_views[:4], BoardConfig(cols=7, rows=5, min_images=3))


def test_too_few_usable_views_is_an_error_naming_the_counts(raw_views):
    with pytest.raises(CalibrateError, match=r"found in 5 of 5 images, need at least 8"):
        calibrate(raw_views[:5], BoardConfig())


def test_mixed_image_sizes_are_an_error_naming_both(raw_views):
    small = cv2.resize(raw_views[1][1], (480, 360))
    with pytest.raises(CalibrateError, match=r"small: image is 480x360, but v0 is 960x720"):
        calibrate([raw_views[0], ("small", small)], BoardConfig())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"cols": 2}, "at least 3x3"),
        ({"rows": 2}, "at least 3x3"),
        ({"square_m": 0.0}, "square size"),
        ({"square_m": float("nan")}, "square size"),
        ({"min_images": 1}, "min_images"),
    ],
)
def test_bad_board_config_is_rejected(kwargs, match):
    with pytest.raises(CalibrateError, match=match):
        BoardConfig(**kwargs)


def test_board_text_parses_and_bad_text_says_the_format():
    assert parse_board("9x6") == (9, 6) and parse_board(" 7X5 ") == (7, 5)
    with pytest.raises(CalibrateError, match="COLSxROWS"):
        parse_board("9-6")


def test_written_file_loads_as_the_same_camera(tmp_path, raw_views):
    result = calibrate(raw_views, BoardConfig())
    path = write_calibration(tmp_path / "sub" / "cam.yaml", result.calibration, "from a test")
    loaded = load_calibration(path)
    assert path.read_text().startswith("# from a test\n")
    np.testing.assert_allclose(loaded.camera_matrix, result.calibration.camera_matrix, atol=1e-5)
    np.testing.assert_allclose(loaded.distortion, result.calibration.distortion, atol=1e-6)
    assert loaded.distortion_model == "plumb_bob" and loaded.projection_matrix.shape == (3, 4)
    assert (loaded.width, loaded.height) == (960, 720)


def test_image_paths_from_a_folder_or_a_glob_and_errors(tmp_path: Path):
    for name in ("b.png", "a.jpg", "notes.txt"):
        (tmp_path / name).write_bytes(b"x")
    assert [p.name for p in image_paths(str(tmp_path))] == ["a.jpg", "b.png"]
    assert [p.name for p in image_paths(str(tmp_path / "*.png"))] == ["b.png"]
    with pytest.raises(CalibrateError, match="no images in pattern"):
        image_paths(str(tmp_path / "*.bmp"))
    with pytest.raises(CalibrateError, match=r"a.jpg: cannot be read as an image"):
        list(read_images(image_paths(str(tmp_path))))
