"""Sweeps: a matrix of seeded races through the ROS-free loop, many at once (no rclpy).

A sweep is the cartesian product of its axes (strategies, tracks, lightings, realism presets,
seeds, and any controller parameter given several values). Each race is one task: on this
machine a process pool runs as many as there are cores; with Ray (`ray_address`) the same tasks
go to a cluster and a task whose worker died is run again. Every finished race is one JSON line
in `races.jsonl`, flushed as it arrives, so an interrupted sweep resumes where it stopped: a
race whose key is already there is not run again.

The parameter files (params/race_controller.yaml, params/gate_detector.yaml) are read once, when
the sweep starts, and travel with every race (`ParamsSnapshot`): an edit made while a sweep runs
does not reach its later races, and a Ray worker flies this machine's files, not its own. Each
row carries the snapshot's hash (`params_sha`); resuming into a races.jsonl written with other
files is refused (`ParamsMismatchError`), so one summary never mixes two sets of parameters.
"""

from __future__ import annotations

import concurrent.futures
from dataclasses import asdict, dataclass, field, replace
import hashlib
import itertools
import json
import math
import multiprocessing
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from .offline import ParamsSnapshot

RESULTS_FILE = "races.jsonl"
SUMMARY_FILE = "summary.json"


class ParamsMismatchError(ValueError):
    """A sweep would resume into rows flown with other parameter files."""


@dataclass(frozen=True)
class RaceSpec:
    """One race of a sweep: everything that decides its outcome."""

    strategy: str
    track: str
    lighting: str = "daylight"
    realism: str = "ideal"
    seed: int = 1
    #: controller parameter overrides, sorted (name, value) pairs
    overrides: tuple[tuple[str, Any], ...] = ()
    timeout_s: float = 90.0
    #: realism field overrides on top of the preset, sorted (field, value) pairs: an effect
    #: switched off to see what it costs (`bench_race.py --attribute`), or a fault
    realism_set: tuple[tuple[str, Any], ...] = ()
    #: detector (DetectorConfig) field overrides, sorted pairs, e.g. (("frame_cue", True),)
    detector_set: tuple[tuple[str, Any], ...] = ()
    #: each sighting carries its capture instant by a frame clock with this smallest latency
    #: (fly_offline's frame_clock_min_latency_s); None: the estimator's latency_s
    frame_clock_min_latency_s: float | None = None
    #: the sweep's parameter files (None: read them when the race starts); not in the key,
    #: which names the race, not the files' values: `params_sha` in the row does that
    params: ParamsSnapshot | None = field(default=None, compare=False)

    def key(self) -> str:
        """Return a stable id of the race: the same spec always has the same key."""
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def as_dict(self) -> dict[str, Any]:
        """Return the spec as JSON-ready data (overrides as a mapping)."""
        d = asdict(replace(self, params=None))
        del d["params"]
        d["overrides"] = dict(self.overrides)
        for name in ("realism_set", "detector_set"):
            if d[name]:
                d[name] = dict(d[name])
            else:
                del d[name]  # races without settings keep the keys they had
        if d["frame_clock_min_latency_s"] is None:
            del d["frame_clock_min_latency_s"]
        return d


@dataclass(frozen=True)
class Matrix:
    """The axes of a sweep.

    `races()` is their product in a seed-major order, so a sweep cut short has covered every
    other axis for the seeds it ran.
    """

    strategies: Sequence[str]
    tracks: Sequence[str]
    lightings: Sequence[str] = ("daylight",)
    realisms: Sequence[str] = ("ideal",)
    seeds: Sequence[int] = (1,)
    #: parameter name -> the values to try (each a separate axis)
    parameter_axes: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    #: overrides applied to every race
    fixed_overrides: Mapping[str, Any] = field(default_factory=dict)
    timeout_s: float = 90.0
    #: realism field overrides applied to every race (RaceSpec.realism_set)
    realism_set: Mapping[str, Any] = field(default_factory=dict)
    #: detector field overrides applied to every race (RaceSpec.detector_set)
    detector_set: Mapping[str, Any] = field(default_factory=dict)
    #: RaceSpec.frame_clock_min_latency_s of every race
    frame_clock_min_latency_s: float | None = None

    def races(self) -> list[RaceSpec]:
        """Every race of the matrix."""
        names = sorted(self.parameter_axes)
        combos = list(itertools.product(*(self.parameter_axes[n] for n in names))) or [()]
        out = []
        for seed in self.seeds:
            for strategy, track, lighting, realism, combo in itertools.product(
                self.strategies, self.tracks, self.lightings, self.realisms, combos
            ):
                overrides = dict(self.fixed_overrides)
                overrides.update(zip(names, combo))
                out.append(
                    RaceSpec(
                        strategy=strategy,
                        track=track,
                        lighting=lighting,
                        realism=realism,
                        seed=int(seed),
                        overrides=tuple(sorted(overrides.items())),
                        timeout_s=self.timeout_s,
                        realism_set=tuple(sorted(self.realism_set.items())),
                        detector_set=tuple(sorted(self.detector_set.items())),
                        frame_clock_min_latency_s=self.frame_clock_min_latency_s,
                    )
                )
        return out


