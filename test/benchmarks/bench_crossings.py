"""Where racing_line's spread of gate crossings comes from: the tracking's part and the estimate's.

    .venv/bin/python test/benchmarks/bench_crossings.py           # seeds 1-5, 3 tracks, 2 lights
    .venv/bin/python test/benchmarks/bench_crossings.py --set racing_line.sigma_k=1.5
    .venv/bin/python test/benchmarks/bench_crossings.py --realism-set calibration_mismatch=0
    .venv/bin/python test/benchmarks/bench_crossings.py --frame-clock 0.15

Flies each race in the lock-step loop (race_control.offline, one per core; the parameter
files plus any `--set`; the realistic sim plus any `--realism-set`: what the spread would be
with that part of reality removed; with `--frame-clock`, every sighting carries the capture
instant a frame clock gives, race_control.offline's `frame_clock_min_latency_s`) and, at
every gate crossing or bar hit, splits where the
drone was across the gate (estimate_error.crossing_split, right of the centre; rms over the
crossings, per lighting, cm):
- `true`: where it was (the referee's);
- `tracking`: where the estimate put it, what the controller knew and did not correct;
- `estimate`: the difference, the estimate's error; also that error 1.0, 0.5 and 0.25 s
  before the crossing (how it builds up), and the filter's flow bias error then (m/s);
- `blind_s`: the median time from the last accepted sighting of that gate to its crossing.
Writes out/bench/crossings.json.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import statistics
import sys

from race_matrix import add_matrix_arguments, fly_all

BEFORE_S = (1.0, 0.5, 0.25)


def fly(job: tuple[str, str, str, int, dict, dict, float | None]) -> dict:
    """Fly one race; return every crossing's split and what led up to it."""
    strategy, track, lighting, seed, overrides, realism_set, frame_clock = job
    import cv2

    cv2.setNumThreads(1)  # one race per core
    from race_control.estimate_error import across_gate_m, crossing_split, truth_at
    from race_control.offline import fly_offline

    r = fly_offline(track, strategy, overrides, lighting=lighting, seed=seed, realism="real",
                    realism_set=realism_set, frame_clock_min_latency_s=frame_clock)
    crossings = []
    for c in crossing_split(r.events, r.estimate, r.trajectory, r.gate_poses):
        if c["error_m"] is None:    # the estimate or the truth does not tell there
            continue
        yaw = r.gate_poses[c["gate"]][1]
        earlier = []
        for back in BEFORE_S:       # the estimate's error across the gate, back then
            p, q = truth_at(r.trajectory, c["t"] - back), truth_at(r.estimate, c["t"] - back)
            earlier.append(None if p is None or q is None else round(
                across_gate_m(p[0] - q[0], p[1] - q[1], yaw), 4))
        bias = min(r.flow_bias, key=lambda b: abs(b[0] - c["t"]), default=None)
        seen = [t for t, ok, k in r.sightings if ok and k == c["gate"] and t <= c["t"]]
        crossings.append({**c, "error_before_m": earlier,
                          "bias_error_mps": None if bias is None else round(
                              across_gate_m(bias[3] - bias[1], bias[4] - bias[2], yaw), 4),
                          "blind_s": round(c["t"] - seen[-1], 3) if seen else None})
    return {"strategy": strategy, "track": track, "lighting": lighting, "seed": seed,
            "gates_passed": r.gates_passed, "gates_total": r.gates_total,
            "crossings": crossings}


def summary(races: list[dict], lighting: str) -> dict:
    """Return the split over one lighting's crossings."""
    from race_control.sweep import rms_cm

    cs = [c for r in races if r["lighting"] == lighting for c in r["crossings"]]
    races_l = [r for r in races if r["lighting"] == lighting]
    blind = [c["blind_s"] for c in cs if c["blind_s"] is not None]
    bias = [c["bias_error_mps"] for c in cs if c["bias_error_mps"] is not None]
    return {
        "lighting": lighting, "races": len(races_l), "crossings": len(cs),
        "gates_pct": round(100 * sum(r["gates_passed"] for r in races_l)
                           / max(1, sum(r["gates_total"] for r in races_l)), 1),
        "true_cm": rms_cm([c["true_m"][0] for c in cs]),
        "tracking_cm": rms_cm([c["estimated_m"][0] for c in cs]),
        "estimate_cm": rms_cm([c["error_m"][0] for c in cs]),
        "estimate_before_cm": {str(b): rms_cm([c["error_before_m"][i] for c in cs])
                               for i, b in enumerate(BEFORE_S)},
        "bias_error_mps": round(math.sqrt(sum(b * b for b in bias) / len(bias)), 4)
        if bias else None,
        "blind_median_s": round(statistics.median(blind), 2) if blind else None,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_matrix_arguments(p, seeds="1-5", out="out/bench/crossings.json")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V",
                   help="a controller parameter for every race (repeatable)")
    p.add_argument("--realism-set", action="append", default=[], metavar="KEY=V",
                   help="a realistic-sim parameter for every race (repeatable)")
    p.add_argument("--frame-clock", type=float, default=None, metavar="MIN_LATENCY_S",
                   help="each sighting carries its capture instant by a frame clock "
                   "(tello_common.frame_clock) with this smallest latency")
    a = p.parse_args(argv)
    from race_control.cli import _kv

    overrides = dict(_kv(s) for s in a.set)
    realism_set = dict(_kv(s) for s in a.realism_set)
    jobs = [(a.strategy, t, li, s, overrides, realism_set, a.frame_clock) for li in a.lighting
            for t in a.track for s in a.seeds]
    races = fly_all(fly, jobs, a.jobs)
    table = [summary(races, li) for li in a.lighting]
    print(f"{'lighting':10s} {'races':>5s} {'gates %':>7s} {'cross':>5s} {'true':>6s} "
          f"{'track':>6s} {'est':>6s}  est at -1.0/-0.5/-0.25 s  bias err  blind s  (cm, m/s)")
    for t in table:
        before = "/".join(f"{v:.1f}" if v is not None else "-"
                          for v in t["estimate_before_cm"].values())
        print(f"{t['lighting']:10s} {t['races']:5d} {t['gates_pct']:7.1f} {t['crossings']:5d} "
              f"{t['true_cm']:6.2f} {t['tracking_cm']:6.2f} {t['estimate_cm']:6.2f}  "
              f"{before:>24s}  {t['bias_error_mps']:8.3f}  {t['blind_median_s']:7.2f}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"overrides": overrides, "realism_set": realism_set,
                               "frame_clock_min_latency_s": a.frame_clock,
                               "summary": table, "races": races},
                              indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
