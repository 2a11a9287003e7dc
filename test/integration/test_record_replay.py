"""A short `tello-race sim` records DIR/bag; `tello-race replay` of it gives the same detections.

One race for both (8 s after start, images at 10 Hz to keep the raw frames ~300 MB): the bag
must open in rosbags' reader and in the mcap reader with its ROS 2 decoder, hold every topic of
the race with counts and stamps that agree with what the race itself reported, and a replay
from its raw frames must reproduce every recorded gate pose from the detector's reset after
the takeoff climb on (same image stamps, within 1 mm). Before the reset the race's detector may
have answered frames the recorder had not yet heard (DDS discovery on a loaded machine): CI once
saw 1.4 mm there.
"""
from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
NS = "/tello"
#: every topic a sim race's bag holds (odom, planned_path: only with a strategy that publishes)
RACE_TOPICS = {f"{NS}/{t}" for t in (
    "image_raw/compressed", "image_raw", "camera_info", "gate_pose", "gates", "cmd_vel", "phase",
    "race_events", "ground_truth", "gates_passed", "detect_ms", "control_latency_ms",
    "runner/parameters")} | {"/tf", "/tf_static"}


def _run(ros_env, argv: list[str], out: Path, timeout_s: float = 300.0):
    proc = subprocess.run([sys.executable, "-m", "race_control.runner", *argv], env=ros_env,
                          cwd=REPO, capture_output=True, text=True, timeout=timeout_s)
    sys.stdout.write(proc.stdout[-3000:])
    sys.stderr.write(proc.stderr[-3000:])
    if proc.returncode not in (0, 1):
        for log in sorted((out / "logs").glob("*.log")):
            sys.stderr.write(f"\n--- {log.name} ---\n{log.read_text(errors='replace')[-2000:]}")
    return proc


@pytest.fixture(scope="module")
def race(tmp_path_factory):
    """One race for the module, on a domain of its own (the lease outlives one test)."""
    from domains import DomainLease
    from race_control.processes import ros_env
    lease = DomainLease()
    try:
        env = ros_env(lease.domain_id)
        out = tmp_path_factory.mktemp("race")
        proc = _run(env, ["sim", "--track", "three_gates.yaml", "--seed", "1", "--timeout", "8",
                          "--realism", "ideal",
                          "--no-video", "--record-raw-images", "--sim-param",
                          "image_rate_hz=10.0", "--out", str(out), "--quiet"], out)
        assert proc.returncode in (0, 1), f"exit {proc.returncode}"
        yield env, out, proc
    finally:
        lease.release()


def _messages(bag: Path) -> dict[str, list]:
    """{topic: [(log time ns, message)]} through rosbags' reader."""
    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, t, data in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(data, conn.msgtype)))
    return out


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_bag_holds_every_topic_with_counts_and_stamps(race):
    _, out, proc = race
    bag = out / "bag"
    msgs = _messages(bag)
    assert RACE_TOPICS <= set(msgs), f"missing {RACE_TOPICS - set(msgs)}"
    report = json.loads((out / "report.json").read_text())
    # the detector answered each frame once: gates and detect_ms per frame, as the report says
    assert len(msgs[f"{NS}/detect_ms"]) == report["perception"]["frames"] > 50
    assert len(msgs[f"{NS}/gates"]) == len(msgs[f"{NS}/detect_ms"])
    # every frame recorded twice (JPEG and raw) and with its camera_info, on the same stamps
    jpeg = [_stamp(m) for _, m in msgs[f"{NS}/image_raw/compressed"]]
    raw = [_stamp(m) for _, m in msgs[f"{NS}/image_raw"]]
    assert jpeg == raw and sorted(jpeg) == jpeg and len(set(jpeg)) == len(jpeg)
    assert {_stamp(m) for _, m in msgs[f"{NS}/camera_info"]} == set(jpeg)
    assert all(m.format == "jpeg" and bytes(m.data[:2]) == b"\xff\xd8"
               for _, m in msgs[f"{NS}/image_raw/compressed"])
    # 10 Hz of sim time between frames
    gaps = {b - a for a, b in zip(jpeg, jpeg[1:])}
    assert gaps == {100_000_000}, sorted(gaps)[:5]
    # gate poses on frame stamps; the events are the referee's, as in events.jsonl
    assert {_stamp(m) for _, m in msgs[f"{NS}/gate_pose"]} <= set(jpeg)
    events = [json.loads(m.data) for _, m in msgs[f"{NS}/race_events"]]
    recorded = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert events == recorded
    # tf: world -> base_link per ground-truth sample, at its stamp; the camera mount once
    truth = msgs[f"{NS}/ground_truth"]
    tf = msgs["/tf"]
    assert len(tf) == len(truth) > 20
    for (_, t), (_, m) in zip(tf, truth):
        (tr,) = t.transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ("world", "base_link")
        assert _stamp(tr) == _stamp(m)
        assert tr.transform.translation.z == pytest.approx(m.pose.position.z)
    (static,) = msgs["/tf_static"]
    (mount,) = static[1].transforms
    assert (mount.child_frame_id, mount.transform.translation.x) == ("camera_optical_frame",
                                                                    pytest.approx(0.035))
    # log times are sim time of the race (none at zero), within the bag's duration
    assert min(t for v in msgs.values() for t, _ in v) > 0
    assert "bag: " in proc.stdout and "MB/min" in proc.stdout


def test_bag_opens_in_the_mcap_reader(race):
    """The standard MCAP reader with its ROS 2 decoder reads every message back."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    _, out, _ = race
    counts: dict[str, int] = {}
    with open(out / "bag" / "bag.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == f"{NS}/gate_pose":
                assert decoded.pose.position.z > 0.2        # a gate in front of the camera
    assert RACE_TOPICS <= set(counts)
    rosbags = {k: len(v) for k, v in _messages(out / "bag").items()}
    assert counts == rosbags


def test_replay_reproduces_the_recorded_gate_poses(race, tmp_path):
    env, out, _ = race
    replay_out = tmp_path / "replay"
    proc = _run(env, ["replay", str(out / "bag"), "--out", str(replay_out), "--quiet"],
                replay_out)
    assert proc.returncode == 0, f"exit {proc.returncode}"
    report = json.loads((replay_out / "report.json").read_text())
    r = report["replay"]
    assert r["images"] == f"{NS}/image_raw" and r["frames_unanswered"] == 0
    # every frame the race's detector answered after its reset (after the climb) is in the bag
    assert r["frames_answered_not_in_bag"] == 0, r
    g = r["gate_pose"]
    assert g["compared_after_stamp_ns"] is not None, "the race recorded no detector reset"
    assert g["recorded"] > 20
    assert g["matched"] == g["recorded"] == g["replayed"], g     # the same frames had a gate
    assert g["diff_mm_max"] < 1.0, g
    # its own bag, report and picture, like a race
    replayed = _messages(replay_out / "bag")
    # the takeoff climb's gate poses come before the reset, counted apart
    assert len(replayed[f"{NS}/gate_pose"]) == g["replayed"] + g["before_reset"]["replayed"]
    assert f"{NS}/cmd_vel" in replayed and f"{NS}/phase" in replayed
    assert report["perception"]["frames"] == r["frames"]
    assert (replay_out / "track.png").stat().st_size > 10_000
