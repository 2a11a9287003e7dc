"""Tests of the kinematics of the simulated Tello.

Step response, limits, takeoff/land/emergency, auto-land, SDK moves, the optical-flow drift and
the battery.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tello_common.rc_mapping import RcCommand
from tello_sim.dynamics import DynamicsConfig, TelloDynamics

DT = 0.01
NO_DRIFT = DynamicsConfig(drift_hover_mps=0.0, drift_speed_gain=0.0)


def fly(
    dyn: TelloDynamics,
    t: float,
    seconds: float,
    rc: RcCommand | None = None,
    keepalive: bool = True,
) -> float:
    """Step for `seconds`; re-send rc every 0.1 s like a controller does (unless keepalive off)."""
    n = int(round(seconds / DT))
    for i in range(n):
        if rc is not None and keepalive and i % 10 == 0:
            dyn.set_rc(rc, t)
        t += DT
        dyn.step(DT, t)
    return t


def airborne(config: DynamicsConfig = NO_DRIFT, **kw) -> tuple[TelloDynamics, float]:
    dyn = TelloDynamics(config, (0.0, 0.0, 0.0), 0.0, **kw)
    assert dyn.takeoff(0.0)
    t = fly(dyn, 0.0, 3.0)
    assert dyn.status == "flying"
    return dyn, t


def test_takeoff_climbs_to_0_9_m_at_half_a_metre_per_second():
    dyn = TelloDynamics(NO_DRIFT)
    assert dyn.status == "landed"
    assert dyn.takeoff(0.0)
    assert dyn.status == "taking_off" and dyn.busy
    t = fly(dyn, 0.0, 1.0)
    # climbing: first-order up to 0.5 m/s, so after 1 s somewhere between 0.2 and 0.5 m
    assert 0.2 < dyn.state.position[2] < 0.5
    assert dyn.status == "taking_off"
    t = fly(dyn, t, 2.5)
    assert dyn.status == "flying" and not dyn.busy
    assert dyn.state.position[2] == pytest.approx(0.9, abs=1e-6)
    assert not dyn.takeoff(t), "a flying drone refuses a second takeoff"


@pytest.mark.parametrize(
    "axis, rc, index, sign",
    [
        ("forward", RcCommand(0, 50, 0, 0), 0, 1.0),
        ("right", RcCommand(50, 0, 0, 0), 1, -1.0),  # a = +right = -y world at yaw 0
        ("up", RcCommand(0, 0, 50, 0), 2, 1.0),
    ],
)
def test_step_response_reaches_63_percent_at_the_time_constant(axis, rc, index, sign):
    dyn, t = airborne()
    tau = NO_DRIFT.time_constant_xy_s
    t = fly(dyn, t, tau, rc)
    v = dyn.state.velocity_world[index] * sign
    assert v == pytest.approx(0.5 * (1 - math.exp(-1)), abs=0.01), f"{axis}: {v:.3f} m/s at tau"
    t = fly(dyn, t, 5 * tau, rc)
    assert dyn.state.velocity_world[index] * sign == pytest.approx(0.5, abs=0.005)


def test_yaw_rc_is_clockwise_and_follows_its_time_constant():
    dyn, t = airborne()
    t = fly(dyn, t, NO_DRIFT.time_constant_yaw_s, RcCommand(0, 0, 0, 60))
    expected = -60 / 57.3 * (1 - math.exp(-1))
    assert dyn.state.yaw_rate_radps == pytest.approx(expected, abs=0.02)
    t = fly(dyn, t, 1.0, RcCommand(0, 0, 0, 60))
    assert dyn.state.yaw_rad < -0.8


def test_body_commands_are_rotated_to_the_world_by_yaw():
    dyn = TelloDynamics(NO_DRIFT, (0.0, 0.0, 0.0), math.radians(90.0))
    dyn.takeoff(0.0)
    t = fly(dyn, 0.0, 3.0)
    t = fly(dyn, t, 4.0, RcCommand(0, 40, 0, 0))
    v = dyn.state.velocity_world
    assert v[1] == pytest.approx(0.4, abs=0.01) and abs(v[0]) < 0.01, "forward at yaw 90 deg is +y"


def test_speed_limit_caps_the_commanded_speed():
    # rc 100 maps to 2 m/s with rc_per_mps 50; the 1.2 m/s limit must cap it
    from tello_common.rc_mapping import RcMapping

    cfg = DynamicsConfig(
        rc_mapping=RcMapping(rc_per_mps=50.0),
        max_speed_xy_mps=1.2,
        max_speed_z_mps=0.7,
        drift_hover_mps=0.0,
        drift_speed_gain=0.0,
    )
    dyn, t = airborne(cfg)
    t = fly(dyn, t, 5.0, RcCommand(100, 100, 100, 0))
    v = dyn.state.velocity_world
    assert math.hypot(v[0], v[1]) == pytest.approx(1.2, abs=0.01)
    assert v[2] == pytest.approx(0.7, abs=0.01)


def test_acceleration_limit_caps_the_rate_of_change():
    cfg = DynamicsConfig(max_accel_xy_mps2=0.5, drift_hover_mps=0.0, drift_speed_gain=0.0)
    dyn, t = airborne(cfg)
    t = fly(dyn, t, 1.0, RcCommand(0, 100, 0, 0))
    # unlimited it would be at 1 - e^-2 = 86 % of 1 m/s; the limit allows 0.5 m/s after 1 s
    assert dyn.state.velocity_world[0] == pytest.approx(0.5, abs=0.01)


def test_auto_land_after_15_s_without_a_command_and_not_before():
    dyn, t = airborne()
    dyn.set_rc(RcCommand(0, 0, 0, 0), t)
    last = t
    t = fly(dyn, t, 14.9)
    assert dyn.status == "flying", "must not land before 15 s of silence"
    t = fly(dyn, t, 0.2)
    assert dyn.status == "landing"
    assert t - last == pytest.approx(15.1, abs=0.02)
    t = fly(dyn, t, 5.0)
    assert dyn.status == "landed" and dyn.state.position[2] == 0.0


def test_commands_keep_it_flying_past_15_s():
    dyn, t = airborne()
    t = fly(dyn, t, 30.0, RcCommand(0, 0, 0, 0))  # rc 0 0 0 0 resent every 0.1 s
    assert dyn.status == "flying"


def test_land_descends_to_the_floor():
    dyn, t = airborne()
    assert dyn.land(t)
    assert dyn.status == "landing"
    t = fly(dyn, t, 1.0)
    assert 0.0 < dyn.state.position[2] < 0.9
    t = fly(dyn, t, 3.0)
    assert dyn.status == "landed" and dyn.state.position[2] == 0.0
    assert not dyn.land(t), "a landed drone refuses land"


def test_emergency_in_the_air_falls_to_the_floor():
    dyn, t = airborne()
    dyn.emergency(t)
    assert dyn.status == "emergency"
    t = fly(dyn, t, 0.2)
    # free fall: 0.5 g t^2 = 0.196 m after 0.2 s
    assert dyn.state.position[2] == pytest.approx(0.9 - 0.5 * 9.81 * 0.2**2, abs=0.01)
    t = fly(dyn, t, 1.0)
    assert dyn.state.position[2] == 0.0 and dyn.status == "emergency"
    assert np.all(dyn.state.velocity_world == 0.0)
    # rc does nothing with the motors off; takeoff restarts it as on the real drone
    t = fly(dyn, t, 1.0, RcCommand(0, 50, 50, 0))
    assert dyn.state.position[2] == 0.0
    assert dyn.takeoff(t)


def test_flying_into_the_floor_is_a_crash():
    dyn, t = airborne()
    t = fly(dyn, t, 4.0, RcCommand(0, 0, -100, 0))
    assert dyn.status == "crashed" and dyn.state.position[2] == 0.0


def test_move_body_flies_the_distance_and_rotate_turns():
    dyn, t = airborne()
    assert dyn.move_body(1.0, 0.5, 0.2, 0.5, t)
    assert dyn.busy
    assert not dyn.move_body(1.0, 0.0, 0.0, 0.5, t), "one move at a time"
    start = t
    for _ in range(2000):
        t = fly(dyn, t, 0.1)
        if not dyn.busy:
            break
    p = dyn.state.position
    assert p == pytest.approx([1.0, 0.5, 1.1], abs=0.03)
    assert 2.0 < t - start < 6.0, "1.1 m at 0.5 m/s with a smooth stop"
    assert dyn.rotate(math.radians(-90.0), t)  # cw 90
    while dyn.busy:
        t = fly(dyn, t, 0.1)
    assert math.degrees(dyn.state.yaw_rad) == pytest.approx(-90.0, abs=1.5)
    assert dyn.move_body(0.5, 0.0, 0.0, 0.5, t)  # forward now is -y
    while dyn.busy:
        t = fly(dyn, t, 0.1)
    assert dyn.state.position[:2] == pytest.approx([1.0, 0.0], abs=0.04)


def test_moves_refused_on_the_floor_and_for_bad_values():
    dyn = TelloDynamics(NO_DRIFT)
    assert not dyn.move_body(1.0, 0.0, 0.0, 0.5, 0.0)
    dyn, t = airborne()
    assert not dyn.move_body(float("nan"), 0.0, 0.0, 0.5, t)
    assert not dyn.move_body(1.0, 0.0, 0.0, 0.0, t)
    assert not dyn.rotate(float("inf"), t)


def _drift_after(
    speed_rc: int, lighting: str, seed: int, seconds: float = 4.0, dt: float = 0.02
) -> float:
    """Lateral error (m) after flying straight: where the drone is minus where it believes."""
    dyn = TelloDynamics(DynamicsConfig(), (0.0, 0.0, 0.0), 0.0, lighting=lighting, seed=seed)
    dyn.takeoff(0.0)
    t = 0.0
    while dyn.status == "taking_off":
        t += dt
        dyn.step(dt, t)
    y0 = dyn.state.position[1]
    dyn.set_rc(RcCommand(0, speed_rc, 0, 0), t)
    for _ in range(int(seconds / dt)):
        t += dt
        dyn.step(dt, t)
    return abs(dyn.state.position[1] - y0)


def _mean_drift(speed_rc: int, lighting: str, n: int = 24) -> float:
    return float(np.mean([_drift_after(speed_rc, lighting, seed) for seed in range(n)]))


def test_drift_grows_with_speed_and_in_artificial_light():
    slow = _mean_drift(10, "daylight")
    fast = _mean_drift(80, "daylight")
    dark = _mean_drift(80, "artificial")
    assert fast > 1.8 * slow, (slow, fast)
    # the same draws, the dim light's factor (1.25: calibrated against the paper's Table III)
    factor = DynamicsConfig().drift_artificial_factor
    assert factor > 1.2
    assert dark / fast == pytest.approx(factor, rel=0.05), (fast, dark)
    # the size matters to a racer: a few cm over 4 s at 0.8 m/s in daylight, more under lamps
    assert 0.02 < fast < 0.2 and dark < 0.5, (fast, dark)


def test_drift_is_seeded_and_reproducible():
    assert _drift_after(50, "artificial", 7) == _drift_after(50, "artificial", 7)
    assert _drift_after(50, "artificial", 7) != _drift_after(50, "artificial", 8)


def test_drift_off_means_the_drone_flies_exactly_what_it_is_told():
    dyn, t = airborne()
    fly(dyn, t, 4.0, RcCommand(0, 50, 0, 0))
    assert abs(dyn.state.position[1]) < 1e-9


def test_battery_drains_with_flight_time():
    dyn, t = airborne()
    b0 = dyn.state.battery_pct
    fly(dyn, t, 60.0, RcCommand(0, 0, 0, 0))
    s = dyn.state
    assert s.flight_time_s == pytest.approx(63.0, abs=0.05)
    assert b0 - s.battery_pct == pytest.approx(7.5, abs=0.1)


@pytest.mark.parametrize(
    "field, value",
    [
        ("time_constant_xy_s", 0.0),
        ("max_speed_xy_mps", -1.0),
        ("drift_speed_gain", float("nan")),
        ("battery_start_pct", 150.0),
    ],
)
def test_bad_dynamics_config_is_rejected_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        DynamicsConfig(**{field: value})


def test_stop_cancels_a_move_and_hovers():
    dyn, t = airborne()
    assert dyn.move_body(2.0, 0.0, 0.0, 0.5, t)
    t = fly(dyn, t, 1.5)
    dyn.stop(t)
    assert not dyn.busy
    x = dyn.state.position[0]
    t = fly(dyn, t, 3.0)
    # it coasts to a halt within a time constant or so, far short of the 2 m
    assert dyn.state.position[0] - x < 0.3 and dyn.state.position[0] < 1.2
    assert abs(dyn.state.velocity_world[0]) < 0.01
