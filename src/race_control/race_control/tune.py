"""Tuning a strategy's parameters with Optuna against a sweep's objective (no rclpy).

Each trial is a small sweep (the training seeds x tracks x lightings) of one parameter set. The
objective puts passes first, then lap time: every missed gate costs more than any lap can
(a missed gate counts as `n_races * (timeout + 1)` seconds, a race that did not finish as the
timeout). The best set is then raced on held-back seeds it never saw, beside the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import json
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .offline import ParamsSnapshot
from .strategies import default_parameters
from .sweep import Matrix, RaceSpec

#: what `tello-race tune` searches by default: parameter -> (low, high), each a range that keeps
#: the strategy's phases meaningful (e.g. a pivot still in front of the gate)
DEFAULT_SPACES: dict[str, dict[str, tuple[float, float]]] = {
    "gate_frame": {
        "gate_frame.d1_m": (0.6, 1.3),
        "gate_frame.along_gain_far": (0.3, 1.5),
        "gate_frame.pivot_max_speed_mps": (0.15, 0.5),
        "gate_frame.pivot_tolerance_m": (0.1, 0.35),
        "gate_frame.delta2_m": (0.08, 0.25),
        "gate_frame.t3_s": (2.0, 4.0),
        "gate_frame.at_gate_speed_mps": (0.2, 0.5),
        "gate_frame.through_speed_mps": (0.2, 0.5),
        "gate_frame.yaw_gain": (1.0, 3.0),
    },
    "drone_frame": {
        "drone_frame.yaw_gain": (1.0, 3.0),
        "drone_frame.approach_speed_mps": (0.15, 0.5),
        "drone_frame.d2_m": (0.8, 1.2),
        "drone_frame.face_forward_gain": (0.3, 1.2),
        "drone_frame.slide_tolerance_lateral_m": (0.04, 0.15),
        "drone_frame.slide_tolerance_distance_m": (0.1, 0.3),
        "drone_frame.through_speed_mps": (0.2, 0.5),
        "drone_frame.t5_s": (3.0, 6.0),
    },
    # the speed and how the path is tracked; the filter's noise figures stay (they describe the
    # drone and the camera, not a preference)
    "racing_line": {
        "racing_line.max_speed_mps": (0.4, 1.2),
        "racing_line.max_lateral_accel_mps2": (0.6, 2.0),
        "racing_line.lead_s": (0.3, 0.8),   # at least dead_time_s
        "racing_line.cross_track_gain": (0.5, 4.0),
        "racing_line.sigma_k": (1.0, 3.0),
        "racing_line.slow_zone_m": (0.6, 2.0),
        "racing_line.straight_m": (0.3, 1.0),
        "racing_line.yaw_gain": (0.6, 2.0),
    },
}


def objective(rows: Sequence[Mapping[str, Any]], timeout_s: float) -> float:
    """Lower is better: missed gates first (each outweighs any lap time), then the laps."""
    n = len(rows)
    missed = sum(int(r.get("gates_total") or 0) - int(r.get("gates_passed") or 0) for r in rows)
    errors = sum(1 for r in rows if r.get("result") == "error")
    laps = sum(
        float(r["lap_time_s"]) if r.get("lap_time_s") is not None else timeout_s for r in rows
    )
    return (missed + errors) * n * (timeout_s + 1.0) + laps


@dataclass(frozen=True)
class TuneConfig:
    """What a tuning run searches and over which races."""

    strategy: str
    tracks: Sequence[str]
    lightings: Sequence[str]
    realism: str
    seeds: Sequence[int]
    holdout_seeds: Sequence[int]
    trials: int = 50
    timeout_s: float = 90.0
    space: Mapping[str, tuple[float, float]] | None = None
    study_seed: int = 0

    def matrix(self, seeds: Sequence[int], overrides: Mapping[str, Any]) -> Matrix:
        """Return the sweep of one parameter set over `seeds`."""
        return Matrix(
            strategies=(self.strategy,),
            tracks=tuple(self.tracks),
            lightings=tuple(self.lightings),
            realisms=(self.realism,),
            seeds=tuple(seeds),
            fixed_overrides=dict(overrides),
            timeout_s=self.timeout_s,
        )


RunRaces = Callable[[Sequence[RaceSpec]], Iterable[Mapping[str, Any]]]


def tune(
    config: TuneConfig, run_races: RunRaces, out_dir: Path, log: Callable[[str], None] = print
) -> dict[str, Any]:
    """Search with Optuna's TPE sampler (seeded) and compare on the held-back seeds.

    Writes trials.jsonl, best_params.yaml and holdout.json to out_dir; returns the comparison.
    """
    import optuna

    space = dict(config.space or DEFAULT_SPACES[config.strategy])
    out_dir.mkdir(parents=True, exist_ok=True)
    trials_path = out_dir / "trials.jsonl"
    trials_path.write_text("")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="minimize", sampler=optuna.samplers.TPESampler(seed=config.study_seed)
    )
    # the parameter files read once: an edit while the study runs does not reach its trials
    snapshot = ParamsSnapshot.read()

    def run_on_snapshot(specs: Sequence[RaceSpec]) -> Iterable[dict[str, Any]]:
        return run_races([replace(s, params=snapshot) for s in specs])

    # the defaults first, so the search starts from what we fly
    flown = {**default_parameters(), **snapshot.controller}
    study.enqueue_trial({k: float(flown[k]) for k in space})

    def run_trial(trial: "optuna.Trial") -> float:
        params = {k: trial.suggest_float(k, lo, hi) for k, (lo, hi) in space.items()}
        rows = list(run_on_snapshot(config.matrix(config.seeds, params).races()))
        value = objective(rows, config.timeout_s)
        record = {
            "trial": trial.number,
            "value": value,
            "params": params,
            "gates_passed": sum(int(r.get("gates_passed") or 0) for r in rows),
            "gates_total": sum(int(r.get("gates_total") or 0) for r in rows),
            "laps": [r.get("lap_time_s") for r in rows],
        }
        with trials_path.open("a") as handle:
            handle.write(json.dumps(record) + "\n")
        log(
            f"trial {trial.number:3d}: {value:9.2f}  gates {record['gates_passed']}/"
            f"{record['gates_total']}  laps {record['laps']}"
        )
        return value

    study.optimize(run_trial, n_trials=config.trials)
    best = dict(study.best_params)
    write_params_yaml(out_dir / "best_params.yaml", {**flown, **best}, config, study.best_value)
    holdout = compare_on_holdout(config, run_on_snapshot, {k: flown[k] for k in space}, best)
    (out_dir / "holdout.json").write_text(json.dumps(holdout, indent=2) + "\n")
    return holdout


def compare_on_holdout(
    config: TuneConfig, run_races: RunRaces, defaults: Mapping[str, Any], best: Mapping[str, Any]
) -> dict[str, Any]:
    """Race the defaults and the best set on the held-back seeds: objective, gates, laps."""
    out: dict[str, Any] = {"seeds": list(config.holdout_seeds)}
    for name, params in (("defaults", defaults), ("tuned", best)):
        rows = list(run_races(config.matrix(config.holdout_seeds, params).races()))
        laps = [r["lap_time_s"] for r in rows if r.get("lap_time_s") is not None]
        out[name] = {
            "objective": objective(rows, config.timeout_s),
            "gates_passed": sum(int(r.get("gates_passed") or 0) for r in rows),
            "gates_total": sum(int(r.get("gates_total") or 0) for r in rows),
            "finished": sum(1 for r in rows if r.get("result") == "finished"),
            "lap_mean_s": round(sum(laps) / len(laps), 2) if laps else None,
            "params": dict(params),
        }
    out["improved"] = out["tuned"]["objective"] < out["defaults"]["objective"]
    return out


def write_params_yaml(
    path: Path, values: Mapping[str, Any], config: TuneConfig, best_value: float
) -> None:
    """Write a race_controller params file (`--params-file`) with the tuned values."""
    import yaml

    header = (
        f"# race_controller parameters tuned by `tello-race tune` for {config.strategy}\n"
        f"# tracks {list(config.tracks)}, lightings {list(config.lightings)}, realism "
        f"{config.realism}, seeds {list(config.seeds)}, {config.trials} trials; "
        f"best objective {best_value:.2f}\n"
    )
    clean = {k: (float(v) if isinstance(v, float) else v) for k, v in values.items()}
    clean["strategy"] = config.strategy
    body = yaml.safe_dump(
        {"/**": {"ros__parameters": dict(sorted(clean.items()))}},
        sort_keys=False,
        default_flow_style=None,
    )
    path.write_text(header + body)
