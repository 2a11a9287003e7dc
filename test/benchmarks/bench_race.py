"""Race benchmark: realism x strategies x lighting x seeds x tracks, with the paper's Table III.

    .venv/bin/python test/benchmarks/bench_race.py          # full: 2 x 3 x 2 x 10 seeds x 3 tracks
    .venv/bin/python test/benchmarks/bench_race.py --quick  # 2 seeds on three_gates
    ... --realism real --strategies drone_frame,gate_frame --graph-sample 12 --attribute 2
    ... --via graph --tracks three_gates --seeds 3           # every race through the ROS graph

`--via sweep` (default) flies the matrix through `tello-race sweep` (race_control.sweep: the
ROS-free loop over the same sim, reality model, detector, estimator and strategies, one race per
core, resumable under out/bench/race_sweep/); `--via graph` through `tello-race sim` (real
nodes over DDS, one ROS domain per race), which also measures the image -> cmd_vel latency and
each node's CPU seconds per wall second (sampled from /proc/<pid>/stat). `--graph-sample N`
flies N of the sweep's races, spread over its cells, through the graph one at a time: the time
the graph would take for the matrix against the sweep's measured time, the outcomes side by
side, and the CPU per node.

`--realism real` is the world of the published numbers (tello_sim.reality), `ideal` the kind
one, `both` (default) runs each for comparison and prints the paper's Table III (passes,
collisions, lap time per strategy and lighting) beside ours under both. Every race that missed
a gate is listed with its reason (crash: collision, blind: ..., timeout) and what the seed drew
(camera pitch, rc gain, flow failures); `--attribute N` re-flies up to N of them per strategy
and lighting with one effect of the real world off at a time (EFFECTS) and says which effect,
switched off alone, lets the race pass every gate.

Prints the paper's lap times beside ours (strategy 1: 26.5 s, strategy 2: 14.4 s) and checks
the goals: >= 95 % of gates passed in daylight, latency p50 <= 15 ms (graph races only).
Writes out/bench/race.json after every step (so a partial run still leaves its numbers).
"""

from __future__ import annotations

import argparse
from concurrent.futures import ThreadPoolExecutor
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "test"))

PAPER_LAP_S = {"drone_frame": 26.5, "gate_frame": 14.4}
PAPER_PASS_PCT = {
    ("drone_frame", "daylight"): 92,
    ("drone_frame", "artificial"): 100,
    ("gate_frame", "daylight"): 100,
    ("gate_frame", "artificial"): 79,
}
#: the paper's collisions per gate passage, % (8 flights of 3 gates per cell)
PAPER_COLLISION_PCT = {
    ("drone_frame", "daylight"): 4,
    ("drone_frame", "artificial"): 4,
    ("gate_frame", "daylight"): 4,
    ("gate_frame", "artificial"): 8,
}
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


