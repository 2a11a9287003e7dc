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


def _write_bag(path: Path, shots: Path, compressed: bool) -> None:
    """Write the shots, each twice, as /tello/image_raw (bgr8) or its JPEGs in a rosbag2."""
    rosbags = pytest.importorskip("rosbags.rosbag2")
    from rosbags.typesys import get_typestore, Stores

    ts = get_typestore(Stores.ROS2_JAZZY)
    image_t = ts.types["sensor_msgs/msg/Image"]
    compressed_t = ts.types["sensor_msgs/msg/CompressedImage"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    msgtype = compressed_t.__msgtype__ if compressed else image_t.__msgtype__
    topic = "/tello/image_raw" + ("/compressed" if compressed else "")
    with rosbags.Writer(path, version=8) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts)
        files = sorted(shots.glob("shot*.png"))
        for i, f in enumerate(f for f in files for _ in range(2)):
            image = cv2.imread(str(f))
            header = header_t(stamp=time_t(sec=i, nanosec=0), frame_id="camera_optical_frame")
            if compressed:
                _, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])
                msg = compressed_t(header=header, format="jpeg", data=jpeg.reshape(-1))
            else:
                h, w = image.shape[:2]
                msg = image_t(header=header, height=h, width=w, encoding="bgr8",
                              is_bigendian=0, step=w * 3, data=image.reshape(-1))
            writer.write(conn, i * 1_000_000_000, ts.serialize_cdr(msg, msgtype))


@pytest.mark.parametrize("compressed", [False, True])
def test_calibrate_from_a_bag_uses_every_nth_frame(shots, tmp_path, capsys, compressed):
    bag = tmp_path / "bag"
    _write_bag(bag, shots, compressed)
    out = tmp_path / "from_bag.yaml"
    code = main(["calibrate", "--from-bag", str(bag), "--every", "2", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "10 views used, 0 rejected" in text  # 20 frames, every 2nd
    shipped = load_calibration(default_camera_file())
    assert abs(load_calibration(out).cx - shipped.cx) < 3.0


def test_a_folder_that_is_no_bag_is_exit_2(tmp_path, capsys):
    assert main(["calibrate", "--from-bag", str(tmp_path), "--out", "x.yaml"]) == 2
    assert "not a rosbag2 folder" in capsys.readouterr().err
    assert main(["calibrate", "--from-bag", str(tmp_path), "--every", "0", "--out", "x"]) == 2
    assert "every must be >= 1" in capsys.readouterr().err
