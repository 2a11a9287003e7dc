"""How good is a gate sighting under real: bearing, range and relative yaw against the truth.

    .venv/bin/python test/benchmarks/bench_sightings.py       # racing_line, seeds 1-5, 3 tracks

Flies each race in the lock-step loop (race_control.offline, one per core) and compares every
gate handed to the strategy with the truth of its frame's capture instant (the sim's pose
then, not at the image stamp: the stamp is capture + latency). Per lighting and range band it
prints the error's mean and std over the sightings, and the std of the per-race means (a
constant error per race, e.g. the calibration mismatch, shows there and not in the std
within a race). This is what the estimator's sighting noise model (EstimatorConfig
gate_*_noise) should describe. Writes out/bench/sightings.json.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import statistics
import sys

from race_matrix import add_matrix_arguments, fly_all

BANDS_M = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 9.0))


def fly(job: tuple[str, str, str, int, str]) -> dict:
    """Fly one race; return its sightings' errors (range m, bearing deg, yaw deg, height m)."""
    strategy, track, lighting, seed, realism = job
    import cv2
    import numpy as np

    cv2.setNumThreads(1)  # one race per core
    from race_control.estimator import rot2, wrap
    from race_control.offline import fly_offline
    from tello_common.paths import resolve_param_path
    from tello_common.track import load_track

    gates = load_track(resolve_param_path(track, "tracks")).gates
    r = fly_offline(track, strategy, {}, lighting=lighting, seed=seed, realism=realism,
                    record_observations=True)
    rows = []
    for obs, position, yaw in r.observations:
        to_body = rot2(yaw).T
        best = None
        for g in gates:   # the gate it is: the one whose true body-frame position is nearest
            d = g.position - position
            body = np.array([*(to_body @ d[:2]), d[2]])
            miss = float(np.linalg.norm(body[:2] - obs.position_m[:2]))
            if best is None or miss < best[0]:
                best = (miss, g, body)
        _, g, body = best
        true_range = float(np.hypot(body[0], body[1]))
        rows.append((
            true_range,
            float(np.hypot(obs.position_m[0], obs.position_m[1])) - true_range,
            math.degrees(wrap(math.atan2(obs.position_m[1], obs.position_m[0])
                              - math.atan2(body[1], body[0]))),
            math.degrees(wrap(obs.yaw_rad - (g.yaw_rad - yaw))),
            float(obs.position_m[2] - body[2]),
        ))
    return {"track": track, "lighting": lighting, "seed": seed, "sightings": rows}


def summary(races: list[dict], lighting: str) -> list[dict]:
    """Per range band: mean, std within races and std of the per-race means."""
    out = []
    for lo, hi in BANDS_M:
        per_race = [[s for s in r["sightings"] if lo <= s[0] < hi]
                    for r in races if r["lighting"] == lighting]
        per_race = [rs for rs in per_race if len(rs) >= 5]
        every = [s for rs in per_race for s in rs]
        if len(per_race) < 2:
            continue
        row = {"lighting": lighting, "range_m": f"{lo:g}-{hi:g}", "sightings": len(every),
               "races": len(per_race)}
        for k, name in ((1, "range_m"), (2, "bearing_deg"), (3, "yaw_deg"), (4, "height_m")):
            means = [statistics.fmean(s[k] for s in rs) for rs in per_race]
            within = [statistics.pstdev(s[k] for s in rs) for rs in per_race]
            row[f"{name}_mean"] = round(statistics.fmean(s[k] for s in every), 4)
            row[f"{name}_std_within"] = round(statistics.median(within), 4)
            row[f"{name}_std_of_race_means"] = round(statistics.stdev(means), 4)
        out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_matrix_arguments(p, seeds="1-5", out="out/bench/sightings.json")
    p.add_argument("--realism", default="real")
    a = p.parse_args(argv)
    jobs = [(a.strategy, t, li, s, a.realism) for li in a.lighting for t in a.track
            for s in a.seeds]
    races = fly_all(fly, jobs, a.jobs)
    table = [row for li in a.lighting for row in summary(races, li)]
    cols = ("range_m", "bearing_deg", "yaw_deg", "height_m")
    print(f"{'lighting':10s} {'range':6s} {'n':>5s}  " + "  ".join(
        f"{c + ' mean/std/races':>28s}" for c in cols))
    for row in table:
        cells = "  ".join(
            f"{row[c + '_mean']:+9.3f} {row[c + '_std_within']:8.3f} "
            f"{row[c + '_std_of_race_means']:8.3f}" for c in cols)
        print(f"{row['lighting']:10s} {row['range_m']:6s} {row['sightings']:5d}  {cells}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": table, "races": [
        {k: v for k, v in r.items() if k != "sightings"} | {"n": len(r["sightings"])}
        for r in races]}, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
