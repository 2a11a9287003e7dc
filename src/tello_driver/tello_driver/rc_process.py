"""The rc stream in a process of its own: an `RcStreamer` that no thread of the driver can stall.

Why a process: in the driver the stream thread shares one GIL with the video decoder, the image
publisher and the executor threads. Under a 1000 Hz cmd_vel flood beside a busy core the stream
thread (SCHED_RR) woke on time but then waited for the GIL (ticks up to 32 ms late here, ~40 in
CI), held by a normal-priority thread that the kernel had preempted for another process: a
priority inversion that no switch interval cures, and a 2-period hole in the stream
(test_driver_faults: the flood test; with the video off the lateness stayed under 4 ms). A child
with its own interpreter has its own GIL.

The child sends on the driver's own command socket (inherited fd), so the Tello sees every
datagram from the one address it replies to. It is fed over a pipe (one text line per message):

  parent -> child   T a b c d t   newest target, received at monotonic t (the watchdog's start)
                    A             activate (after takeoff)
                    D h n         deactivate; h = 1: send one rc 0 0 0 0; acknowledged with n
                    S             stop (answered with `bye`)
  child -> parent   ready r       started; r = 1: SCHED_RR granted, 0: refused, - : not asked
                    ack n s w     deactivate n done (s datagrams sent, w watchdog hovers)
                    log text      a warning for the driver's log
                    bye s w       stopped

`deactivate()` returns only after the child acknowledged it, so, as in-process, no stream datagram
follows its hover and a `land` sent after it goes out after the hover.

If the driver dies (SIGKILL, a crash) while the stream is active, the child sees its pipe close
and sends rc 0 0 0 0 and `land` twice, then exits: the drone never keeps flying a stale stick
command. If the child cannot start or dies, the stream goes on in the driver (`RcStreamer`),
logged as an error.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Callable

from tello_common.rc_mapping import HOVER, RcCommand

from .sdk import RcStreamConfig, RcStreamer

_log = logging.getLogger(__name__)

ACK_TIMEOUT_S = 0.5  # a child that does not confirm a deactivate this fast is treated as dead
START_TIMEOUT_S = 5.0  # interpreter start-up on a slow Jetson, with the re-exec of the ROS wheels
FAILSAFE_LAND_SPACING_S = 0.1  # the SDK's command spacing: two `land`, against one lost datagram


class RcStreamProcess:
    """The parent's side: same interface as `RcStreamer` (set_target, activate, deactivate, close).

    `fd` is the command socket the child sends on; `send` sends one rc datagram from this
    process, for the in-process fallback.
    """

    def __init__(
        self,
        fd: int,
        drone_address: tuple[str, int],
        send: Callable[[RcCommand], None],
        config: RcStreamConfig,
        log: logging.Logger | None = None,
        python: str = sys.executable,
    ) -> None:
        self.config = config
        self._send = send
        self._log = log or _log
        self._lock = threading.Lock()  # the mirror below, the fallback switch, the pipe writes
        self._acked = threading.Condition(self._lock)
        self._active = False
        self._target = HOVER
        self._last_cmd_s = -math.inf
        self._ack_seq = 0  # the last deactivate the child confirmed
        self._seq = 0
        self._closing = False
        self._fallback: RcStreamer | None = None
        self.realtime: bool | None = None
        self.sent = 0  # as the child last reported
        self.watchdog_hovers = 0
        self.dropped_targets = 0  # a full pipe: the next target supersedes them anyway
        command = [
            python, "-m", "tello_driver.rc_process", "--fd", str(fd),
            "--drone", drone_address[0], str(drone_address[1]),
            "--rate-hz", repr(config.rate_hz), "--cmd-timeout-s", repr(config.cmd_timeout_s),
            "--realtime-priority", str(config.realtime_priority),
        ]
        try:
            self._child = subprocess.Popen(
                command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(fd,),
                bufsize=0,
            )
        except OSError as exc:
            self._child = None
            self._log.error(f"rc stream process did not start ({exc}): the stream runs in the "
                            f"driver, where a busy machine can delay it")
            self._fallback = RcStreamer(send, config, log=self._log)
            return
        self._stdin = self._child.stdin.fileno()
        os.set_blocking(self._stdin, False)  # a stuck child never blocks a cmd_vel callback
        self._reader = threading.Thread(target=self._read, name="tello-rc-pipe", daemon=True)
        self._reader.start()

    @property
    def active(self) -> bool:
        return self._active

    @property
    def pid(self) -> int | None:
        return None if self._child is None else self._child.pid

    @property
    def in_process(self) -> bool:
        """True when the stream runs in the driver (the child failed)."""
        return self._fallback is not None

    def set_target(self, rc: RcCommand, received_s: float | None = None) -> None:
        now = time.monotonic()
        at = now if received_s is None else min(received_s, now)
        with self._lock:
            if at < self._last_cmd_s:
                return
            self._target, self._last_cmd_s = rc, at
            if self._fallback is not None:
                self._fallback.set_target(rc, at)
                return
            line = f"T {rc.a} {rc.b} {rc.c} {rc.d} {at!r}\n"
            if not self._write(line, wait_s=0.0):
                self.dropped_targets += 1

    def activate(self) -> None:
        with self._lock:
            self._active, self._target = True, HOVER
            if self._fallback is not None:
                self._fallback.activate()
            elif not self._write("A\n", wait_s=ACK_TIMEOUT_S):
                self._fall_back_locked("did not take `activate`")

    def deactivate(self, send_hover: bool = True) -> None:
        with self._lock:
            self._active, self._target = False, HOVER
            if self._fallback is None:
                self._seq += 1
                seq = self._seq
                if self._write(f"D {int(send_hover)} {seq}\n", wait_s=ACK_TIMEOUT_S):
                    deadline = time.monotonic() + ACK_TIMEOUT_S
                    while self._ack_seq < seq and self._fallback is None:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            break
                        self._acked.wait(left)
                    if self._ack_seq >= seq:
                        return
                if self._fallback is None:
                    self._fall_back_locked("did not confirm a deactivate")
            self._fallback.deactivate(send_hover=send_hover)

    def close(self) -> None:
        with self._lock:
            self._closing = True
            if self._fallback is None and self._child is not None:
                self._write("S\n", wait_s=ACK_TIMEOUT_S)
        if self._child is not None:
            try:
                self._child.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self._child.kill()
                self._child.wait(timeout=2.0)
            self._reader.join(timeout=2.0)
            self._child.stdin.close()
            self._child.stdout.close()
        if self._fallback is not None:
            self._fallback.close()

    # ---- inside --------------------------------------------------------------------------
    def _write(self, line: str, wait_s: float) -> bool:
        """One whole line to the child (a pipe write <= PIPE_BUF is atomic); False: not sent."""
        data = line.encode("ascii")
        deadline = time.monotonic() + wait_s
        while True:
            try:
                os.write(self._stdin, data)
                return True
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                select.select([], [self._stdin], [], left)
            except OSError:  # EPIPE: the child is gone
                return False

    def _read(self) -> None:
        for raw in _lines(self._child.stdout.fileno()):
            words = raw.decode("utf-8", errors="replace").split(" ", 1)
            kind, rest = words[0], (words[1] if len(words) > 1 else "")
            if kind == "ack" or kind == "bye":
                try:
                    numbers = [int(x) for x in rest.split()]
                    if len(numbers) != (3 if kind == "ack" else 2):
                        raise ValueError(f"{len(numbers)} numbers")
                except ValueError:
                    self._log.warning(f"rc stream process: unreadable line {raw[:80]!r}")
                    continue
                with self._lock:
                    if kind == "ack":
                        self._ack_seq = max(self._ack_seq, numbers[0])
                        numbers = numbers[1:]
                    self.sent, self.watchdog_hovers = numbers[0], numbers[1]
                    self._acked.notify_all()
            elif kind == "ready":
                self.realtime = {"1": True, "0": False}.get(rest)
            elif kind == "log":
                self._log.warning(rest)
        code = self._child.wait()
        with self._lock:
            if not self._closing and self._fallback is None:
                self._fall_back_locked(f"exited with code {code}")
            self._acked.notify_all()

    def _fall_back_locked(self, why: str) -> None:
        """Carry the stream on in this process, in the state the child had."""
        self._log.error(f"rc stream process {why}: the stream goes on in the driver")
        if self._child is not None and self._child.poll() is None:
            self._child.kill()
        fallback = RcStreamer(self._send, self.config, log=self._log)
        if self._active:
            fallback.activate()
            if math.isfinite(self._last_cmd_s):
                fallback.set_target(self._target, self._last_cmd_s)
        self._fallback = fallback
        self._acked.notify_all()


def _lines(fd: int):
    """Yield the lines read from `fd` until its end (one os.read per chunk, not per byte)."""
    buffer = b""
    while True:
        try:
            chunk = os.read(fd, 65536)
        except InterruptedError:
            continue
        except OSError:
            chunk = b""
        if not chunk:
            return
        buffer += chunk
        *lines, buffer = buffer.split(b"\n")
        yield from lines


# ---- the child ---------------------------------------------------------------------------
class _PipeLog:
    """RcStreamer's warnings, as `log` lines for the driver to print."""

    def __init__(self, emit: Callable[[str], None]) -> None:
        self._emit = emit

    def warning(self, text: str) -> None:
        self._emit("log " + text.replace("\n", " "))

    info = error = warning


