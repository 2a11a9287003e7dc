"""Perception benchmark: our gate detector vs the paper's pipeline (gate_perception.baseline).

1. Speed and recall on one recorded sequence: smooth scripted flights through
   params/tracks/three_gates.yaml (take-off hover, a look away at the wall with no marker in
   view, then approach and fly through each gate), rendered once per lighting preset by
   tello_sim.camera.CameraRenderer and cached under out/bench/perception_frames/. Both
   detectors run the frames in order (ours tracks); per frame the best of `repeats` timed runs
   counts (the machine is shared). Recall = frames with a correct detection of the target (the
   next gate to pass) / frames where its marker is fully visible, from projecting its corners.
   A detection is correct when it carries the target's id and its gate centre is within
   max(0.1 m, 10 % of the distance) of the truth.
2. Accuracy (the paper's Tables I-II against ground truth): random drone poses 0.6-2.5 m from
   gate 0, +-30 deg relative yaw, marker fully in view, both presets; each image detected from
   scratch (no tracking); mean absolute error of the gate centre (mm, optical x/y/z) and of the
   gate orientation (deg; roll about the optical z axis, pitch about x, yaw about y, from the
   rotation vector of R_est R_true^T).
3. Levers: the same sequence with the speed levers switched on one after another. Along the
   sequence the gate centre error of every correct detection is also averaged, so the
   tracking levers (whose corners never come from a from-scratch detection) are held to the
   truth too, not only the from-scratch poses of part 2.
4. Real photographs (test/data/real_photos: six photos, 87 DICT_6X6_250 markers, labels):
   both detectors from scratch on each photo, interleaved, best of `repeats` x 5 runs;
   recall of the labelled markers, false ids (ids not in the photo) and ms per photo.

Realism (`--realism real`, the default; `ideal` is the kind world the earlier numbers were
measured in). Under `real` the unknowns of one drone are drawn from `--seed` by
tello_sim.reality.draw (seed 1 by default, as tello-race sim): the sequence is rendered with the
drawn render calibration (off the nominal one as two published Tello calibrations differ) and
camera mount pitch, the body tilts with the acceleration of the scripted flight
(tello_sim.command_path.Attitude), and each lighting's frames go in order through the video
channel (tello_sim.channel.VideoChannel: the emulator's libx264 at the Tello's bit rate and
keyframe interval, burst datagram loss, the driver's reassembly and decoder, frames dropped on
the receiving side). Both detectors get the NOMINAL calibration, as on a real drone; truth
(which marker is fully visible, the true gate pose in the optical frame) comes from the true
pose, the attitude and the render camera. A frame the channel does not deliver reaches no
detector: it is excluded from recall for both (it says nothing about either detector, and
counting it would add the same misses to both), the tracking detectors see the gap as a real
stream has it, and the count of such frames is reported with the recall that counts them as
misses. Latency is not simulated here: it delays a frame but does not change what a detector
finds in it. Part 2 under `real`: each pose is a short static burst (BURST_FRAMES renders of the
hovering drone, each with its own sensor noise) through H.264 without loss or drops, the last
decoded frame detected (a P-frame, as most frames of a real stream); an extra column renders the
same poses with the nominal camera, to separate the calibration mismatch from the codec.
With --calibrate, part 2 also runs both detectors with the calibration `tello-race calibrate`
finds from CALIBRATION_VIEWS chessboard views of the render camera through the same channel
(tello_sim.chessboard), as a user calibrates a real drone: the truth never reaches a detector.

    nice -n 19 .venv/bin/python test/benchmarks/bench_perception.py [--quick]
        [--realism real|ideal] [--seed N] [--skip sequence|accuracy|photos ...] [--calibrate]
writes out/bench/perception.json (perception_quick.json for --quick, _ideal under ideal, and
the parts run appended when some are skipped). Each part prints its table when it is done.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import hashlib
import json
import math
from pathlib import Path
import sys
import time

import cv2
import numpy as np

from tello_sim.channel import VideoChannel
from tello_sim.command_path import Attitude
from tello_sim.reality import draw, preset, RealismConfig, RealityDraw

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "src" / "gate_perception"))
sys.path.insert(0, str(REPO / "test"))

from gate_perception.baseline import BaselineDetector  # noqa: E402
from gate_perception.detector import DetectorConfig, GateDetector  # noqa: E402
from real_photos import DICTIONARY as PHOTO_DICTIONARY  # noqa: E402
from real_photos import load_all as load_photos  # noqa: E402
from tello_common.calibration import load_calibration  # noqa: E402
from tello_common.track import load_track  # noqa: E402
from tello_sim.camera import CameraRenderer, gate_pose_in_optical, world_to_optical  # noqa: E402

TRACK = REPO / "params" / "tracks" / "three_gates.yaml"
CAMERA = REPO / "params" / "camera" / "tello_960x720.yaml"
OUT = REPO / "out" / "bench"
PRESETS = ("daylight", "artificial")
PAPER_MM = {"x": 14.91, "y": 6.27, "z": 10.18}
PAPER_DEG = {"roll": 3.14, "pitch": 1.41, "yaw": 1.18}
RATE_HZ = 30.0
PARTS = ("sequence", "accuracy", "photos")
BURST_FRAMES = 5  # part 2 under real: the detected frame is the 5th of a static burst (P-frame)
#: what the frames depend on besides the script and the renderer: the realism chain's sources
CHAIN_SOURCES = (
    REPO / "src" / "tello_sim" / "tello_sim" / "reality.py",
    REPO / "src" / "tello_sim" / "tello_sim" / "channel.py",
    REPO / "src" / "tello_sim" / "tello_sim" / "command_path.py",
    REPO / "src" / "tello_sim" / "tello_sim" / "emulator_video.py",
    REPO / "src" / "tello_common" / "tello_common" / "h264.py",
)


@dataclass(frozen=True)
class World:
    """The world the frames come from: a realism preset and the unknowns drawn for one drone."""

    name: str  # ideal | real
    seed: int
    config: RealismConfig
    draw: RealityDraw

    @property
    def camera_pitch_rad(self) -> float:
        """Return the true camera mount pitch (+ down) the renderer and the truth use."""
        return math.radians(self.draw.camera_pitch_deg)

    def as_report(self) -> dict:
        """Return what perception.json records of the world."""
        report = self.draw.as_report()
        return {
            "preset": self.name,
            "seed": self.seed,
            "camera_pitch_deg": report["camera_pitch_deg"],
            "render_calibration": report["render_calibration"],
        }


def make_world(name: str, seed: int, calib) -> World:
    """Return the named realism preset with its unknowns drawn from `seed`."""
    config = preset(name)
    return World(name, seed, config, draw(config, seed, calib, preset_name=name))


# --- the scripted flight -------------------------------------------------------------------------
def _catmull_rom(points: np.ndarray, samples_per_m: float) -> np.ndarray:
    out = []
    pts = np.vstack([points[0], points, points[-1]])
    for i in range(1, len(pts) - 2):
        p0, p1, p2, p3 = pts[i - 1], pts[i], pts[i + 1], pts[i + 2]
        n = max(2, int(np.linalg.norm(p2 - p1) * samples_per_m))
        for s in np.linspace(0.0, 1.0, n, endpoint=False):
            out.append(
                0.5
                * (
                    (2 * p1)
                    + (-p0 + p2) * s
                    + (2 * p0 - 5 * p1 + 4 * p2 - p3) * s * s
                    + (-p0 + 3 * p1 - 3 * p2 + p3) * s**3
                )
            )
    out.append(points[-1])
    return np.array(out)


def flight(track, speed_mps: float) -> list[tuple[np.ndarray, float, np.ndarray, float]]:
    """(position, yaw, velocity, yaw rate) per frame at RATE_HZ."""
    poses: list[tuple[np.ndarray, float]] = []
    start = track.start_position + np.array([0.0, 0.0, 1.0])
    yaw0 = track.start_yaw_rad
    # hover, then look away at the side wall and back: frames with no marker at all
    for _ in range(10):
        poses.append((start.copy(), yaw0))
    for a in np.concatenate([np.linspace(0, 1.6, 24), np.full(8, 1.6), np.linspace(1.6, 0, 24)]):
        poses.append((start.copy(), yaw0 + float(a)))
    way = [start]
    for g in track.gates:
        way += [
            g.from_gate_frame(-1.2, 0.0, 0.0),
            g.from_gate_frame(-0.5, 0.0, 0.0),
            g.position,
            g.from_gate_frame(0.4, 0.0, 0.0),
        ]
    path = _catmull_rom(np.array(way), samples_per_m=RATE_HZ / speed_mps)
    for i in range(len(path)):
        d = path[min(i + 3, len(path) - 1)] - path[max(i - 3, 0)]
        poses.append(
            (path[i], math.atan2(d[1], d[0]) if np.linalg.norm(d[:2]) > 1e-6 else poses[-1][1])
        )
    out = []
    for i, (p, yaw) in enumerate(poses):
        q, yq = poses[min(i + 1, len(poses) - 1)]
        dyaw = math.atan2(math.sin(yq - yaw), math.cos(yq - yaw))
        out.append((p, yaw, (q - p) * RATE_HZ, dyaw * RATE_HZ))
    return out


def target_gate(track, position: np.ndarray, passed: int) -> int:
    """Index of the next gate to pass (the referee's notion, simplified: crossed the plane)."""
    while passed < len(track.gates) and track.gates[passed].to_gate_frame(position)[0] > 0:
        passed += 1
    return passed


def marker_corners_px(
    gate, position, yaw, calib, roll: float = 0.0, pitch: float = 0.0, camera_pitch: float = 0.0
) -> np.ndarray | None:
    """Projected marker corners (TL TR BR BL), or None when not fully visible from the front.

    `calib` is the camera that takes the picture (the render camera), the attitude and the
    mount pitch (rad) are the true ones.
    """
    r, t = world_to_optical(position, yaw, roll, pitch, camera_pitch)
    h = gate.marker_size / 2
    pts = np.array(
        [
            r @ (gate.marker_center + a * gate.right + b * gate.up) + t
            for a, b in ((-h, h), (h, h), (h, -h), (-h, -h))
        ]
    )
    if np.any(pts[:, 2] < 0.1):
        return None
    normal_opt = r @ (-gate.normal)
    if normal_opt @ (-pts.mean(axis=0) / np.linalg.norm(pts.mean(axis=0))) < math.cos(
        math.radians(75)
    ):
        return None  # seen edge-on or from behind
    ip, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), calib.camera_matrix, calib.distortion)
    ip = ip.reshape(4, 2)
    if np.any(ip < 2) or np.any(ip[:, 0] > calib.width - 3) or np.any(ip[:, 1] > calib.height - 3):
        return None
    return ip


