"""`tello-race calibrate`: a file a detector can load on success, exit 2 with the reason else."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from race_control.runner import main
from tello_common.calibration import load_calibration
from tello_common.paths import default_camera_file
from tello_sim.chessboard import board_poses, BoardLook, render_board


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    """Ten PNG views of a 9x6 board (0.025 m) through the shipped camera, and a blank one."""
    calib = load_calibration(default_camera_file())
    folder = tmp_path_factory.mktemp("shots")
    rng = np.random.default_rng(5)
    for i, (r, t) in enumerate(board_poses(calib, 10, rng)):
        cv2.imwrite(str(folder / f"shot{i:02d}.png"), render_board(calib, r, t, BoardLook(), rng))
    cv2.imwrite(str(folder / "zz_blank.png"), np.full((720, 960, 3), 120, np.uint8))
    return folder


def test_calibrate_writes_a_loadable_file_and_reports_rejects(shots, tmp_path, capsys):
    out = tmp_path / "tello.yaml"
    code = main(["calibrate", "--images", str(shots), "--board", "9x6", "--square-m", "0.025",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "10 views used, 1 rejected" in text and "zz_blank.png" in text
    calib = load_calibration(out)
    shipped = load_calibration(default_camera_file())
    assert abs(calib.cx - shipped.cx) < 3.0 and abs(calib.fx - shipped.fx) < 3.0
    assert "RMS reprojection error" in out.read_text().splitlines()[1]


@pytest.mark.parametrize(
    "extra, reason",
    [
        (["--board", "9by6"], "COLSxROWS"),
        (["--board", "7x5"], "7x5 board was found in 0 of"),
        (["--square-m", "-1"], "square size"),
        (["--min-images", "20"], "need at least 20"),
    ],
)
def test_bad_input_is_exit_2_with_the_reason(shots, tmp_path, capsys, extra, reason):
    out = tmp_path / "x.yaml"
    code = main(["calibrate", "--images", str(shots), "--out", str(out), *extra])
    assert code == 2
    assert reason in capsys.readouterr().err
    assert not out.exists()


def test_no_images_and_unreadable_files_are_exit_2(tmp_path, capsys):
    assert main(["calibrate", "--images", str(tmp_path / "*.png"), "--out", "x.yaml"]) == 2
    assert "no images in pattern" in capsys.readouterr().err
    (tmp_path / "broken.png").write_bytes(b"not a png")
    assert main(["calibrate", "--images", str(tmp_path), "--out", "x.yaml"]) == 2
    assert "broken.png: cannot be read as an image" in capsys.readouterr().err


def test_missing_required_arguments_exit_2():
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--images", "somewhere"])
    assert exc.value.code == 2
