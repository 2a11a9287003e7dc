"""One race, as a sequence of small steps.

Start the graph, wait for images and services, take off, wait until airborne, start the
controller, fly (the race loop), land, then write the report.

Every wait is on the shared Wakeup (ROS callbacks, the process watchers and service futures
notify it) with a predicate, never a sleep loop. The drone lands after `finished`, after the
strategy is done, on a crash, on the timeout (sim time), on Ctrl-C/SIGTERM, and at once when
any node of the graph exits (never calling a service of the node that died).
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib.util
import math
import os
from pathlib import Path
import shutil
import signal
import sys
import time
from typing import Callable

from .course import expected_ids, GateOrder
from .estimate_error import error_summary
from .graph import DETECTOR_RESET, DRONE_NODE, ExitWatch, graph_env, graph_specs, start_graph
from .monitor import Monitor
from .plots import draw_track
from .processes import NodeProcess, stop_all
from .report import build_report, RaceRecord, summary_line, write_events, write_report
from .video import OnboardVideo
from .wakeup import Wakeup

#: files of an earlier race in the same folder, removed first so none is mistaken for this one's
OUTPUTS = ("report.json", "events.jsonl", "phases.jsonl", "track.png", "onboard.mp4")
#: the longest a race-loop wait lasts without news (sim: ground truth wakes it at ~30 Hz)
RACE_WAKE_MAX_S = 0.25


class InterruptError(Exception):
    """Ctrl-C or SIGTERM: raised in the main thread by the signal handler."""


class NodeExitError(RuntimeError):
    """A node of the graph exited during the race; the message says which, how and its log."""


@dataclass
class Progress:
    """How far the sequence got (what the landing has to undo) and the race's pace."""

    airborne: bool = False
    started: bool = False
    t_start: float = 0.0
    #: the monitor's clock when the race loop ended (the landing follows); None before
    t_end: float | None = None
    sim_elapsed: float = 0.0
    race_wall: float = 0.0


@dataclass
class SteadyHeight:
    """The end of the takeoff climb.

    Ground truth above min_m and still (within tol_m between samples) for hold_s.
    """

    min_m: float = 0.5
    tol_m: float = 0.01
    hold_s: float = 0.3
    _last_z: float | None = None
    _since: float | None = None

    def update(self, t: float, z: float) -> bool:
        """Feed one (time, height) sample; True once the height has been steady for hold_s."""
        if z <= self.min_m:
            return False
        steady = self._last_z is not None and abs(z - self._last_z) < self.tol_m
        self._last_z = z
        if not steady:
            self._since = None
            return False
        self._since = t if self._since is None else self._since
        return t - self._since > self.hold_s


