"""`tello-race sweep` and `tello-race tune`: the command lines of race_control.sweep and .tune.

tello-race sweep [--strategy S ...] [--track T ...] [--lighting L ...] [--realism R ...]
                 [--seeds 1-10] [--set KEY=V1,V2 ...] [--jobs N] [--ray ADDRESS|local]
                 [--out DIR]
tello-race tune  --strategy S [--track T ...] [--seeds 1-4] [--holdout-seeds 101-104]
                 [--trials 50] [--space KEY=LO:HI ...] [--jobs N] [--ray ...] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys
from typing import Any, Sequence

import yaml

from .cli import _kv
from .overrides import check_override
from .strategies import config_from_parameters, STRATEGIES
from .sweep import (
    format_table,
    Matrix,
    ParamsMismatchError,
    run_in_pool,
    run_on_ray,
    run_sweep,
    write_summary,
)
from .tune import DEFAULT_SPACES, tune, TuneConfig

EXIT_OK, EXIT_CONFIG = 0, 2
TRACKS = ("three_gates.yaml", "slalom.yaml", "yawed.yaml")
LIGHTINGS = ("daylight", "artificial")
REALISMS = ("ideal", "real")


def parse_seeds(text: str) -> list[int]:
    """`1-10`, `1,3,5` or `1-3,8` -> the seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds: expected e.g. 1-10 or 1,3,5, got {text!r}")
    if any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"seeds must be >= 0, got {text!r}")
    return seeds


def _axis(text: str) -> tuple[str, list[Any]]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=V1[,V2...], got {text!r}")
    key, values = text.split("=", 1)
    return key.strip(), [yaml.safe_load(v) for v in values.split(",")]


