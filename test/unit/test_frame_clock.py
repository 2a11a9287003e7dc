"""A frame's capture instant from its arrival and its number, and the estimator using it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from race_control.estimator import EstimatorConfig, GatePose, PoseEstimator, rot2, Telemetry
from race_control.strategies import GateObservation
from tello_common.frame_clock import FrameClock

PERIOD = 1.0 / 30.0


def test_the_capture_instant_is_exact_once_the_smallest_latency_has_been_seen():
    """Latencies 0.30, 0.22, 0.15 (the smallest), 0.34, 0.19 s; the clock is told 0.15."""
    clock = FrameClock(PERIOD, 0.15)
    latencies = [0.30, 0.22, 0.15, 0.34, 0.19]
    captured = [clock.capture_s(n, n * PERIOD + lat) for n, lat in enumerate(latencies)]
    # before the smallest arrives, each frame is taken as less late than it is
    assert captured[0] == pytest.approx(0.30 - 0.15)
    assert captured[1] == pytest.approx(PERIOD + 0.22 - 0.15)
    for n in (2, 3, 4):
        assert captured[n] == pytest.approx(n * PERIOD, abs=1e-12)
        assert clock.latency_s(n, n * PERIOD + latencies[n]) == pytest.approx(latencies[n])


def test_a_dropped_frame_does_not_shift_the_clock():
    """Frame 3 never arrives: frame 4's number still says when it was taken."""
    clock = FrameClock(PERIOD, 0.2)
    for n in (0, 1, 2, 4, 5):
        assert clock.capture_s(n, n * PERIOD + 0.2) == pytest.approx(n * PERIOD)


@pytest.mark.parametrize("period, floor", [(0.0, 0.1), (float("nan"), 0.1), (PERIOD, -0.1)])
def test_a_bad_period_or_latency_is_rejected_by_name(period, floor):
    with pytest.raises(ValueError, match="frame_period_s" if floor >= 0 else "min_latency_s"):
        FrameClock(period, floor)


def test_a_non_finite_arrival_is_rejected():
    with pytest.raises(ValueError, match="arrival_s"):
        FrameClock(PERIOD, 0.15).capture_s(0, math.nan)


def test_a_sighting_with_its_capture_instant_is_fused_there_not_latency_s_before_its_stamp():
    """Flying at 1 m/s, one frame 0.40 s late: taken as 0.25 s old it is 15 cm off along."""
    gate = GatePose(np.array([3.0, 0.0, 1.0]), 0.0)

    def error_m(with_capture: bool) -> float:
        cfg = EstimatorConfig(initial_position_sigma_m=1.0, gate_position_noise_m=0.005,
                              gate_position_noise_per_m=0.0, gate_lateral_noise_per_m=0.0,
                              gate_chi2=1e6)
        est = PoseEstimator(cfg)
        est.reset(0.0, [0.3, 0.0, 1.0], 0.0)          # 0.3 m off along the flight
        for k in range(1, 11):                         # 1 s at 1 m/s, telemetry at 10 Hz
            t = 0.1 * k
            est.on_telemetry(Telemetry(t, np.array([1.0, 0.0, 0.0]), 0.0, height_m=1.0))
        truth_then = np.array([0.6, 0.0, 1.0])         # where it was at the capture, t = 0.6
        body = rot2(0.0).T @ (gate.position_m[:2] - truth_then[:2])
        obs = GateObservation(stamp_s=1.0, position_m=np.array([*body, 0.0]), yaw_rad=0.0,
                              capture_s=0.6 if with_capture else None)
        est.on_gate(obs, [gate], prefer=0)
        return float(np.linalg.norm(est.position_m[:2] - [1.0, 0.0]))

    assert error_m(True) < 0.02
    assert error_m(False) > 0.1


def test_the_offline_race_hands_the_estimator_each_sighting_with_its_capture_instant():
    """Under real the latency wanders in 0.15-0.35 s: each clocked sighting is that late."""
    from race_control.offline import fly_offline

    def sightings(clock):
        r = fly_offline("three_gates.yaml", "racing_line", {}, lighting="daylight", seed=1,
                        timeout_s=1.0, realism="real", record_observations=True,
                        frame_clock_min_latency_s=clock)
        return [obs for obs, _, _ in r.observations]

    clocked = sightings(0.15)
    assert len(clocked) > 10
    late = [obs.stamp_s - obs.capture_s for obs in clocked]
    assert min(late) >= 0.15 - 1e-9 and max(late) <= 0.35 + 0.05
    assert max(late) - min(late) > 0.02          # the wander is seen, not one fixed latency
    assert all(obs.capture_s is None for obs in sightings(None))
