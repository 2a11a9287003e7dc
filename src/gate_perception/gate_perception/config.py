"""The detector's configuration from the node's parameter values: one function for every user.

The gate_detector node, the lock-step race loop (race_control.offline, which the sweeps fly)
and the benchmarks build their DetectorConfig here, so a sweep measures the detector the node
runs, parameter file included. No rclpy.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from tello_common.params import check_values, ConfigError
from tello_common.track import parse_colour, TrackError

from .detector import DetectorConfig, GateGeometry
from .frame_cue import FrameCueConfig, FrameGeometry
from .parameters import PARAMETERS
from .track_geometry import cues_from_track, TrackCues

#: parameters of the node that do not shape the detector (the node's own plumbing)
NOT_DETECTOR = ("track", "camera_file", "stats_period_s")


def checked_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """Return every parameter's value (the table's default where `values` has none), checked.

    ConfigError names each bad or unknown key, as the node rejects them.
    """
    return check_values(PARAMETERS, values, allow_unknown=("use_sim_time",))


def config_from_values(v: Mapping[str, Any], cues: TrackCues) -> DetectorConfig:
    """Build the detector's config from checked parameter values and the track's cues.

    `cues`: the track's markers and frames (cues_from_track), or TrackCues(v["dictionary"])
    without a track. ConfigError names what is wrong beyond the table's types and ranges.
    """
    offset = v["marker_offset_m"]
    try:
        colour = parse_colour(v["frame_colour"], Path("parameter"), "frame_colour")
    except TrackError as exc:
        raise ConfigError(str(exc)) from exc
    by_id = cues.geometry_by_id
    cfg = DetectorConfig(
        dictionary=cues.dictionary,
        geometry=GateGeometry(v["marker_size_m"], (offset[0], offset[1])),
        geometry_by_id=by_id,
        only_known_ids=bool(by_id) or not cues.markers,
        markers=cues.markers,
        frame_cue=v["frame_cue"] or not cues.markers,  # a markerless track: the only cue
        frame_cue_near_m=v["frame_cue_near_m"],
        frame_geometry=FrameGeometry(colour_bgr=(colour[2], colour[1], colour[0])),
        frame_geometry_by_id=cues.frames_by_id,
        frame=FrameCueConfig(
            hue_tolerance_deg=v["frame_hue_tolerance_deg"],
            min_saturation=v["frame_min_saturation"],
            min_value=v["frame_min_value"],
        ),
        frame_depth_m=v["frame_depth_m"],
        frame_match_m=v["frame_match_m"],
        frame_keep_frames=v["frame_keep_frames"],
        frame_continue_frames=v["frame_continue_frames"],
        frame_max_speed_mps=v["frame_max_speed_mps"],
        selection=v["selection"],
        expected_id=v["expected_id"],
        lookahead_id=v["lookahead_id"],
        tracking=v["tracking"],
        search_scale=v["search_scale"],
        search_subsample=v["search_subsample"],
        search_min_side_px=v["search_min_side_px"],
        rescan_period=v["rescan_period"],
        roi_margin=v["roi_margin"],
        roi_search_px=v["roi_search_px"],
        thresh_win_min=v["thresh_win"],
        thresh_win_max=v["thresh_win"],
        edge_refine=v["edge_refine"],
        upright_prior=v["upright_prior"],
    )
    cfg.validate()
    return cfg


def config_for_track(track: str | Path, values: Mapping[str, Any] | None = None) -> DetectorConfig:
    """Return the detector the node would run on a track file, with parameter `values`.

    The table's defaults where `values` has none; ConfigError names a bad value or track.
    """
    return config_from_values(checked_values(dict(values or {})), cues_from_track(str(track)))
