"""params/tello_driver.yaml holds every driver parameter, with the node's defaults."""
from __future__ import annotations

import yaml

from tello_driver.parameters import PARAMETERS


def test_yaml_matches_node_defaults(params_dir):
    doc = yaml.safe_load((params_dir / "tello_driver.yaml").read_text())
    values = doc["/**"]["ros__parameters"]
    assert set(values) == set(PARAMETERS)
    for name, (default, _text) in PARAMETERS.items():
        assert values[name] == default and type(values[name]) is type(default), name
