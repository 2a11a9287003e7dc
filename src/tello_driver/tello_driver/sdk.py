"""Tello SDK 2.0 commands over UDP: request/reply with timeouts and retries, and the rc stream.

No rclpy here. Facts we honour (docs/reference.md, Tello SDK):
- the reply comes back to the socket that sent the command, from the drone's port 8889; a
  datagram from any other address is not a reply and is ignored (counted);
- commands are spaced >= 0.1 s apart, else the drone drops them; `rc` is the exception: it has
  no reply, is sent at a fixed rate, and is never retried (the next tick supersedes it);
- replies are `ok`, `error` / `error <text>`, `unknown command: ...`, or a value (`battery?`).
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
import math
import os
import queue
import socket
import threading
import time
from typing import Callable

from tello_common.rc_mapping import HOVER, RcCommand

_log = logging.getLogger(__name__)


class CommandTimeoutError(TimeoutError):
    """No reply from the drone within the timeout, after every retry."""


class CommandCancelledError(CommandTimeoutError):
    """The wait for a reply was cut short by `TelloCommander.cancel()` (link lost, shutdown)."""


_CANCEL = object()  # put on the reply queue to wake a waiting send()


@dataclass(frozen=True)
class CommandConfig:
    drone_ip: str = "192.168.10.1"
    command_port: int = 8889
    local_ip: str = "0.0.0.0"  # local bind address of the command socket
    local_command_port: int = 0  # 0 = any free port (several drivers on one host)
    command_interval_s: float = 0.1  # the SDK's minimum spacing between commands
    reply_timeout_s: float = 3.0
    retries: int = 2  # extra attempts after a timeout

    def __post_init__(self) -> None:
        for name in ("command_port", "local_command_port"):
            port = getattr(self, name)
            if not 0 <= port <= 65535 or (name == "command_port" and port == 0):
                raise ValueError(f"{name} must be a UDP port, got {port}")
        if not (math.isfinite(self.command_interval_s) and self.command_interval_s >= 0):
            raise ValueError(f"command_interval_s must be >= 0, got {self.command_interval_s}")
        if not (math.isfinite(self.reply_timeout_s) and self.reply_timeout_s > 0):
            raise ValueError(f"reply_timeout_s must be > 0, got {self.reply_timeout_s}")
        if self.retries < 0:
            raise ValueError(f"retries must be >= 0, got {self.retries}")


@dataclass(frozen=True)
class Reply:
    command: str
    text: str
    attempts: int
    elapsed_s: float

    @property
    def ok(self) -> bool:
        return self.text.strip().lower() == "ok"

    @property
    def is_error(self) -> bool:
        t = self.text.strip().lower()
        return t.startswith("error") or t.startswith("unknown command")

    @property
    def value(self) -> str:
        return self.text.strip()


class TelloCommander:
    """One command socket to the drone.

    `send()` is blocking and serialised (the SDK has no request ids: one command in flight at a
    time); `send_rc()` and `send_no_reply()` bypass the queue.
    """

    def __init__(self, config: CommandConfig) -> None:
        self.config = config
        self.drone_address = (config.drone_ip, config.command_port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((config.local_ip, config.local_command_port))
        self._sock.settimeout(0.2)
        self._replies: queue.Queue[object] = queue.Queue()
        self._generation = 0  # cancel() bumps it: a send of an older one gives up
        self._command_lock = threading.Lock()
        self._last_command_s = -math.inf
        self._stop = threading.Event()
        self.ignored_datagrams = 0
        self.timeouts = 0
        self.last_reply_monotonic_s = -math.inf
        self._thread = threading.Thread(target=self._receive, name="tello-command", daemon=True)
        self._thread.start()

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def fileno(self) -> int:
        """Return the command socket's descriptor: the rc stream process sends on it too."""
        return self._sock.fileno()

    @property
    def busy(self) -> bool:
        return self._command_lock.locked()

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data, address = self._sock.recvfrom(4096)
            except socket.timeout:
                continue
            except OSError:
                # ICMP port-unreachable of a missing drone, or the socket closed at shutdown
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            if address != self.drone_address:
                self.ignored_datagrams += 1
                continue
            try:
                text = data.decode("utf-8", errors="replace").strip()
            except Exception:  # noqa: BLE001
                continue
            self.last_reply_monotonic_s = time.monotonic()
            self._replies.put(text)

    def _sendto(self, text: str) -> None:
        try:
            self._sock.sendto(text.encode("ascii"), self.drone_address)
        except OSError as exc:
            # no route / unreachable: the same as a lost datagram, the caller's timeout handles it
            _log.debug("sendto %s failed: %s", self.drone_address, exc)

    def send(
        self,
        command: str,
        timeout_s: float | None = None,
        retries: int | None = None,
        lock_wait_s: float | None = None,
    ) -> Reply:
        """Send a command and wait for its reply.

        Raises CommandTimeoutError after every retry failed, or when another command still holds
        the socket after `lock_wait_s` (None: wait for it); CommandCancelledError when cancel()
        is called meanwhile.
        """
        timeout_s = self.config.reply_timeout_s if timeout_s is None else timeout_s
        retries = self.config.retries if retries is None else retries
        started = time.monotonic()
        if not self._command_lock.acquire(timeout=-1 if lock_wait_s is None else lock_wait_s):
            raise CommandTimeoutError(
                f"{command!r} not sent: another command still waits for its reply"
            )
        try:
            return self._send_locked(command, timeout_s, retries, started)
        finally:
            self._command_lock.release()

    def _send_locked(self, command: str, timeout_s: float, retries: int, started: float) -> Reply:
        generation = self._generation
        for attempt in range(1, retries + 2):
            if self._stop.is_set() or generation != self._generation:
                raise CommandCancelledError(f"{command!r} cancelled")
            wait = self._last_command_s + self.config.command_interval_s - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            # a late reply to an earlier, timed-out command must not answer this one
            self._drain()
            self._sendto(command)
            self._last_command_s = time.monotonic()
            deadline = time.monotonic() + timeout_s
            text = None
            while text is None:
                try:
                    item = self._replies.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    break
                if item is _CANCEL:
                    if generation != self._generation or self._stop.is_set():
                        self._last_command_s = time.monotonic()
                        raise CommandCancelledError(
                            f"{command!r} cancelled while waiting for its reply"
                        )
                    continue  # a stale wake-up from an earlier cancel
                text = str(item)
            self._last_command_s = time.monotonic()
            if text is None:
                continue
            return Reply(command, text, attempt, time.monotonic() - started)
        self.timeouts += 1
        raise CommandTimeoutError(
            f"no reply from {self.drone_address[0]}:{self.drone_address[1]} to "
            f"{command!r} after {retries + 1} attempt(s) of {timeout_s:g} s"
        )

    def _drain(self) -> None:
        while True:
            try:
                self._replies.get_nowait()
            except queue.Empty:
                return

    def send_rc(self, rc: RcCommand) -> None:
        """Fire and forget: no reply, no spacing, no retry."""
        self._sendto(rc.to_sdk())

    def cancel(self) -> None:
        """Wake a send() waiting for its reply now.

        The waiting send() raises CommandCancelledError; sends that start after this are not
        affected.
        """
        self._generation += 1
        self._replies.put(_CANCEL)

    def send_no_reply(self, command: str) -> None:
        """For `emergency`: must go out now, even while another command waits for its reply."""
        self._sendto(command)

    def close(self) -> None:
        self._stop.set()
        self.cancel()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._sock.close()


