"""One DetectorConfig for the node, the lock-step loop and the sweeps, from parameter values."""
from __future__ import annotations

import shutil

import pytest

from gate_perception.config import checked_values, config_from_values
from gate_perception.detector import ConfigError, DetectorConfig
from gate_perception.track_geometry import cues_from_track, TrackCues
from race_control.offline import fly_offline
from race_control.strategies import parameters_from_yaml


def test_the_parameter_file_gives_the_detector_config_defaults(params_dir):
    """params/gate_detector.yaml flies DetectorConfig's defaults (the published numbers)."""
    cues = cues_from_track(str(params_dir / "tracks" / "three_gates.yaml"))
    values = checked_values(parameters_from_yaml(params_dir / "gate_detector.yaml"))
    built = config_from_values(values, cues)
    assert built == DetectorConfig(dictionary=cues.dictionary, geometry_by_id=cues.geometry_by_id,
                                   only_known_ids=True, frame_geometry_by_id=cues.frames_by_id)
    markerless = cues_from_track(str(params_dir / "tracks" / "three_gates_markerless.yaml"))
    assert config_from_values(values, markerless).frame_cue      # the only cue there


def test_bad_values_are_rejected_with_the_parameter_named():
    with pytest.raises(ConfigError, match="thresh_win"):
        checked_values({"thresh_win": 0})
    with pytest.raises(ConfigError, match="no_such"):
        checked_values({"no_such": 1})
    with pytest.raises(ConfigError, match="frame_colour"):
        config_from_values(checked_values({"frame_colour": "grey"}), TrackCues("DICT_4X4_50"))


def test_the_lock_step_loop_reads_the_detector_parameter_file(params_dir, tmp_path,
                                                              monkeypatch):
    """A user's edit of params/gate_detector.yaml reaches the sweeps (a bad one is refused)."""
    mine = tmp_path / "params"
    shutil.copytree(params_dir, mine)
    path = mine / "gate_detector.yaml"
    path.write_text(path.read_text().replace("thresh_win: 5", "thresh_win: 0"))
    monkeypatch.setenv("TELLO_RACING_PARAMS", str(mine))
    with pytest.raises(ConfigError, match="thresh_win"):
        fly_offline("three_gates.yaml", "drone_frame", timeout_s=0.5, render=False)