class Race:
    """One `tello-race` run: the processes, the monitor node and what they recorded."""

    def __init__(self, args, track, track_path: Path) -> None:
        """`args` validated by cli.validate, which also loaded `track` from `track_path`."""
        self.args = args
        self.track = track
        self.track_path = track_path
        self.sim = args.mode == "sim"
        self.out = Path(args.out)
        self.wakeup = Wakeup()
        self.watch = ExitWatch(self.wakeup.notify)
        self.procs: list[NodeProcess] = []
        self.monitor: Monitor | None = None
        self.recorder = None         # a recorder.BagRecorder unless --no-record
        self.live = None             # a live.LiveView with --foxglove
        self.tap = None              # tap.Tap: the topics to the bag and the live view
        self.progress = Progress()
        self.record = RaceRecord(strategy=args.strategy, track=track.name,
                                 gates_total=len(track.gates),
                                 lighting=args.lighting if self.sim else None,
                                 seed=args.seed if self.sim else None)
        self.wall0 = time.monotonic()
        self.startup_deadline = self.wall0 + args.startup_timeout

    # --- the whole run -------------------------------------------------------------------------
    def run(self) -> dict:
        """Fly, land, stop every process, write the outputs; returns the report."""
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._fly()
        except InterruptError as exc:
            self.record.error = f"interrupted ({exc})"
        except RuntimeError as exc:
            self.record.error = str(exc)
        finally:
            for s in old:
                signal.signal(s, signal.SIG_IGN)     # a second Ctrl-C must not skip the landing
            self._wind_down()
            for s, handler in old.items():
                signal.signal(s, handler)
        return self._write_outputs()

    @staticmethod
    def _on_signal(signum, frame) -> None:
        raise InterruptError(signal.Signals(signum).name)

    def _fly(self) -> None:
        self._start()
        self._wait_for_images()
        self._wait_for_services()
        self._takeoff()
        self._wait_airborne()
        self._reset_detector()
        self._start_controller()
        try:
            self._race_loop()
        finally:
            # the estimate's error is measured up to here (see _race_window)
            self.progress.t_end = self.monitor.now_s()

    def _wind_down(self) -> None:
        if self.record.error and self.monitor is not None:
            self.monitor.say(f"error: {self.record.error}")
        try:
            self._land()
        except Exception as exc:  # noqa: BLE001 - landing is best effort; processes stop anyway
            print(f"tello-race: landing failed: {exc}", file=sys.stderr)
        if self.monitor is not None and self.monitor.video is not None:
            self.monitor.video.close()
        stop_all(self.procs)

    # --- the steps -----------------------------------------------------------------------------
    def dead(self) -> bool:
        """Tell whether any node of the graph has exited."""
        return self.watch.first_exit is not None

    def check_alive(self) -> None:
        """Raise NodeExitError when a node of the graph has exited."""
        reason = self.watch.reason()
        if reason:
            raise NodeExitError(reason)

    def _start(self) -> None:
        log_dir = self.out / "logs"
        log_dir.mkdir(parents=True, exist_ok=True)
        for stale in OUTPUTS:
            (self.out / stale).unlink(missing_ok=True)
        args = self.args
        domain_id = (args.domain_id if args.domain_id is not None
                     else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
        sinks = self._start_sinks()
        self.monitor = Monitor(domain_id, args.namespace, use_sim_time=self.sim,
                               video=not args.no_video, quiet=args.quiet, wakeup=self.wakeup,
                               images=bool(sinks))
        if sinks:
            # before the nodes start: the bag must not miss their first messages while the
            # subscriptions are still being matched
            from .tap import Tap
            self.tap = Tap(self.monitor.node, args.namespace, sinks, camera_pitch_rad(args))
            self.monitor.image_listeners.append(self.tap.on_image)
        if args.graph != "remote":     # remote: the nodes run on the drone-side host
            start_graph(graph_specs(args, self.track_path, self.track),
                        graph_env(domain_id, args.graph), args.namespace, log_dir, self.procs)
        for proc in self.procs:
            self.watch.watch(proc)
        if not args.no_video:
            g = self.track.gates[0]
            self.monitor.video = OnboardVideo(self.out / "onboard.mp4", rate_hz=30.0,
                                              outer_size_m=g.outer_size, bar_width_m=g.bar_width,
                                              phase_at=self.monitor.phase_at)
        sim_text = (f", {args.lighting}, seed {args.seed}, real-time factor "
                    f"{args.realtime_factor}" if self.sim else "")
        self.monitor.say(f"{args.mode}: {self.track.name} ({len(self.track.gates)} gates), "
                         f"strategy {args.strategy}{sim_text}")
        self.startup_deadline = time.monotonic() + args.startup_timeout

    def _start_sinks(self) -> list:
        """Open the bag (unless --no-record) and the live view (--foxglove)."""
        args, sinks = self.args, []
        record = not args.no_record
        if record and importlib.util.find_spec("rosbags") is None:
            # recording is a pip-only feature (no Ubuntu package): a native install races on
            print("tello-race: not recording the race: the rosbags package is not installed "
                  "(pip install rosbags); --no-record says this is meant", file=sys.stderr)
            record = False
        if record:
            from .recorder import BagRecorder, RecorderConfig, RUN_KEY, run_metadata, TRACK_KEY
            from .tap import BagSink
            shutil.rmtree(self.out / "bag", ignore_errors=True)
            self.recorder = BagRecorder(RecorderConfig(self.out / "bag", args.jpeg_quality,
                                                       args.record_raw_images, args.namespace))
            self.recorder.set_metadata(TRACK_KEY, self.track_path.read_text())
            self.recorder.set_metadata(RUN_KEY, run_metadata(args, args.namespace))
            sinks.append(BagSink(self.recorder))
        if args.foxglove:
            from .live import LiveView
            self.live = LiveView(self.track, args.namespace, host=args.foxglove_host,
                                 port=args.foxglove_port)
            print(f"tello-race: Foxglove live view on ws://{args.foxglove_host}:"
                  f"{self.live.port}", flush=True)
            sinks.append(self.live)
        return sinks

    def _wait_for_images(self) -> None:
        """camera_info shares the image stamp and is small: its arrival means images flow."""
        m = self.monitor
        m.until(lambda: m.camera_info is not None or self.dead(),
                self.startup_deadline - time.monotonic())
        self.check_alive()
        if m.camera_info is None:
            raise RuntimeError(f"no camera_info/image_raw within {self.args.startup_timeout} s")
        m.say("images flowing")

    def _wait_for_services(self) -> None:
        """Wait for the detector and controller before takeoff (else the 15 s auto-land looms)."""
        for service in ("start", "takeoff"):
            ready = self.monitor.wait_for_service(
                service, self.startup_deadline - time.monotonic(), give_up=self.dead)
            self.check_alive()
            if not ready:
                raise RuntimeError(f"service {service} not available within "
                                   f"{self.args.startup_timeout} s")

    def _reset_detector(self) -> None:
        """Start the detector's history at a frame the bag holds, once the drone hovers.

        The detector answers frames from its start, and the recorder hears it only once DDS
        discovery has matched them (seconds later on a loaded machine): tracks built on frames
        the bag never heard would make a replay differ. After the reset the detector's history
        starts after the frame its answer names, and the note says which. After the climb, not
        before the takeoff: on a track without markers the ids go by what is seen first, and
        from the floor the first gate can be above the view while the second is in it (it got
        the first gate's id and the drone flew at it); from the hover height, as the offline
        loop starts, the first gate is the nearest in view.
        """
        m = self.monitor
        if self.tap is not None:
            heard = m.until(lambda: (self.tap.last_detected_stamp_ns is not None
                                     and m.images > 0) or self.dead(),
                            max(1.0, self.startup_deadline - time.monotonic()))
            self.check_alive()
            if not heard:
                m.say("the recorder has not heard the detector: a replay may differ until the "
                      "first frame without a gate")
        ok, msg = m.call_trigger(DETECTOR_RESET, timeout_s=5.0, give_up=self.dead)
        self.check_alive()
        if not ok:
            m.say(f"detector reset: {msg}")
            return
        if self.tap is not None:
            self.tap.note_detector_reset(msg)

    def _takeoff(self) -> None:
        ok, msg = self.monitor.call_trigger("takeoff", timeout_s=30.0, give_up=self.dead)
        self.check_alive()
        if not ok:
            raise RuntimeError(f"takeoff refused: {msg}")
        self.progress.airborne = True
        self.monitor.say(f"takeoff: {msg}")

    def _wait_airborne(self) -> None:
        """Wait until the takeoff climb is over.

        In sim: ground truth steady near its hover height, at most 8 s of sim time. Else a
        fixed second (the driver answers when it is up).
        """
        m = self.monitor
        if not self.sim:
            self.wakeup.wait_for(self.dead, 1.0)
            self.check_alive()
            return
        climb, seen, t0 = SteadyHeight(), 0, m.now_s()
        deadline = time.monotonic() + self.args.startup_timeout
        while time.monotonic() < deadline:
            self.check_alive()
            with m.lock:
                samples, seen = m.trajectory[seen:], len(m.trajectory)
            if any(climb.update(t, z) for t, _, _, z in samples) or m.now_s() - t0 > 8.0:
                return
            m.until(lambda: len(m.trajectory) > seen or self.dead(), RACE_WAKE_MAX_S)
        raise RuntimeError("the drone did not climb after takeoff")

    def _start_controller(self) -> None:
        ok, msg = self.monitor.call_trigger("start", give_up=self.dead)
        self.check_alive()
        if not ok:
            raise RuntimeError(f"controller start refused: {msg}")
        if self.tap is not None:
            self.tap.note_service("race_controller", "start")
        self.progress.started = True
        self.progress.t_start = self.monitor.now_s()
        self.monitor.say(f"start: {msg}")

    # --- the race loop -------------------------------------------------------------------------
    def _race_loop(self) -> None:
        """Fly until the race is over.

        Strategy switches on time, the detector told the next gate; woken by every race
        event, phase, gate count and ground-truth sample.
        """
        args = self.args
        switches = sorted(args.switch_strategy_at)
        ids = expected_ids(self.track) if args.gate_order else None
        order = GateOrder(ids) if ids else None
        rtf = args.realtime_factor if self.sim else 1.0
        wall_limit = args.timeout / rtf * 3.0 + 60.0
        wall_start = time.monotonic()
        seen = self.wakeup.count
        while True:
            self.check_alive()
            elapsed = self.monitor.now_s() - self.progress.t_start
            self._switch_strategies(switches, elapsed)
            if order is not None:
                self._update_detector(order)
            self.progress.sim_elapsed = elapsed
            self.progress.race_wall = time.monotonic() - wall_start
            if self._race_over(elapsed, self.progress.race_wall, wall_limit):
                return
            due = [at for at, _ in switches[:1]] + [args.timeout]
            wait_s = min(RACE_WAKE_MAX_S, max(0.0, (min(due) - elapsed) / rtf))
            seen = self.wakeup.wait_after(seen, wait_s)

    def _switch_strategies(self, switches: list[tuple[float, str]], elapsed: float) -> None:
        while switches and elapsed >= switches[0][0]:
            _, name = switches.pop(0)
            ok, reason = self.monitor.set_parameter("race_controller", "strategy", name,
                                                    give_up=self.dead)
            if ok and self.tap is not None:
                self.tap.note_parameter("race_controller", "strategy", name)
            self.monitor.say(f"switch strategy to {name}: {'ok' if ok else 'rejected: ' + reason}")

    def _update_detector(self, order: GateOrder) -> None:
        with self.monitor.lock:
            gates = self.monitor.controller_gates
        for change in order.update(gates, self.monitor.phase()):
            ok, reason = self.monitor.set_parameter("gate_detector", change.parameter,
                                                    change.marker_id, timeout_s=2.0,
                                                    give_up=self.dead)
            if ok and self.tap is not None:
                self.tap.note_parameter("gate_detector", change.parameter, change.marker_id)
            if change.parameter == "expected_id" or not ok:
                what = "next gate" if change.parameter == "expected_id" else "lookahead"
                self.monitor.say(f"detector: {what} {change.gate} (id {change.marker_id})"
                                 + ("" if ok else f" failed: {reason}"))

    def _race_over(self, elapsed: float, wall_s: float, wall_limit: float) -> bool:
        m = self.monitor
        kinds = m.event_types()
        if "finished" in kinds or "crash" in kinds:
            return True
        with m.lock:
            aborted = any(p.endswith(":aborted") for _, p in m.phases)
        if aborted:
            self.record.reason = ("blind: the controller hovered, then landed (images or gate "
                                  "stale)")
            m.say(self.record.reason)
            return True
        if m.phase().endswith(":done"):
            # the referee judges the pass the strategy counted: give its event a moment
            if self.sim and not self._wait_sim(1.0, lambda: "finished" in m.event_types()):
                self.record.reason = "the strategy is done but the referee has not seen every gate"
                m.say(self.record.reason)
            return True
        if elapsed > self.args.timeout:
            self.record.timed_out = True
            self.record.reason = f"timeout after {self.args.timeout} s"
            m.say(self.record.reason)
            return True
        if wall_s > wall_limit:
            self.record.timed_out = True
            self.record.reason = (f"wall-clock limit {wall_limit:.0f} s reached "
                                  f"(sim at {elapsed:.1f} s)")
            m.say(self.record.reason)
            return True
        return False

    def _wait_sim(self, sim_s: float, predicate: Callable[[], bool], wall_s: float = 30.0) -> bool:
        """Until predicate() (True) or sim_s of the monitor's clock or wall_s (its last value)."""
        t0 = self.monitor.now_s()
        self.monitor.until(lambda: predicate() or self.monitor.now_s() - t0 >= sim_s, wall_s)
        return bool(predicate())

    # --- landing -------------------------------------------------------------------------------
    def _land(self) -> None:
        """Stop the controller, land, and wait for the touchdown.

        After a node exited: land at once, without a call to the node that died (a dead
        controller's stop would only time out while the drone flies on its last command).
        """
        m, p = self.monitor, self.progress
        if m is None:
            return
        exited = self.watch.first_exit.name if self.dead() else None
        drone = DRONE_NODE[self.args.mode]
        if p.started and exited is None:
            m.call_trigger("stop", timeout_s=3.0, give_up=self.dead)
        if p.airborne and exited != drone:
            ok, msg = m.call_trigger("land", timeout_s=10.0)
            m.say(f"land: {msg or ok}")
            self._wait_touchdown()
        if p.started and exited not in (None, "race_controller"):
            m.call_trigger("stop", timeout_s=3.0)       # after the land: it must not wait on this

    def _wait_touchdown(self) -> None:
        if self.sim:
            self._wait_sim(6.0, lambda: bool(self.monitor.event_types() & {"landed", "crash"}),
                           wall_s=15.0)
        else:
            time.sleep(3.0)       # no referee on a real drone: time to touch down and settle

    # --- the outputs ---------------------------------------------------------------------------
    def _collect(self) -> tuple[list, list, list, str | None]:
        """Copy what the monitor recorded into the record.

        Returns (trajectory, phases, estimate during the race, video error).
        """
        m, rec = self.monitor, self.record
        if m is None:
            return [], [], [], None
        with m.lock:
            rec.events = list(m.events)
            rec.detect_ms = list(m.detect_ms)
            rec.latency_ms = list(m.latency_ms)
            rec.controller_gates_passed = m.controller_gates
            rec.controller_pass_times = list(m.controller_pass_times)
            rec.realism = m.realism
            trajectory, phases = list(m.trajectory), list(m.phases)
            estimate = self._race_window(m.estimate)
        rec.estimate = error_summary(estimate, trajectory)
        video_error = m.video.error if m.video is not None else None
        m.close()
        return trajectory, phases, estimate, video_error

    def _race_window(self, samples: list) -> list:
        """Return the samples from the controller's start to the end of the race loop.

        The offline loop measures its estimate over the same span; the landing that follows
        is not flown on the estimate.
        """
        p = self.progress
        if not p.started:
            return []
        end = math.inf if p.t_end is None else p.t_end
        return [s for s in samples if p.t_start <= s[0] <= end]

    def _write_outputs(self) -> dict:
        trajectory, phases, estimate, video_error = self._collect()
        self._close_sinks()
        report = build_report(self.record)
        write_report(report, self.out / "report.json")
        write_events(self.record.events, self.out / "events.jsonl")
        write_events([{"t": round(t, 4), "phase": ph} for t, ph in phases],
                     self.out / "phases.jsonl")
        try:
            draw_track(self.out / "track.png", self.track, trajectory, phases,
                       self.record.events, self._title(report), estimate=estimate)
        except Exception as exc:  # noqa: BLE001 - the report is written; the picture is extra
            print(f"tello-race: track.png failed: {exc}", file=sys.stderr)
        if video_error:
            print(f"tello-race: onboard.mp4 failed: {video_error}", file=sys.stderr)
        p = self.progress
        print(summary_line(report, time.monotonic() - self.wall0, p.sim_elapsed, p.race_wall,
                           self.out / "report.json"), flush=True)
        if self.record.error:
            print(f"tello-race: error: {self.record.error}", flush=True)
        return report

    def _close_sinks(self) -> None:
        if self.live is not None:
            self.live.close()
        if self.recorder is None:
            return
        stats = self.recorder.close()
        print(bag_summary(self.out / "bag", stats), flush=True)

    def _title(self, report: dict) -> str:
        a = self.args
        lap = report["lap_time_s"]
        return (f"{self.track.name}, {a.strategy}"
                + (f", {a.lighting}, seed {a.seed}" if self.sim else "")
                + f": {report['result']}, {report['gates_passed']}/{report['gates_total']} gates"
                + (f", lap {lap:.1f} s" if lap is not None else ""))


def bag_summary(path: Path, stats) -> str:
    """Return the one line that says what went into the bag (and its size per minute)."""
    mb = stats.size_bytes / 1e6
    per_min = mb / (stats.duration_s / 60.0) if stats.duration_s > 0 else 0.0
    line = (f"bag: {path} ({sum(stats.counts.values())} messages on {len(stats.counts)} "
            f"topics, {mb:.1f} MB over {stats.duration_s:.1f} s = {per_min:.0f} MB/min)")
    if stats.images_dropped:
        line += f", {stats.images_dropped} images dropped (encoder behind)"
    if stats.error:
        line += f"; error: {stats.error}"
    return line


def camera_pitch_rad(args) -> float:
    """Return the camera's pitch for base_link -> camera_optical_frame.

    The sim's mount in sim, else the controller's.

    (A real drone's mount is what the controller is told.)
    """
    from .cli import params_file
    from .strategies import parameters_from_yaml
    node, overrides = (("tello_sim", args.sim_param) if args.mode == "sim"
                       else ("race_controller", args.controller_param))
    files = params_file(f"{node}.yaml")
    values = parameters_from_yaml(files[0]) if files else {}
    values.update(dict(overrides))
    return float(values.get("camera_pitch_rad", 0.0))
