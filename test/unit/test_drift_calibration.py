"""The realistic preset's dim-light drift against what the paper measured (no rclpy).

The paper's first strategy (our drone_frame) passed 24 of 24 gates in artificial light (Table
III: 8 flights of 3 gates), its last stretch flown blind at rc 30 (0.3 m/s) on a timer. Whatever
else a real Tello does, its flow bias alone must leave that result a fair chance: here >= 5 %,
with every assumption chosen in the preset's favour (the shortest blind stretch, no error at its
start, every other effect off). The first preset, 2.5x the daylight drift in dim light, gave it
less than 1 %.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from tello_common.paths import params_dir
from tello_common.track import load_track
from tello_sim.drift import FlowDrift
from tello_sim.reality import REAL, RealismConfig, with_overrides
from tello_sim.referee import Referee

TRACK = load_track(params_dir() / "tracks" / "three_gates.yaml")
FLY_THROUGH_MPS = 0.3  # the paper's phase 5: rc 0 30 0 0 at ~1 cm/s per stick unit
# the shortest reading of the blind stretch: the marker, 0.19 m beside the gate's centre, leaves
# the 960x720 view (half-width ~27 deg) ~0.36 m before the gate: 1.2 s at 0.3 m/s
BLIND_S = 1.2
PAPER_GATES = 24


def lateral_margin_m() -> float:
    """How far off the centre line the guard may be and still clear the bars."""
    return TRACK.gates[0].inner_half - Referee(TRACK).guard_radius_m


def blind_offset_sd_m(sigma_mps: float, correlation_s: float, blind_s: float) -> float:
    """Std of the offset a stationary OU velocity bias integrates to over blind_s."""
    ratio = blind_s / correlation_s
    return sigma_mps * correlation_s * math.sqrt(2.0 * (ratio - 1.0 + math.exp(-ratio)))


def chance_of_the_papers_result(config: RealismConfig, lighting: str) -> float:
    """P(every one of the paper's 24 gates passed | only the flow bias acts)."""
    drift = FlowDrift(config, lighting, (), seed=0)
    sigma = drift.sigma_xy_mps(FLY_THROUGH_MPS, 0.0)
    sd = blind_offset_sd_m(sigma, config.drift_correlation_s, BLIND_S)
    per_gate = 2.0 * NormalDist().cdf(lateral_margin_m() / sd) - 1.0
    if lighting == "artificial" and config.failure_rate_per_min > 0:
        # a flow failure (failure_factor x the std) that overlaps the blind stretch: a miss
        mean_failure_s = sum(config.failure_duration_s) / 2.0
        overlap = config.failure_rate_per_min / 60.0 * (mean_failure_s + BLIND_S)
        per_gate *= 1.0 - min(overlap, 1.0)
    return per_gate**PAPER_GATES


def test_the_offset_formula_is_what_the_sims_drift_integrates_to():
    # the formula above against FlowDrift itself, so the calibration checks the sim's process
    config = REAL
    dt, runs = 0.02, 600
    offsets = []
    for seed in range(runs):
        drift = FlowDrift(config, "artificial", (), seed=seed)
        drift.bias_body_xy = np.array([0.0, 0.0])
        for _ in range(int(8.0 / dt)):  # reach the stationary spread first
            drift.step(dt, FLY_THROUGH_MPS, 0.0, 0.0)
        lateral = 0.0
        for _ in range(int(BLIND_S / dt)):
            drift.step(dt, FLY_THROUGH_MPS, 0.0, 0.0)
            lateral -= drift.bias_body_xy[1] * dt
        offsets.append(lateral)
    sigma = FlowDrift(config, "artificial", (), 0).sigma_xy_mps(FLY_THROUGH_MPS, 0.0)
    expected = blind_offset_sd_m(sigma, config.drift_correlation_s, BLIND_S)
    assert abs(np.std(offsets) / expected - 1.0) < 0.12


def test_the_dim_light_drift_leaves_the_papers_24_of_24_a_fair_chance():
    assert chance_of_the_papers_result(REAL, "artificial") >= 0.05
    assert chance_of_the_papers_result(REAL, "daylight") >= 0.05
    # the first preset's 2.5x did not: the test can fail
    harsh = with_overrides(REAL, {"drift_artificial_factor": 2.5})
    assert chance_of_the_papers_result(harsh, "artificial") < 0.01


def test_dim_light_still_drifts_more_than_daylight():
    # the paper's second strategy lost 21 points in artificial light (100 -> 79 %): the flow
    # degrades in dim light, and the preset keeps that
    art = FlowDrift(REAL, "artificial", (), 0).sigma_xy_mps(FLY_THROUGH_MPS, 0.0)
    day = FlowDrift(REAL, "daylight", (), 0).sigma_xy_mps(FLY_THROUGH_MPS, 0.0)
    assert art >= 1.2 * day
    assert REAL.failure_rate_per_min > 0