def _range(text: str) -> tuple[str, tuple[float, float]]:
    try:
        key, span = text.split("=", 1)
        lo, hi = (float(v) for v in span.split(":", 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected KEY=LOW:HIGH, got {text!r}")
    if not lo < hi:
        raise argparse.ArgumentTypeError(f"{key}: LOW must be below HIGH, got {text!r}")
    return key.strip(), (lo, hi)


def _common(p: argparse.ArgumentParser, out: str) -> None:
    p.add_argument(
        "--track",
        nargs="+",
        default=list(TRACKS),
        help="track files (names under params/tracks/ or paths)",
    )
    p.add_argument("--lighting", nargs="+", choices=LIGHTINGS, default=list(LIGHTINGS))
    p.add_argument("--timeout", type=float, default=90.0, help="race time limit (sim s)")
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="races at once (default: one per core)",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="run the races on a Ray cluster at ADDRESS, or `local` to start one here",
    )
    p.add_argument("--out", default=out, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    """Build the parser of the sweep and tune sub-commands."""
    parser = argparse.ArgumentParser(prog="tello-race")
    sub = parser.add_subparsers(dest="mode", required=True)
    s = sub.add_parser("sweep", help="a matrix of seeded races through the ROS-free loop")
    s.add_argument("--strategy", nargs="+", choices=sorted(STRATEGIES), default=sorted(STRATEGIES))
    s.add_argument("--realism", nargs="+", choices=REALISMS, default=["real"])
    s.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1-10"))
    s.add_argument(
        "--set",
        dest="axes",
        action="append",
        type=_axis,
        default=[],
        metavar="KEY=V1,V2",
        help="a controller parameter axis (one value: fixed)",
    )
    s.add_argument(
        "--realism-set",
        dest="realism_set",
        action="append",
        type=_kv,
        default=[],
        metavar="FIELD=V",
        help="a realism field on top of the preset for every race, e.g. "
        "camera_pitch_deg_range=[0,0] or dead_time_s=0 (repeatable)",
    )
    s.add_argument(
        "--detector-set",
        dest="detector_set",
        action="append",
        type=_kv,
        default=[],
        metavar="FIELD=V",
        help="a detector setting for every race, e.g. frame_cue=true (repeatable)",
    )
    s.add_argument(
        "--frame-clock",
        dest="frame_clock",
        type=float,
        default=None,
        metavar="MIN_LATENCY_S",
        help="each sighting carries its capture instant as a frame clock puts it "
        "(tello_common.frame_clock, this smallest latency), not the stamp minus latency_s",
    )
    s.add_argument(
        "--by",
        default="realism,strategy,lighting",
        help="summary groups, comma-separated race fields",
    )
    _common(s, "out/sweep")
    t = sub.add_parser("tune", help="search a strategy's parameters with Optuna")
    t.add_argument("--strategy", choices=sorted(STRATEGIES), required=True)
    t.add_argument("--realism", choices=REALISMS, default="real")
    t.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1-3"))
    t.add_argument("--holdout-seeds", type=parse_seeds, default=parse_seeds("101-106"))
    t.add_argument("--trials", type=int, default=50)
    t.add_argument(
        "--space",
        action="append",
        type=_range,
        default=[],
        metavar="KEY=LO:HI",
        help="search this parameter in [LO, HI] (repeatable; default: a preset)",
    )
    t.add_argument("--study-seed", type=int, default=0)
    _common(t, "out/tune")
    return parser


def _executor(args) -> Any:
    if args.ray:
        return lambda specs: run_on_ray(specs, args.ray, args.jobs)
    return lambda specs: run_in_pool(specs, args.jobs)


def sweep_main(args) -> int:
    """Run a sweep, print its summary table, write races.jsonl and summary.json."""
    axes = {k: v for k, v in args.axes if len(v) > 1}
    fixed = {k: v[0] for k, v in args.axes if len(v) == 1}
    reason = _check(
        args.strategy,
        [{**fixed, **dict(zip(axes, combo))} for combo in _combos(axes)],
    )
    if not reason:
        reason = _check_realism(args.realism, dict(args.realism_set))
    if not reason:
        reason = _check_detector(dict(args.detector_set))
    if not reason and args.frame_clock is not None and not (
            math.isfinite(args.frame_clock) and 0.0 <= args.frame_clock < 5.0):
        reason = f"--frame-clock {args.frame_clock}: a smallest latency in [0, 5) s"
    if not reason and args.frame_clock is not None and set(args.strategy) != {"racing_line"}:
        reason = "--frame-clock: only racing_line's estimator takes capture instants"
    if reason:
        print(f"tello-race sweep: {reason}", file=sys.stderr)
        return EXIT_CONFIG
    matrix = Matrix(
        strategies=args.strategy,
        tracks=args.track,
        lightings=args.lighting,
        realisms=args.realism,
        seeds=args.seeds,
        parameter_axes=axes,
        fixed_overrides=fixed,
        timeout_s=args.timeout,
        realism_set=dict(args.realism_set),
        detector_set=dict(args.detector_set),
        frame_clock_min_latency_s=args.frame_clock,
    )
    out = Path(args.out)
    try:
        run = run_sweep(matrix, out, jobs=args.jobs, ray_address=args.ray,
                        progress=not args.quiet)
    except ParamsMismatchError as exc:
        print(f"tello-race sweep: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    by = [b.strip() for b in args.by.split(",") if b.strip()] + sorted(axes)
    table = write_summary(out, run, by)
    print(format_table(table, by))
    print(
        f"{len(run.rows)} races ({run.ran} run, {run.skipped} already done) in "
        f"{run.wall_s:.1f} s -> {out / 'races.jsonl'}, {out / 'summary.json'}"
    )
    return EXIT_OK


def _combos(axes: dict[str, list[Any]]) -> list[tuple]:
    import itertools

    return list(itertools.product(*axes.values())) or [()]


def _check(strategies: Sequence[str], override_sets: Sequence[dict[str, Any]]) -> str | None:
    """Return why a set of controller overrides is invalid, or None.

    Each key and value is checked as `tello-race sim --controller-param` checks it (the node's
    table: name, type, range); then each strategy's config is built from the whole set.
    """
    for overrides in override_sets:
        for key, value in overrides.items():
            reason = check_override("race_controller", key, value)
            if reason:
                return reason
        for name in strategies:
            try:
                config_from_parameters(name, overrides)
            except (ValueError, TypeError) as exc:
                return str(exc)
    return None


def _check_realism(presets: Sequence[str], settings: dict[str, Any]) -> str | None:
    """Return why realism field overrides are invalid on one of the presets, or None."""
    from tello_sim.reality import preset, with_overrides

    for name in presets:
        try:
            with_overrides(preset(name), settings)
        except (ValueError, TypeError) as exc:
            return str(exc)
    return None


def _check_detector(settings: dict[str, Any]) -> str | None:
    """Return why detector settings are invalid (unknown field, bad value), or None."""
    from dataclasses import fields

    from gate_perception.detector import DetectorConfig

    known = {f.name for f in fields(DetectorConfig)}
    for key, value in settings.items():
        if key not in known:
            return f"unknown detector setting {key!r}; known: {', '.join(sorted(known))}"
        default = getattr(DetectorConfig, key, None)
        if isinstance(default, bool) and not isinstance(value, bool):
            return f"detector setting {key} must be true or false, got {value!r}"
    # the detector's own check (ranges, combinations) before any race starts
    from dataclasses import replace

    from gate_perception.detector import ConfigError
    try:
        replace(DetectorConfig(), **settings).validate()
    except (ConfigError, TypeError, ValueError) as exc:
        return f"detector settings: {exc}"
    return None


def tune_main(args) -> int:
    """Run a tuning study and print the held-back comparison."""
    space = dict(args.space) or DEFAULT_SPACES[args.strategy]
    reason = _check(
        [args.strategy],
        [{k: lo for k, (lo, _) in space.items()}, {k: hi for k, (_, hi) in space.items()}],
    )
    if reason:
        print(f"tello-race tune: {reason}", file=sys.stderr)
        return EXIT_CONFIG
    if set(args.seeds) & set(args.holdout_seeds):
        print("tello-race tune: --holdout-seeds must differ from --seeds", file=sys.stderr)
        return EXIT_CONFIG
    config = TuneConfig(
        strategy=args.strategy,
        tracks=args.track,
        lightings=args.lighting,
        realism=args.realism,
        seeds=args.seeds,
        holdout_seeds=args.holdout_seeds,
        trials=args.trials,
        timeout_s=args.timeout,
        space=space,
        study_seed=args.study_seed,
    )
    out = Path(args.out)
    result = tune(config, _executor(args), out)
    for name in ("defaults", "tuned"):
        r = result[name]
        print(
            f"held-back seeds {result['seeds']}, {name:8s}: objective {r['objective']:.2f}, "
            f"gates {r['gates_passed']}/{r['gates_total']}, finished {r['finished']}, "
            f"mean lap {r['lap_mean_s']} s"
        )
    print(
        f"{'improved' if result['improved'] else 'NOT improved'} on held-back seeds -> "
        f"{out / 'best_params.yaml'}, {out / 'trials.jsonl'}"
    )
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `tello-race sweep|tune` (the runner hands these sub-commands here)."""
    args = build_parser().parse_args(argv)
    if args.jobs < 1:
        print("tello-race: --jobs must be >= 1", file=sys.stderr)
        return EXIT_CONFIG
    return sweep_main(args) if args.mode == "sweep" else tune_main(args)


if __name__ == "__main__":
    sys.exit(main())