class CpuSampler:
    """CPU seconds of every descendant of one process, by node (the `-m module` it runs).

    Sampled from /proc/<pid>/stat (utime + stime) every period_s while it runs.
    """

    def __init__(self, root_pid: int, period_s: float = 0.5) -> None:
        self.root_pid = root_pid
        self.period_s = period_s
        self._seen: dict[
            int, tuple[str, float, float, float]
        ] = {}  # pid -> name, first, last, cpu
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @staticmethod
    def _stat(pid: int) -> tuple[int, float] | None:
        try:
            text = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return None
        fields = text.rsplit(")", 1)[1].split()
        return int(fields[1]), (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # ppid, cpu s

    @staticmethod
    def _name(pid: int) -> str:
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            return "?"
        argv = [a.decode(errors="replace") for a in argv]
        if "-m" in argv and argv.index("-m") + 1 < len(argv):
            return argv[argv.index("-m") + 1]
        return Path(argv[0]).name if argv and argv[0] else "?"

    def _run(self) -> None:
        while not self._stop.is_set():
            stats = {}
            for entry in Path("/proc").iterdir():
                if entry.name.isdigit():
                    st = self._stat(int(entry.name))
                    if st is not None:
                        stats[int(entry.name)] = st
            family, grew = {self.root_pid}, True
            while grew:
                grew = False
                for pid, (ppid, _) in stats.items():
                    if ppid in family and pid not in family:
                        family.add(pid)
                        grew = True
            now = time.monotonic()
            for pid in family:
                if pid not in stats:
                    continue
                name, first, _, _ = self._seen.get(pid, (self._name(pid), now, now, 0.0))
                self._seen[pid] = (name, first, now, stats[pid][1])
            self._stop.wait(self.period_s)

    def stop(self) -> dict[str, float]:
        """Node -> CPU seconds per wall second over its life (processes of one name summed)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        cpu: dict[str, float] = {}
        wall: dict[str, float] = {}
        for name, first, last, seconds in self._seen.values():
            cpu[name] = cpu.get(name, 0.0) + seconds
            wall[name] = max(wall.get(name, 0.0), last - first)
        return {n: round(cpu[n] / wall[n], 3) for n in cpu if wall[n] > 1.0}


GOAL_PASS_PCT = 95.0
GOAL_LATENCY_P50_MS = 15.0


def run_one(
    strategy: str,
    track: str,
    lighting: str,
    seed: int,
    out: Path,
    rtf: float,
    timeout_s: float,
    realism: str = "real",
) -> dict:
    from domains import DomainLease
    from race_control.processes import ros_env

    lease = DomainLease()
    try:
        env = ros_env(lease.domain_id)
        argv = [
            sys.executable,
            "-m",
            "race_control.runner",
            "sim",
            "--strategy",
            strategy,
            "--track",
            str(REPO / "params" / "tracks" / f"{track}.yaml"),
            "--lighting",
            lighting,
            "--seed",
            str(seed),
            "--realtime-factor",
            str(rtf),
            "--timeout",
            str(timeout_s),
            "--no-video",
            "--quiet",
            "--out",
            str(out),
            "--realism",
            realism,
        ]
        t0 = time.monotonic()
        proc = subprocess.Popen(
            argv, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        sampler = CpuSampler(proc.pid)
        try:
            stdout, _ = proc.communicate(timeout=timeout_s / min(rtf, 1.0) * 3 + 180)
        except subprocess.TimeoutExpired:
            proc.kill()
            stdout, _ = proc.communicate()
        cpu = sampler.stop()
        wall = time.monotonic() - t0
    finally:
        lease.release()
    try:
        report = json.loads((out / "report.json").read_text())
    except (OSError, json.JSONDecodeError):
        report = {
            "result": "error",
            "gates_total": 0,
            "gates_passed": 0,
            "collisions": 0,
            "lap_time_s": None,
            "latency_ms": {"p50": None, "p99": None},
            "perception": {"frames": 0, "detect_ms_p50": None},
        }
    summary = stdout.strip().splitlines()[-1] if stdout.strip() else ""
    achieved = None
    if "(x" in summary:
        try:
            achieved = float(summary.split("(x")[1].split(")")[0])
        except ValueError:
            pass
    drawn = dict(report.get("realism") or {})
    drawn.pop("config", None)
    return {
        "realism": realism,
        "reason": report.get("reason"),
        "drawn": drawn,
        "cpu_s_per_s": cpu,
        "strategy": strategy,
        "track": track,
        "lighting": lighting,
        "seed": seed,
        "exit_code": proc.returncode,
        "result": report["result"],
        "gates_total": report["gates_total"],
        "gates_passed": report["gates_passed"],
        "collisions": report["collisions"],
        "lap_time_s": report["lap_time_s"],
        "latency_p50_ms": report["latency_ms"]["p50"],
        "latency_p99_ms": report["latency_ms"]["p99"],
        "detect_ms_p50": report["perception"]["detect_ms_p50"],
        "frames": report["perception"]["frames"],
        "wall_s": round(wall, 1),
        "achieved_rtf": achieved,
    }


def _med(values):
    values = [v for v in values if v is not None]
    return round(statistics.median(values), 2) if values else None


def summarise(races: list[dict]) -> list[dict]:
    rows = []
    keys = sorted({(r["realism"], r["strategy"], r["lighting"], r["track"]) for r in races})
    keys += sorted({(r["realism"], r["strategy"], r["lighting"], "ALL") for r in races})
    for realism, strategy, lighting, track in keys:
        sel = [
            r
            for r in races
            if r["strategy"] == strategy
            and r["lighting"] == lighting
            and r["realism"] == realism
            and (track == "ALL" or r["track"] == track)
        ]
        total = sum(r["gates_total"] for r in sel)
        passed = sum(r["gates_passed"] for r in sel)
        laps = [r["lap_time_s"] for r in sel if r["lap_time_s"] is not None]
        rows.append(
            {
                "realism": realism,
                "strategy": strategy,
                "lighting": lighting,
                "track": track,
                "races": len(sel),
                "finished": sum(1 for r in sel if r["result"] == "finished"),
                "crashed": sum(1 for r in sel if r["result"] == "crashed"),
                "gates_passed_pct": round(100.0 * passed / total, 1) if total else None,
                "collisions": sum(r["collisions"] for r in sel),
                "collisions_per_gate_pct": round(
                    100.0 * sum(r["collisions"] for r in sel) / total, 1
                )
                if total
                else None,
                "lap_time_s_median": _med(laps),
                "lap_time_s_min": min(laps) if laps else None,
                "lap_time_s_max": max(laps) if laps else None,
                "paper_lap_time_s": PAPER_LAP_S.get(strategy)
                if track in ("three_gates", "ALL")
                else None,
                "paper_gates_passed_pct": PAPER_PASS_PCT.get((strategy, lighting)),
                "paper_collisions_per_gate_pct": PAPER_COLLISION_PCT.get((strategy, lighting)),
                "latency_p50_ms": _med([r["latency_p50_ms"] for r in sel]),
                "latency_p99_ms": _med([r["latency_p99_ms"] for r in sel]),
                "detect_ms_p50": _med([r["detect_ms_p50"] for r in sel]),
                "achieved_rtf": _med([r["achieved_rtf"] for r in sel]),
            }
        )
    return rows


def print_table_iii(rows: list[dict]) -> None:
    """Print the paper's Table III (passes, collisions per gate, lap time) beside ours."""
    fmt = lambda v, w, p=0: f"{v:>{w}.{p}f}" if isinstance(v, (int, float)) else f"{'-':>{w}}"  # noqa: E731
    cells = {(r["realism"], r["strategy"], r["lighting"]): r for r in rows if r["track"] == "ALL"}
    worlds = sorted({k[0] for k in cells}, reverse=True)  # real first
    head = f"{'strategy':<12}{'lighting':<11}{'paper: pass%':>13}{'coll%':>6}{'lap':>6}"
    for w in worlds:
        head += f" | {w + ': pass%':>13}{'coll%':>6}{'lap':>6}{'races':>6}"
    print("Table III, the paper's (8 flights of 3 gates per cell) beside ours")
    print(head)
    print("-" * len(head))
    for strategy, lighting in sorted({(k[1], k[2]) for k in cells}):
        line = (
            f"{strategy:<12}{lighting:<11}{fmt(PAPER_PASS_PCT.get((strategy, lighting)), 13)}"
            f"{fmt(PAPER_COLLISION_PCT.get((strategy, lighting)), 6)}"
            f"{fmt(PAPER_LAP_S.get(strategy), 6, 1)}"
        )
        for w in worlds:
            r = cells.get((w, strategy, lighting))
            line += " | " + (
                f"{fmt(r['gates_passed_pct'], 13, 1)}{fmt(r['collisions_per_gate_pct'], 6, 1)}"
                f"{fmt(r['lap_time_s_median'], 6, 1)}{r['races']:>6}"
                if r
                else f"{'-':>31}"
            )
        print(line)
    print(
        "(paper lap times: one randomly checked flight each; ours: the median of finished races)"
    )


def print_failures(races: list[dict]) -> None:
    """Every race that missed a gate: why, and what its seed drew."""
    missed = [r for r in races if r["gates_passed"] < r["gates_total"]]
    if not missed:
        return
    print(
        "\nraces that missed a gate "
        "(reason; drawn: camera pitch, rc gain at full stick, flow failures):"
    )
    for r in sorted(
        missed, key=lambda r: (r["realism"], r["strategy"], r["lighting"], r["track"], r["seed"])
    ):
        d = r.get("drawn") or {}
        print(
            f"  {r['realism']:<6}{r['strategy']:<12}{r['lighting']:<11}{r['track']:<12}"
            f"seed {r['seed']:<3}"
            f"{r['gates_passed']}/{r['gates_total']}  {r.get('reason')}; "
            f"pitch {d.get('camera_pitch_deg')} deg, "
            f"rc100 {d.get('rc_full_stick_mps')} m/s, failures {d.get('flow_failure_windows_s')}"
        )


def print_cpu(races: list[dict]) -> None:
    """Print each node's median CPU seconds per wall second and per sim second.

    Per sim second = per wall second / achieved real-time factor: on a loaded machine the sim
    slows down, and per wall second hides the cost.
    """
    for realism in sorted({r["realism"] for r in races}, reverse=True):
        wall: dict[str, list[float]] = {}
        sim: dict[str, list[float]] = {}
        for r in races:
            if r["realism"] == realism:
                for name, v in (r.get("cpu_s_per_s") or {}).items():
                    wall.setdefault(name, []).append(v)
                    if r.get("achieved_rtf"):
                        sim.setdefault(name, []).append(v / r["achieved_rtf"])
        text = ", ".join(
            f"{n} {_med(v)} ({_med(sim.get(n, []))} per sim s)" for n, v in sorted(wall.items())
        )
        print(f"CPU s per wall s ({realism}, median over races): {text}")


def print_table(rows: list[dict]) -> None:
    head = (
        f"{'realism':<8}{'strategy':<12}{'lighting':<11}{'track':<12}"
        f"{'races':>6}{'fin':>5}{'crash':>6}{'gates%':>8}"
        f"{'paper%':>7}{'coll':>6}{'lap med':>9}{'paper':>7}"
        f"{'lat p50':>9}{'lat p99':>9}{'det p50':>9}{'rtf':>6}"
    )
    print(head)
    print("-" * len(head))
    fmt = lambda v, w, p=1: f"{v:>{w}.{p}f}" if isinstance(v, (int, float)) else f"{'-':>{w}}"  # noqa: E731
    for r in rows:
        print(
            f"{r['realism']:<8}{r['strategy']:<12}{r['lighting']:<11}{r['track']:<12}"
            f"{r['races']:>6}{r['finished']:>5}{r['crashed']:>6}"
            f"{fmt(r['gates_passed_pct'], 8)}{fmt(r['paper_gates_passed_pct'], 7, 0)}"
            f"{r['collisions']:>6}"
            f"{fmt(r['lap_time_s_median'], 9)}{fmt(r['paper_lap_time_s'], 7)}"
            f"{fmt(r['latency_p50_ms'], 9)}"
            f"{fmt(r['latency_p99_ms'], 9)}{fmt(r['detect_ms_p50'], 9, 2)}"
            f"{fmt(r['achieved_rtf'], 6, 2)}"
        )


def goals(rows: list[dict]) -> dict:
    """Judge the goals in the published world: `real` when it ran, else `ideal`."""
    world = "real" if any(r["realism"] == "real" for r in rows) else "ideal"
    rows = [r for r in rows if r["realism"] == world]
    day = [r for r in rows if r["track"] == "ALL" and r["lighting"] == "daylight"]
    all_rows = [r for r in rows if r["track"] == "ALL"]
    lat = [r["latency_p50_ms"] for r in all_rows if r["latency_p50_ms"] is not None]
    return {
        "realism": world,
        "daylight_gates_passed_pct": {r["strategy"]: r["gates_passed_pct"] for r in day},
        "daylight_goal_met": bool(day)
        and all((r["gates_passed_pct"] or 0) >= GOAL_PASS_PCT for r in day),
        "latency_p50_ms_median": _med(lat),
        "latency_goal_met": bool(lat) and max(lat) <= GOAL_LATENCY_P50_MS,
    }


#: one effect of the real preset switched off at a time (`--attribute`): the realism fields that
#: make it ideal again. A failed race that passes every gate with one of them off failed of it.
EFFECTS: dict[str, dict] = {
    "camera pitch": {"camera_pitch_deg_range": [0.0, 0.0]},
    "command path": {
        "rc_rate_hz": 0.0,
        "uplink_delay_s": 0.0,
        "dead_time_s": 0.0,
        "time_constant_xy_s": -1.0,
        "time_constant_z_s": -1.0,
        "time_constant_yaw_s": -1.0,
    },
    "rc gain": {"rc_gain_range": [1.0, 1.0], "yaw_gain_range": [1.0, 1.0]},
    "tilt": {"attitude": False},
    "calibration": {"calibration_mismatch": 0.0},
    "drift": {"drift": False},
    "video": {"h264": False, "datagram_loss": 0.0, "frame_drop": 0.0},
    "latency": {"latency_min_s": -1.0, "latency_max_s": -1.0},
}


def _track_file(track: str) -> str:
    return track if track.endswith(".yaml") else f"{track}.yaml"


def row_from_sweep(row: dict) -> dict:
    """Return a sweep row (races.jsonl) in this benchmark's race format (no graph-only fields)."""
    drawn = dict(row.get("realism_drawn") or {})
    drawn.pop("config", None)
    return {
        "realism": row["realism"],
        "reason": row.get("reason") or (None if row["result"] == "finished" else row["result"]),
        "drawn": drawn,
        "cpu_s_per_s": None,
        "strategy": row["strategy"],
        "track": Path(row["track"]).stem,
        "lighting": row["lighting"],
        "seed": row["seed"],
        "exit_code": None,
        "result": row["result"],
        "gates_total": row.get("gates_total", 0),
        "gates_passed": row.get("gates_passed", 0),
        "collisions": row.get("collisions", 0),
        "lap_time_s": row.get("lap_time_s"),
        "latency_p50_ms": None,
        "latency_p99_ms": None,
        "detect_ms_p50": None,
        "frames": None,
        "wall_s": row.get("wall_s"),
        "sim_s": row.get("sim_s"),
        "estimate_error_m": row.get("estimate_error_m"),
        "achieved_rtf": None,
    }


def graph_sample(plan: list[tuple], n: int) -> list[tuple]:
    """Return `n` races of the plan spread over its cells.

    Each (realism, strategy, track, lighting) cell gives its first seed before any cell gives
    a second, in the plan's seed-major order.
    """
    by_cell: dict[tuple, list[tuple]] = {}
    for job in plan:
        by_cell.setdefault(job[:4], []).append(job)
    picked: list[tuple] = []
    depth = 0
    while len(picked) < min(n, len(plan)):
        for jobs in by_cell.values():
            if depth < len(jobs) and len(picked) < n:
                picked.append(jobs[depth])
        depth += 1
    return picked


def attribute(failed: list[dict], out: Path, jobs: int, timeout_s: float) -> list[dict]:
    """Re-fly each failed race under `real` with one effect off at a time, through the sweep.

    Returns one row per failed race: which effects, switched off alone, let it pass every gate.
    """
    from race_control.sweep import RaceSpec, run_in_pool, run_sweep

    specs = {}
    for effect, settings in EFFECTS.items():
        for r in failed:
            specs[(r["strategy"], r["track"], r["lighting"], r["seed"], effect)] = RaceSpec(
                strategy=r["strategy"],
                track=_track_file(r["track"]),
                lighting=r["lighting"],
                realism="real",
                seed=int(r["seed"]),
                timeout_s=timeout_s,
                realism_set=tuple(sorted(settings.items())),
            )
    # one sweep over every (race, effect): the pool keeps every core busy
    run = run_sweep(
        list(specs.values()),
        out,
        jobs=jobs,
        executor=lambda todo: run_in_pool(todo, jobs),
    )
    by_key = {row["key"]: row for row in run.rows}
    rows = []
    for r in failed:
        recovered, outcome = [], {}
        for effect in EFFECTS:
            spec = specs[(r["strategy"], r["track"], r["lighting"], r["seed"], effect)]
            row = by_key.get(spec.key(), {})
            outcome[effect] = f"{row.get('gates_passed', 0)}/{row.get('gates_total', 0)}"
            if row.get("gates_total") and row["gates_passed"] == row["gates_total"]:
                recovered.append(effect)
        rows.append(
            {
                **{k: r[k] for k in ("strategy", "track", "lighting", "seed", "reason")},
                "gates": f"{r['gates_passed']}/{r['gates_total']}",
                "recovered_by": recovered,
                "with_one_effect_off": outcome,
            }
        )
    return rows


def ablate(
    strategies, tracks, lightings, seeds, out: Path, jobs: int, timeout_s: float
) -> list[dict]:
    """Fly the kind world with a bar hit ending the race, then with one real effect added.

    One arm per effect (EFFECTS' fields set to the `real` preset's values on top of `ideal`),
    every strategy x track x lighting x seed in each: the gates each effect costs on its own,
    over many seeds (one failed race re-flown with an effect off is chaotic: any change of the
    world re-rolls everything after it).
    """
    from race_control.sweep import Matrix, run_sweep
    from tello_sim.reality import REAL

    def real_value(name: str):
        v = getattr(REAL, name)
        return list(v) if isinstance(v, tuple) else v

    arms = {"none (ideal, a bar hit ends the race)": {}}
    arms.update({e: {f: real_value(f) for f in fields} for e, fields in EFFECTS.items()})
    specs, arm_of = [], {}
    for arm, settings in arms.items():
        matrix = Matrix(
            strategies=strategies,
            tracks=[_track_file(t) for t in tracks],
            lightings=lightings,
            realisms=("ideal",),
            seeds=seeds,
            timeout_s=timeout_s,
            realism_set={"collision_ends_race": True, **settings},
        )
        for spec in matrix.races():
            specs.append(spec)
            arm_of[spec.key()] = arm
    run = run_sweep(specs, out, jobs=jobs)
    rows = []
    for arm in arms:
        for strategy in strategies:
            for lighting in lightings:
                sel = [
                    r
                    for r in run.rows
                    if arm_of.get(r["key"]) == arm
                    and r["strategy"] == strategy
                    and r["lighting"] == lighting
                ]
                total = sum(r.get("gates_total", 0) for r in sel)
                passed = sum(r.get("gates_passed", 0) for r in sel)
                rows.append(
                    {
                        "effect": arm,
                        "strategy": strategy,
                        "lighting": lighting,
                        "races": len(sel),
                        "gates_passed_pct": round(100.0 * passed / total, 1) if total else None,
                        "crashed": sum(r["result"] == "crashed" for r in sel),
                        "finished": sum(r["result"] == "finished" for r in sel),
                    }
                )
    return rows


def print_ablation(rows: list[dict]) -> None:
    """Print gates passed per effect (rows) and strategy x lighting (columns)."""
    cols = sorted({(r["strategy"], r["lighting"]) for r in rows})
    head = f"{'the kind world plus':<40}"
    head += "".join(f"{s[:11] + ' ' + li[:5]:>19}" for s, li in cols)
    print("\ngates passed % (crashed races) with one effect of the real world on its own:")
    print(head)
    print("-" * len(head))
    for effect in dict.fromkeys(r["effect"] for r in rows):
        line = f"{effect:<40}"
        for c in cols:
            r = next(
                x for x in rows if x["effect"] == effect and (x["strategy"], x["lighting"]) == c
            )
            line += f"{r['gates_passed_pct']:>13} ({r['crashed']:>2}/{r['races']:<2})"
        print(line)


def print_attribution(rows: list[dict]) -> None:
    """Print per failed race the effects that alone let it pass; then how often each did."""
    if not rows:
        return
    print("\nfailed races under real, re-flown with one effect off at a time:")
    for r in rows:
        print(
            f"  {r['strategy']:<12}{r['lighting']:<11}{r['track']:<12}seed {r['seed']:<3}"
            f"{r['gates']} ({r['reason']}): "
            + (
                f"passes with {', '.join(r['recovered_by'])} off"
                if r["recovered_by"]
                else "no single effect off lets it pass"
            )
        )
    counts = {e: sum(e in r["recovered_by"] for r in rows) for e in EFFECTS}
    none = sum(not r["recovered_by"] for r in rows)
    text = ", ".join(f"{e} {n}" for e, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    print(f"  of {len(rows)} failed races, recovered by switching off: {text}; by none: {none}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="2 seeds on three_gates")
    p.add_argument("--tracks", default="three_gates,slalom,yawed")
    p.add_argument("--strategies", default="drone_frame,gate_frame,racing_line")
    p.add_argument("--lightings", default="daylight,artificial")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument(
        "--realism",
        choices=("real", "ideal", "both"),
        default="both",
        help="the world(s) to race in; the goals are judged under real",
    )
    p.add_argument(
        "--via",
        choices=("sweep", "graph"),
        default="sweep",
        help="sweep: the ROS-free loop (tello-race sweep), one race per core; graph: "
        "tello-race sim, real nodes over DDS, latency and CPU per node measured",
    )
    p.add_argument(
        "--graph-sample",
        type=int,
        default=0,
        metavar="N",
        help="after a sweep, fly N of its races through the graph one at a time: the time "
        "ratio, the outcomes side by side and the CPU per node",
    )
    p.add_argument(
        "--attribute",
        type=int,
        default=0,
        metavar="N",
        help="re-fly up to N failed races per strategy and lighting under real with one "
        "effect off at a time, to say which effect cost the gates",
    )
    p.add_argument(
        "--ablate",
        action="store_true",
        help="instead of the matrix: the kind world with each effect of the real one added "
        "alone (every strategy, track, lighting and seed), the gates each effect costs",
    )
    p.add_argument(
        "--detector-set",
        action="append",
        default=[],
        metavar="FIELD=V",
        help="a detector setting for every race of the sweep, e.g. frame_cue=false",
    )
    p.add_argument("--realtime-factor", type=float, default=1.0)
    p.add_argument("--timeout", type=float, default=120.0, help="sim seconds per race")
    p.add_argument("--out", default=str(REPO / "out" / "bench"))
    p.add_argument(
        "--jobs",
        type=int,
        default=0,
        help="races at once (sweep: default one per core; graph: default 1, each on its own "
        "ROS domain, 2 on 2 cores: ~1.15 cores per race, so the sim may fall below real time)",
    )
    a = p.parse_args(argv)
    import yaml

    detector_set = {
        k.strip(): yaml.safe_load(v) for k, v in (x.split("=", 1) for x in a.detector_set)
    }
    tracks = ["three_gates"] if a.quick else a.tracks.split(",")
    seeds = list(range(a.first_seed, a.first_seed + (2 if a.quick else a.seeds)))
    strategies = a.strategies.split(",")
    lightings = a.lightings.split(",")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    name = "race_quick.json" if a.quick else "race.json"
    # seed-major: a run cut short still covers every track, lighting and strategy evenly
    worlds = ["real", "ideal"] if a.realism == "both" else [a.realism]
    plan = [
        (w, s, t, light, seed)
        for seed in seeds
        for t in tracks
        for light in lightings
        for s in strategies
        for w in worlds
    ]
    config = {
        "via": a.via,
        "realism": worlds,
        "strategies": strategies,
        "tracks": tracks,
        "lightings": lightings,
        "seeds": seeds,
        "realtime_factor": a.realtime_factor,
        "timeout_s": a.timeout,
        "planned": len(plan),
        "cpu_count": os.cpu_count(),
        "detector_set": detector_set,
    }
    doc: dict = {"config": config}
    if a.ablate:
        rows = ablate(
            strategies,
            tracks,
            lightings,
            seeds,
            out / ("race_ablation_quick" if a.quick else "race_ablation"),
            a.jobs or os.cpu_count() or 1,
            a.timeout,
        )
        print_ablation(rows)
        path = out / ("race_ablation_quick.json" if a.quick else "race_ablation.json")
        path.write_text(json.dumps({"config": config, "ablation": rows}, indent=2) + "\n")
        print(f"wrote {path}")
        return 0

    def write(races: list[dict]) -> None:
        rows = summarise(races)
        doc.update(summary=rows, goals=goals(rows), races=races)
        config["done"] = len(races)
        (out / name).write_text(json.dumps(doc, indent=2) + "\n")

    if a.via == "sweep":
        from race_control.sweep import Matrix, run_sweep

        jobs = a.jobs or os.cpu_count() or 1
        config["jobs"] = jobs
        sweep_dir = out / ("race_sweep_quick" if a.quick else "race_sweep")
        matrix = Matrix(
            strategies=strategies,
            tracks=[_track_file(t) for t in tracks],
            lightings=lightings,
            realisms=worlds,
            seeds=seeds,
            timeout_s=a.timeout,
            detector_set=detector_set,
        )
        run = run_sweep(matrix, sweep_dir, jobs=jobs)
        races = [row_from_sweep(r) for r in run.rows]
        sim_total = sum(r.get("sim_s") or 0.0 for r in run.rows)
        doc["sweep"] = {
            "dir": str(sweep_dir),
            "races": len(run.rows),
            "ran": run.ran,
            "already_done": run.skipped,
            "wall_s": round(run.wall_s, 1),
            "sim_s": round(sim_total, 1),
            "jobs": jobs,
        }
        print(
            f"sweep: {len(run.rows)} races ({run.ran} run now) in {run.wall_s:.0f} s wall, "
            f"{sim_total:.0f} s of racing, {jobs} at once -> {sweep_dir}"
        )
        write(races)
        if a.graph_sample:
            doc["graph_sample"] = compare_with_graph(
                plan, races, run, a.graph_sample, out, a.realtime_factor, a.timeout
            )
            write(races)
    else:
        races = run_graph(plan, out, a.jobs or 1, a.realtime_factor, a.timeout, write)
    rows = summarise(races)
    print()
    print_table(rows)
    print()
    print_table_iii(rows)
    print_failures(races)
    if a.attribute:
        failed = [
            r
            for r in races
            if r["realism"] == "real" and r["gates_total"] and r["gates_passed"] < r["gates_total"]
        ]
        picked: list[dict] = []
        for cell in sorted({(r["strategy"], r["lighting"]) for r in failed}):
            picked += [r for r in failed if (r["strategy"], r["lighting"]) == cell][: a.attribute]
        doc["attribution"] = attribute(
            picked, out / "race_attribution", a.jobs or os.cpu_count() or 1, a.timeout
        )
        write(races)
        print_attribution(doc["attribution"])
    print()
    print_cpu(races if a.via == "graph" else doc.get("graph_sample", {}).get("races", []))
    g = goals(rows)
    print(
        f"\ngoals ({g['realism']}): >= {GOAL_PASS_PCT:.0f} % gates in daylight: "
        f"{g['daylight_gates_passed_pct']} -> "
        f"{'met' if g['daylight_goal_met'] else 'NOT met'}; "
        f"latency p50 <= {GOAL_LATENCY_P50_MS:.0f} ms: "
        f"median {g['latency_p50_ms_median']} ms -> "
        f"{'met' if g['latency_goal_met'] else 'NOT met'}"
    )
    print(f"wrote {out / name}")
    return 0


def run_graph(plan, out: Path, jobs: int, rtf: float, timeout_s: float, write) -> list[dict]:
    """Fly every race of the plan through `tello-race sim` (`jobs` at once)."""
    races: list[dict] = []
    t0 = time.monotonic()
    lock = threading.Lock()

    def one(job: tuple[str, str, str, str, int]) -> None:
        realism, strategy, track, lighting, seed = job
        race_out = out / "races" / f"{realism}-{track}-{strategy}-{lighting}-{seed}"
        r = run_one(strategy, track, lighting, seed, race_out, rtf, timeout_s, realism)
        with lock:
            races.append(r)
            print(
                f"[{len(races)}/{len(plan)} {time.monotonic() - t0:6.0f} s] "
                f"{realism} {track} {strategy} "
                f"{lighting} seed {seed}: "
                f"{r['result']} {r['gates_passed']}/{r['gates_total']} coll {r['collisions']} "
                f"lap {r['lap_time_s']} "
                f"lat p50 {r['latency_p50_ms']} p99 {r['latency_p99_ms']} rtf {r['achieved_rtf']} "
                f"({r['reason'] or 'ok'}) cpu {r['cpu_s_per_s']}",
                flush=True,
            )
            write(races)

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for f in [pool.submit(one, job) for job in plan]:
            f.result()
    return races


def compare_with_graph(plan, races, run, n: int, out: Path, rtf: float, timeout_s: float) -> dict:
    """Fly `n` of the sweep's races through the graph one at a time; the time ratio.

    The graph's time for the whole matrix is the sample's mean wall time per race times the
    matrix size (the sample is spread over every cell); the sweep's is its measured wall time.
    """
    sample = graph_sample(plan, n)
    by_job = {
        (r["realism"], r["strategy"], r["track"], r["lighting"], r["seed"]): r for r in races
    }
    graph_races = []
    t0 = time.monotonic()
    for i, (realism, strategy, track, lighting, seed) in enumerate(sample, 1):
        race_out = out / "races_graph" / f"{realism}-{track}-{strategy}-{lighting}-{seed}"
        g = run_one(strategy, track, lighting, seed, race_out, rtf, timeout_s, realism)
        s = by_job[(realism, strategy, track, lighting, seed)]
        g["sweep"] = {k: s[k] for k in ("result", "gates_passed", "lap_time_s", "wall_s", "sim_s")}
        graph_races.append(g)
        print(
            f"[graph {i}/{len(sample)} {time.monotonic() - t0:6.0f} s] {realism} {track} "
            f"{strategy} {lighting} seed {seed}: graph {g['gates_passed']}/{g['gates_total']} "
            f"lap {g['lap_time_s']} in {g['wall_s']} s; sweep {s['gates_passed']}/"
            f"{s['gates_total']} lap {s['lap_time_s']} ({s['wall_s']} s on one core)",
            flush=True,
        )
    graph_wall = sum(g["wall_s"] for g in graph_races)
    per_race = graph_wall / len(graph_races)
    graph_total = per_race * len(races)
    sweep_wall = run.wall_s if run.ran == len(run.rows) else None
    agree = sum(g["gates_passed"] == g["sweep"]["gates_passed"] for g in graph_races)
    result = {
        "races": graph_races,
        "sample": len(graph_races),
        "graph_wall_s_sample": round(graph_wall, 1),
        "graph_wall_s_per_race": round(per_race, 2),
        "graph_wall_s_matrix_estimate": round(graph_total, 1),
        "sweep_wall_s_matrix": None if sweep_wall is None else round(sweep_wall, 1),
        "ratio": None if sweep_wall is None else round(sweep_wall / graph_total, 3),
        "same_gates_passed": agree,
    }
    print(
        f"\nthe graph one race at a time: {per_race:.1f} s per race over {len(graph_races)} "
        f"races spread over the matrix -> {graph_total:.0f} s for its {len(races)} races; "
        + (
            f"the sweep took {sweep_wall:.0f} s: {sweep_wall / graph_total:.2f} of the "
            "graph's time"
            if sweep_wall is not None
            else "(the sweep was resumed: no wall time for the whole matrix)"
        )
        + f"; same gates passed in {agree}/{len(graph_races)} (the real world's draws diverge "
        "with timing)"
    )
    return result


if __name__ == "__main__":
    sys.exit(main())
