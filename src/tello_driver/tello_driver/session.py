"""One Tello session: connection, keep-alive, failsafes, flight commands (no rclpy).

The node only wires ROS to this. A supervisor thread here:
- connects: sends `command` every `connect_retry_s` until the drone answers (a clear log line
  first, then a reminder now and then), then `streamon`;
- supervises the link: nothing from the drone (no state datagram, no reply) for
  `link_lost_timeout_s` -> link lost, logged once. While lost, rc is pointless and stops; every
  `connect_retry_s` the driver sends `land` (if it was flying) and `command`. When the drone
  answers again: `command`, `streamon`, logged once, and a drone that was flying lands: after a
  blind spell it must not resume racing. Every command the supervisor sends waits at most
  `connect_timeout_s`, never the 3 s x 3 of an ordinary command, so it sees the silence in time;
- keeps the drone alive: while flying the rc stream runs at its fixed rate, and every
  `keepalive_period_s` (flying or not) a cheap `battery?` query goes out. Whether the Tello counts
  `rc` as a command for its 15 s auto-land is disputed (docs/reference.md), so we do not rely
  on it; a query with a reply does count, and its reply doubles as a link check;
- failsafes while flying: controller silent for `controller_timeout_s` -> land; battery at or
  below `low_battery_pct` -> land (each disabled with 0).

Shutdown takes well under 2 s whatever the link does: any wait for a reply is cancelled, then
`rc 0 0 0 0` and, if flying, `land` go out (twice, against a lost datagram) without waiting for
the reply, which a Tello sends only once it is down.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import logging
import math
import threading
import time
from typing import Callable

from tello_common.h264 import DecodedFrame
from tello_common.rc_mapping import is_finite_twist, RcMapping, twist_to_rc

from .rc_process import RcStreamProcess
from .sdk import (
    CommandCancelledError,
    CommandConfig,
    CommandTimeoutError,
    RcStreamConfig,
    RcStreamer,
    Reply,
    TelloCommander,
)
from .state import StateConfig, StateReceiver, StateSample
from .video import VideoConfig, VideoReceiver

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SessionConfig:
    command: CommandConfig = field(default_factory=CommandConfig)
    state_port: int = 8890
    video_port: int = 11111
    video: bool = True
    video_size: tuple[int, int] | None = None  # (w, h) of the calibration; other sizes skipped
    rc: RcStreamConfig = field(default_factory=RcStreamConfig)
    rc_mapping: RcMapping = field(default_factory=RcMapping)
    connect_retry_s: float = 1.0  # period of `command` while the drone is missing
    connect_timeout_s: float = 0.5  # reply timeout of each connect attempt
    keepalive_period_s: float = 5.0  # `battery?` period; well inside the 15 s auto-land
    link_lost_timeout_s: float = 2.0  # nothing from the drone this long -> link lost
    takeoff_timeout_s: float = 20.0
    land_timeout_s: float = 15.0
    controller_timeout_s: float = 5.0  # no cmd_vel at all while flying -> land (0: off)
    low_battery_pct: int = 10  # battery <= this while flying -> land (0: off)
    video_retry_s: float = 5.0  # connected but no frame this long -> `streamon` again

    def __post_init__(self) -> None:
        for name in ("state_port", "video_port"):
            port = getattr(self, name)
            if not 1 <= port <= 65535:
                raise ValueError(f"{name} must be a UDP port 1..65535, got {port}")
        for name in (
            "connect_retry_s",
            "connect_timeout_s",
            "keepalive_period_s",
            "video_retry_s",
            "takeoff_timeout_s",
            "land_timeout_s",
            "link_lost_timeout_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if self.keepalive_period_s >= 15.0:
            raise ValueError(
                f"keepalive_period_s must be < 15 s (the Tello's auto-land), got "
                f"{self.keepalive_period_s}"
            )
        if not (math.isfinite(self.controller_timeout_s) and self.controller_timeout_s >= 0):
            raise ValueError(
                f"controller_timeout_s must be >= 0 (0 = off), got {self.controller_timeout_s}"
            )
        if not 0 <= self.low_battery_pct <= 100:
            raise ValueError(f"low_battery_pct must be within 0..100, got {self.low_battery_pct}")
        if self.link_lost_timeout_s <= self.connect_timeout_s:
            raise ValueError(
                f"link_lost_timeout_s ({self.link_lost_timeout_s}) must be longer "
                f"than connect_timeout_s ({self.connect_timeout_s})"
            )


@dataclass(frozen=True)
class CommandResult:
    success: bool
    message: str


class TelloSession:
    """Owns the sockets and threads of one drone. Thread-safe public methods."""

    def __init__(
        self,
        config: SessionConfig,
        on_frame: Callable[[DecodedFrame], None] | None = None,
        on_state: Callable[[StateSample], None] | None = None,
        log: logging.Logger | None = None,
    ) -> None:
        self.config = config
        self.log = log or _log
        cmd = config.command
        self.commander = TelloCommander(cmd)
        self.rc: RcStreamer | RcStreamProcess
        if config.rc.own_process:
            self.rc = RcStreamProcess(
                self.commander.fileno(), self.commander.drone_address, self.commander.send_rc,
                config.rc, log=self.log,
            )
        else:
            self.rc = RcStreamer(self.commander.send_rc, config.rc, log=self.log)
        self._on_state_user = on_state
        self.state_rx = StateReceiver(
            StateConfig(cmd.drone_ip, cmd.local_ip, config.state_port), self._on_state
        ).start()
        self.video_rx = None
        if config.video:
            self.video_rx = VideoReceiver(
                VideoConfig(
                    cmd.drone_ip, cmd.local_ip, config.video_port, expected_size=config.video_size
                ),
                on_frame,
                log=self.log,
            ).start()
        self._lock = threading.Lock()
        self.connected = False
        self.link_lost = False  # was connected, then silent; cleared when it answers
        self._lost_since_s = -math.inf
        self._land_after_link_loss = False
        self._taking_off = False
        self.flying = False
        self._landing = False
        self._last_cmd_vel_s = -math.inf
        self._flying_since_s = -math.inf
        self._failsafe_reason = ""
        self._stop = threading.Event()
        self._wake = threading.Event()
        self.connect_attempts = 0
        self.links_lost = 0
        self.failsafe_landings: list[str] = []
        self._supervisor = threading.Thread(
            target=self._supervise, name="tello-session", daemon=True
        )
        self._supervisor.start()

    # ---- inputs ----------------------------------------------------------------------------
    def set_velocity(
        self,
        forward_mps: float,
        left_mps: float,
        up_mps: float,
        yaw_rate_radps: float,
        received_monotonic_s: float | None = None,
    ) -> bool:
        """Take a cmd_vel, received at `received_monotonic_s` (default now).

        False (and nothing sent) for NaN/inf; too large values are clamped. O(1): it only
        stores the newest target.
        """
        if not is_finite_twist(forward_mps, left_mps, up_mps, yaw_rate_radps):
            return False
        rc = twist_to_rc(forward_mps, left_mps, up_mps, yaw_rate_radps, self.config.rc_mapping)
        self._last_cmd_vel_s = time.monotonic()
        self.rc.set_target(rc, received_monotonic_s)
        return True

    def _on_state(self, sample: StateSample) -> None:
        if self._on_state_user is not None:
            self._on_state_user(sample)
        if (
            self.flying
            and not self._landing
            and self.config.low_battery_pct > 0
            and sample.state.battery_pct <= self.config.low_battery_pct
        ):
            self._request_failsafe(
                f"battery {sample.state.battery_pct} % <= {self.config.low_battery_pct} %"
            )

    # ---- flight commands -------------------------------------------------------------------
    @property
    def address(self) -> str:
        return f"{self.config.command.drone_ip}:{self.config.command.command_port}"

    def takeoff(self) -> CommandResult:
        """Take off and start the rc stream; refused while not connected or shutting down."""
        if self._stop.is_set():
            return CommandResult(False, "shutting down")
        if self.link_lost:
            return CommandResult(False, f"link to the Tello at {self.address} lost; no takeoff")
        if not self.connected:
            return CommandResult(False, f"not connected to the Tello at {self.address}")
        if self.flying:
            return CommandResult(True, "already flying")
        with self._lock:
            self._taking_off = True
        try:
            # no retry: a takeoff that was received but answered late must not be sent twice
            reply = self.commander.send(
                "takeoff", timeout_s=self.config.takeoff_timeout_s, retries=0
            )
        except CommandTimeoutError as exc:
            return CommandResult(False, str(exc))
        finally:
            with self._lock:
                self._taking_off = False
        if not reply.ok:
            return CommandResult(False, f"takeoff refused: {reply.text}")
        with self._lock:
            self.flying = True
            self._landing = False
            self._flying_since_s = time.monotonic()
        self.rc.activate()
        return CommandResult(True, "airborne")

    def land(self, reason: str = "requested") -> CommandResult:
        """Send rc 0 0 0 0, then `land`, waiting for the drone to be down.

        While the link is lost it returns at once: the supervisor already sends `land` until
        the drone answers.
        """
        if self.link_lost:
            what = (
                f"`land` is sent every {self.config.connect_retry_s:g} s until it answers"
                if self._land_after_link_loss
                else "it was not flying"
            )
            return CommandResult(False, f"link to the Tello at {self.address} lost: {what}")
        if self._stop.is_set():
            return CommandResult(False, "shutting down (land was sent)")
        with self._lock:
            was_flying = self.flying
            self._landing = True
        # sticks to zero first so the drone does not drift while the land command goes out
        self.rc.deactivate(send_hover=True)
        try:
            reply = self.commander.send("land", timeout_s=self.config.land_timeout_s, retries=1)
        except CommandTimeoutError as exc:
            with self._lock:
                self._landing = False
            if self.link_lost:
                return CommandResult(
                    False,
                    f"link to the Tello at {self.address} lost while "
                    f"landing: `land` is sent until it answers",
                )
            if was_flying and not self._stop.is_set():
                self.rc.activate()  # still in the air as far as we know: keep it controlled
            return CommandResult(False, str(exc))
        with self._lock:
            self._landing = False
            if reply.ok:
                self.flying = False
        if not reply.ok:
            if was_flying:
                self.rc.activate()
            return CommandResult(False, f"land refused: {reply.text}")
        self.log.info(f"landed ({reason})")
        return CommandResult(True, "landed")

    def emergency(self) -> CommandResult:
        self.commander.send_no_reply("emergency")
        self.rc.deactivate(send_hover=False)
        with self._lock:
            self.flying = False
        return CommandResult(True, "emergency sent: motors stopped")

    def _request_failsafe(self, reason: str) -> None:
        with self._lock:
            if self._failsafe_reason:
                return
            self._failsafe_reason = reason
        self._wake.set()

    # ---- supervisor ------------------------------------------------------------------------
    def _last_heard_s(self) -> float:
        """When the drone last sent anything: a state datagram or a reply."""
        state = self.state_rx.latest()
        state_s = state.received_monotonic_s if state is not None else -math.inf
        return max(state_s, self.commander.last_reply_monotonic_s)

    def _quick(self, command: str) -> Reply | None:
        """Send a supervisor command: one try, a short wait, never queued behind a long one."""
        cfg = self.config
        try:
            return self.commander.send(
                command,
                timeout_s=cfg.connect_timeout_s,
                retries=0,
                lock_wait_s=cfg.connect_timeout_s,
            )
        except CommandTimeoutError:
            return None

    def _supervise(self) -> None:
        cfg = self.config
        missing_logged_at = -math.inf
        last_keepalive = last_streamon = last_probe = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if self.link_lost:
                if self._recover():
                    last_keepalive = last_streamon = last_probe = time.monotonic()
                else:
                    self._stop.wait(cfg.connect_retry_s)
                continue
            if not self.connected:
                self.connect_attempts += 1
                reply = self._quick("command")
                if reply is None or not reply.ok:
                    if reply is not None:
                        self.log.warning(f"`command` answered {reply.text!r}; retrying")
                    elif now - missing_logged_at > 30.0:
                        self.log.warning(
                            f"no Tello answers at {self.address} (is this host on the drone's "
                            f"Wi-Fi?); retrying `command` every {cfg.connect_retry_s:g} s"
                        )
                        missing_logged_at = now
                    self._stop.wait(cfg.connect_retry_s)
                    continue
                if cfg.video:
                    self._streamon()
                self.connected = True
                last_keepalive = last_streamon = last_probe = time.monotonic()
                self.log.info(
                    f"connected to the Tello at {self.address} (SDK mode"
                    f"{', video on' if cfg.video else ''})"
                )
                continue
            silent_s = now - self._last_heard_s()
            if silent_s > cfg.link_lost_timeout_s:
                self._declare_link_lost(silent_s)
                continue
            reason = self._failsafe_reason
            if reason:
                if self.flying:
                    self.log.error(f"failsafe: {reason}: landing")
                    self.failsafe_landings.append(reason)
                    self.land(reason=f"failsafe: {reason}")
                with self._lock:
                    self._failsafe_reason = ""
                continue
            if (
                self.flying
                and not self._landing
                and cfg.controller_timeout_s > 0
                and now - max(self._last_cmd_vel_s, self._flying_since_s)
                > cfg.controller_timeout_s
            ):
                self._request_failsafe(f"no cmd_vel for {cfg.controller_timeout_s:g} s")
                continue
            if self.video_rx is not None and now - last_streamon >= cfg.video_retry_s:
                last_streamon = now
                latest = self.video_rx.latest()
                if latest is None or now - latest.decoded_monotonic_s > cfg.video_retry_s:
                    # a lost `streamon` (or a drone that restarted its stream): ask again
                    self.log.warning(
                        f"no video for {cfg.video_retry_s:g} s; sending streamon again"
                    )
                    if not self.commander.busy:
                        self._streamon()
            # the keep-alive, and a probe when the state stream is silent (a firewall on the
            # state port must not look like a lost link while replies still come)
            probe_due = (
                silent_s > cfg.link_lost_timeout_s / 2
                and now - last_probe >= cfg.link_lost_timeout_s / 2
            )
            if (
                now - last_keepalive >= cfg.keepalive_period_s or probe_due
            ) and not self.commander.busy:  # a command in flight is itself the keep-alive
                last_keepalive = last_probe = now
                self._quick("battery?")
            self._wake.wait(0.05)
            self._wake.clear()

    def _streamon(self) -> None:
        reply = self._quick("streamon")
        if reply is None:
            self.log.warning(f"no reply to `streamon` within {self.config.connect_timeout_s:g} s")
        elif not reply.ok:
            self.log.warning(f"`streamon` answered {reply.text!r}")

    def _declare_link_lost(self, silent_s: float) -> None:
        cfg = self.config
        with self._lock:
            self.link_lost = True
            self.connected = False
            self._lost_since_s = time.monotonic() - silent_s
            self._land_after_link_loss = self.flying or self._taking_off
            self.links_lost += 1
        # one hover in case only the way back is down; then nothing: nobody answers
        self.rc.deactivate(send_hover=True)
        self.commander.cancel()  # a takeoff/land waiting for its reply gives up now
        if self._land_after_link_loss:
            what = (
                f"it was flying: the Tello hovers and lands by itself after 15 s without "
                f"commands; sending `land` and `command` every {cfg.connect_retry_s:g} s, "
                f"and it lands when it answers"
            )
        else:
            what = f"sending `command` every {cfg.connect_retry_s:g} s"
        self.log.error(
            f"link lost: nothing from the Tello at {self.address} for {silent_s:.1f} s "
            f"(no state, no reply); {what}"
        )

    def _recover(self) -> bool:
        """One attempt while the link is lost; True when the drone answers and is connected."""
        cfg = self.config
        if self._land_after_link_loss:
            reply = self._quick("land")
            if reply is not None and _landed_reply(reply):
                self._mark_landed()
                self._land_after_link_loss = False
                self.log.info(f"`land` answered {reply.text!r}: down or on the way (link lost)")
        reply = self._quick("command")
        if self._stop.is_set() or reply is None or not reply.ok:
            return False
        if cfg.video:
            self._streamon()
        with self._lock:
            self.link_lost = False
            self.connected = True
        lost_for_s = time.monotonic() - self._lost_since_s
        self.log.info(
            f"link back after {lost_for_s:.1f} s: SDK mode again"
            f"{', video on' if cfg.video else ''}"
        )
        if self._land_after_link_loss:  # also a takeoff cut short: it may be up
            self.log.warning("it was flying when the link was lost: landing, not racing on blind")
            self._land_after_reconnect()
        self._land_after_link_loss = False
        return True

    def _land_after_reconnect(self) -> None:
        self.rc.deactivate(send_hover=True)
        try:
            reply = self.commander.send("land", timeout_s=self.config.land_timeout_s, retries=0)
        except CommandTimeoutError as exc:
            if not isinstance(exc, CommandCancelledError):
                self.log.error(f"land after the link came back: {exc}")
            return
        if _landed_reply(reply):
            self._mark_landed()
            self.log.info("landed (link lost)")
        else:
            self.log.error(f"land after the link came back answered {reply.text!r}")

    def _mark_landed(self) -> None:
        with self._lock:
            self.flying = False
            self._landing = False
        self.rc.deactivate(send_hover=False)

    # ---- shutdown --------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Send rc 0 0 0 0, then `land` if flying, then close everything.

        Takes < 2 s whatever the link does (no reply is waited for). Idempotent.
        """
        if self._stop.is_set():
            return
        self._stop.set()
        self._wake.set()
        self.commander.cancel()  # a takeoff, land or probe waiting for a reply gives up
        # the receive threads end within their socket timeout: let them run out side by side
        self.state_rx.stop()
        if self.video_rx is not None:
            self.video_rx.stop()
        self.rc.deactivate(send_hover=True)
        if self.flying or self._taking_off or self._land_after_link_loss:
            self.log.info(
                "shutting down while flying: rc 0 0 0 0, then `land` (not waiting for "
                "the drone to be down)"
            )
            for _ in range(2):  # against one lost datagram; a second land is harmless
                time.sleep(self.config.command.command_interval_s)
                self.commander.send_no_reply("land")
        self._supervisor.join(timeout=1.0)
        self.rc.close()
        self.state_rx.close()
        if self.video_rx is not None:
            self.video_rx.close()
        self.commander.close()


def _landed_reply(reply: Reply) -> bool:
    """Tell whether `land` was answered with: down, on the way down, or on the ground.

    On the ground: a drone that restarted while the link was lost.
    """
    text = reply.text.strip().lower()
    return reply.ok or "not flying" in text or "landing" in text
