"""The emulator's faults, without sockets to a driver: overrides, the fault clock, the stream."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tello_common.calibration import load_calibration
from tello_common.params import check_value, ConfigError
from tello_common.paths import params_dir
from tello_common.track import load_track
from tello_sim import parameters
from tello_sim.emulator import parse_args
from tello_sim.emulator_video import VideoStreamer
from tello_sim.reality import IDEAL, overrides_from_text, REAL, with_overrides
from tello_sim.world import SimConfig, SimWorld

CAL = load_calibration(params_dir() / "camera" / "tello_960x720.yaml")
TRACK = load_track(params_dir() / "tracks" / "three_gates.yaml")
SPECS = {spec.name: spec for spec in parameters.PARAMETERS}


def sim_node_reason(name: str, value) -> str:
    """Return the reason the sim node gives for `realism.<name>` = value."""
    with pytest.raises(ConfigError) as info:
        check_value(SPECS[f"realism.{name}"], value)
    return str(info.value)


# ----- overrides from the command line ----------
def test_overrides_are_read_as_yaml_and_typed_as_the_sim_nodes_parameters():
    got = overrides_from_text(
        ["fault_frame_drop_pct=20", "realism.collision_ends_race=false",
         "rc_gain_range=[0.9, 1.1]", "latency_min_s=-1", "latency_max_s=-1"]
    )
    assert got == {
        "fault_frame_drop_pct": 20.0,
        "collision_ends_race": False,
        "rc_gain_range": [0.9, 1.1],
        "latency_min_s": -1.0,
        "latency_max_s": -1.0,
    }
    config = with_overrides(REAL, got)
    assert config.fault_frame_drop_pct == 20.0 and config.rc_gain_range == (0.9, 1.1)
    assert config.latency_min_s is None and config.latency_max_s is None  # negative: None


@pytest.mark.parametrize(
    "text, name, value",
    [
        ("fault_frame_drop_pct=150", "fault_frame_drop_pct", 150),
        ("fault_freeze_stream_s=-2", "fault_freeze_stream_s", -2),
        ("frame_drop=lots", "frame_drop", "lots"),
        ("attitude=1", "attitude", 1),
    ],
)
def test_a_bad_value_gets_the_sim_nodes_reason(text, name, value):
    with pytest.raises(ConfigError) as info:
        overrides_from_text([text])
    assert str(info.value) == sim_node_reason(name, value)


def test_unknown_names_and_malformed_pairs_are_named():
    with pytest.raises(ConfigError, match="did you mean realism.fault_freeze_stream_s"):
        overrides_from_text(["fault_freez_stream_s=3"])
    with pytest.raises(ConfigError, match="KEY=VALUE, got 'fault_freeze_stream_s'"):
        overrides_from_text(["fault_freeze_stream_s"])


def test_the_emulator_command_line_refuses_a_bad_override_naming_it(capsys):
    with pytest.raises(SystemExit) as info:
        parse_args(["--realism-set", "fault_frame_drop_pct=150"])
    assert info.value.code == 2
    assert sim_node_reason("fault_frame_drop_pct", 150) in capsys.readouterr().err
    # the cross-field checks are RealismConfig's: min above max under the real preset
    with pytest.raises(SystemExit):
        parse_args(["--realism-set", "latency_min_s=0.5"])
    assert "latency_min_s (0.5) must not exceed latency_max_s" in capsys.readouterr().err
    args = parse_args(["--realism", "ideal", "--realism-set", "fault_freeze_stream_s=60",
                       "--realism-set", "frame_drop=0.1"])
    assert args.realism_config == with_overrides(
        IDEAL, {"fault_freeze_stream_s": 60.0, "frame_drop": 0.1}
    )


# ----- the fault clock ----------
def captures(world: SimWorld, seconds: float) -> list[float]:
    world.step(seconds)
    return [round(f.capture_s, 4) for f in world.pop_frames()]


def test_faults_count_from_the_fault_clock():
    realism = with_overrides(
        IDEAL,
        {"fault_freeze_at_s": 0.5, "fault_freeze_stream_s": 0.5,
         "fault_telemetry_stop_at_s": 1.0},
    )
    world = SimWorld(TRACK, CAL, SimConfig(render=False, image_latency_s=0.0), realism)
    world.fault_origin_s = float("inf")  # the emulator before takeoff: no fault strikes
    before = captures(world, 2.0)
    assert len(before) == 61 and world.telemetry_alive()  # 30 fps, 0 s to 2 s inclusive
    world.start_fault_clock()  # at 2 s: the freeze is [2.5, 3.0), telemetry stops at 3.0
    after = captures(world, 0.99)
    assert world.telemetry_alive()
    after += captures(world, 0.51)
    assert [t for t in after if t < 2.5] == [round(2 + i / 30, 4) for i in range(1, 15)]
    assert [t for t in after if t >= 2.5] == [round(3 + i / 30, 4) for i in range(0, 16)]
    assert not world.telemetry_alive()


# ----- the stream ----------
class FakeEncoder:
    def encode(self, image: np.ndarray) -> bytes:
        return bytes(3000)  # three datagrams


class RecordingSocket:
    def __init__(self) -> None:
        self.sent: list[float] = []
        self._lock = threading.Lock()

    def sendto(self, data: bytes, target) -> int:
        with self._lock:
            self.sent.append(time.monotonic())
        return len(data)


def test_a_stalled_stream_and_a_dropped_frame_send_nothing():
    sock = RecordingSocket()
    frames: list[int] = []
    streamer = VideoStreamer(sock, FakeEncoder(), fps=30.0,
                             on_sent=lambda n, _t: frames.append(n))
    try:
        streamer.set_target(("127.0.0.1", 9))
        streamer.submit(np.zeros((720, 960, 3), np.uint8))
        time.sleep(0.5)
        # the newest render is repeated at the stream's rate (the renderer may be slower)
        assert len(frames) >= 5 and frames[0] == 3, frames
        streamer.stall()  # no frame is coming (a freeze): silence
        time.sleep(0.1)
        quiet_from = len(sock.sent)
        time.sleep(0.4)
        assert len(sock.sent) == quiet_from and streamer.stalls == 1
        streamer.submit(np.zeros((720, 960, 3), np.uint8))
        streamer.drop()  # the newest frame was lost: nothing goes out
        time.sleep(0.4)
        assert len(sock.sent) == quiet_from and streamer.frames_dropped == 1
        streamer.submit(np.zeros((720, 960, 3), np.uint8))
        time.sleep(0.4)
        assert len(sock.sent) > quiet_from  # a new frame: the stream is back
    finally:
        streamer.close()
