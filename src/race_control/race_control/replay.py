"""`tello-race replay BAG`: the recorded frames through the detector and controller again.

No drone: gate_detector and race_controller run as processes (the race's graph, on sim time),
and this process publishes /clock and, frame by frame at their recorded stamps, camera_info and
image_raw (the raw frames where the bag has them, else the JPEGs decoded). It waits for the
detector to answer each frame before the next, so no frame is dropped and two replays of one
bag see the same thing; a frame the race's detector never got (its answer, `gates`, is
missing from the bag) is left out, so the detector sees what it saw then. What the runner
told the nodes during the race (the detector's next gate, the controller's start, strategy
switches) is told again after the same frame. Gate poses are compared from the detector's
reset after the takeoff climb on (`gate_pose.compared_after_stamp_ns`; those before it apart,
under `before_reset`): from there the race's detector saw only frames the bag holds.

Writes DIR/bag (the new race: the replayed gate poses, commands, phases), DIR/report.json (the
race's as recorded, the replay's own perception and latency figures, and under `replay` how its
gate poses compare with the recorded ones) and DIR/track.png (the recorded ground truth, where
the bag has one).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import shutil
import sys
import time
from typing import Any, Callable

import numpy as np

from .cli import _kv, check_overrides, ConfigError, EXIT_CONFIG
from .graph import DETECTOR_RESET

#: wall seconds to wait for the detector's answer to one frame before going on without it
FRAME_ANSWER_TIMEOUT_S = 2.0
#: wall seconds without an answer after which the frame is sent again (a detection takes ~30 ms)
FRAME_RESEND_AFTER_S = 0.5
OUTPUTS = ("report.json", "events.jsonl", "phases.jsonl", "track.png")


def build_parser() -> argparse.ArgumentParser:
    """Build the `tello-race replay` parser."""
    p = argparse.ArgumentParser(prog="tello-race replay",
                                description="Feed a recorded race's frames to the detector "
                                            "and controller again, with any parameters changed.")
    p.add_argument("bag", help="the race's bag folder (DIR/bag of tello-race sim|tello)")
    p.add_argument("--out", default="out/replay", help="output folder (bag/, report.json, "
                                                       "track.png, logs/)")
    p.add_argument("--images", choices=("auto", "raw", "compressed"), default="auto",
                   help="which recorded frames to feed: raw (exact), compressed (JPEG), or "
                        "auto (raw where recorded)")
    p.add_argument("--detector-param", action="append", type=_kv, default=[], metavar="K=V")
    p.add_argument("--controller-param", action="append", type=_kv, default=[], metavar="K=V")
    p.add_argument("--domain-id", type=int, default=None)
    p.add_argument("--jpeg-quality", type=int, default=90)
    p.add_argument("--startup-timeout", type=float, default=90.0)
    p.add_argument("--quiet", action="store_true")
    return p


# --- reading the bag (rosbags, no rclpy) ---------------------------------------------------------
@dataclass
class RecordedRace:
    """What a race's bag says about itself."""

    path: Path
    run: dict[str, Any]
    track_yaml: str
    namespace: str
    image_topic: str
    notes: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    trajectory: list[tuple[float, float, float, float]] = field(default_factory=list)
    gate_poses: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    #: image stamps of the frames the race's detector answered (its `gates`): a frame it never
    #: got (lost on the way) is not fed, or the tracker would start from another state
    answered: set[int] = field(default_factory=set)


def _custom_data(path: Path) -> dict[str, str]:
    import yaml
    meta = yaml.safe_load((path / "metadata.yaml").read_text())
    return dict(meta["rosbag2_bagfile_information"].get("custom_data") or {})