def run_race(spec: RaceSpec) -> dict[str, Any]:
    """Fly one race offline and return its row for races.jsonl.

    Never raises: an exception in the race is recorded as `result: "error"` with its reason.
    """
    from .offline import fly_offline

    row: dict[str, Any] = {"key": spec.key(), **spec.as_dict()}
    started = time.monotonic()
    try:
        params = spec.params or ParamsSnapshot.read()
        row["params_sha"] = params.sha
        result = fly_offline(
            spec.track,
            spec.strategy,
            dict(spec.overrides),
            lighting=spec.lighting,
            seed=spec.seed,
            timeout_s=spec.timeout_s,
            realism=spec.realism,
            realism_set=dict(spec.realism_set),
            detector_params=dict(spec.detector_set),
            files=params,
            frame_clock_min_latency_s=spec.frame_clock_min_latency_s,
        )
    except Exception as exc:  # noqa: BLE001 - a bad race must not end the sweep; its row says why
        row.update(
            result="error",
            reason=f"{type(exc).__name__}: {exc}",
            wall_s=round(time.monotonic() - started, 3),
        )
        return row
    row.update(
        result=result.outcome,
        gates_total=result.gates_total,
        gates_passed=result.gates_passed,
        collisions=result.collisions,
        lap_time_s=result.lap_time_s,
        sim_s=round(result.sim_s, 3),
        wall_s=round(result.wall_s, 3),
        reason=result.why,
        realism_drawn=result.realism_drawn,
        estimate_error_m=(None if result.estimate_error_m is None
                          else round(result.estimate_error_m, 4)),
        # where each gate was crossed (its plane) or hit (the contact), right / up of its
        # centre: how far from a bar a race flew, which tells two arms apart on far fewer
        # races than the gates they pass; and where the estimate put the drone then (the
        # difference is the estimate's error there, the rest the tracking's)
        crossings=result.crossings(),
    )
    return row


# --------------------------------------------------------------------------- results file


def load_results(path: Path) -> dict[str, dict[str, Any]]:
    """Read key -> row of every race in races.jsonl that finished.

    An `error` row is run again; a torn last line (the sweep was killed while writing) is
    ignored.
    """
    rows: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "key" in row and row.get("result") != "error":
            rows[row["key"]] = row
    return rows


