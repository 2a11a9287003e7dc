"""`tello-race calibrate`: a camera calibration file from chessboard images. No ROS.

    tello-race calibrate (--images DIR_OR_GLOB | --from-bag BAG [--every N]) [--board 9x6]
                         [--square-m 0.025] [--min-images 8] --out FILE.yaml

Exit 0 with the file written, 2 with the reason on bad input (no or unreadable images, mixed
sizes, too few views with the board found, a bad --board, a folder that is no bag).
"""

from __future__ import annotations

import argparse
import sys

from gate_perception.calibrate import (
    BoardConfig,
    calibrate,
    CalibrateError,
    image_paths,
    parse_board,
    read_images,
    write_calibration,
)

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def build_parser() -> argparse.ArgumentParser:
    """Build the `tello-race calibrate` parser (argparse exits 2 on bad arguments)."""
    p = argparse.ArgumentParser(
        prog="tello-race calibrate",
        description="Calibrate the camera (plumb_bob) from images of a printed chessboard and "
        "write a camera_calibration YAML file for gate_detector's camera_file.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--images",
                     help="a folder of images, or a glob such as 'shots/*.png' (quote it)")
    src.add_argument("--from-bag", metavar="BAG",
                     help="a rosbag2 folder (e.g. tello-race's DIR/bag): its image_raw, else "
                          "image_raw/compressed")
    p.add_argument("--every", type=int, default=10,
                   help="with --from-bag: use every N-th frame (consecutive frames of a held "
                        "board are near duplicates)")
    p.add_argument("--board", default="9x6",
                   help="inner corners COLSxROWS (squares per row - 1 x per column - 1)")
    p.add_argument("--square-m", type=float, default=0.025,
                   help="side of one printed square in metres (measure the print)")
    p.add_argument("--min-images", type=int, default=8,
                   help="fewest views with the board found that make a calibration")
    p.add_argument("--camera-name", default="tello_front")
    p.add_argument("--out", required=True, help="the calibration YAML to write")
    return p


def main(argv: list[str]) -> int:
    """Run `tello-race calibrate ...` (argv without 'calibrate'); exit 0, or 2 on bad input."""
    args = build_parser().parse_args(argv)
    try:
        cols, rows = parse_board(args.board)
        board = BoardConfig(cols, rows, args.square_m, args.min_images, args.camera_name)
        if args.from_bag:
            from .calibrate_bag import bag_views
            views = bag_views(args.from_bag, args.every)
        else:
            views = read_images(image_paths(args.images))
        result = calibrate(views, board)
        comment = (
            f"Calibrated by tello-race calibrate from {len(result.used)} views of a "
            f"{cols}x{rows} chessboard ({args.square_m} m squares);\n"
            f"RMS reprojection error {result.rms_px:.3f} px."
        )
        out = write_calibration(args.out, result.calibration, comment)
    except CalibrateError as exc:
        print(f"tello-race calibrate: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for name in result.rejected:
        print(f"rejected (board not found): {name}")
    print(result.summary())
    print(f"wrote {out}")
    return EXIT_OK
