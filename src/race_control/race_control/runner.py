"""tello-race: run a whole race, launch-free, and show what happened.

    tello-race sim   [--strategy drone_frame|gate_frame|racing_line] [--track FILE]
                     [--lighting daylight|artificial] [--seed N] [--out DIR] [--timeout S]
                     [--realtime-factor F] [--no-video] ...
    tello-race tello [--strategy ...] [--drone-ip IP] [--out DIR] ...
    tello-race replay BAG [--out DIR] [--detector-param K=V] [--controller-param K=V] ...
    tello-race calibrate --images DIR_OR_GLOB [--board 9x6] [--square-m 0.025] --out FILE

Unless --no-record, the race is also a rosbag2 in MCAP storage, DIR/bag/ (recorder, tap);
--foxglove serves it live to the Foxglove app (live); `replay` feeds a bag's frames to the
detector and controller again (replay).

Each node is its own process (race_control.processes.start_node) under one namespace, with its
log in DIR/logs/. An in-process monitor node waits for images, calls takeoff, then the
controller's start, prints progress, records race_events (DIR/events.jsonl), ground truth,
phases, gate poses and latency, and lands at the end: after `finished`, after the strategy is
done, on a crash, on the timeout (sim time), on Ctrl-C/SIGTERM, or at once when a node of the
graph exits; then it stops every process it started, by pid. Exit 0 when all gates were
passed, 1 when not, 2 on bad arguments or configuration (an unknown or mistyped node
parameter included). Writes DIR/report.json, DIR/track.png and (unless --no-video)
DIR/onboard.mp4.

The pieces: cli (arguments, validation), overrides (node parameter checks), course (gate
order), graph (the processes), monitor (the ROS node), race (the sequence), report/plots.
"""
from __future__ import annotations

import sys

from tello_common.paths import resolve_param_path

from .cli import build_parser, ConfigError, EXIT_ALL_GATES, EXIT_CONFIG, EXIT_NOT_ALL, validate


def run(args) -> int:
    """Validate, fly one race and return the exit code."""
    try:
        track = validate(args)
    except ConfigError as exc:
        print(f"tello-race: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    if args.graph == "only":       # the drone-side host of a two-host race
        return _serve(args, track)
    # ROS (rclpy and the message packages) only once a race really starts: `--help` and a
    # refused configuration need none of it
    from .race import Race
    race = Race(args, track, resolve_param_path(args.track, "tracks").resolve())
    report = race.run()
    all_gates = report["gates_passed"] >= report["gates_total"] and not race.record.error
    return EXIT_ALL_GATES if all_gates else EXIT_NOT_ALL


def _serve(args, track) -> int:
    """Start the drone-side nodes and keep them up (`--graph only`)."""
    import os
    from pathlib import Path

    from .graph import graph_env, graph_specs, serve_graph, start_graph
    domain_id = (args.domain_id if args.domain_id is not None
                 else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    log_dir = Path(args.out) / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    procs: list = []
    try:
        start_graph(graph_specs(args, resolve_param_path(args.track, "tracks").resolve(), track),
                    graph_env(domain_id, args.graph), args.namespace, log_dir, procs)
    except BaseException:
        from .processes import stop_all
        stop_all(procs)
        raise
    return serve_graph(procs)


def main(argv: list[str] | None = None) -> int:
    """Run `tello-race` (the console entry point) and return its exit code."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("sweep", "tune"):      # the ROS-free loop: race_control.sweep_cli
        from .sweep_cli import main as sweep_main
        return sweep_main(argv)
    if argv and argv[0] == "replay":      # a recorded race's frames through the nodes again
        from .replay import main as replay_main
        return replay_main(argv[1:])
    if argv and argv[0] == "calibrate":      # chessboard images -> a camera calibration file
        from .calibrate_cli import main as calibrate_main
        return calibrate_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)       # bad arguments: argparse exits with code 2
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
