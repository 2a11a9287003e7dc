"""`tello_emulator`: a Tello EDU on loopback, speaking SDK 2.0 over UDP and flying SimWorld.

    tello_emulator [--track FILE] [--lighting L] [--seed N] [--bind 127.0.0.1]
                   [--command-port 8889] [--state-port 8890] [--video-port 11111]
                   [--log FILE] [--events FILE] [--realtime-factor F] [--no-video] ...

It listens for commands on --bind:--command-port and answers each to its sender. After
`command` it pushes the state string at 10 Hz to the commanding host's --state-port, and after
`streamon` H.264 of the sim camera to the commanding host's --video-port (ports on the host
side, as the real drone uses 8890/11111 on whoever commanded it). Several emulators run side by
side on different --bind addresses (127.0.0.x) or command ports. No rclpy: the driver is tested
against the protocol, over real sockets.

--log FILE   every received datagram, one JSON object a line:
             {"t": wall_s,
              "mono": monotonic_s, "kt": kernel_wall_s, "src": "ip:port", "data": "..."}
             (CLOCK_MONOTONIC is shared by the processes of one machine: tests compare it with
             their own time.monotonic(); "kt" is when the kernel received the datagram, wall
             clock, so timing on the wire is measured right even when the emulator is starved)
--events FILE  the referee's events as JSON lines, the dicts of `race_events`.
--realism real|ideal  the sim's world (tello_sim.reality), as the ROS sim's `realism`: real
             (default) adds the Tello's dead time and lag, unknown gains, tilt, drift, the
             calibration mismatch, crash on a bar hit, per-frame latency and burst loss on the
             video datagrams; the stream itself is real H.264 already, and the rc rate is the
             driver's own. ideal is the kind world the integration tests fly.
--realism-set KEY=VALUE  (repeatable) one field of that world, named and checked as the ROS
             sim's `realism.<field>` parameters (e.g. fault_freeze_stream_s=60). Every effect
             and fault acts on what goes over UDP: frames dropped (frame_drop,
             fault_frame_drop_pct) are not sent, a frozen stream sends no video datagram, a
             latency spike holds the frames back, and the state datagrams stop at
             fault_telemetry_stop_at_s.
--fault-clock start|takeoff  what the fault_* times count from: the emulator's start (as the
             ROS sim) or the first takeoff (default: how long the host stack takes to start
             is wall time here, so a fault timed from the start strikes at no particular point
             of the race)
--video-log FILE  one JSON line per video frame sent: {"mono": monotonic_s, "t": the sim time
             its image was released (a repeat: the same), "datagrams": n}
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import logging
import math
from pathlib import Path
import selectors
import signal
import socket
import struct
import sys
import time
from typing import IO

import numpy as np

from tello_common.calibration import CalibrationError, load_calibration
from tello_common.paths import default_camera_file, resolve_param_path
from tello_common.track import load_track, TrackError

from .emulator_protocol import SdkProtocol
from .reality import overrides_from_text, preset, PRESETS, with_overrides
from .world import LIGHTINGS, SimConfig, SimWorld

_log = logging.getLogger("tello_emulator")

STATE_PERIOD_S = 0.1  # the Tello pushes its state at ~10 Hz
STEP_S = 0.01  # the loop's period; SimWorld sub-steps physics itself
SO_TIMESTAMPNS = 35  # Linux: a struct timespec (CLOCK_REALTIME) with each datagram
_TIMESPEC = struct.Struct("@qq")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="tello_emulator",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--track",
        default="three_gates.yaml",
        help="track YAML (a path, or a name under params/tracks/)",
    )
    ap.add_argument("--lighting", default="daylight", choices=LIGHTINGS)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bind", default="127.0.0.1", help="address the emulated drone listens on")
    ap.add_argument("--command-port", type=int, default=8889)
    ap.add_argument("--state-port", type=int, default=8890, help="host port the state goes to")
    ap.add_argument("--video-port", type=int, default=11111, help="host port the video goes to")
    ap.add_argument("--log", type=Path, help="JSON lines of every received datagram")
    ap.add_argument("--events", type=Path, help="JSON lines of the referee's events")
    ap.add_argument("--camera-file", default="", help="calibration YAML (default: the Tello's)")
    ap.add_argument(
        "--realtime-factor",
        type=float,
        default=1.0,
        help="sim seconds per wall second (the protocol's timeouts stay wall time)",
    )
    ap.add_argument(
        "--image-latency",
        type=float,
        default=0.0,
        help="extra sim camera latency, s, on top of encode+network (default 0)",
    )
    ap.add_argument("--fps", type=float, default=30.0, help="video frame rate (the Tello: 30)")
    ap.add_argument(
        "--render-rate",
        type=float,
        default=30.0,
        help="sim camera renders per second; the stream stays at --fps, repeating the "
        "newest render (lower it on a loaded machine)",
    )
    ap.add_argument("--no-video", action="store_true", help="ignore streamon: no rendering")
    ap.add_argument(
        "--stamp-frames",
        action="store_true",
        help="draw the encode time as a corner barcode (the video benchmark)",
    )
    ap.add_argument("--no-noise", action="store_true", help="no sensor noise / motion blur")
    ap.add_argument(
        "--realism",
        choices=PRESETS,
        default="real",
        help="the world: real (a Tello as it is) or ideal (the kind test world)",
    )
    ap.add_argument(
        "--realism-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one realism field (as the sim node's realism.<field>); repeatable",
    )
    ap.add_argument(
        "--fault-clock",
        choices=("start", "takeoff"),
        default="takeoff",
        help="the fault_* times count from the emulator's start or from the first takeoff",
    )
    ap.add_argument(
        "--repeat-limit",
        type=float,
        default=0.25,
        help="sim s: the stream repeats the newest render at most this long (at least two "
        "render periods) after it came; longer without one (a freeze, a latency spike) it "
        "sends nothing",
    )
    ap.add_argument("--video-log", type=Path, help="JSON lines of every video frame sent")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.repeat_limit) and 0 < args.repeat_limit <= 10):
        ap.error("--repeat-limit must be within (0, 10] s")
    try:
        args.realism_config = with_overrides(
            preset(args.realism), overrides_from_text(args.realism_set)
        )
    except ValueError as exc:  # ConfigError too: the reason names the field
        ap.error(f"--realism-set: {exc}")
    for name in ("command_port", "state_port", "video_port"):
        if not 1 <= getattr(args, name) <= 65535:
            ap.error(f"--{name.replace('_', '-')} must be a UDP port 1..65535")
    if not (math.isfinite(args.realtime_factor) and 0.05 <= args.realtime_factor <= 20):
        ap.error("--realtime-factor must be within 0.05..20")
    if not (math.isfinite(args.image_latency) and 0 <= args.image_latency <= 2):
        ap.error("--image-latency must be within 0..2 s")
    for name in ("fps", "render_rate"):
        if not (math.isfinite(getattr(args, name)) and 1 <= getattr(args, name) <= 60):
            ap.error(f"--{name.replace('_', '-')} must be within 1..60")
    if args.seed < 0:
        ap.error("--seed must be >= 0")
    try:
        socket.inet_aton(args.bind)
    except OSError:
        ap.error(f"--bind must be an IPv4 address, got {args.bind!r}")
    return args


class _JsonLines:
    def __init__(self, path: Path | None) -> None:
        self._file: IO | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "a", buffering=1)  # line-buffered: readers see it live

    def write(self, obj: dict) -> None:
        if self._file is not None:
            self._file.write(json.dumps(obj) + "\n")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class Emulator:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        track_path = resolve_param_path(args.track, "tracks")
        self.track = load_track(track_path)
        camera = (
            resolve_param_path(args.camera_file, "camera")
            if args.camera_file
            else default_camera_file()
        )
        calibration = load_calibration(camera)
        self.video_enabled = not args.no_video
        config = SimConfig(
            lighting=args.lighting,
            seed=args.seed,
            image_latency_s=args.image_latency,
            image_rate_hz=args.render_rate,
            render=self.video_enabled,
            motion_blur=not args.no_noise,
            noise=not args.no_noise,
        )
        # the driver samples rc itself and the stream is real H.264 here: the world models the
        # rest (frame drops and faults included: a dropped frame is not sent), and the streamer
        # loses datagrams with the same burst model
        self.realism = replace(args.realism_config, rc_rate_hz=0.0, h264=False)
        self.world = SimWorld(self.track, calibration, config, self.realism, args.realism)
        self._fault_clock_waits = args.fault_clock == "takeoff"
        if self._fault_clock_waits:
            self.world.fault_origin_s = math.inf  # no fault before the takeoff
        if args.realism_set:
            _log.info(f"realism {args.realism} with {', '.join(args.realism_set)}")
        if self.video_enabled:
            _ = self.world.renderer  # build it now (~1-2 s), not while the first command waits
        self.protocol = SdkProtocol(self.world)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # SO_REUSEADDR lets a client that binds 0.0.0.0 on the same port (DJITelloPy binds
        # its command socket to 8889, the port it sends to) share the port with us on one host
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((args.bind, args.command_port))
        self.sock.setblocking(False)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self._kernel_stamps = True
        except OSError:  # not Linux: the log's "kt" is our receive time
            self._kernel_stamps = False
        # state and video leave from the drone's address too (clients filter on it)
        self.out_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.out_sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
        self.out_sock.bind((args.bind, 0))
        self.log = _JsonLines(args.log)
        self.events = _JsonLines(args.events)
        self.video_log = _JsonLines(args.video_log)
        self.host_ip: str | None = None
        self.streaming = False
        self.video = None
        self._last_frame_t = 0.0  # sim time of the newest frame released to the stream
        # a slow --render-rate releases a frame every 1/rate: that is no stall
        self._repeat_limit_s = max(args.repeat_limit, 2.0 / args.render_rate)
        self._running = True

    def stop(self, *_args) -> None:
        self._running = False

    def _start_video(self) -> None:
        if self.video is None:
            from .channel import GilbertElliottLoss
            from .emulator_video import EncoderConfig, H264Encoder, VideoStreamer

            cal = self.world.calibration
            encoder = H264Encoder(
                EncoderConfig(width=cal.width, height=cal.height, fps=self.args.fps)
            )
            r = self.realism
            loss = GilbertElliottLoss(
                r.datagram_loss,
                r.loss_burst_datagrams,
                np.random.default_rng(self.world.draw.channel_seed),
            )
            self.video = VideoStreamer(
                self.out_sock,
                encoder,
                fps=self.args.fps,
                stamp_frames=self.args.stamp_frames,
                loss=loss,
                on_sent=self._on_frame_sent,
            )
        self.video.set_target((self.host_ip, self.args.video_port))

    def _on_frame_sent(self, datagrams: int, release_t: float) -> None:
        """Log one video frame sent (the streamer's thread)."""
        self.video_log.write(
            {"mono": time.monotonic(), "t": round(release_t, 4), "datagrams": datagrams}
        )

    def _submit_frames(self) -> None:
        """Hand the newest released frame to the streamer; a dropped one withdraws the last."""
        frames = self.world.pop_frames()
        if not frames or self.video is None or not self.streaming:
            return
        self._last_frame_t = self.world.t
        image = frames[-1].image  # None: dropped (frame_drop, fault_frame_drop_pct)
        if image is not None:
            self.video.submit(image, frames[-1].stamp_s)
        else:
            self.video.drop()

    def _stall_if_no_frames(self) -> None:
        """Silence the stream once no frame was released for --repeat-limit of sim time.

        Sim time, as the faults are: a frozen or held-back stream goes quiet, while a starved
        emulator (whose sim time slows down with it) keeps repeating its newest render.
        """
        if self.video is not None and self.world.t - self._last_frame_t > self._repeat_limit_s:
            self.video.stall()

    def _receive(self) -> tuple[bytes, tuple[str, int], float]:
        """One datagram, its sender and when the kernel received it (wall clock)."""
        if not self._kernel_stamps:
            data, address = self.sock.recvfrom(4096)
            return data, address, time.time()
        data, ancillary, _flags, address = self.sock.recvmsg(
            4096, socket.CMSG_SPACE(_TIMESPEC.size)
        )
        for level, kind, payload in ancillary:
            if (
                level == socket.SOL_SOCKET
                and kind == SO_TIMESTAMPNS
                and len(payload) >= _TIMESPEC.size
            ):
                seconds, nanoseconds = _TIMESPEC.unpack(payload[: _TIMESPEC.size])
                return data, address, seconds + nanoseconds * 1e-9
        return data, address, time.time()

    def _on_datagram(self, data: bytes, address: tuple[str, int], kernel_wall_s: float) -> None:
        text = data.decode("utf-8", errors="replace")
        self.log.write(
            {
                "t": time.time(),
                "mono": time.monotonic(),
                "kt": kernel_wall_s,
                "src": f"{address[0]}:{address[1]}",
                "data": text,
            }
        )
        was_sdk = self.protocol.sdk_mode
        reply = self.protocol.handle(text, address)
        word = text.strip().split(" ")[0].lower() if text.strip() else ""
        if self.protocol.sdk_mode and (not was_sdk or word == "command"):
            if self.host_ip != address[0]:
                _log.info(f"commanded by {address[0]}; state to :{self.args.state_port}")
            self.host_ip = address[0]
        if reply is not None and reply == "ok" and word in ("streamon", "streamoff"):
            self.streaming = word == "streamon"
            if self.video_enabled and self.streaming:
                self._start_video()
            elif self.video is not None:
                self.video.set_target(None)
        if reply is not None:
            self._reply(reply, address)

    def _reply(self, text: str, address: tuple[str, int]) -> None:
        # `unknown command: <text>` echoes what came in, which may be any bytes (a stray RTPS
        # datagram on our port once crashed the emulator here); the wire is ASCII, as a Tello's
        try:
            self.sock.sendto(text.encode("ascii", errors="replace"), address)
        except OSError as exc:
            _log.debug(f"reply to {address} failed: {exc}")

    def run(self) -> int:
        selector = selectors.DefaultSelector()
        selector.register(self.sock, selectors.EVENT_READ)
        rtf = self.args.realtime_factor
        last = time.monotonic()
        next_state = last
        _log.info(
            f"Tello emulator on {self.args.bind}:{self.args.command_port}, track "
            f"{self.track.name}, {'video' if self.video_enabled else 'no video'}"
        )
        try:
            while self._running:
                now = time.monotonic()
                timeout = max(0.0, min(last + STEP_S, next_state) - now)
                for _key, _ev in selector.select(timeout):
                    while True:
                        try:
                            data, address, kernel_wall_s = self._receive()
                        except (BlockingIOError, InterruptedError):
                            break
                        except OSError:
                            break
                        self._on_datagram(data, address, kernel_wall_s)
                now = time.monotonic()
                if now - last >= STEP_S:
                    # wall time elapsed, capped so a stall (load) does not become a jump
                    self.world.step(min(now - last, 0.1) * rtf)
                    last = now
                    airborne = self.world.state.status in ("taking_off", "flying")
                    if self._fault_clock_waits and airborne:
                        self._fault_clock_waits = False
                        self.world.start_fault_clock()
                        _log.info(f"fault clock started at takeoff (sim {self.world.t:.2f} s)")
                    for text, address in self.protocol.poll():
                        self._reply(text, address)
                    for event in self.world.pop_events():
                        self.events.write(event)
                        _log.info(f"event {event}")
                    self._submit_frames()
                    self._stall_if_no_frames()
                if self.host_ip is not None and now >= next_state and self.world.telemetry_alive():
                    next_state = max(next_state + STATE_PERIOD_S, now)
                    try:
                        self.out_sock.sendto(
                            self.protocol.state_string().encode("ascii"),
                            (self.host_ip, self.args.state_port),
                        )
                    except OSError:
                        pass
                elif self.host_ip is None:
                    next_state = now + STATE_PERIOD_S
        finally:
            for event in self.world.pop_events():
                self.events.write(event)
            if self.video is not None:
                self.video.close()
            self.sock.close()
            self.out_sock.close()
            self.log.close()
            self.events.close()
            self.video_log.close()
            video = ""
            if self.video is not None:
                v = self.video
                video = (
                    f"; video {v.frames_sent} frames sent ({v.frames_repeated} repeats, "
                    f"{v.frames_late} late; of {v.frames_submitted + v.frames_dropped} "
                    f"released {v.frames_dropped} dropped; stalled {v.stalls} times), encode "
                    f"{1000 * v.encode_time_s / max(1, v.frames_sent):.1f} ms/frame"
                )
            _log.info(f"stopped; drone {self.world.state.status}{video}")
        return 0


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING if args.quiet else logging.INFO,
        format="[tello_emulator] %(message)s",
        stream=sys.stderr,
    )
    try:
        emulator = Emulator(args)
    except (TrackError, CalibrationError, FileNotFoundError) as exc:
        _log.error(f"bad configuration: {exc}")
        sys.exit(2)
    except OSError as exc:
        _log.error(f"cannot bind {args.bind}:{args.command_port}: {exc.strerror or exc}")
        sys.exit(1)
    signal.signal(signal.SIGINT, emulator.stop)
    signal.signal(signal.SIGTERM, emulator.stop)
    sys.exit(emulator.run())


if __name__ == "__main__":
    main()
