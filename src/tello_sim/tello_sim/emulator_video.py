"""The emulator's video: BGR frames -> H.264 as a Tello sends it, over UDP (no rclpy).

libx264 with `tune=zerolatency` (no B-frames, no lookahead: one frame in, one frame out) and
`preset=ultrafast`, a keyframe every `gop` frames with SPS/PPS repeated in band (x264 does so
when no global header is requested), so a decoder that joins late starts at the next keyframe,
as with a real Tello. Each frame goes out in datagrams of at most 1460 bytes, ending with a
shorter one (tello_common.h264.packetise).

`stamp_barcode` / `read_barcode` put a number (the encode time) into the image's top-left corner
as big black/white cells that survive compression: the video benchmark reads it back after the
driver's decode, to measure encode -> publish across processes.
"""

from __future__ import annotations

from dataclasses import dataclass
import fractions
import logging
import socket
import threading
import time
from typing import Callable

import numpy as np

from tello_common.h264 import MAX_DATAGRAM, packetise

_log = logging.getLogger(__name__)

BARCODE_BITS = 48
BARCODE_CELL_PX = 12  # 48 cells x 12 px = 576 px wide, 12 px high + a guard row


def stamp_barcode(image: np.ndarray, value: int, cell_px: int = BARCODE_CELL_PX) -> None:
    """Write `value` (48 bits, MSB first) into row 0 of cells, in place: white = 1, black = 0."""
    if not 0 <= value < 1 << BARCODE_BITS:
        raise ValueError(f"barcode value must fit {BARCODE_BITS} bits, got {value}")
    for bit in range(BARCODE_BITS):
        on = (value >> (BARCODE_BITS - 1 - bit)) & 1
        image[0:cell_px, bit * cell_px : (bit + 1) * cell_px] = 255 if on else 0


def read_barcode(image: np.ndarray, cell_px: int = BARCODE_CELL_PX) -> int:
    """Read the value written by stamp_barcode at the cell centres, after lossy coding."""
    value = 0
    c = cell_px // 2
    for bit in range(BARCODE_BITS):
        patch = image[c - 2 : c + 2, bit * cell_px + c - 2 : bit * cell_px + c + 2]
        value = (value << 1) | int(patch.mean() > 127)
    return value


@dataclass(frozen=True)
class EncoderConfig:
    width: int = 960
    height: int = 720
    fps: float = 30.0
    gop: int = 30  # a keyframe every second, as the Tello does about
    bit_rate: int = 2_500_000  # the Tello streams ~2-4 Mbit/s


class H264Encoder:
    def __init__(self, config: EncoderConfig = EncoderConfig()) -> None:
        import av

        self._av = av
        self.config = config
        ctx = av.CodecContext.create("libx264", "w")
        ctx.width = config.width
        ctx.height = config.height
        ctx.pix_fmt = "yuv420p"
        ctx.time_base = fractions.Fraction(1, int(round(config.fps)))
        ctx.framerate = fractions.Fraction(int(round(config.fps)), 1)
        ctx.gop_size = config.gop
        ctx.bit_rate = config.bit_rate
        ctx.max_b_frames = 0
        # repeat-headers: SPS/PPS before every keyframe, in band (Annex-B), as the Tello sends
        ctx.options = {
            "preset": "ultrafast",
            "tune": "zerolatency",
            "x264-params": f"keyint={config.gop}:min-keyint={config.gop}:repeat-headers=1",
        }
        self._ctx = ctx
        self._pts = 0

    def encode(self, image: np.ndarray) -> bytes:
        """One BGR frame -> its Annex-B bytes (zerolatency: never held back)."""
        if image.shape[:2] != (self.config.height, self.config.width):
            import cv2

            image = cv2.resize(image, (self.config.width, self.config.height))
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="bgr24")
        frame.pts = self._pts
        self._pts += 1
        return b"".join(bytes(p) for p in self._ctx.encode(frame))