def attitudes(poses, config: RealismConfig) -> list[tuple[float, float]]:
    """(pitch, roll) per frame of the scripted flight: the tilt its acceleration implies.

    The script's velocity jumps where its spline segments meet, which no Tello flies: its
    velocity follows a command through a lag (the preset's time_constant_xy_s), so the
    acceleration is that of the script's velocity through the same lag. The body follows the
    acceleration through the sim's attitude lag (level when the preset has no attitude).
    """
    model = Attitude(config.attitude_time_constant_s, config.max_tilt_deg, config.attitude)
    lag_s = config.time_constant_xy_s or 0.0
    k = 1.0 - math.exp(-1.0 / (RATE_HZ * lag_s)) if lag_s > 0 else 1.0
    out = []
    flown = np.array(poses[0][2], dtype=float)
    for _, yaw, v, _ in poses:
        accel = (v - flown) * k * RATE_HZ
        flown = flown + (v - flown) * k
        model.update(accel, yaw, 1.0 / RATE_HZ, airborne=True)
        out.append((model.pitch_rad, model.roll_rad))
    return out


def render_sequence(track, calib, quick: bool, world: World) -> list[dict]:
    """Render (and send through the world's video channel) the sequence, or load it cached.

    Each frame's meta: the true pose and attitude, the target gate, the gates whose marker is
    fully visible to the render camera, and `file` None when the channel delivered nothing.
    """
    speed = 1.2 if quick else 0.6
    src = (
        (REPO / "src" / "tello_sim" / "tello_sim" / "camera.py").read_bytes()
        + TRACK.read_bytes()
        + (REPO / "src" / "tello_sim" / "tello_sim" / "render_textures.py").read_bytes()
        + Path(__file__)
        .read_bytes()
        # the markers spelt in two parts, so this literal does not end the hashed span early
        .split(b"# --- the scripted " + b"flight")[1]
        .split(b"# --- end of " + b"flight")[0]
        + b"".join(path.read_bytes() for path in CHAIN_SOURCES)
        + CAMERA.read_bytes()
    )
    key = hashlib.sha1(src + f"{speed} {world.name} {world.seed}".encode()).hexdigest()[:12]
    folder = OUT / "perception_frames" / f"{world.name}_seed{world.seed}_{key}"
    meta_path = folder / "meta.json"
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        print(f"sequence: {len(meta)} cached frames in {folder}")
        return [dict(m, image=folder / m["file"] if m["file"] else None) for m in meta]
    folder.mkdir(parents=True, exist_ok=True)
    meta = []
    started = time.monotonic()
    render_calib, camera_pitch = world.draw.render_calibration, world.camera_pitch_rad
    poses = flight(track, speed)
    tilts = attitudes(poses, world.config)
    for n_preset, lighting in enumerate(PRESETS):
        renderer = CameraRenderer(
            track, render_calib, lighting=lighting, seed=7, camera_pitch_rad=camera_pitch
        )
        channel = None
        if world.config.h264 or world.config.frame_drop > 0:
            channel = VideoChannel(
                world.config,
                render_calib.width,
                render_calib.height,
                RATE_HZ,
                seed=world.draw.channel_seed + n_preset,
            )
        passed = 0
        for i, ((p, yaw, v, yaw_rate), (pitch, roll)) in enumerate(zip(poses, tilts)):
            image = renderer.render(
                p, yaw, roll_rad=roll, pitch_rad=pitch, velocity_world=v, yaw_rate_radps=yaw_rate
            )
            damaged = False
            if channel is not None:
                before = channel.frames_damaged
                image = channel.transmit(image)
                damaged = channel.frames_damaged > before
            name = None
            if image is not None:
                name = f"{lighting}_{i:04d}.png"
                cv2.imwrite(str(folder / name), image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
            passed = target_gate(track, p, passed)
            visible = [
                g.index
                for g in track.gates
                if marker_corners_px(g, p, yaw, render_calib, roll, pitch, camera_pitch)
                is not None
            ]
            meta.append(
                {
                    "file": name,
                    "preset": lighting,
                    "index": i,
                    "position": p.tolist(),
                    "yaw": yaw,
                    "pitch": pitch,
                    "roll": roll,
                    "camera_pitch": camera_pitch,
                    "damaged": damaged,
                    "target": passed if passed < len(track.gates) else None,
                    "visible": visible,
                }
            )
    meta_path.write_text(json.dumps(meta))
    print(
        f"sequence: rendered {len(meta)} frames in {time.monotonic() - started:.0f} s -> {folder}"
    )
    return [dict(m, image=folder / m["file"] if m["file"] else None) for m in meta]


# --- end of flight


def true_gate_pose(gate, frame: dict) -> tuple[np.ndarray, np.ndarray]:
    """Return the true (centre, R_gate_to_opt) of `gate` in the optical frame of `frame`."""
    return gate_pose_in_optical(
        gate,
        np.asarray(frame["position"]),
        frame["yaw"],
        frame.get("roll", 0.0),
        frame.get("pitch", 0.0),
        frame.get("camera_pitch", 0.0),
    )


def correct(result, gate, frame: dict) -> bool:
    """Return whether `result` holds `gate`'s id with its centre near the truth."""
    p_true, _ = true_gate_pose(gate, frame)
    tol = max(0.1, 0.1 * float(np.linalg.norm(p_true)))
    return any(
        g.marker_id == gate.marker_id and np.linalg.norm(g.position_m - p_true) < tol
        for g in result.gates
    )


def position_error_mm(result, gate, frame: dict) -> np.ndarray:
    """|x|, |y|, |z| error (mm, optical) of the detection of `gate` nearest its true centre."""
    p_true, _ = true_gate_pose(gate, frame)
    g = min(
        (g for g in result.gates if g.marker_id == gate.marker_id),
        key=lambda g: float(np.linalg.norm(g.position_m - p_true)),
    )
    return np.abs(g.position_m - p_true) * 1e3


def smeared(frames: list[dict], gop: int) -> np.ndarray:
    """Frames from one with a lost datagram up to the next keyframe (approximate: every `gop`).

    A lost datagram damages its frame and, through the references, the frames after it until
    the encoder's next keyframe; the channel counts only the first.
    """
    out = np.zeros(len(frames), dtype=bool)
    bad = False
    for i, f in enumerate(frames):
        if f.get("index", i) % gop == 0:
            bad = False
        bad = bad or f.get("damaged", False)
        out[i] = bad
    return out


def run_sequences(makers: dict, frames, images, track, repeats: int, gop: int) -> dict[str, dict]:
    """Run every detector on every delivered frame, interleaved frame by frame.

    Interleaved so a burst of load from other processes hits all of them alike; each detector
    keeps its own tracking state per preset; per frame the best of `repeats` passes counts.
    A frame the channel dropped (image None) reaches no detector and leaves recall (both).
    Returns per detector: times, recall, categories.
    """
    names = list(makers)
    delivered = np.array([img is not None for img in images])
    times = {n: np.full(len(frames), np.inf) for n in names}
    hits = {n: np.zeros(len(frames), dtype=bool) for n in names}
    errors_mm = {n: [] for n in names}  # gate centre error of each correct detection
    for rep in range(repeats):
        detectors: dict[tuple[str, str], object] = {}
        for i, (f, img) in enumerate(zip(frames, images)):
            if img is None:
                continue
            order = names if (i + rep) % 2 == 0 else names[::-1]
            for n in order:
                det = detectors.get((n, f["preset"]))
                if det is None:
                    det = detectors[(n, f["preset"])] = makers[n]()
                result = det.detect(img)
                times[n][i] = min(times[n][i], result.detect_ms)
                tgt = f["target"]
                if rep == 0 and tgt is not None and tgt in f["visible"]:
                    hits[n][i] = correct(result, track.gates[tgt], f)
                    if hits[n][i]:
                        errors_mm[n].append(position_error_mm(result, track.gates[tgt], f))
    visible = np.array([f["target"] is not None and f["target"] in f["visible"] for f in frames])
    eligible = visible & delivered
    smear = smeared(frames, gop) & eligible
    n_vis = np.array([len(f["visible"]) for f in frames])
    cat = {"none": n_vis == 0, "one": n_vis == 1, "several": n_vis >= 2}
    out = {}
    for n in names:
        t = times[n][delivered]
        out[n] = {
            "ms_mean": float(t.mean()),
            "ms_p50": float(np.median(t)),
            "ms_max": float(t.max()),
            "ms_by_markers": {
                k: (float(times[n][m & delivered].mean()) if (m & delivered).any() else None)
                for k, m in cat.items()
            },
            "frames_by_markers": {k: int((m & delivered).sum()) for k, m in cat.items()},
            "recall": float(hits[n][eligible].mean()) if eligible.any() else float("nan"),
            # the same hits over every frame with the target visible, drops counted as misses
            "recall_drops_as_misses": (
                float(hits[n][visible].mean()) if visible.any() else float("nan")
            ),
            "recall_smeared": float(hits[n][smear].mean()) if smear.any() else None,
            "recall_clean": (
                float(hits[n][eligible & ~smear].mean()) if (eligible & ~smear).any() else None
            ),
            "tracked_pose_mae_mm": (
                np.mean(errors_mm[n], axis=0).round(2).tolist() if errors_mm[n] else None
            ),
            "eligible": int(eligible.sum()),
            "eligible_dropped": int((visible & ~delivered).sum()),
            "eligible_smeared": int(smear.sum()),
            "frames_delivered": int(delivered.sum()),
        }
    return out


def accuracy_poses(
    track, calib, n: int, rng, camera_pitch: float = 0.0
) -> list[tuple[np.ndarray, float]]:
    """Random hovering poses before gate 0 whose marker `calib` (the render camera) sees whole."""
    gate = track.gates[0]
    out = []
    while len(out) < n:
        d = rng.uniform(0.6, 2.5)
        bearing = rng.uniform(-0.6, 0.6)
        direction = np.array(
            [math.cos(gate.yaw_rad + bearing), math.sin(gate.yaw_rad + bearing), 0.0]
        )
        pos = gate.marker_center - d * direction
        pos[2] = gate.marker_center[2] + rng.uniform(-0.2, 0.2)
        yaw = gate.yaw_rad + bearing + rng.uniform(-0.35, 0.35)
        rel = math.atan2(math.sin(yaw - gate.yaw_rad), math.cos(yaw - gate.yaw_rad))
        if abs(rel) > math.radians(30):
            continue
        if marker_corners_px(gate, pos, yaw, calib, camera_pitch=camera_pitch) is None:
            continue
        p_true, _ = gate_pose_in_optical(gate, pos, yaw, camera_pitch_rad=camera_pitch)
        if not 0.6 <= np.linalg.norm(p_true) <= 2.5:
            continue
        out.append((pos, yaw))
    return out


def hover_image(renderer, pos, yaw, config: RealismConfig) -> np.ndarray:
    """Return what a hovering drone delivers: raw, or the last of a static burst via H.264.

    No datagram loss or drops here (part 1 measures what they cost): the pose is measured on
    a frame that arrived whole. A fresh encoder per pose, so each burst starts on a keyframe
    and the detected frame is a P-frame, as most frames of a real stream are.
    """
    if not config.h264:
        return renderer.render(pos, yaw)
    channel = VideoChannel(
        replace(config, datagram_loss=0.0, frame_drop=0.0),
        renderer.width,
        renderer.height,
        RATE_HZ,
        seed=0,
    )
    image = None
    for _ in range(BURST_FRAMES):
        image = channel.transmit(renderer.render(pos, yaw))
    if image is None:
        raise RuntimeError("the H.264 channel delivered nothing for a lossless static burst")
    return image


ACCURACY_VARIANTS = {
    "no edge refinement (cornerSubPix corners)": {"edge_refine": False},
    "no upright prior (IPPE blend by fit only)": {"upright_prior": False},
}
#: under real: ours on the same poses rendered with the nominal camera (the codec alone)
NOMINAL_CAMERA = "nominal camera (no calibration mismatch)"
#: --calibrate: both detectors given the calibration tello-race calibrate finds in the sim
CALIBRATED = {"ours": "ours, calibrated", "baseline": "baseline, calibrated"}
CALIBRATION_VIEWS = 20  # chessboard views through the video channel, as the README tells users


def pose_errors(gate, result, pos, yaw, camera_pitch: float) -> np.ndarray | None:
    """|x| |y| |z| (mm) and |roll| |pitch| |yaw| (deg) of the gate's detection, or None."""
    found = [g for g in result.gates if g.marker_id == gate.marker_id]
    if not found:
        return None
    g = found[0]
    p_true, r_true = gate_pose_in_optical(gate, pos, yaw, camera_pitch_rad=camera_pitch)
    rv = cv2.Rodrigues(g.rotation @ r_true.T)[0].reshape(3)
    return np.r_[np.abs(g.position_m - p_true) * 1e3, np.degrees(np.abs([rv[2], rv[0], rv[1]]))]


def accuracy(
    track, calib, n_per_preset: int, config: DetectorConfig, world: World, calibrated=None
) -> dict:
    """Tables I-II: each detector from scratch on random hovering poses, both lightings.

    The images come from the world's render camera (through H.264 under real); every detector
    is given the nominal calibration `calib`, and with `calibrated` (a CameraCalibration found
    from chessboard views, never the truth) both detectors also run with that one.
    """
    gate = track.gates[0]
    k, dist = calib.camera_matrix, calib.distortion
    render_calib, camera_pitch = world.draw.render_calibration, world.camera_pitch_rad
    makers = {
        "ours": lambda: GateDetector(config, k, dist),
        "baseline": lambda: BaselineDetector(config, k, dist),
    }
    for name, change in ACCURACY_VARIANTS.items():
        makers[name] = lambda change=change: GateDetector(replace(config, **change), k, dist)
    if calibrated is not None:
        kc, dc = calibrated.camera_matrix, calibrated.distortion
        makers[CALIBRATED["ours"]] = lambda: GateDetector(config, kc, dc)
        makers[CALIBRATED["baseline"]] = lambda: BaselineDetector(config, kc, dc)
    mismatched = render_calib is not calib
    names = list(makers) + ([NOMINAL_CAMERA] if mismatched else [])
    errs: dict[str, list] = {name: [] for name in names}
    detected = dict.fromkeys(names, 0)
    total = 0
    for lighting in PRESETS:
        renderer = CameraRenderer(
            track, render_calib, lighting=lighting, seed=11, camera_pitch_rad=camera_pitch
        )
        nominal = (
            CameraRenderer(track, calib, lighting=lighting, seed=11, camera_pitch_rad=camera_pitch)
            if mismatched
            else None
        )
        rng = np.random.default_rng(3)
        for pos, yaw in accuracy_poses(track, render_calib, n_per_preset, rng, camera_pitch):
            image = hover_image(renderer, pos, yaw, world.config)
            total += 1
            results = {name: make().detect(image) for name, make in makers.items()}
            if nominal is not None:
                image = hover_image(nominal, pos, yaw, world.config)
                results[NOMINAL_CAMERA] = makers["ours"]().detect(image)
            for name, result in results.items():
                e = pose_errors(gate, result, pos, yaw, camera_pitch)
                if e is not None:
                    detected[name] += 1
                    errs[name].append(e)
    out = {"samples": total}
    for name, e in errs.items():
        e = np.array(e).reshape(-1, 6)
        out[name] = {
            "detected": detected[name],
            "pose_mae_mm": dict(zip("xyz", (float(v) for v in e[:, :3].mean(axis=0)))),
            "angle_mae_deg": dict(
                zip(("roll", "pitch", "yaw"), (float(v) for v in e[:, 3:].mean(axis=0)))
            ),
        }
    return out


def self_calibration(world: World, seed: int, result: dict):
    """Calibrate the world's camera as a user would: chessboard views through the channel.

    The views come from the render (true) camera, through H.264 under real; the detectors get
    only what `tello-race calibrate`'s core makes of them. Records it in `result`.
    """
    from gate_perception.calibrate import calibrate
    from tello_sim.chessboard import channel_views

    t0 = time.perf_counter()
    views = channel_views(
        world.draw.render_calibration, world.config, n=CALIBRATION_VIEWS, seed=seed
    )
    fitted = calibrate(views)
    c, truth = fitted.calibration, world.draw.render_calibration
    errors = {
        name: getattr(c, name) - getattr(truth, name) for name in ("fx", "fy", "cx", "cy")
    }
    print(
        f"\nSelf-calibration ({len(views)} chessboard views through the channel, "
        f"{time.perf_counter() - t0:.1f} s): {fitted.summary()}; off the render camera by "
        + " ".join(f"{n} {v:+.2f}" for n, v in errors.items())
        + " px"
    )
    result["self_calibration"] = {
        "views": len(views),
        "used": len(fitted.used),
        "rms_px": fitted.rms_px,
        "camera_matrix": np.asarray(c.camera_matrix).tolist(),
        "distortion": np.ravel(c.distortion).tolist(),
        "error_vs_render_px": errors,
    }
    return c


def real_photos(repeats: int) -> dict:
    """Ours and the paper's pipeline on the real photographs, each photo from scratch."""
    config = DetectorConfig(dictionary=PHOTO_DICTIONARY)
    out = {}
    rows = {"ours": [], "baseline": []}
    for photo in load_photos():
        k, d = photo.camera_matrix, photo.distortion
        makers = {
            "ours": lambda: GateDetector(config, k, d),
            "baseline": lambda: BaselineDetector(config, k, d),
        }
        best = dict.fromkeys(makers, math.inf)
        found: dict[str, set[int]] = {}
        for rep in range(repeats):
            for n in list(makers) if rep % 2 == 0 else list(makers)[::-1]:
                result = makers[n]().detect(photo.image)
                best[n] = min(best[n], result.detect_ms)
                found[n] = {g.marker_id for g in result.gates}
        for n in makers:
            rows[n].append(
                (
                    photo.name,
                    len(photo.ids),
                    len(found[n] & photo.ids),
                    sorted(found[n] - photo.ids),
                    best[n],
                )
            )
    for n, r in rows.items():
        out[n] = {
            "photos": len(r),
            "markers": sum(x[1] for x in r),
            "recall": sum(x[2] for x in r) / sum(x[1] for x in r),
            "false_ids": sum(len(x[3]) for x in r),
            "ms_total": sum(x[4] for x in r),
            "per_photo": [
                {"photo": x[0], "markers": x[1], "found": x[2], "false_ids": x[3], "ms": x[4]}
                for x in r
            ],
        }
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="fewer frames and poses (a few minutes at most)"
    )
    ap.add_argument(
        "--realism",
        choices=("real", "ideal"),
        default="real",
        help="the world the frames come from (default real: H.264 with loss, calibration "
        "mismatch, mount pitch, tilt; ideal: raw frames of the nominal camera)",
    )
    ap.add_argument(
        "--seed", type=int, default=1, help="draws the unknowns under real (as tello-race sim)"
    )
    ap.add_argument(
        "--skip",
        action="append",
        default=[],
        choices=PARTS,
        help="leave a part out (repeatable); each part prints its table as soon as it is done",
    )
    ap.add_argument(
        "--calibrate",
        action="store_true",
        help="part 2 also with the calibration tello-race calibrate finds from chessboard "
        "views of the render camera (through the channel): columns 'calibrated'",
    )
    args = ap.parse_args(argv)
    sys.stdout.reconfigure(line_buffering=True)  # a long run shows each part when done
    if args.seed < 0:
        ap.error(f"--seed must be a non-negative integer, got {args.seed}")
    track, calib = load_track(TRACK), load_calibration(CAMERA)
    k, dist = calib.camera_matrix, calib.distortion
    config = DetectorConfig()
    world = make_world(args.realism, args.seed, calib)
    repeats = 2 if args.quick else 3
    w = world.as_report()
    result: dict = {
        "realism": w,
        "quick": args.quick,
        "paper": {"pose_mae_mm": PAPER_MM, "angle_mae_deg": PAPER_DEG},
    }
    if "sequence" not in args.skip:
        frames = render_sequence(track, calib, args.quick, world)
        images = [
            cv2.imread(str(f["image"]), cv2.IMREAD_COLOR) if f["image"] is not None else None
            for f in frames
        ]

        levers = [
            ("paper pipeline (baseline)", None),
            (
                "+ subpix+edge corners, IPPE blend; default windows",
                replace(
                    config,
                    tracking=False,
                    search_scale=1.0,
                    thresh_win_min=3,
                    thresh_win_max=23,
                    thresh_win_step=10,
                    min_marker_px=7.2,
                ),
            ),
            (
                "+ one tuned threshold window (5 px)",
                replace(config, tracking=False, search_scale=1.0, min_marker_px=7.2),
            ),
            (
                "+ decimated search (x0.5), full-res re-read+refine",
                replace(config, tracking=False),
            ),
            ("+ ROI tracking: window search per marker", replace(config, direct_tracking=False)),
            ("+ direct tracking: edges from prediction + bits (ours)", config),
        ]
        makers = {
            name: (
                (lambda: BaselineDetector(config, k, dist))
                if cfg is None
                else (lambda cfg=cfg: GateDetector(cfg, k, dist))
            )
            for name, cfg in levers
        }
        runs = run_sequences(makers, frames, images, track, repeats, world.config.h264_gop)
        lever_rows = [(name, runs[name]) for name, _ in levers]
        base, ours = runs[levers[0][0]], runs[levers[-1][0]]

        speedup = base["ms_mean"] / ours["ms_mean"]
        tilt = max(max(abs(f.get("pitch", 0.0)), abs(f.get("roll", 0.0))) for f in frames)
        print(
            f"\nRealism {world.name}, seed {world.seed}: render camera fx fy cx cy "
            f"{w['render_calibration']['fx']:.1f} {w['render_calibration']['fy']:.1f} "
            f"{w['render_calibration']['cx']:.1f} {w['render_calibration']['cy']:.1f} "
            "(the detectors' "
            f"{k[0, 0]:.1f} {k[1, 1]:.1f} {k[0, 2]:.1f} {k[1, 2]:.1f}), mount pitch "
            f"{w['camera_pitch_deg']:.1f} deg, largest tilt {math.degrees(tilt):.1f} deg"
        )
        print(
            f"Sequence: {len(frames)} frames ({', '.join(PRESETS)}), {ours['frames_delivered']} "
            f"delivered; {ours['eligible']} delivered with the target marker fully visible "
            f"({ours['eligible_smeared']} of them after a lost datagram, before the next "
            "keyframe; "
            f"{ours['eligible_dropped']} more not delivered: excluded); frames by visible markers "
            f"{ours['frames_by_markers']}; best of {repeats} runs"
        )
        print(
            f"{'detector / lever':<50} {'ms mean':>8} {'p50':>6} {'max':>6} "
            f"{'none':>6} {'one':>6} {'several':>7} {'recall':>7}"
        )
        for name, r in lever_rows:
            by = r["ms_by_markers"]
            f = lambda v: f"{v:6.2f}" if v is not None else "     -"  # noqa: E731
            print(
                f"{name:<50} {r['ms_mean']:8.2f} {r['ms_p50']:6.2f} {r['ms_max']:6.2f} "
                f"{f(by['none'])} {f(by['one'])} {f(by['several']):>7} {r['recall']:7.3f}"
            )
        print(f"speedup (mean ms baseline / ours): {speedup:.2f}x")
        for label, key in (
            ("recall, undelivered frames counted as misses", "recall_drops_as_misses"),
            ("recall on frames after a lost datagram", "recall_smeared"),
            ("recall on the other delivered frames", "recall_clean"),
        ):
            mine, theirs = ours[key], base[key]
            if mine is not None and theirs is not None:
                print(f"{label}: ours {mine:.3f}, paper pipeline {theirs:.3f}")
        print(
            "gate centre error along the sequence (correct detections, mean |x| |y| |z| mm): "
            + "; ".join(
                f"{name.split(':')[0].split(' (')[0]} {r['tracked_pose_mae_mm']}"
                for name, r in (lever_rows[0], lever_rows[-2], lever_rows[-1])
            )
        )
        result.update(
            {
                "frames": len(frames),
                "ms_per_frame": {"ours": ours["ms_mean"], "baseline": base["ms_mean"]},
                "speedup": speedup,
                "recall": {"ours": ours["recall"], "baseline": base["recall"]},
                "recall_drops_as_misses": {
                    "ours": ours["recall_drops_as_misses"],
                    "baseline": base["recall_drops_as_misses"],
                },
                "frames_delivered": ours["frames_delivered"],
                "eligible": ours["eligible"],
                "eligible_dropped": ours["eligible_dropped"],
                "detail": {"ours": ours, "baseline": base},
                "levers": [
                    {
                        "lever": n,
                        "ms_mean": r["ms_mean"],
                        "ms_by_markers": r["ms_by_markers"],
                        "recall": r["recall"],
                        "tracked_pose_mae_mm": r["tracked_pose_mae_mm"],
                    }
                    for n, r in lever_rows
                ],
            }
        )

    if "accuracy" not in args.skip:
        calibrated = self_calibration(world, args.seed, result) if args.calibrate else None
        acc = accuracy(track, calib, 40 if args.quick else 150, config, world, calibrated)
        print(
            f"\nAccuracy vs ground truth: {acc['samples']} random poses 0.6-2.5 m, +-30 deg, "
            f"both presets (detected: ours {acc['ours']['detected']}, "
            f"baseline {acc['baseline']['detected']})"
        )
        variant_names = [
            n for n in (*ACCURACY_VARIANTS, NOMINAL_CAMERA, *CALIBRATED.values()) if n in acc
        ]
        labels = {n: n if n in CALIBRATED.values() else f"ours, {n.split(' (')[0]}"
                  for n in variant_names}
        print(
            f"{'mean abs error':<16} {'paper':>8} {'baseline':>9} {'ours':>8}   "
            + "   ".join(labels[n] for n in variant_names)
        )
        variants = [acc[n] for n in variant_names]
        for ax in "xyz":
            print(
                f"{ax + ' (mm)':<16} {PAPER_MM[ax]:8.2f} "
                f"{acc['baseline']['pose_mae_mm'][ax]:9.2f} "
                f"{acc['ours']['pose_mae_mm'][ax]:8.2f}   "
                + "   ".join(
                    f"{v['pose_mae_mm'][ax]:{len(labels[n])}.2f}"
                    for n, v in zip(variant_names, variants)
                )
            )
        for ax in ("roll", "pitch", "yaw"):
            print(
                f"{ax + ' (deg)':<16} {PAPER_DEG[ax]:8.2f} "
                f"{acc['baseline']['angle_mae_deg'][ax]:9.2f} "
                f"{acc['ours']['angle_mae_deg'][ax]:8.2f}   "
                + "   ".join(
                    f"{v['angle_mae_deg'][ax]:{len(labels[n])}.2f}"
                    for n, v in zip(variant_names, variants)
                )
            )

        result.update(
            {
                "pose_mae_mm": acc["ours"]["pose_mae_mm"],
                "angle_mae_deg": acc["ours"]["angle_mae_deg"],
                "baseline_accuracy": {
                    k2: acc["baseline"][k2] for k2 in ("pose_mae_mm", "angle_mae_deg", "detected")
                },
                "accuracy_samples": acc["samples"],
                "accuracy_detected": acc["ours"]["detected"],
                "accuracy_variants": {n: acc[n] for n in variant_names},
            }
        )

    if "photos" not in args.skip:
        photos = real_photos(repeats * 5)
        print(
            f"\nReal photographs: {photos['ours']['photos']} photos, {photos['ours']['markers']} "
            f"labelled markers, each detected from scratch, best of {repeats * 5} interleaved runs"
        )
        print(
            f"{'photo':<36} {'markers':>7} {'ours':>5} {'paper':>5} {'ms ours':>8} {'ms paper':>9}"
        )
        for mine, theirs in zip(photos["ours"]["per_photo"], photos["baseline"]["per_photo"]):
            print(
                f"{mine['photo']:<36} {mine['markers']:7d} {mine['found']:5d} "
                f"{theirs['found']:5d} "
                f"{mine['ms']:8.2f} {theirs['ms']:9.2f}"
            )
        for n, label in (("ours", "ours"), ("baseline", "paper pipeline")):
            r = photos[n]
            print(
                f"{label}: recall {r['recall']:.3f}, false ids {r['false_ids']}, "
                f"{r['ms_total']:.1f} ms for all photos"
            )
        print(
            f"speed on the photos (ms paper / ours): "
            f"{photos['baseline']['ms_total'] / photos['ours']['ms_total']:.2f}x"
        )

        result["real_photos"] = photos

    OUT.mkdir(parents=True, exist_ok=True)
    name = "perception" + ("_ideal" if world.name == "ideal" else "")
    name += "_quick" if args.quick else ""
    name += "_calibrated" if args.calibrate and "accuracy" not in args.skip else ""
    if args.skip:  # a partial run does not overwrite the whole one
        name += "_" + "_".join(part for part in PARTS if part not in args.skip)
    (OUT / f"{name}.json").write_text(json.dumps(result, indent=2))
    print(f"\nwrote {OUT / f'{name}.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
