"""The referee: gate passes, collisions with the gate frames, crashes and the lap time.

Rules (docs/design.md, the referee):
- a pass is the drone centre crossing the plane of the *next* gate from the approach side to
  the exit side, the crossing point inside the opening (|right|, |up| < inner_half). A gate
  crossed out of order, backwards or outside its opening does not count;
- a collision is the guard (radius guard_radius_m around the drone centre) touching a bar of a
  gate frame or the marker's plate in its corner; one event per contact episode per gate. The
  guard is a short vertical cylinder (a horizontal disc of radius guard_radius_m thickened by
  +-guard_half_height_m, the Tello's ~4 cm body; 0 gives the pure disc) and the bars are boxes
  bar_width wide and bar_depth_m deep centred on the gate plane. Gates are yawed about the vertical
  only, so both stay axis-aligned in the gate frame and the test is exact;
- a crash is hitting the floor while flying (not a landing), an emergency stop in the air,
  leaving the bounds (the track's bounding box plus bounds_margin_m) or, with
  collision_ends_race, touching a bar (a real Tello that clips a frame tumbles);
- the lap starts at the first non-zero rc after the drone is airborne (the controller's
  `start`), and the lap time is the last pass minus that start; `finished` follows the pass of
  the last gate.
Events are the race_events dicts of docs/report_format.md. No rclpy here.
"""

from __future__ import annotations

import numpy as np

from tello_common.track import Gate, Track

from .dynamics import DroneState

#: statuses in which the drone is under its own power (a crash/pass can happen)
_POWERED = ("taking_off", "flying", "landing")


def marker_plate_half_m(gate: Gate) -> float:
    """Return half the side of the marker's white plate.

    The plate is the marker plus a one-cell quiet zone on each side, as the camera renders it (a
    marker of n bits is n + 2 cells with its black border).
    """
    import cv2

    bits = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, gate.marker_dictionary)).markerSize
    return gate.marker_size * (bits + 4) / (bits + 2) / 2.0


def _bars(gate: Gate) -> dict[str, tuple[float, float, float, float]]:
    """Return each solid part of the frame as (right_min, right_max, up_min, up_max).

    In the gate frame: the four bars and the marker plate, which sticks into the opening's corner.
    """
    h, w = gate.outer_size / 2.0, gate.bar_width
    bars = {
        "left": (-h, -h + w, -h, h),
        "right": (h - w, h, -h, h),
        "bottom": (-h, h, -h, -h + w),
        "top": (-h, h, h - w, h),
    }
    if gate.has_marker:  # a gate without a marker has no plate in its opening
        mr, mu = gate.marker_offset
        p = marker_plate_half_m(gate)
        bars["marker_plate"] = (mr - p, mr + p, mu - p, mu + p)
    return bars


def guard_touches_bar(
    along: float,
    right: float,
    up: float,
    bar: tuple[float, float, float, float],
    guard_radius_m: float,
    guard_half_height_m: float,
    bar_depth_m: float,
) -> bool:
    """Tell whether the guard cylinder at (along, right, up) (gate frame) touches the bar box."""
    r_min, r_max, u_min, u_max = bar
    if up + guard_half_height_m < u_min or up - guard_half_height_m > u_max:
        return False
    # horizontal: distance from the disc centre to the bar's (along, right) rectangle
    da = max(abs(along) - bar_depth_m / 2.0, 0.0)
    dr = max(r_min - right, 0.0, right - r_max)
    return da * da + dr * dr <= guard_radius_m * guard_radius_m


