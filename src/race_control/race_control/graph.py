"""The race's process graph: which nodes run with which parameters, and a watch on their exit.

The drone (tello_sim or tello_driver) starts first, then gate_detector, then race_controller;
stop_all stops them in reverse. No ROS here: the nodes are child processes (processes.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import sys
import threading
from typing import Any, Callable, Mapping, Sequence

from .cli import params_file
from .course import expected_ids, search_directions
from .processes import NodeProcess, ros_env, start_node, stop_all

#: the node that flies (takeoff, land) in each mode
DRONE_NODE = {"sim": "tello_sim", "tello": "tello_driver"}
#: the detector's std_srvs/Trigger that forgets its tracks (answer: the last frame's stamp)
DETECTOR_RESET = "gate_detector/reset"


@dataclass
class NodeSpec:
    """One node of the graph: its executable and its `-p` parameters (over params/<node>.yaml)."""

    executable: str
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def params_files(self) -> list[Path]:
        """params/<executable>.yaml, when it exists."""
        return params_file(f"{self.executable}.yaml")


def drone_spec(args, track_path: Path) -> NodeSpec:
    """tello_sim (sim) or tello_driver (tello), with the command line's choices and overrides."""
    if args.mode == "sim":
        return NodeSpec("tello_sim", {"track": str(track_path), "lighting": args.lighting,
                                      "seed": args.seed, "real_time_factor": args.realtime_factor,
                                      "realism": args.realism, **dict(args.sim_param)})
    return NodeSpec("tello_driver", {"drone_ip": args.drone_ip, **dict(args.driver_param)})


def detector_spec(args, track_path: Path, track) -> NodeSpec:
    """gate_detector on the track's gates, told the first gate's id when ids are in order."""
    params: dict[str, Any] = {"track": str(track_path)}
    ids = expected_ids(track) if args.gate_order else None
    if ids:
        params.update(selection="expected_id", expected_id=ids[0])
    params.update(dict(args.detector_param))
    return NodeSpec("gate_detector", params)


def controller_spec(args, track_path: Path, track) -> NodeSpec:
    """Return race_controller with the strategy, the gate count, search sides and the track.

    The track itself goes too: racing_line estimates its pose against the gates.
    """
    return NodeSpec("race_controller", {"strategy": args.strategy, "gates_total": len(track.gates),
                                        "track": str(track_path),
                                        "search_directions": search_directions(track),
                                        **dict(args.controller_param)})


def graph_specs(args, track_path: Path, track) -> list[NodeSpec]:
    """Return the nodes of the race in start order; in sim every node runs on sim time."""
    specs = [drone_spec(args, track_path), detector_spec(args, track_path, track),
             controller_spec(args, track_path, track)]
    if args.mode == "sim":
        for spec in specs[1:]:
            spec.params["use_sim_time"] = True
    return specs


def graph_env(domain_id: int, graph: str) -> dict[str, str]:
    """Return the nodes' environment: this host only, unless the graph spans two hosts.

    On two hosts the nodes discover as the user's environment says (docs/native_install.md).
    """
    if graph == "local":
        return ros_env(domain_id)
    return ros_env(domain_id, ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get(
        "ROS_AUTOMATIC_DISCOVERY_RANGE") or "SUBNET")


def serve_graph(procs: Sequence[NodeProcess]) -> int:
    """Keep the drone-side nodes of a two-host race up; return the exit code.

    Until Ctrl-C / SIGTERM (then stop them, which lands the drone) or until one exits (then
    stop the others and return 1).
    """
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop.wait(0.2):
            dead = [p for p in procs if not p.alive()]
            if dead:
                print(f"tello-race: {dead[0].name} exited with code {dead[0].returncode()} "
                      f"(log: {dead[0].log_path})", file=sys.stderr)
                return 1
        return 0
    finally:
        stop_all(procs)
        for s, handler in old.items():
            signal.signal(s, handler)


def start_graph(specs: Sequence[NodeSpec], env: Mapping[str, str], namespace: str,
                log_dir: Path, started: list[NodeProcess]) -> None:
    """Start every node, appending each to `started` at once.

    So a failure part-way still stops those already running.
    """
    for spec in specs:
        started.append(start_node(spec.executable, env, namespace=namespace, params=spec.params,
                                  params_files=spec.params_files, log_dir=log_dir))


class ExitWatch:
    """A thread per node process, blocked on its exit.

    The first exit is recorded and `on_exit` is called at once, so the race reacts without
    polling the processes.
    """

    def __init__(self, on_exit: Callable[[], None]) -> None:
        """`on_exit`: called (from a watcher thread) after each exit is recorded."""
        self._on_exit = on_exit
        self._lock = threading.Lock()
        self.first_exit: NodeProcess | None = None

    def watch(self, proc: NodeProcess) -> None:
        """Start watching `proc` (a daemon thread ends with it)."""
        threading.Thread(target=self._wait, args=(proc,), name=f"watch-{proc.name}",
                         daemon=True).start()

    def _wait(self, proc: NodeProcess) -> None:
        proc.popen.wait()
        with self._lock:
            if self.first_exit is None:
                self.first_exit = proc
        self._on_exit()

    def reason(self) -> str | None:
        """'<node> exited with code <rc> (log: <path>)' for the first node that exited."""
        with self._lock:
            proc = self.first_exit
        if proc is None:
            return None
        return f"{proc.name} exited with code {proc.returncode()} (log: {proc.log_path})"