def _child_main(args: argparse.Namespace) -> int:
    # a Ctrl-C reaches the whole process group: the driver's orderly shutdown stops us, not it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sys.setswitchinterval(0.0005)  # two threads only; the stream must not wait for the reader
    sock = socket.socket(fileno=args.fd)
    drone = (args.drone[0], int(args.drone[1]))
    out_lock = threading.Lock()

    def emit(line: str) -> None:
        with out_lock:
            try:
                os.write(1, (line + "\n").encode("utf-8", errors="replace"))
            except OSError:
                pass  # the driver is gone; the pipe's end tells the main loop

    realtime = "-"
    if args.realtime_priority > 0 and hasattr(os, "sched_setscheduler"):
        # the reader thread too: a preempted reader holding our GIL would stall the stream
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(args.realtime_priority))
            realtime = "1"
        except (OSError, ValueError):
            realtime = "0"

    def send_text(text: str) -> None:
        try:
            sock.sendto(text.encode("ascii"), drone)
        except OSError:
            pass  # no route: the same as a lost datagram

    streamer = RcStreamer(
        lambda rc: send_text(rc.to_sdk()),
        RcStreamConfig(args.rate_hz, args.cmd_timeout_s, args.realtime_priority),
        log=_PipeLog(emit),
    )
    emit(f"ready {realtime}")
    for line in _lines(0):
        words = line.decode("ascii", errors="replace").split()
        if not words:
            continue
        kind = words[0]
        if kind == "T" and len(words) == 6:
            a, b, c, d = (int(x) for x in words[1:5])
            streamer.set_target(RcCommand(a, b, c, d), float(words[5]))
        elif kind == "A":
            streamer.activate()
        elif kind == "D" and len(words) == 3:
            streamer.deactivate(send_hover=words[1] == "1")
            emit(f"ack {words[2]} {streamer.sent} {streamer.watchdog_hovers}")
        elif kind == "S":
            streamer.deactivate(send_hover=False)
            streamer.close()
            emit(f"bye {streamer.sent} {streamer.watchdog_hovers}")
            return 0
    # the pipe ended without `S`: the driver is gone
    if streamer.active:
        streamer.deactivate(send_hover=True)
        print("tello_driver rc process: the driver is gone while flying: rc 0 0 0 0, then land",
              file=sys.stderr, flush=True)
        for _ in range(2):
            time.sleep(FAILSAFE_LAND_SPACING_S)
            send_text("land")
    streamer.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the Tello rc stream (started by tello_driver)")
    parser.add_argument("--fd", type=int, required=True, help="the command socket's descriptor")
    parser.add_argument("--drone", nargs=2, required=True, metavar=("IP", "PORT"))
    parser.add_argument("--rate-hz", type=float, required=True)
    parser.add_argument("--cmd-timeout-s", type=float, required=True)
    parser.add_argument("--realtime-priority", type=int, default=0)
    return _child_main(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
