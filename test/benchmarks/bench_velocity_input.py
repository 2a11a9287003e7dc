"""What racing_line's filter dead-reckons on between sightings, against the truth.

    .venv/bin/python test/benchmarks/bench_velocity_input.py     # seeds 1-3, 3 tracks, 2 lights

Flies each race in the lock-step loop (race_control.offline, one per core, the defaults) and,
at every prediction step of the pose estimator after the first 3 s, compares in body axes
(forward, left; rms over the steps, m/s):
- `bias`: the Tello's true flow bias (its velocity estimate minus the truth);
- `held`: the last state message minus that true bias, minus the true velocity: what is wrong
  with the message itself (10 Hz, whole dm/s, held while the drone accelerates);
- `carried`: the same, the message carried on to the step through the rc response to the
  commands sent (estimator.carry_velocity_on, what `extrapolate_telemetry` flies);
- `used`: the same, for the velocity the filter dead-reckons on at the step (the held
  message by default; carried on with `extrapolate_telemetry`; the filtered one with
  `track_telemetry_velocity`, race_control.tello_velocity);
- `bias_error`: the filter's flow bias minus the true one.
`--set racing_line.KEY=V` flies racing_line with that parameter (several: repeat it).
Writes out/bench/velocity_input.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from race_matrix import add_matrix_arguments, fly_all

AFTER_S = 3.0   # the take-off and the climb: no flow bias to speak of yet


NAMES = ("bias", "held", "carried", "used", "bias_error")


def fly(job: tuple[str, str, str, int, dict]) -> dict:
    """Fly one race; return the rms of each velocity error, per axis."""
    strategy, track, lighting, seed, params = job
    import cv2
    import numpy as np

    cv2.setNumThreads(1)  # one race per core
    import race_control.estimator as estimator
    from race_control.offline import fly_offline

    steps = []
    predict = estimator.PoseEstimator.predict

    def sampled(self, now_s: float) -> None:   # the filter's inputs at each step, then the step
        tel = self._telemetry
        if tel is not None and self.t is not None and now_s > self.t:
            held = tel.velocity_body_mps[:2].astype(float)
            carried = estimator.carry_velocity_on(
                held, tel.stamp_s, now_s, self.commands_since(tel.stamp_s - self.dead_time_s),
                max(self.rc_gain, 0.3), self.dead_time_s, self.response_time_s)
            used = self._tello_velocity_body(now_s)
            steps.append((now_s, held, carried, used,
                          self.x[estimator.BF:estimator.BL + 1].copy()))
        predict(self, now_s)

    estimator.PoseEstimator.predict = sampled
    try:
        r = fly_offline(track, strategy, params, lighting=lighting, seed=seed, realism="real")
    finally:
        estimator.PoseEstimator.predict = predict
    truth, bias, heading = (np.array(a) for a in (r.trajectory, r.flow_bias, r.heading))

    def at(a: np.ndarray, t: float) -> np.ndarray:
        return a[min(int(np.searchsorted(a[:, 0], t)), len(a) - 1)]

    rows = []
    for now, held, carried, used, bias_est in steps:
        if now < AFTER_S:
            continue
        a, b = at(truth, now - 0.034), at(truth, now + 0.034)
        if b[0] <= a[0]:
            continue
        yaw = float(at(heading, now)[1])
        to_body = estimator.rot2(yaw).T
        v_true = to_body @ ((b[1:3] - a[1:3]) / (b[0] - a[0]))
        b_true = to_body @ at(bias, now)[1:3]
        rows.append((b_true, held - b_true - v_true, carried - b_true - v_true,
                     used - b_true - v_true, bias_est - b_true))
    out = {"track": track, "lighting": lighting, "seed": seed, "steps": len(rows),
           "gates": f"{r.gates_passed}/{r.gates_total}"}
    for k, name in enumerate(NAMES):
        values = np.array([row[k] for row in rows]) if rows else np.zeros((1, 2))
        out[name] = [round(float(x), 4) for x in np.sqrt(np.mean(values ** 2, axis=0))]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_matrix_arguments(p, seeds="1-3", out="out/bench/velocity_input.json")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V",
                   help="a controller parameter, e.g. racing_line.track_telemetry_velocity=true")
    a = p.parse_args(argv)
    from race_control.cli import _kv

    params = dict(_kv(item) for item in a.set)
    jobs = [(a.strategy, t, li, s, params) for li in a.lighting for t in a.track
            for s in a.seeds]
    races = fly_all(fly, jobs, a.jobs)
    names = NAMES
    print(f"{'track':18s} {'lighting':10s} {'seed':>4s} {'gates':>5s}  "
          + "  ".join(f"{n + ' fwd/left':>20s}" for n in names))
    for r in races:
        print(f"{r['track']:18s} {r['lighting']:10s} {r['seed']:4d} {r['gates']:>5s}  "
              + "  ".join(f"{r[n][0]:9.3f} {r[n][1]:9.3f}" for n in names))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"params": params, "races": races}, indent=1) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