class ResultsFile:
    """Appends one JSON line per race and flushes it, so nothing finished is lost."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        torn = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
        self._handle = path.open("a")
        if torn:  # a sweep killed mid-line: end that line, or the next row would join it
            self._handle.write("\n")

    def write(self, row: Mapping[str, Any]) -> None:
        """Append a row and flush it to disk."""
        self._handle.write(json.dumps(row, sort_keys=True) + "\n")
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        """Close the file."""
        self._handle.close()


# --------------------------------------------------------------------------- executors


def _init_worker() -> None:
    # one race per core: OpenCV's own threads would only fight the other races for the cores
    import cv2

    cv2.setNumThreads(1)


def run_in_pool(specs: Sequence[RaceSpec], jobs: int) -> Iterator[dict[str, Any]]:
    """Rows as races finish, `jobs` races at a time in worker processes."""
    ctx = multiprocessing.get_context("forkserver")
    with concurrent.futures.ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker
    ) as pool:
        futures = [pool.submit(run_race, spec) for spec in specs]
        for future in concurrent.futures.as_completed(futures):
            yield future.result()


def run_on_ray(
    specs: Sequence[RaceSpec], address: str, jobs: int | None = None, max_retries: int = 3
) -> Iterator[dict[str, Any]]:
    """Rows as races finish on a Ray cluster (`address`), or on one started here (`local`).

    Each race is a Ray task; Ray runs a task again when its worker process or node dies
    (`max_retries`), so a lost worker costs time, not a result.
    """
    import ray

    if not ray.is_initialized():
        if address == "local":
            ray.init(
                num_cpus=jobs or os.cpu_count(),
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    remote = ray.remote(num_cpus=1, max_retries=max_retries)(_ray_race)
    pending = [remote.remote(spec) for spec in specs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            yield ray.get(ref)


def _ray_race(spec: RaceSpec) -> dict[str, Any]:
    _init_worker()
    return run_race(spec)


# --------------------------------------------------------------------------- the sweep


@dataclass
class SweepRun:
    """What a sweep did: every row of the matrix (old and new) and the time it took."""

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    wall_s: float
    #: ParamsSnapshot.sha of the files every row was flown with
    params_sha: str = ""


def run_sweep(
    matrix: Matrix | Sequence[RaceSpec],
    out_dir: Path,
    jobs: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    executor: Callable[..., Iterable[dict[str, Any]]] | None = None,
) -> SweepRun:
    """Run every race of `matrix` (or a list of races) not already in out_dir/races.jsonl.

    Return all its rows.

    Raise ParamsMismatchError, before any race, when a row there was flown with other parameter
    files than the ones this sweep reads now.
    """
    params = ParamsSnapshot.read()
    races = matrix.races() if isinstance(matrix, Matrix) else list(matrix)
    specs = [replace(s, params=params) for s in races]
    path = out_dir / RESULTS_FILE
    done = load_results(path)
    other = sorted({r["params_sha"] for r in done.values()
                    if r.get("params_sha") not in (None, params.sha)})
    if other:
        raise ParamsMismatchError(
            f"{path} holds races flown with other parameter files (params_sha "
            f"{', '.join(other)}; now {params.sha}): give a new --out, or fly them again"
        )
    todo = [s for s in specs if s.key() not in done]
    jobs = jobs or os.cpu_count() or 1
    started = time.monotonic()
    if todo:
        if executor is not None:
            rows = executor(todo)
        elif ray_address:
            rows = run_on_ray(todo, ray_address, jobs)
        else:
            rows = run_in_pool(todo, jobs)
        out = ResultsFile(path)
        bar = _progress(len(todo), progress)
        try:
            for row in rows:
                out.write(row)
                done[row["key"]] = row
                bar.update(1)
                bar.set_postfix_str(_row_text(row), refresh=False)
        finally:
            bar.close()
            out.close()
    wall = time.monotonic() - started
    rows = [done[s.key()] for s in specs if s.key() in done]
    return SweepRun(rows=rows, ran=len(todo), skipped=len(specs) - len(todo), wall_s=wall,
                    params_sha=params.sha)


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        disable=not enabled,
        unit="race",
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def _row_text(row: Mapping[str, Any]) -> str:
    return (
        f"{row.get('strategy')} {row.get('track')} {row.get('lighting')} s{row.get('seed')}: "
        f"{row.get('gates_passed')}/{row.get('gates_total')}"
    )


# --------------------------------------------------------------------------- summary


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Return the Wilson score interval of a proportion (95 %); (0, 1) for no trials."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def median_interval(
    values: Sequence[float], confidence: float = 0.95
) -> tuple[float, float] | None:
    """Return a distribution-free confidence interval of the median.

    From order statistics (the binomial method); None with fewer than 6 values, where no
    95 % interval exists.
    """
    xs = sorted(values)
    n = len(xs)
    if n < 6:
        return None
    from math import comb

    best = None
    for lo in range(n // 2, -1, -1):
        hi = n - 1 - lo
        coverage = sum(comb(n, k) for k in range(lo + 1, hi + 1)) / 2**n
        if coverage >= confidence:
            best = (xs[lo], xs[hi])
            break
    return best


def summarise(
    rows: Iterable[Mapping[str, Any]], by: Sequence[str] = ("realism", "strategy", "lighting")
) -> list[dict[str, Any]]:
    """Summarise the rows, one line per group.

    Races, gates passed (with a Wilson 95 % interval over gates), finished races, collisions
    per race, crashes, the median lap with its 95 % interval, and the crossings' split
    (crossing_split_cm).
    """
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for row in rows:
        if row.get("result") == "error":
            continue
        groups.setdefault(tuple(row.get(k) for k in by), []).append(row)
    table = []
    for key in sorted(groups, key=lambda k: tuple(str(v) for v in k)):
        g = groups[key]
        passed = sum(int(r["gates_passed"]) for r in g)
        total = sum(int(r["gates_total"]) for r in g)
        laps = [float(r["lap_time_s"]) for r in g if r.get("lap_time_s") is not None]
        lo, hi = wilson_interval(passed, total)
        lap_ci = median_interval(laps)
        table.append(
            {
                **dict(zip(by, key)),
                "races": len(g),
                "finished": sum(1 for r in g if r.get("result") == "finished"),
                "gates_passed_pct": round(100.0 * passed / total, 1) if total else None,
                "gates_passed_ci_pct": [round(100 * lo, 1), round(100 * hi, 1)],
                "collisions_per_race": round(sum(int(r["collisions"]) for r in g) / len(g), 3),
                "crashes": sum(1 for r in g if r.get("result") == "crashed"),
                "lap_median_s": round(_median(laps), 2) if laps else None,
                "lap_ci_s": [round(v, 2) for v in lap_ci] if lap_ci else None,
                "crossing_split_cm": crossing_split_cm(g),
            }
        )
    return table


def rms_cm(values: Iterable[float | None]) -> float | None:
    """Return the root mean square of offsets in m, in cm (0.01); None values are left out."""
    told = [v for v in values if v is not None]
    if not told:
        return None
    return round(100.0 * math.sqrt(sum(v * v for v in told) / len(told)), 2)


def crossing_split_cm(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any] | None:
    """Return the rms across the gates (right) of where the rows' races crossed, in cm.

    `true`: where the drone crossed (or hit); `tracking`: where its estimate put it, what the
    controller knew and did not correct; `estimate`: the difference, the estimate's error.
    Over the crossings that have an estimate (racing_line); None for none. The two parts are
    nearly independent, so true^2 ~ tracking^2 + estimate^2 says which one to work on.
    """
    pairs = [(c["offset_m"][0], c["estimated_offset_m"][0])
             for r in rows for c in r.get("crossings") or ()
             if c.get("estimated_offset_m") is not None]
    if not pairs:
        return None
    return {"crossings": len(pairs), "true": rms_cm([t for t, _ in pairs]),
            "tracking": rms_cm([e for _, e in pairs]),
            "estimate": rms_cm([t - e for t, e in pairs])}


def _median(xs: Sequence[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def format_table(table: Sequence[Mapping[str, Any]], by: Sequence[str]) -> str:
    """Format the summary as an aligned text table."""
    head = [
        *by,
        "races",
        "finished",
        "gates %",
        "95% CI",
        "coll/race",
        "crashes",
        "lap med s",
        "95% CI",
        "cross cm true/track/est",
    ]
    lines = [head]
    for t in table:
        ci = t["gates_passed_ci_pct"]
        lap_ci = t["lap_ci_s"]
        lines.append(
            [
                *(str(t[k]) for k in by),
                str(t["races"]),
                str(t["finished"]),
                f"{t['gates_passed_pct']}",
                f"{ci[0]}-{ci[1]}",
                f"{t['collisions_per_race']}",
                str(t["crashes"]),
                "-" if t["lap_median_s"] is None else f"{t['lap_median_s']}",
                "-" if not lap_ci else f"{lap_ci[0]}-{lap_ci[1]}",
                "-" if not t.get("crossing_split_cm") else "/".join(
                    f"{t['crossing_split_cm'][k]:.1f}" for k in ("true", "tracking", "estimate")),
            ]
        )
    widths = [max(len(r[i]) for r in lines) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in lines)


def write_summary(out_dir: Path, run: SweepRun, by: Sequence[str]) -> list[dict[str, Any]]:
    """Write summary.json (the table, plus how long the sweep took) and return the table."""
    table = summarise(run.rows, by)
    doc = {
        "groups": table,
        "races": len(run.rows),
        "ran": run.ran,
        "skipped": run.skipped,
        "wall_s": round(run.wall_s, 1),
        "sim_s": round(sum(float(r.get("sim_s") or 0.0) for r in run.rows), 1),
        "params_sha": run.params_sha,
    }
    (out_dir / SUMMARY_FILE).write_text(json.dumps(doc, indent=2) + "\n")
    return table
