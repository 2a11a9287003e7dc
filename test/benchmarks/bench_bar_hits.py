"""Why racing_line hits bars under real: race_control.explain over a matrix of seeded races.

    .venv/bin/python test/benchmarks/bench_bar_hits.py            # seeds 1-10, 3 tracks, 2 lights

Flies each race in the lock-step loop (race_control.offline, one per core), explains every bar
hit (the estimate's error across the gate, the time since the last accepted sighting and which
gate it was of, the flow bias true and learned) and prints, per lighting, how the hits break
down. Writes every hit to out/bench/bar_hits.json.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
import json
from pathlib import Path
import statistics
import sys

from race_matrix import add_matrix_arguments, fly_all


def fly(job: tuple[str, str, str, int]) -> dict:
    """Fly one race and explain its bar hits."""
    strategy, track, lighting, seed = job
    import cv2

    cv2.setNumThreads(1)  # one race per core
    from race_control.explain import explain_collisions
    from race_control.offline import fly_offline
    from tello_common.paths import resolve_param_path
    from tello_common.track import load_track

    r = fly_offline(track, strategy, {}, lighting=lighting, seed=seed, realism="real")
    hits = explain_collisions(r, load_track(resolve_param_path(track, "tracks")))
    return {"strategy": strategy, "track": track, "lighting": lighting, "seed": seed,
            "gates_passed": r.gates_passed, "gates_total": r.gates_total,
            "hits": [asdict(h) for h in hits]}


def summary(rows: list[dict], lighting: str) -> dict:
    """Break the hits of one lighting down by what the estimate knew."""
    races = [r for r in rows if r["lighting"] == lighting]
    hits = [h for r in races for h in r["hits"]]
    out = {"lighting": lighting, "races": len(races),
           "gates_passed": sum(r["gates_passed"] for r in races),
           "gates_total": sum(r["gates_total"] for r in races), "hits": len(hits)}
    if not hits:
        return out
    errors = [abs(h["error_right_m"]) for h in hits if h["error_right_m"] == h["error_right_m"]]
    out.update(
        seen_within_0_1_s=sum(h["blind_s"] < 0.1 for h in hits),
        last_seen_the_next_gate=sum(h["last_seen_gate"] == h["gate"] + 1 for h in hits),
        last_seen_the_hit_gate=sum(h["last_seen_gate"] == h["gate"] for h in hits),
        error_across_median_m=round(statistics.median(errors), 3) if errors else None,
        error_across_over_0_08_m=sum(e > 0.08 for e in errors),
        error_toward_the_centre=sum(h["error_right_m"] * h["offset_right_m"] < 0 for h in hits),
        bias_across_median_mps=round(statistics.median(
            abs(h["flow_bias_right_mps"]) for h in hits), 3),
        learned_bias_off_median_mps=round(statistics.median(
            abs(h["learned_bias_right_mps"] - h["flow_bias_right_mps"]) for h in hits), 3),
    )
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_matrix_arguments(p, seeds="1-10", out="out/bench/bar_hits.json")
    a = p.parse_args(argv)
    jobs = [(a.strategy, t, li, s) for li in a.lighting for t in a.track for s in a.seeds]
    rows = fly_all(fly, jobs, a.jobs)
    table = [summary(rows, li) for li in a.lighting]
    for row in table:
        print(json.dumps(row))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": table, "races": rows}, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