class VideoStreamer:
    """A thread that streams at a fixed frame rate, as a camera does.

    Every 1/fps it encodes the newest image handed in (again, if the sim has not rendered a new one
    since: the renderer may run slower than the stream, e.g. --render-rate on a loaded machine) and
    sends it. Nothing is queued, so encoding can never make the stream lag behind the sim.

    `drop()` withdraws the newest image: the frame was lost, nothing goes out until the next
    one; `stall()` does the same for a stream whose frames stopped coming (a frozen camera,
    frames held back by a latency spike: the caller judges that on sim time), so it sends
    nothing, as a real one does, instead of the last picture with fresh stamps. `on_sent(n)` is
    called (the streamer's thread) after each frame with the number of datagrams sent and the
    time handed in with the image.
    """

    def __init__(
        self,
        sock: socket.socket,
        encoder: H264Encoder,
        fps: float = 30.0,
        stamp_frames: bool = False,
        max_datagram: int = MAX_DATAGRAM,
        loss=None,
        on_sent: Callable[[int, float], None] | None = None,
    ) -> None:
        self._sock = sock
        self._encoder = encoder
        self.period_s = 1.0 / fps
        self.stamp_frames = stamp_frames
        self.max_datagram = max_datagram
        self.loss = loss  # channel.GilbertElliottLoss or None: WiFi bursts
        self._cond = threading.Condition()
        self._image: np.ndarray | None = None
        self._image_t = 0.0  # the caller's time of the image (the emulator: sim time)
        self._fresh = False
        self.on_sent = on_sent
        self._target: tuple[str, int] | None = None
        self._stop = False
        self.frames_sent = 0
        self.frames_repeated = 0
        self.frames_late = 0
        self.frames_dropped = 0  # withdrawn by drop()
        self.frames_submitted = 0  # images handed in by submit()
        self.stalls = 0  # times stall() silenced the stream
        self.bytes_sent = 0
        self.encode_time_s = 0.0
        self._thread = threading.Thread(target=self._run, name="emulator-video", daemon=True)
        self._thread.start()

    def set_target(self, target: tuple[str, int] | None) -> None:
        with self._cond:
            self._target = target
            self._cond.notify()

    def submit(self, image: np.ndarray, t: float = 0.0) -> None:
        """Hand in the newest image (`t`: its time, for on_sent); it goes out next frame time."""
        with self._cond:
            self._image = image
            self._image_t = t
            self._fresh = True
            self.frames_submitted += 1

    def drop(self) -> None:
        """Withdraw the newest image (the frame is lost): nothing goes out until the next one."""
        with self._cond:
            self._image = None
            self._fresh = False
            self.frames_dropped += 1

    def stall(self) -> None:
        """Stop repeating the newest image (no frame is coming): silence until the next one."""
        with self._cond:
            if self._image is not None:
                self._image = None
                self._fresh = False
                self.stalls += 1

    def _run(self) -> None:
        next_t = time.monotonic()
        while True:
            with self._cond:
                while not self._stop and (self._target is None or self._image is None):
                    self._cond.wait(0.1)
                    next_t = time.monotonic()
                if self._stop:
                    return
                wait = next_t - time.monotonic()
                if wait > 0:
                    self._cond.wait(wait)
                    continue
                image, target, image_t = self._image, self._target, self._image_t
                if not self._fresh:
                    self.frames_repeated += 1
                self._fresh = False
            next_t += self.period_s
            if next_t < time.monotonic():  # behind (load): skip, never burst
                self.frames_late += 1
                next_t = time.monotonic() + self.period_s
            self._send(image, target, image_t)

    def _send(self, image: np.ndarray, target: tuple[str, int], image_t: float = 0.0) -> None:
        if self.stamp_frames:
            image = image.copy()
            # wall-clock microseconds at encode start (mod 2^48): the benchmark compares it with
            # the driver's image stamp, which is the wall clock at decode
            stamp_barcode(image, int(time.time() * 1e6) % (1 << BARCODE_BITS))
        started = time.perf_counter()
        data = self._encoder.encode(image)
        self.encode_time_s += time.perf_counter() - started
        sent = 0
        for chunk in packetise(data, self.max_datagram):
            if self.loss is not None and self.loss.lose():
                continue  # lost over the air
            try:
                self._sock.sendto(chunk, target)
            except OSError as exc:  # nobody listening yet: like radio into the void
                _log.debug("video sendto %s failed: %s", target, exc)
                break
            self.bytes_sent += len(chunk)
            sent += 1
        self.frames_sent += 1
        if self.on_sent is not None:
            self.on_sent(sent, image_t)

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=2.0)