def gate_poses_of(reader, topic: str) -> dict[int, tuple[float, float, float]]:
    """Return {header stamp ns: gate centre (m, optical frame)} of a bag's gate_pose."""
    out = {}
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, _, raw in reader.messages(connections=conns):
        m = reader.deserialize(raw, conn.msgtype)
        p = m.pose.position
        out[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = (p.x, p.y, p.z)
    return out


def read_race(path: Path, images: str = "auto") -> RecordedRace:
    """Read what a replay needs from a race's bag (ConfigError when it is not one)."""
    from rosbags.highlevel import AnyReader

    from .recorder import (
        COMPRESSED_TOPIC,
        IMAGE_TOPIC,
        RUN_KEY,
        RUNNER_PARAMETERS_TOPIC,
        TRACK_KEY,
    )
    if not (path / "metadata.yaml").exists():
        raise ConfigError(f"{path}: not a rosbag2 folder (no metadata.yaml)")
    custom = _custom_data(path)
    if TRACK_KEY not in custom or RUN_KEY not in custom:
        raise ConfigError(f"{path}: no tello-race metadata ({TRACK_KEY}, {RUN_KEY}): "
                          "not recorded by tello-race")
    run = json.loads(custom[RUN_KEY])
    ns = run.get("namespace", "/tello").rstrip("/")
    with AnyReader([path]) as reader:
        topics = {c.topic for c in reader.connections}
        raw, compressed = f"{ns}/{IMAGE_TOPIC}", f"{ns}/{COMPRESSED_TOPIC}"
        if images == "raw" or (images == "auto" and raw in topics):
            image_topic = raw
        else:
            image_topic = compressed
        if image_topic not in topics:
            raise ConfigError(f"{path}: no {image_topic} in the bag (topics: "
                              f"{', '.join(sorted(topics))})")
        race = RecordedRace(path, run, custom[TRACK_KEY], ns, image_topic)
        wanted = {f"{ns}/{RUNNER_PARAMETERS_TOPIC}", f"{ns}/race_events", f"{ns}/ground_truth"}
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _, data in reader.messages(connections=conns):
            m = reader.deserialize(data, conn.msgtype)
            if conn.topic.endswith("/ground_truth"):
                p = m.pose.position
                t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                race.trajectory.append((t, p.x, p.y, p.z))
            else:
                try:
                    item = json.loads(m.data)
                except json.JSONDecodeError:
                    continue
                (race.events if conn.topic.endswith("/race_events") else race.notes).append(item)
        race.gate_poses = gate_poses_of(reader, f"{ns}/gate_pose")
        from .tap import header_stamp_ns
        conns = [c for c in reader.connections if c.topic == f"{ns}/gates"]
        race.answered = {header_stamp_ns(data)
                         for _, _, data in reader.messages(connections=conns)}
    return race


def reset_stamp_ns(notes: list[dict]) -> int | None:
    """Return the frame after which the race's detector was reset (None: no reset recorded).

    From there on the detector's history is frames the bag holds, so a replay reproduces it.
    """
    for note in notes:
        if note.get("service") == DETECTOR_RESET:
            return int(note.get("after_stamp_ns") or 0)
    return None


def compare_gate_poses(recorded: dict[int, tuple], replayed: dict[int, tuple],
                       after_ns: int | None = None) -> dict[str, Any]:
    """How the replay's gate poses agree with the race's, frame by frame (by image stamp).

    Frames up to `after_ns` (the detector's reset) are counted apart, under `before_reset`:
    the race's detector may have answered frames there that the bag never heard, and its
    tracks from them make poses differ by a fraction of a millimetre.
    """
    def counts(rec: dict, rep: dict) -> dict[str, Any]:
        common = sorted(set(rec) & set(rep))
        diffs = [float(np.linalg.norm(np.subtract(rec[s], rep[s]))) * 1e3 for s in common]
        return {"recorded": len(rec), "replayed": len(rep), "matched": len(common),
                "only_recorded": len(set(rec) - set(rep)),
                "only_replayed": len(set(rep) - set(rec)),
                "diff_mm_p50": round(float(np.median(diffs)), 4) if diffs else None,
                "diff_mm_max": round(float(np.max(diffs)), 4) if diffs else None}
    if after_ns is None:
        return {**counts(recorded, replayed), "compared_after_stamp_ns": None}
    def split(poses: dict, later: bool) -> dict:
        return {s: p for s, p in poses.items() if (s > after_ns) == later}
    return {**counts(split(recorded, True), split(replayed, True)),
            "compared_after_stamp_ns": after_ns,
            "before_reset": counts(split(recorded, False), split(replayed, False))}


def wait_for_answer(until: Callable[[Callable[[], bool], float], bool],
                    answered: Callable[[], bool], send_again: Callable[[], None],
                    timeout_s: float = FRAME_ANSWER_TIMEOUT_S,
                    resend_after_s: float = FRAME_RESEND_AFTER_S) -> tuple[bool, int]:
    """Wait for the detector's answer to a frame, sending it again while none comes.

    Frame and answer are best effort (the contract's sensor QoS), and a 2 MB frame can be lost
    on a loaded machine. The detector answers a frame sent again from its first result, so its
    tracks still see each frame once. `until(predicate, timeout_s)` waits for the predicate.
    Return (answered within `timeout_s`, how many times the frame was sent again).
    """
    deadline = time.monotonic() + timeout_s
    resent = 0
    while True:
        left = deadline - time.monotonic()
        if until(answered, min(resend_after_s, max(left, 0.0))):
            return True, resent
        if left <= resend_after_s:
            return False, resent
        resent += 1
        send_again()


# --- the replay (rclpy) --------------------------------------------------------------------------
class Replay:
    """One replay: the nodes, the publisher of the frames, the new bag and the outputs."""

    def __init__(self, args, race: RecordedRace) -> None:
        """`args` from build_parser, checked; `race` read from args.bag."""
        self.args = args
        self.race = race
        self.out = Path(args.out)
        self.procs: list = []
        self.frames = 0
        self.frames_unanswered = 0
        self.frames_resent = 0
        self.frames_not_seen_live = 0
        self._in_bag: set[int] = set()

    def _graph_args(self, track_path: Path):
        """Return the race's command line as the graph needs it, with this replay's overrides."""
        run = self.race.run
        detector = {**run.get("detector_param", {}), **dict(self.args.detector_param)}
        controller = {**run.get("controller_param", {}), **dict(self.args.controller_param)}
        return argparse.Namespace(mode="sim", strategy=run.get("strategy", "drone_frame"),
                                  gate_order=run.get("gate_order", True),
                                  detector_param=list(detector.items()),
                                  controller_param=list(controller.items()),
                                  track=str(track_path))

    def run(self) -> dict:
        """Replay every frame, stop the nodes, write the outputs; return the report."""
        from tello_common.track import load_track

        from .graph import controller_spec, detector_spec, start_graph
        from .monitor import Monitor
        from .processes import ros_env, stop_all
        from .recorder import BagRecorder, RecorderConfig, RUN_KEY, TRACK_KEY
        from .tap import BagSink, Tap
        from .wakeup import Wakeup

        self.out.mkdir(parents=True, exist_ok=True)
        for stale in OUTPUTS:
            (self.out / stale).unlink(missing_ok=True)
        shutil.rmtree(self.out / "bag", ignore_errors=True)
        track_path = self.out / "track.yaml"
        track_path.write_text(self.race.track_yaml)
        self.track = load_track(track_path)
        gargs = self._graph_args(track_path)
        specs = [
            detector_spec(gargs, track_path, self.track),
            controller_spec(gargs, track_path, self.track),
        ]
        for spec in specs:
            spec.params["use_sim_time"] = True
        domain_id = (self.args.domain_id if self.args.domain_id is not None
                     else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
        recorder = BagRecorder(RecorderConfig(self.out / "bag", self.args.jpeg_quality,
                                              namespace=self.race.namespace))
        recorder.set_metadata(TRACK_KEY, self.race.track_yaml)
        recorder.set_metadata(RUN_KEY, json.dumps({**self.race.run, "replay_of": str(
            self.race.path), "detector_param": dict(gargs.detector_param),
            "controller_param": dict(gargs.controller_param)}))
        wakeup = Wakeup()
        self.monitor = None
        error = None
        try:
            log_dir = self.out / "logs"
            log_dir.mkdir(parents=True, exist_ok=True)
            env = ros_env(domain_id)
            from tello_common.dds import apply_large_image_profile
            apply_large_image_profile()   # before rclpy.init: 2 MB frames need the big segment
            self.monitor = Monitor(domain_id, self.race.namespace, use_sim_time=True,
                                   video=False, quiet=self.args.quiet, wakeup=wakeup)
            self.tap = Tap(self.monitor.node, self.race.namespace, [BagSink(recorder)])
            self.tap.on_detected = wakeup.notify      # each answer wakes the frame loop at once
            start_graph(specs, env, self.race.namespace, log_dir, self.procs)
            self._feed()
        except RuntimeError as exc:
            error = str(exc)
        finally:
            stop_all(self.procs)
        return self._write_outputs(recorder, error)

    def _feed(self) -> None:
        """Publish every frame in stamp order, each after the detector answered the last."""
        from rclpy.qos import qos_profile_sensor_data
        from rosbags.highlevel import AnyReader
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image

        from tello_common.ros_msgs import bgr_image_msg
        m, ns = self.monitor, self.race.namespace
        clock_pub = m.node.create_publisher(Clock, "/clock", 10)
        image_pub = m.node.create_publisher(Image, f"{ns}/image_raw", qos_profile_sensor_data)
        info_pub = m.node.create_publisher(CameraInfo, f"{ns}/camera_info",
                                           qos_profile_sensor_data)
        deadline = time.monotonic() + self.args.startup_timeout
        if not m.until(lambda: image_pub.get_subscription_count() > 0,
                       deadline - time.monotonic()):
            raise RuntimeError("gate_detector did not subscribe to image_raw")
        # both directions matched, or the first frames or their answers are lost to discovery
        if not m.until(lambda: self.tap.publisher_count("gates") > 0,
                       deadline - time.monotonic()):
            raise RuntimeError("gate_detector's gates not heard")
        if not m.wait_for_service("start", deadline - time.monotonic()):
            raise RuntimeError("race_controller's start service not available")
        notes = sorted(self.race.notes, key=lambda n: n.get("after_stamp_ns") or 0)
        last_stamp = -1
        compressed = self.race.image_topic.endswith("/compressed")
        from .tap import header_stamp_ns
        with AnyReader([self.race.path]) as reader:
            # camera_info first (small): in the bag it may come just after its frame
            conns = [c for c in reader.connections if c.topic == f"{ns}/camera_info"]
            infos = {header_stamp_ns(data): bytes(data)
                     for _, _, data in reader.messages(connections=conns)}
            conns = [c for c in reader.connections if c.topic == self.race.image_topic]
            for conn, _, data in reader.messages(connections=conns):
                msg = reader.deserialize(data, conn.msgtype)
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                if stamp <= last_stamp:
                    continue
                self._in_bag.add(stamp)
                if self.race.answered and stamp not in self.race.answered:
                    self.frames_not_seen_live += 1
                    continue
                while notes and (notes[0].get("after_stamp_ns") or 0) <= last_stamp:
                    self._tell(notes.pop(0))
                clock = Clock()
                clock.clock.sec = msg.header.stamp.sec
                clock.clock.nanosec = msg.header.stamp.nanosec
                clock_pub.publish(clock)
                if stamp in infos:
                    info_pub.publish(infos.pop(stamp))
                if compressed:
                    import cv2
                    image = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
                    out = bgr_image_msg(image, clock.clock, msg.header.frame_id)
                else:
                    out = bytes(data)
                image_pub.publish(out)
                self.frames += 1
                last_stamp = stamp
                answered, resent = wait_for_answer(
                    m.until, lambda s=stamp: self.tap.last_detected_stamp_ns == s,
                    lambda out=out: image_pub.publish(out))
                self.frames_resent += resent
                if not answered:
                    self.frames_unanswered += 1
                    m.say(f"frame {stamp * 1e-9:.3f} s: no answer from gate_detector")
                if self.frames % 100 == 0:
                    m.say(f"{self.frames} frames replayed")
        while notes:
            self._tell(notes.pop(0))
        m.until(lambda: False, 0.5)          # the last commands and phases reach the bag

    def _tell(self, note: dict) -> None:
        """Tell a node what the runner told it during the race (a parameter or a service)."""
        m = self.monitor
        if "service" in note:
            ok, why = m.call_trigger(note["service"], timeout_s=10.0)
            m.say(f"{note['node']}: {note['service']} {'ok' if ok else 'failed: ' + why}")
            if ok and note["service"] == DETECTOR_RESET:
                self.tap.note_detector_reset(why)
            else:
                self.tap.note_service(note["node"], note["service"])
            return
        ok, why = m.set_parameter(note["node"], note["name"], note["value"], timeout_s=5.0)
        if not ok:
            m.say(f"{note['node']}: {note['name']}={note['value']!r} failed: {why}")
        self.tap.note_parameter(note["node"], note["name"], note["value"])

    def _answered_not_in_bag(self) -> int:
        """Frames the race's detector answered after its reset whose image the bag lacks.

        The recorder lost them (a stall behind a best-effort camera): from each such frame
        until the next search of the whole frame a replay may differ.
        """
        after = reset_stamp_ns(self.race.notes) or 0
        return len({s for s in self.race.answered if s > after} - self._in_bag)

    def _write_outputs(self, recorder, error: str | None) -> dict:
        from rosbags.highlevel import AnyReader

        from .plots import draw_track
        from .race import bag_summary
        from .report import build_report, RaceRecord, write_events, write_report
        m, run = self.monitor, self.race.run
        record = RaceRecord(strategy=run.get("strategy", ""), track=self.track.name,
                            gates_total=len(self.track.gates), lighting=run.get("lighting"),
                            seed=run.get("seed"), events=list(self.race.events), error=error)
        phases: list = []
        if m is not None:
            with m.lock:
                record.detect_ms, record.latency_ms = list(m.detect_ms), list(m.latency_ms)
                record.controller_gates_passed = m.controller_gates
                record.controller_pass_times = list(m.controller_pass_times)
                phases = list(m.phases)
            m.close()
        stats = recorder.close()
        if not self.args.quiet:
            print(bag_summary(self.out / "bag", stats), flush=True)
        with AnyReader([self.out / "bag"]) as reader:
            replayed = gate_poses_of(reader, f"{self.race.namespace}/gate_pose")
        report = build_report(record)
        report["replay"] = {"bag": str(self.race.path), "images": self.race.image_topic,
                            "frames": self.frames, "frames_unanswered": self.frames_unanswered,
                            "frames_resent": self.frames_resent,
                            "frames_not_seen_live": self.frames_not_seen_live,
                            "frames_answered_not_in_bag": self._answered_not_in_bag(),
                            "gate_pose": compare_gate_poses(self.race.gate_poses, replayed,
                                                            reset_stamp_ns(self.race.notes))}
        write_report(report, self.out / "report.json")
        write_events(record.events, self.out / "events.jsonl")
        write_events([{"t": round(t, 4), "phase": ph} for t, ph in phases],
                     self.out / "phases.jsonl")
        title = f"replay of {self.track.name}, {record.strategy}: {self.frames} frames"
        try:
            draw_track(self.out / "track.png", self.track, self.race.trajectory, phases,
                       record.events, title)
        except (OSError, ValueError) as exc:
            print(f"tello-race replay: track.png failed: {exc}", file=sys.stderr)
        g = report["replay"]["gate_pose"]
        print(f"tello-race replay: {self.frames} frames ({self.frames_unanswered} unanswered, "
              f"{self.frames_resent} sent again), "
              f"gate poses {g['replayed']} vs {g['recorded']} recorded, {g['matched']} matched, "
              f"max diff {g['diff_mm_max']} mm -> {self.out / 'report.json'}", flush=True)
        if error:
            print(f"tello-race replay: error: {error}", flush=True)
        return report


def main(argv: list[str]) -> int:
    """Run `tello-race replay ...` (argv without the 'replay'); exit 0, or 1 on an error, 2."""
    args = build_parser().parse_args(argv)
    try:
        check_overrides(args)
        race = read_race(Path(args.bag), args.images)
    except ConfigError as exc:
        print(f"tello-race replay: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    report = Replay(args, race).run()
    return 1 if report.get("result") == "error" else 0
