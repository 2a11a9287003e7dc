"""Per-id gate geometry from a track file (params/tracks/*.yaml), for the detector."""

from __future__ import annotations

from dataclasses import dataclass, field

from tello_common.paths import resolve_param_path

from .detector import ConfigError, GateGeometry
from .frame_cue import FrameGeometry

#: the dictionary a detector is built with on a track without markers (it searches none)
UNUSED_DICTIONARY = "DICT_4X4_50"


@dataclass(frozen=True)
class TrackCues:
    """What the detector takes from a track: markers (dictionary, per id) and frames per id."""

    dictionary: str
    geometry_by_id: dict[int, GateGeometry] = field(default_factory=dict)
    frames_by_id: dict[int, FrameGeometry] = field(default_factory=dict)
    markers: bool = True  # False: no gate carries a marker (ids are the gates' indices)


def cues_from_track(path: str) -> TrackCues:
    """Return the markers and frames of a track file for the detector.

    ConfigError when the track mixes dictionaries or gives one id two geometries (the detector
    could not tell them apart).
    """
    from tello_common.track import load_track, TrackError

    try:
        track = load_track(resolve_param_path(path, "tracks"))
    except TrackError as exc:
        raise ConfigError(f"track: {exc}") from exc
    frames: dict[int, FrameGeometry] = {}
    for gate in track.gates:
        frame = FrameGeometry(gate.outer_size, gate.bar_width, gate.colour_bgr)
        if frames.setdefault(gate.marker_id, frame) != frame:
            raise ConfigError(
                f"track {path}: gates sharing marker id {gate.marker_id} differ in frame size "
                "or colour"
            )
    if track.markerless:
        return TrackCues(UNUSED_DICTIONARY, {}, frames, markers=False)
    if len(track.dictionaries) != 1:
        raise ConfigError(
            f"track {path}: gates use several dictionaries {sorted(track.dictionaries)}; "
            "one detector searches one dictionary"
        )
    by_id: dict[int, GateGeometry] = {}
    for gate in track.gates:
        geo = GateGeometry(
            marker_size_m=gate.marker_size, marker_offset_m=tuple(gate.marker_offset)
        )
        if by_id.setdefault(gate.marker_id, geo) != geo:
            raise ConfigError(
                f"track {path}: gates sharing marker id {gate.marker_id} differ in marker size "
                "or offset"
            )
    return TrackCues(next(iter(track.dictionaries)), by_id, frames)


def geometry_from_track(path: str) -> tuple[str, dict[int, GateGeometry]]:
    """Return (dictionary, geometry by marker id) of a track file (cues_from_track's markers).

    A track without markers gives no marker geometry.
    """
    cues = cues_from_track(path)
    return cues.dictionary, cues.geometry_by_id