class Referee:
    def __init__(
        self,
        track: Track,
        guard_radius_m: float = 0.09,
        bounds_margin_m: float = 2.0,
        guard_half_height_m: float = 0.02,
        bar_depth_m: float = 0.02,
        collision_ends_race: bool = False,
    ) -> None:
        for name, value in (
            ("guard_radius_m", guard_radius_m),
            ("bounds_margin_m", bounds_margin_m),
            ("guard_half_height_m", guard_half_height_m),
            ("bar_depth_m", bar_depth_m),
        ):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a non-negative number, got {value!r}")
        self.track = track
        self.collision_ends_race = bool(collision_ends_race)
        self.guard_radius_m = float(guard_radius_m)
        self.guard_half_height_m = float(guard_half_height_m)
        self.bar_depth_m = float(bar_depth_m)
        self.bounds_min, self.bounds_max = self.track_bounds(track, bounds_margin_m)
        self.passes: list[dict] = []
        self.collisions: list[dict] = []
        self.crashes: list[dict] = []
        self.next_gate = 0
        self.finished = False
        self.lap_start_t: float | None = None
        self.lap_time_s: float | None = None
        self._prev: DroneState | None = None
        self._prev_t = 0.0
        self._in_contact = [False] * len(track.gates)
        self._touched = [False] * len(
            track.gates
        )  # a collision since this gate was last approached
        self._bars = [_bars(g) for g in track.gates]
        self._out_of_bounds = False

    @staticmethod
    def track_bounds(track: Track, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Return the axis-aligned box around the start and every gate frame, grown by margin_m.

        The floor stays the floor.
        """
        points = [track.start_position]
        for g in track.gates:
            h = g.outer_size / 2.0
            for dr in (-h, h):
                for du in (-h, h):
                    points.append(g.from_gate_frame(0.0, dr, du))
        pts = np.array(points)
        lo = pts.min(axis=0) - margin_m
        hi = pts.max(axis=0) + margin_m
        lo[2] = 0.0
        return lo, hi

    @property
    def gates_passed(self) -> int:
        return len(self.passes)

    def update(self, t: float, state: DroneState, rc_nonzero: bool) -> list[dict]:
        """Judge the motion since the previous update; returns the new race_events dicts."""
        events: list[dict] = []
        prev, prev_t = self._prev, self._prev_t
        self._prev, self._prev_t = state.copy(), float(t)
        if prev is None:
            return events
        self._status_events(t, prev, state, events)
        if self.lap_start_t is None and rc_nonzero and state.status == "flying":
            self.lap_start_t = t
        if state.airborne or prev.airborne:
            self._collisions(t, state, events)
            if not self.finished:
                self._passes(prev_t, t, prev, state, events)
            self._bounds(t, state, events)
        return events

    def _status_events(
        self, t: float, prev: DroneState, state: DroneState, events: list[dict]
    ) -> None:
        if prev.status == state.status:
            return
        if state.status == "taking_off":
            events.append({"t": t, "type": "takeoff"})
            self._out_of_bounds = False
        elif state.status == "landed" and prev.status == "landing":
            events.append({"t": t, "type": "landed"})
        elif state.status == "emergency" and prev.airborne:
            self._crash(t, "emergency", state, events)
        elif state.status == "crashed" and prev.status in _POWERED and state.position[2] <= 1e-6:
            self._crash(t, "floor", state, events)

    def _crash(self, t: float, reason: str, state: DroneState, events: list[dict]) -> None:
        event = {
            "t": t,
            "type": "crash",
            "reason": reason,
            "position": [round(float(v), 4) for v in state.position],
        }
        self.crashes.append(event)
        events.append(event)

    def _bounds(self, t: float, state: DroneState, events: list[dict]) -> None:
        if self._out_of_bounds or state.status not in _POWERED:
            return
        p = state.position
        if np.any(p < self.bounds_min - 1e-9) or np.any(p > self.bounds_max + 1e-9):
            self._out_of_bounds = True
            self._crash(t, "out_of_bounds", state, events)

    def _collisions(self, t: float, state: DroneState, events: list[dict]) -> None:
        for gate in self.track.gates:
            along, right, up = gate.to_gate_frame(state.position)
            reach = self.guard_radius_m + self.bar_depth_m
            touching = []
            if abs(along) <= reach:
                touching = [
                    name
                    for name, bar in self._bars[gate.index].items()
                    if guard_touches_bar(
                        along,
                        right,
                        up,
                        bar,
                        self.guard_radius_m,
                        self.guard_half_height_m,
                        self.bar_depth_m,
                    )
                ]
            if touching and not self._in_contact[gate.index]:
                event = {
                    "t": t,
                    "type": "collision",
                    "gate": gate.index,
                    "bars": touching,
                    "offset_m": [round(float(right), 4), round(float(up), 4)],
                }
                self.collisions.append(event)
                events.append(event)
                self._touched[gate.index] = True
                if self.collision_ends_race and state.status in _POWERED:
                    self._crash(t, "collision", state, events)
            self._in_contact[gate.index] = bool(touching)

    def _passes(
        self, t0: float, t: float, prev: DroneState, state: DroneState, events: list[dict]
    ) -> None:
        gate = self.track.gates[self.next_gate]
        a0 = gate.to_gate_frame(prev.position)
        a1 = gate.to_gate_frame(state.position)
        if not (a0[0] < 0.0 <= a1[0]):
            if a0[0] >= 0.0 > a1[0]:
                self._touched[gate.index] = False  # backed out: a fresh attempt
            return
        # the crossing point, interpolated between the two updates
        f = -a0[0] / (a1[0] - a0[0])
        cross = a0 + f * (a1 - a0)
        if abs(cross[1]) >= gate.inner_half or abs(cross[2]) >= gate.inner_half:
            self._touched[gate.index] = False  # a miss beside the gate: nothing to count
            return
        t_cross = round(float(t0 + f * (t - t0)), 6)
        event = {
            "t": t_cross,
            "type": "gate_passed",
            "gate": gate.index,
            "offset_m": [round(float(cross[1]), 4), round(float(cross[2]), 4)],
            "collision": self._touched[gate.index],
        }
        self.passes.append(event)
        events.append(event)
        self.next_gate += 1
        if self.next_gate < len(self.track.gates):
            self._touched[self.next_gate] = False  # only contacts on the way to it count
        if self.next_gate == len(self.track.gates):
            self.finished = True
            start = self.lap_start_t
            self.lap_time_s = None if start is None else round(t_cross - start, 4)
            events.append(
                {
                    "t": t_cross,
                    "type": "finished",
                    "lap_time_s": self.lap_time_s,
                    "gates_passed": len(self.passes),
                    "collisions": len(self.collisions),
                }
            )