@dataclass(frozen=True)
class RcStreamConfig:
    rate_hz: float = 30.0  # >= 20 Hz: smooth control, and the keep-alive while flying
    cmd_timeout_s: float = 0.25  # no cmd_vel this long -> rc 0 0 0 0 (hover)
    # SCHED_RR priority of the stream thread (1 = the lowest real-time one; 0 = normal): on a
    # loaded machine a normal thread was woken up to 190 ms late, a 6-period gap in the stream
    realtime_priority: int = 1
    # in a child process with its own GIL (rc_process): no driver thread can delay a tick
    own_process: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 100.0):
            raise ValueError(f"rc rate_hz must be within 1..100, got {self.rate_hz}")
        if not (math.isfinite(self.cmd_timeout_s) and self.cmd_timeout_s > 0):
            raise ValueError(f"cmd_timeout_s must be > 0, got {self.cmd_timeout_s}")
        if not 0 <= self.realtime_priority <= 99:
            raise ValueError(
                f"rc realtime_priority must be within 0..99 (0 = off), got "
                f"{self.realtime_priority}"
            )


class RcStreamer:
    """A thread that sends the current rc target at a fixed rate while active.

    The cmd_vel watchdog lives here rather than in a ROS timer: the thread wakes exactly at
    `last command + cmd_timeout_s` and sends `rc 0 0 0 0` then, so the hover does not wait for
    the next tick nor for an executor busy with a 20 s takeoff call.

    `set_target()` is O(1) and wakes nobody: it stores the newest target and its time under a
    lock that the stream thread only holds to read them (never while sending), so a cmd_vel flood
    of any rate costs the stream thread nothing. The thread sends on a monotonic schedule and
    needs no wake-up for a new target: the next tick, at most one period away, carries it.
    """

    def __init__(
        self,
        send: Callable[[RcCommand], None],
        config: RcStreamConfig,
        clock: Callable[[], float] = time.monotonic,
        log: logging.Logger | None = None,
    ) -> None:
        self._send = send
        self.config = config
        self._log = log or _log
        self.realtime: bool | None = None  # SCHED_RR granted; None: not asked for
        self._clock = clock
        self._cond = threading.Condition()
        # held around each datagram and by deactivate(): no stream datagram follows its hover
        self._send_lock = threading.Lock()
        self._active = False
        self._target = HOVER
        self._last_cmd_s = -math.inf
        self._timed_out = True
        self._stop = False
        self.sent = 0
        self.watchdog_hovers = 0
        self._thread = threading.Thread(target=self._run, name="tello-rc", daemon=True)
        self._thread.start()

    @property
    def active(self) -> bool:
        return self._active

    def set_target(self, rc: RcCommand, received_s: float | None = None) -> None:
        """Store the newest command; the watchdog counts from `received_s` (default now).

        Pass when the command arrived (this clock), so a late callback does not push the hover
        later.
        """
        now = self._clock()
        at = now if received_s is None else min(received_s, now)
        with self._cond:
            if at < self._last_cmd_s:
                return  # an older command than the one we have
            self._target = rc
            self._last_cmd_s = at
            self._timed_out = False

    def activate(self) -> None:
        """Start streaming (after takeoff), from hover until a new command arrives."""
        with self._cond:
            self._target = HOVER
            self._timed_out = True
            self._active = True
            self._cond.notify()

    def deactivate(self, send_hover: bool = True) -> None:
        """Stop streaming; with send_hover one `rc 0 0 0 0`, after which nothing else is sent."""
        with self._cond:
            self._active = False
            self._target = HOVER
            self._timed_out = True
        with self._send_lock:
            if send_hover:
                self._send(HOVER)

    def _run(self) -> None:
        self._set_realtime_priority()
        period = 1.0 / self.config.rate_hz
        next_tick = self._clock()
        while True:
            with self._cond:
                if self._stop:
                    return
                now = self._clock()
                if not self._active:
                    self._cond.wait(timeout=0.1)
                    next_tick = self._clock()
                    continue
                deadline = (
                    math.inf if self._timed_out else self._last_cmd_s + self.config.cmd_timeout_s
                )
                if not self._timed_out and now >= deadline:
                    self._timed_out = True
                    self._target = HOVER
                    self.watchdog_hovers += 1
                    rc = HOVER
                    next_tick = now + period
                elif now >= next_tick:
                    rc = self._target
                    next_tick += period
                    if next_tick < now:  # fell behind (load): do not burst to catch up
                        next_tick = now + period
                else:
                    self._cond.wait(timeout=max(0.0, min(next_tick, deadline) - now))
                    continue
            with self._send_lock:
                if self._active:  # deactivate() may have come in between
                    self._send(rc)
                    self.sent += 1

    def _set_realtime_priority(self) -> None:
        """Ask for SCHED_RR for this thread only (Linux: pid 0 is the calling thread).

        Then the stream is woken on time even when every core is busy; without the permission
        (CAP_SYS_NICE or an rtprio limit) it stays at normal priority and says so once.
        """
        priority = self.config.realtime_priority
        if priority <= 0 or not hasattr(os, "sched_setscheduler"):
            return
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
        except (OSError, ValueError) as exc:
            self.realtime = False
            self._log.warning(
                f"rc stream at normal priority (SCHED_RR {priority} refused: {exc}); "
                f"on a busy machine its rate may drop: grant CAP_SYS_NICE or an "
                f"rtprio limit, or set rc_realtime_priority 0 to silence this"
            )
            return
        self.realtime = True

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=2.0)
