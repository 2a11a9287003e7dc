"""Track files: the shipped ones load with the right geometry.

Each bad file gives one clear TrackError naming the file and the key.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tello_common.track import load_track, TrackError

PARAMS = Path(__file__).resolve().parents[2] / "params"

GOOD = {
    "name": "t",
    "gate": {
        "outer_size": 0.5,
        "bar_width": 0.05,
        "marker_size": 0.08,
        "marker_dictionary": "DICT_4X4_50",
        "marker_offset": [0.19, -0.19],
    },
    "start": {"position": [0.0, 0.0, 0.0], "yaw_deg": 0.0},
    "gates": [
        {"marker_id": 0, "position": [2.0, 0.0, 1.0], "yaw_deg": 0.0},
        {"marker_id": 1, "position": [4.0, -0.4, 1.0], "yaw_deg": -20.0},
    ],
}


def _mixed(doc: dict) -> None:
    """Gate 0 with its marker, gate 1 without."""
    marker = {k: doc["gate"].pop(k) for k in ("marker_size", "marker_offset")}
    doc["gates"][0].update(marker)
    doc["gates"][1] = {"marker_dictionary": "none", "position": [4.0, 0.0, 1.0], "yaw_deg": 0}


def write(tmp_path: Path, doc, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return path


def variant(edit) -> dict:
    doc = yaml.safe_load(yaml.safe_dump(GOOD))
    edit(doc)
    return doc


def test_good_track_geometry(tmp_path):
    track = load_track(write(tmp_path, GOOD, "good.yaml"))
    assert track.name == "t" and len(track.gates) == 2
    g = track.gates[1]
    assert g.yaw_rad == pytest.approx(math.radians(-20.0))
    assert g.inner_half == pytest.approx(0.2)
    # at yaw -20 deg the normal points forward-right; right is perpendicular, horizontal
    assert g.normal == pytest.approx([math.cos(g.yaw_rad), math.sin(g.yaw_rad), 0.0])
    assert g.right @ g.normal == pytest.approx(0.0) and g.right[2] == 0.0
    assert np.cross(g.right, g.up) == pytest.approx(-g.normal), (
        "right x up points at the approaching drone"
    )
    assert g.marker_center == pytest.approx(g.position + 0.19 * g.right - 0.19 * g.up)
    p = g.from_gate_frame(0.3, -0.1, 0.05)
    assert g.to_gate_frame(p) == pytest.approx([0.3, -0.1, 0.05])


def test_gate_entry_overrides_the_defaults(tmp_path):
    doc = variant(
        lambda d: d["gates"][1].update(
            marker_size=0.1, marker_dictionary="DICT_ARUCO_ORIGINAL", marker_id=303
        )
    )
    track = load_track(write(tmp_path, doc))
    assert track.gates[0].marker_size == 0.08 and track.gates[1].marker_size == 0.1
    assert track.gates[1].marker_id == 303 and track.dictionaries == {
        "DICT_4X4_50",
        "DICT_ARUCO_ORIGINAL",
    }


def test_shipped_shared_id_track_is_the_papers_marker():
    track = load_track(PARAMS / "tracks" / "shared_id.yaml")
    assert {(g.marker_dictionary, g.marker_id, g.marker_size) for g in track.gates} == {
        ("DICT_ARUCO_ORIGINAL", 303, 0.065)
    }


BAD_CASES = {
    "missing_key": (lambda d: d["gates"][1].pop("position"), "gates[1].position", "missing"),
    "missing_default": (lambda d: d["gate"].pop("bar_width"), "gates[0].bar_width", "missing"),
    "wrong_type_number": (
        lambda d: d["gate"].update(outer_size="big"),
        "gate.outer_size",
        "number",
    ),
    "wrong_type_in_entry": (
        lambda d: d["gates"][1].update(outer_size="big"),
        "gates[1].outer_size",
        "number",
    ),
    "wrong_type_bool": (
        lambda d: d["gates"][0].update(yaw_deg=True),
        "gates[0].yaw_deg",
        "number",
    ),
    "wrong_type_vector": (
        lambda d: d["gates"][0].update(position=[1.0, 2.0]),
        "gates[0].position",
        "3 numbers",
    ),
    "nan": (
        lambda d: d["gates"][0].update(position=[1.0, float("nan"), 1.0]),
        "gates[0].position[1]",
        "finite",
    ),
    "unknown_dictionary": (
        lambda d: d["gate"].update(marker_dictionary="DICT_9X9_1"),
        "gate.marker_dictionary",
        "DICT_9X9_1",
    ),
    "marker_id_out_of_range": (
        lambda d: d["gates"][1].update(marker_id=50),
        "gates[1].marker_id",
        "0-49",
    ),
    "negative_marker_id": (
        lambda d: d["gates"][0].update(marker_id=-1),
        "gates[0].marker_id",
        "non-negative",
    ),
    "bar_too_wide": (lambda d: d["gate"].update(bar_width=0.25), "gate.bar_width", "no opening"),
    "gate_below_floor": (
        lambda d: d["gates"][0].update(position=[2.0, 0.0, 0.2]),
        "gates[0].position",
        "below the floor",
    ),
    "empty_gates": (lambda d: d.update(gates=[]), "gates", "non-empty"),
    "marker_outside_gate": (
        lambda d: d["gate"].update(marker_offset=[0.25, 0.0]),
        "gate.marker_offset",
        "outside",
    ),
    "unknown_gate_key": (
        lambda d: d["gates"][0].update(color="red"),
        "gates[0].color",
        "not a gate key",
    ),
    "colour_unknown_name": (
        lambda d: d["gate"].update(colour="purplish"), "gate.colour", "colour name"
    ),
    "colour_short_hex": (
        lambda d: d["gates"][1].update(colour="#f5a"), "gates[1].colour", "'#rrggbb'"
    ),
    "colour_bad_hex_digit": (
        lambda d: d["gate"].update(colour="#f56e1g"), "gate.colour", "'#rrggbb'"
    ),
    "colour_a_number": (lambda d: d["gate"].update(colour=255), "gate.colour", "got 255"),
    "colour_a_list": (
        lambda d: d["gate"].update(colour=[245, 110, 20]), "gate.colour", "colour name"
    ),
    "colour_grey": (lambda d: d["gate"].update(colour="#808080"), "gate.colour", "too grey"),
    "markerless_with_marker_id": (
        lambda d: d["gate"].update(marker_dictionary="none"),
        "gates[0].marker_id",
        "no meaning on a gate without a marker",
    ),
    "markerless_and_marker_gates": (_mixed, "gates[1].marker_dictionary", "or none does"),
    "unknown_track_key": (lambda d: d.update(gatez=[]), "gatez", "not a track key"),
    "start_position": (
        lambda d: d["start"].update(position="origin"),
        "start.position",
        "3 numbers",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_track_names_file_and_key(tmp_path, case):
    edit, key, why = BAD_CASES[case]
    path = write(tmp_path, variant(edit), f"{case}.yaml")
    with pytest.raises(TrackError) as info:
        load_track(path)
    message = str(info.value)
    assert str(path) in message, message
    assert f"'{key}'" in message, message
    assert why in message, message
    assert "\n" not in message, "one line"


@pytest.mark.parametrize(
    "text, why",
    [("name: [unclosed", "not valid YAML"), ("- just\n- a list\n", "mapping"), ("", "mapping")],
)
def test_unreadable_track_files(tmp_path, text, why):
    path = write(tmp_path, text)
    with pytest.raises(TrackError, match=why) as info:
        load_track(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(TrackError, match="cannot read") as info:
        load_track(tmp_path / "nope.yaml")
    assert "nope.yaml" in str(info.value)


def test_markerless_track_is_flown_in_list_order():
    """The shipped markerless track: no marker, orange frames, ids = the gates' places."""
    track = load_track(PARAMS / "tracks" / "three_gates_markerless.yaml")
    marked = load_track(PARAMS / "tracks" / "three_gates.yaml")
    assert track.markerless and not marked.markerless
    assert [g.marker_id for g in track.gates] == [0, 1, 2]
    assert not any(g.has_marker for g in track.gates)
    assert [g.colour_rgb for g in track.gates] == [(245, 110, 20)] * 3
    for a, b in zip(track.gates, marked.gates):
        assert a.position == pytest.approx(b.position) and a.yaw_rad == b.yaw_rad


def test_colour_by_name_or_hex(tmp_path):
    doc = variant(lambda d: d["gates"][1].update(colour="#1E50DC"))
    track = load_track(write(tmp_path, doc, "c.yaml"))
    assert track.gates[0].colour_rgb == (245, 110, 20), "default: orange"
    assert track.gates[1].colour_rgb == (30, 80, 220)
    assert track.gates[1].colour_bgr == (220, 80, 30)
