"""Why a race hit a bar: race_control.explain on a scripted flight and on a real offline race."""

from __future__ import annotations

import math

import numpy as np
import pytest

from race_control.explain import explain_collisions, format_collisions
from race_control.offline import OfflineResult
from tello_common.paths import params_dir
from tello_common.track import load_track


def test_the_error_is_split_along_and_across_the_gate_it_hit():
    """An estimate 0.12 m left of the truth and 0.05 m short, in the hit gate's own frame."""
    track = load_track(params_dir() / "tracks" / "three_gates.yaml")
    gate = track.gates[0]
    normal = np.array([math.cos(gate.yaw_rad), math.sin(gate.yaw_rad)])
    right = np.array([math.sin(gate.yaw_rad), -math.cos(gate.yaw_rad)])
    times = [k / 30 for k in range(0, 91)]
    speed = 0.6
    truth = [(t, *(gate.position[:2] + normal * speed * (t - 3.0)), 1.0) for t in times]
    off = -0.12 * right - 0.05 * normal
    est = [(t, x + off[0], y + off[1], z) for t, x, y, z in truth]
    bias = [(t, *(0.1 * right), *(-0.02 * right)) for t in times]
    result = OfflineResult(
        events=[{"t": 3.0, "type": "collision", "gate": 0, "bars": ["right"],
                 "offset_m": [0.13, 0.0]}],
        trajectory=truth, estimate=est, gates_total=3,
        sightings=[(2.0, True, 0), (2.5, True, 1), (2.9, False, 1)],
        flow_bias=bias,
    )
    (r,) = explain_collisions(result, track)
    assert r.gate == 0 and r.bars == ("right",) and r.offset_right_m == 0.13
    assert r.error_right_m == pytest.approx(-0.12, abs=1e-9)
    assert r.error_along_m == pytest.approx(-0.05, abs=1e-9)
    assert r.blind_s == pytest.approx(0.5)  # the rejected sighting at 2.9 s does not count
    assert r.last_seen_gate == 1
    assert r.speed_mps == pytest.approx(speed, rel=1e-6)
    assert r.flow_bias_right_mps == pytest.approx(0.1)
    assert r.learned_bias_right_mps == pytest.approx(-0.02)
    assert "-0.120" in format_collisions([r])


def test_a_race_without_an_estimate_or_a_sighting_still_gets_its_line():
    track = load_track(params_dir() / "tracks" / "three_gates.yaml")
    result = OfflineResult(
        events=[{"t": 1.0, "type": "collision", "gate": 1, "bars": ["left"],
                 "offset_m": [-0.2, 0.0]}],
        trajectory=[(0.9, 0.0, 0.0, 1.0), (1.0, 0.05, 0.0, 1.0)],
    )
    (r,) = explain_collisions(result, track)
    assert math.isnan(r.error_right_m) and math.isinf(r.blind_s) and r.last_seen_gate == -1
    assert math.isnan(r.flow_bias_right_mps)
    assert "inf" in format_collisions([r])


def test_offline_explain_prints_a_line_per_bar_hit(capsys):
    """`race_control.offline --explain`: the JSON result, then the collisions it counted."""
    import json

    from race_control.offline import main

    argv = ["--strategy", "racing_line", "--lighting", "artificial", "--seed", "4",
            "--timeout", "12", "--explain"]
    assert main(argv) == 0
    out = capsys.readouterr().out.strip().splitlines()
    result = json.loads(out[0])
    table = out[1:]
    if result["collisions"] == 0:
        assert table == ["no collision"]
    else:
        assert table[0].startswith("t s") and "est err right m" in table[0]
        assert len(table) == 1 + result["collisions"]


def test_a_misspelt_controller_parameter_is_an_error_not_the_default(capsys):
    """`--param relocate_after=0` (no `racing_line.`) once flew the defaults without a word."""
    from race_control.offline import fly_offline, main

    with pytest.raises(ValueError, match="did you mean racing_line.relocate_after"):
        fly_offline("three_gates.yaml", "racing_line", {"relocate_after": 0}, render=False)
    assert main(["--track", "three_gates.yaml", "--strategy", "racing_line",
                 "--param", "relocate_after=0"]) == 2
    assert "has no parameter 'relocate_after'" in capsys.readouterr().err
