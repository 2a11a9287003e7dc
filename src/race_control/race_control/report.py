"""report.json of a race (docs/report_format.md), built from what the runner recorded. Pure Python.

The referee's race_events are the truth for passes, collisions, crashes and the lap time; the
detector's detect_ms and the controller's control_latency_ms give the perception and latency
figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

RESULTS = ("finished", "timeout", "crashed", "error")


def percentile(values: Sequence[float], q: float) -> float | None:
    """Linear-interpolated percentile (numpy's default), None for no data."""
    data = sorted(float(v) for v in values if math.isfinite(v))
    if not data:
        return None
    if len(data) == 1:
        return round(data[0], 3)
    pos = (len(data) - 1) * q / 100.0
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(data) - 1)
    return round(data[lo] + (data[hi] - data[lo]) * (pos - lo), 3)


@dataclass
class RaceRecord:
    """Everything the runner's monitor collected during one race."""

    strategy: str
    track: str
    gates_total: int
    lighting: str | None = None
    seed: int | None = None
    events: list[dict] = field(default_factory=list)  # race_events, in arrival order
    detect_ms: list[float] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)
    controller_gates_passed: int = 0  # what the strategy counted (no referee on a real drone)
    controller_pass_times: list[float] = field(default_factory=list)
    error: str | None = None  # why the race failed (result "error")
    timed_out: bool = False
    reason: str | None = None  # why it ended short of the finish, if not an error
    realism: dict | None = None  # the sim's preset and its draw (None: a real drone)
    #: the estimate's error against the truth (estimate_error.error_summary); None without
    #: an estimate (the paper's strategies) or without a truth (a real drone)
    estimate: dict | None = None


def result_of(record: RaceRecord) -> str:
    if record.error:
        return "error"
    types = {e.get("type") for e in record.events}
    if "finished" in types:
        return "finished"
    if "crash" in types:
        return "crashed"
    if not record.events and record.controller_gates_passed >= record.gates_total > 0:
        return "finished"  # a real drone: no referee, the strategy's count is all we have
    return "timeout"


def reason_of(record: RaceRecord, result: str) -> str | None:
    """Why the race did not finish (report.json `reason`); None when it finished."""
    if result == "finished":
        return None
    if result == "error":
        return record.error
    if result == "crashed":
        crash = next(e for e in record.events if e.get("type") == "crash")
        return f"crash: {crash.get('reason', 'unknown')}"
    return record.reason or "the race ended before every gate was passed"


def passes_of(events: Iterable[dict]) -> list[dict]:
    seen: set[int] = set()
    out = []
    for e in events:
        if e.get("type") == "gate_passed" and e.get("gate") not in seen:
            seen.add(e.get("gate"))
            out.append(
                {
                    "gate": int(e["gate"]),
                    "t": float(e["t"]),
                    "offset_m": [float(v) for v in e.get("offset_m", [math.nan, math.nan])],
                    "collision": bool(e.get("collision", False)),
                }
            )
    return out


def build_report(record: RaceRecord) -> dict[str, Any]:
    passes = passes_of(record.events)
    finished = next((e for e in record.events if e.get("type") == "finished"), None)
    collisions = sum(1 for e in record.events if e.get("type") == "collision")
    if record.events or record.lighting is not None:
        gates_passed = len(passes)
    else:
        gates_passed = record.controller_gates_passed
        passes = [
            {"gate": i, "t": t, "offset_m": None, "collision": None}
            for i, t in enumerate(record.controller_pass_times)
        ]
    lap = finished.get("lap_time_s") if finished else None
    result = result_of(record)
    return {
        "strategy": record.strategy,
        "track": record.track,
        "lighting": record.lighting,
        "seed": record.seed,
        "result": result,
        "reason": reason_of(record, result),
        "gates_total": int(record.gates_total),
        "gates_passed": int(gates_passed),
        "collisions": int(collisions),
        "lap_time_s": None if lap is None else float(lap),
        "passes": passes,
        "perception": {
            "frames": len(record.detect_ms),
            "detect_ms_p50": percentile(record.detect_ms, 50),
        },
        "latency_ms": {
            "p50": percentile(record.latency_ms, 50),
            "p99": percentile(record.latency_ms, 99),
        },
        "realism": record.realism,
        "estimate": record.estimate,
    }


def summary_line(
    report: dict[str, Any], wall_s: float, sim_s: float, race_wall_s: float, path: str | Path
) -> str:
    """Return the runner's last line: result, gates, lap, latency, pace and the report path."""
    lat = report["latency_ms"]
    pace = (
        f", sim {sim_s:.1f} s in {race_wall_s:.1f} s wall (x{sim_s / race_wall_s:.2f})"
        if race_wall_s > 0
        else ""
    )
    return (
        f"tello-race: {report['result']}, {report['gates_passed']}/{report['gates_total']} "
        f"gates, collisions {report['collisions']}, lap {report['lap_time_s']} s, latency "
        f"p50 {lat['p50']} ms p99 {lat['p99']} ms, {wall_s:.1f} s wall{pace} -> {path}"
    )


def write_report(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2) + "\n")


def write_events(events: Iterable[dict], path: str | Path) -> None:
    with open(path, "w") as f:
        for e in events:
            f.write(json.dumps(e) + "\n")


def read_events(path: str | Path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
