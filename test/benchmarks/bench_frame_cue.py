"""The frame cue: pose error per distance, the closest pose, and what it costs the detector.

An approach to gate 0 of three_gates_markerless.yaml (and of three_gates.yaml, with markers)
along its normal from 2.6 m to 0.3 m, 2 cm a frame (~0.6 m/s at 30 fps), 5 cm off its centre
line, rendered in both lighting presets. Per 0.1-0.5 m distance bin: the median and worst
position error (mm) and yaw error (deg) against the truth, the median CPU time of detect()
(ms, frame cue on), and the closest distance with a pose. The cost: detect() on the same
frames with the frame cue on and off, in the same run, as CPU time of this process
(time.process_time: a loaded machine stretches wall time, not it).

    nice -n 19 .venv/bin/python test/benchmarks/bench_frame_cue.py
"""

from __future__ import annotations

from dataclasses import replace
import math
import statistics
import sys
import time

import numpy as np

from gate_perception.config import config_for_track
from gate_perception.detector import GateDetector
from tello_common.calibration import load_calibration
from tello_common.paths import default_camera_file, params_dir
from tello_common.track import load_track
from tello_sim.camera import CameraRenderer, gate_pose_in_optical

BINS = ((2.0, 2.6), (1.5, 2.0), (1.0, 1.5), (0.7, 1.0), (0.5, 0.7), (0.4, 0.5), (0.3, 0.4))
LATERAL_M, BELOW_M = 0.05, 0.03


def approach(track_name: str, lighting: str, seed: int = 3):
    """Yield (distance along the normal, image, true centre, true rotation) frames."""
    track = load_track(params_dir() / "tracks" / track_name)
    cal = load_calibration(default_camera_file())
    renderer = CameraRenderer(track, cal, lighting=lighting, seed=seed)
    gate = track.gates[0]
    for d in np.arange(2.6, 0.29, -0.02):
        pos = gate.position - d * gate.normal + LATERAL_M * gate.right
        pos = pos - np.array([0.0, 0.0, BELOW_M])
        yaw = gate.yaw_rad + 0.03
        image = renderer.render(pos, yaw, velocity_world=0.6 * gate.normal)
        p, r = gate_pose_in_optical(gate, pos, yaw)
        yield float(d), image, p, r


def detector(track_name: str, **overrides) -> GateDetector:
    """Return the race's detector on this track (expected gate 0), with `overrides`."""
    cal = load_calibration(default_camera_file())
    cfg = config_for_track(params_dir() / "tracks" / track_name,
                           {"selection": "expected_id", "expected_id": 0, "frame_cue": True})
    return GateDetector(replace(cfg, **overrides), cal.camera_matrix, cal.distortion)


def yaw_error_deg(r: np.ndarray, truth: np.ndarray) -> float:
    """Return the rotation's yaw (about the camera's vertical) off the truth, degrees."""
    d = r @ truth.T
    return math.degrees(math.atan2(d[0, 2], d[0, 0]))


def run(track_name: str, lighting: str) -> dict:
    """Fly the approach with the frame cue on and off; return the errors and the costs."""
    frames = list(approach(track_name, lighting))
    on, off = detector(track_name), detector(track_name, frame_cue=False) if (
        "markerless" not in track_name
    ) else None
    rows = []
    ms_on, ms_off = [], []
    for d, image, p, r in frames:
        t0 = time.process_time()
        res = on.detect(image)
        ms_on.append((time.process_time() - t0) * 1e3)
        if off is not None:
            t0 = time.process_time()
            res_off = off.detect(image)
            ms_off.append((time.process_time() - t0) * 1e3)
        else:
            res_off = None
        g = res.chosen
        rows.append((
            d,
            None if g is None else float(np.linalg.norm(g.position_m - p)) * 1e3,
            None if g is None else yaw_error_deg(g.rotation, r),
            None if g is None else g.source,
            None if res_off is None else res_off.chosen is not None,
            ms_on[-1],
        ))
    return {"rows": rows, "ms_on": ms_on, "ms_off": ms_off}


def report(track_name: str, lighting: str, out: dict) -> None:
    """Print the table of one run."""
    rows = out["rows"]
    print(f"\n{track_name} {lighting}: distance bin | poses | pos err mm median/max | "
          "|yaw err| deg median/max | sources | CPU ms median"
          + (" | marker-only poses" if out["ms_off"] else ""))
    for lo, hi in BINS:
        b = [row for row in rows if lo <= row[0] < hi]
        got = [row for row in b if row[1] is not None]
        if not b:
            continue
        pe = [row[1] for row in got]
        ye = [abs(row[2]) for row in got]
        srcs = sorted({row[3] for row in got})
        line = (f"  {lo:.1f}-{hi:.1f} m | {len(got)}/{len(b)} | "
                + (f"{statistics.median(pe):.0f}/{max(pe):.0f} | "
                   f"{statistics.median(ye):.1f}/{max(ye):.1f} | {','.join(srcs)}"
                   if got else "- | - | -")
                + f" | {statistics.median(row[5] for row in b):.1f}")
        if out["ms_off"]:
            line += f" | {sum(1 for row in b if row[4])}/{len(b)}"
        print(line)
    have = [row[0] for row in rows if row[1] is not None]
    gap = next((row[0] for row in rows if row[1] is None and row[0] > min(have, default=9)),
               None)
    print(f"  closest distance with a pose: {min(have, default=float('nan')):.2f} m"
          + (f" (first gap at {gap:.2f} m)" if gap is not None else " (no gap above it)"))
    print(f"  detect CPU ms median: frame cue on {statistics.median(out['ms_on']):.2f}"
          + (f", off {statistics.median(out['ms_off']):.2f}" if out["ms_off"] else ""))


def main() -> int:
    for track_name in ("three_gates_markerless.yaml", "three_gates.yaml"):
        for lighting in ("daylight", "artificial"):
            report(track_name, lighting, run(track_name, lighting))
    return 0


if __name__ == "__main__":
    sys.exit(main())
