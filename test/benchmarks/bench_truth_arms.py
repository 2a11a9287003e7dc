"""What limits racing_line under real: its races with parts of the pose estimate made perfect.

    .venv/bin/python test/benchmarks/bench_truth_arms.py      # seeds 1-5, 3 tracks, 2 lights

Flies the same seeded races (race_control.offline, one per core) once per arm: the filter as
it is, then with the sim's truth in place of its flow bias, its heading, or its whole pose
(`fly_offline(truth_in_estimate=...)`: imposed before every control step, with no uncertainty
left). An arm that passes many more gates than the filter names the part whose error costs
them; the whole-pose arm is what the command path alone allows. The bias at each sighting's
capture (carried by the filter between) is the best a filter learning it from sightings could
know, where the bias every step is known even in a blind stretch. Prints % of gates per arm and
lighting and writes out/bench/truth_arms.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from race_matrix import add_matrix_arguments, fly_all

ARMS = {
    "the filter": (),
    "true flow bias": ("flow_bias",),
    "true flow bias at each sighting's capture": ("flow_bias_at_sightings",),
    "true heading": ("heading",),
    "true pose (position, heading, flow bias)": ("position", "heading", "flow_bias"),
}


def fly(job: tuple[str, str, str, int, str]) -> dict:
    """Fly one race of one arm."""
    strategy, track, lighting, seed, arm = job
    import cv2

    cv2.setNumThreads(1)  # one race per core
    from race_control.offline import fly_offline

    r = fly_offline(track, strategy, {}, lighting=lighting, seed=seed, realism="real",
                    truth_in_estimate=ARMS[arm])
    return {"arm": arm, "track": track, "lighting": lighting, "seed": seed,
            "gates_passed": r.gates_passed, "gates_total": r.gates_total,
            "lap_time_s": r.lap_time_s, "estimate_error_m": r.estimate_error_m}


def table(rows: list[dict], lightings: list[str]) -> list[dict]:
    """% of gates passed and races finished, per arm and lighting."""
    out = []
    for arm in ARMS:
        for li in lightings:
            races = [r for r in rows if r["arm"] == arm and r["lighting"] == li]
            passed = sum(r["gates_passed"] for r in races)
            total = sum(r["gates_total"] for r in races)
            out.append({"arm": arm, "lighting": li, "races": len(races),
                        "gates": f"{passed}/{total}",
                        "pass_pct": round(100.0 * passed / total, 1) if total else None,
                        "finished": sum(r["lap_time_s"] is not None for r in races)})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_matrix_arguments(p, seeds="1-5", out="out/bench/truth_arms.json")
    a = p.parse_args(argv)
    jobs = [(a.strategy, t, li, s, arm) for arm in ARMS for li in a.lighting for t in a.track
            for s in a.seeds]
    rows = fly_all(fly, jobs, a.jobs)
    result = table(rows, a.lighting)
    print(f"{'arm':44s} {'lighting':10s} {'gates':>8s} {'%':>6s} {'finished':>8s}")
    for row in result:
        print(f"{row['arm']:44s} {row['lighting']:10s} {row['gates']:>8s} "
              f"{row['pass_pct']:6.1f} {row['finished']:8d}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"arms": {k: list(v) for k, v in ARMS.items()},
                               "summary": result, "races": rows}, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
