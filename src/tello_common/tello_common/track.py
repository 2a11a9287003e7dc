"""Race tracks: `params/tracks/*.yaml` (schema in docs/track_format.md) loaded and validated.

Geometry of a gate (world frame: x forward from the start, y left, z up):
- `position` is the centre of the square opening; `yaw_rad` the direction of flight through it,
  so `normal` = (cos yaw, sin yaw, 0) points from the approach side to the exit side.
- `right` and `up` span the gate plane as an approaching drone sees it:
  right = (sin yaw, -cos yaw, 0), up = (0, 0, 1).
- the marker is on the approach face; its centre is position + offset_x * right + offset_y * up.
- a track whose gates carry no marker (`marker_dictionary: none`) is flown in list order: each
  gate's id is then its index, and only the frame (its `colour`) can be seen.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

GATE_KEYS = (
    "outer_size", "bar_width", "marker_size", "marker_dictionary", "marker_offset", "colour"
)
GATE_ENTRY_KEYS = GATE_KEYS + ("marker_id", "position", "yaw_deg")
#: `marker_dictionary` of gates without a marker (the frame is the only cue)
NO_MARKER = "none"
#: the keys only a gate with a marker needs
MARKER_KEYS = ("marker_id", "marker_size", "marker_offset")
#: gate colours by name, RGB 0-255; any other colour as "#rrggbb"
COLOUR_NAMES: dict[str, tuple[int, int, int]] = {
    "orange": (245, 110, 20),
    "red": (220, 30, 30),
    "green": (30, 180, 60),
    "blue": (30, 80, 220),
    "yellow": (240, 210, 30),
    "magenta": (220, 40, 200),
    "cyan": (30, 200, 220),
}
DEFAULT_COLOUR = "orange"
#: a gate colour must stand out from the grey room: max - min channel, out of 255
MIN_COLOUR_CHROMA = 80


class TrackError(ValueError):
    """A track file that cannot be flown; the message names the file and the key."""


@dataclass(frozen=True)
class Gate:
    index: int
    marker_id: int
    position: np.ndarray  # (3,) gate centre, world, m
    yaw_rad: float  # direction of flight through the gate
    outer_size: float  # m, square frame, outside edge to outside edge
    bar_width: float  # m
    marker_size: float  # m, black border to black border
    marker_dictionary: str  # cv2.aruco name, e.g. DICT_4X4_50
    marker_offset: tuple[float, float]  # marker centre from gate centre, (+right, +up), m
    #: the frame's paint, RGB 0-255 (what the frame cue segments)
    colour_rgb: tuple[int, int, int] = COLOUR_NAMES[DEFAULT_COLOUR]

    @property
    def has_marker(self) -> bool:
        """Tell whether the gate carries an ArUco marker (else only its frame is seen)."""
        return self.marker_dictionary != NO_MARKER

    @property
    def colour_bgr(self) -> tuple[int, int, int]:
        """Return the frame's colour in OpenCV's channel order."""
        r, g, b = self.colour_rgb
        return (b, g, r)

    @property
    def normal(self) -> np.ndarray:
        return np.array([math.cos(self.yaw_rad), math.sin(self.yaw_rad), 0.0])

    @property
    def right(self) -> np.ndarray:
        return np.array([math.sin(self.yaw_rad), -math.cos(self.yaw_rad), 0.0])

    @property
    def up(self) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0])

    @property
    def inner_half(self) -> float:
        """Half the side of the opening."""
        return self.outer_size / 2.0 - self.bar_width

    @property
    def marker_center(self) -> np.ndarray:
        return self.position + self.marker_offset[0] * self.right + self.marker_offset[1] * self.up

    def to_gate_frame(self, point_world: np.ndarray) -> np.ndarray:
        """(along normal, right, up) of a world point relative to the gate centre."""
        d = np.asarray(point_world, dtype=float) - self.position
        return np.array([d @ self.normal, d @ self.right, d @ self.up])

    def from_gate_frame(self, along: float, right: float, up: float) -> np.ndarray:
        return self.position + along * self.normal + right * self.right + up * self.up


@dataclass(frozen=True)
class Track:
    name: str
    start_position: np.ndarray  # (3,) world, drone on the floor
    start_yaw_rad: float
    gates: tuple[Gate, ...]
    source: Path | None = None

    @property
    def dictionaries(self) -> set[str]:
        return {g.marker_dictionary for g in self.gates}

    @property
    def markerless(self) -> bool:
        """Tell whether no gate carries a marker (ids are the gates' indices)."""
        return not any(g.has_marker for g in self.gates)


def _fail(path: Path, key: str, why: str) -> TrackError:
    return TrackError(f"{path}: '{key}' {why}")


def _number(value: Any, path: Path, key: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(path, key, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise _fail(path, key, f"must be positive, got {value!r}")
    return float(value)


def _vector(value: Any, n: int, path: Path, key: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise _fail(path, key, f"must be a list of {n} numbers, got {value!r}")
    return np.array([_number(v, path, f"{key}[{i}]") for i, v in enumerate(value)])


def parse_colour(value: Any, path: Path, key: str) -> tuple[int, int, int]:
    """Return the RGB of a colour key: a name of COLOUR_NAMES or "#rrggbb".

    The colour must be saturated enough (MIN_COLOUR_CHROMA) to be told from the grey room.
    """
    names = ", ".join(COLOUR_NAMES)
    if not isinstance(value, str) or not value:
        raise _fail(path, key, f"must be a colour name ({names}) or '#rrggbb', got {value!r}")
    text = value.strip().lower()
    if text in COLOUR_NAMES:
        return COLOUR_NAMES[text]
    if len(text) != 7 or text[0] != "#" or any(c not in "0123456789abcdef" for c in text[1:]):
        raise _fail(path, key, f"must be a colour name ({names}) or '#rrggbb', got {value!r}")
    rgb = (int(text[1:3], 16), int(text[3:5], 16), int(text[5:7], 16))
    if max(rgb) - min(rgb) < MIN_COLOUR_CHROMA:
        raise _fail(
            path,
            key,
            f"{value!r} is too grey to be told from the room (max - min channel "
            f"{max(rgb) - min(rgb)} < {MIN_COLOUR_CHROMA})",
        )
    return rgb


def _dictionary_size(name: str) -> int | None:
    """How many ids a cv2.aruco dictionary holds, or None when OpenCV has no such name."""
    import cv2

    const = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if const is None:
        return None
    return int(cv2.aruco.getPredefinedDictionary(const).bytesList.shape[0])


def _gate(entry: Any, defaults: dict, index: int, path: Path) -> Gate:
    where = f"gates[{index}]"
    if not isinstance(entry, dict):
        raise _fail(path, where, "must be a mapping with marker_id, position, yaw_deg")
    unknown = set(entry) - set(GATE_ENTRY_KEYS)
    if unknown:
        raise _fail(
            path,
            f"{where}.{sorted(unknown)[0]}",
            f"is not a gate key (known: {', '.join(GATE_ENTRY_KEYS)})",
        )
    merged = {**defaults, **entry}
    merged.setdefault("colour", DEFAULT_COLOUR)
    markerless = merged.get("marker_dictionary") == NO_MARKER

    def at(key: str) -> str:
        # name the key where the value is written: the gate entry, or the 'gate' defaults
        return f"{where}.{key}" if key in entry else f"gate.{key}"

    if markerless:
        given = [k for k in MARKER_KEYS if k in merged]
        if given:
            raise _fail(
                path, at(given[0]), "has no meaning on a gate without a marker "
                f"(marker_dictionary: {NO_MARKER})"
            )
        # no marker to identify it: the gate is known by its place in the list
        merged.update(marker_id=index, marker_size=0.0, marker_offset=[0.0, 0.0])
    for key in GATE_ENTRY_KEYS:
        if key not in merged:
            raise _fail(path, f"{where}.{key}", "is missing (and has no default under 'gate')")

    dictionary = merged["marker_dictionary"]
    marker_id = merged["marker_id"]
    if isinstance(marker_id, bool) or not isinstance(marker_id, int) or marker_id < 0:
        raise _fail(path, at("marker_id"), f"must be a non-negative integer, got {marker_id!r}")
    if not markerless:
        size = _dictionary_size(dictionary) if isinstance(dictionary, str) else None
        if size is None:
            raise _fail(
                path,
                at("marker_dictionary"),
                f"is not a cv2.aruco dictionary (or {NO_MARKER!r}): {dictionary!r}",
            )
        if marker_id >= size:
            raise _fail(
                path, at("marker_id"), f"{marker_id} is not in {dictionary} (ids 0-{size - 1})"
            )
    colour = parse_colour(merged["colour"], path, at("colour"))
    outer = _number(merged["outer_size"], path, at("outer_size"), positive=True)
    bar = _number(merged["bar_width"], path, at("bar_width"), positive=True)
    if 2 * bar >= outer:
        raise _fail(path, at("bar_width"), f"{bar} leaves no opening in a {outer} m gate")
    marker = _number(merged["marker_size"], path, at("marker_size"), positive=not markerless)
    offset = _vector(merged["marker_offset"], 2, path, at("marker_offset"))
    if not markerless and np.any(np.abs(offset) + marker / 2 > outer / 2 + 1e-9):
        raise _fail(
            path, at("marker_offset"), f"{offset.tolist()} puts the marker outside the gate"
        )
    position = _vector(merged["position"], 3, path, at("position"))
    if position[2] - outer / 2 < 0:
        raise _fail(path, at("position"), f"puts the gate below the floor (z={position[2]})")
    yaw = _number(merged["yaw_deg"], path, at("yaw_deg"))
    return Gate(
        index=index,
        marker_id=int(marker_id),
        position=position,
        yaw_rad=math.radians(yaw),
        outer_size=outer,
        bar_width=bar,
        marker_size=marker,
        marker_dictionary=dictionary,
        marker_offset=(float(offset[0]), float(offset[1])),
        colour_rgb=colour,
    )


def load_track(path: str | Path) -> Track:
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise TrackError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise TrackError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise TrackError(f"{path}: expected a mapping with 'name', 'gate', 'start', 'gates'")
    unknown = set(doc) - {"name", "gate", "start", "gates"}
    if unknown:
        raise _fail(
            path, sorted(unknown)[0], "is not a track key (known: name, gate, start, gates)"
        )
    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _fail(path, "name", "must be a non-empty string")
    defaults = doc.get("gate", {}) or {}
    if not isinstance(defaults, dict):
        raise _fail(path, "gate", "must be a mapping of gate defaults")
    bad = set(defaults) - set(GATE_ENTRY_KEYS)
    if bad:
        raise _fail(
            path,
            f"gate.{sorted(bad)[0]}",
            f"is not a gate key (known: {', '.join(GATE_ENTRY_KEYS)})",
        )
    start = doc.get("start", {"position": [0.0, 0.0, 0.0], "yaw_deg": 0.0})
    if not isinstance(start, dict):
        raise _fail(path, "start", "must be a mapping with position and yaw_deg")
    start_pos = _vector(start.get("position", [0.0, 0.0, 0.0]), 3, path, "start.position")
    start_yaw = math.radians(_number(start.get("yaw_deg", 0.0), path, "start.yaw_deg"))
    gates_doc = doc.get("gates")
    if not isinstance(gates_doc, list) or not gates_doc:
        raise _fail(path, "gates", "must be a non-empty list of gates in flight order")
    gates = tuple(_gate(entry, defaults, i, path) for i, entry in enumerate(gates_doc))
    with_marker = [g.index for g in gates if g.has_marker]
    if with_marker and len(with_marker) < len(gates):
        first = next(g.index for g in gates if not g.has_marker)
        raise _fail(
            path,
            f"gates[{first}].marker_dictionary",
            f"is {NO_MARKER!r} while gates {with_marker} carry markers: a track's gates all "
            "carry a marker or none does",
        )
    return Track(
        name=name, start_position=start_pos, start_yaw_rad=start_yaw, gates=gates, source=path
    )
