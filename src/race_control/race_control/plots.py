"""track.png: a top view of the race (matplotlib, Agg; no display needed).

Gates as short segments across their opening with the marker side marked and an arrow for the
direction of flight; the flown path coloured by the controller's phase; the strategy's pose
estimate beside it, when it has one (racing_line's `odom`); passes and collisions.
"""

from __future__ import annotations

import bisect
from pathlib import Path
from typing import Sequence

import numpy as np


def phase_at(timeline: Sequence[tuple[float, str]], t: float) -> str:
    """Return the phase in force at time t, from (t, phase) changes sorted by time."""
    times = [p[0] for p in timeline]
    i = bisect.bisect_right(times, t) - 1
    return timeline[i][1] if i >= 0 else "idle"


def draw_track(
    path: str | Path,
    track,
    trajectory: Sequence[tuple[float, float, float, float]],
    phases: Sequence[tuple[float, str]],
    events: Sequence[dict],
    title: str,
    estimate: Sequence[tuple[float, float, float, float]] = (),
) -> None:
    """Draw the top view into `path`.

    trajectory: (t, x, y, z) in world, the truth; phases: (t, '<strategy>:<phase>') changes;
    estimate: (t, x, y, z) in world, the strategy's pose estimate (a dashed line, legend
    "estimate"; none drawn when empty).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6), dpi=110)
    for gate in track.gates:
        half = gate.outer_size / 2.0
        a = gate.position - half * gate.right
        b = gate.position + half * gate.right
        ax.plot([a[0], b[0]], [a[1], b[1]], color="black", lw=3, solid_capstyle="butt", zorder=3)
        m = gate.marker_center
        ax.plot(m[0], m[1], marker="s", color="tab:red", ms=5, zorder=4)
        n = gate.normal * 0.25
        ax.annotate(
            "",
            xy=(gate.position[0] + n[0], gate.position[1] + n[1]),
            xytext=(gate.position[0], gate.position[1]),
            arrowprops={"arrowstyle": "->", "color": "gray", "lw": 1},
            zorder=2,
        )
        ax.text(
            gate.position[0],
            gate.position[1] + half + 0.08,
            f"{gate.index} (id {gate.marker_id})",
            ha="center",
            fontsize=8,
        )
    ax.plot(
        track.start_position[0],
        track.start_position[1],
        marker="^",
        color="black",
        ms=8,
        label="start",
        ls="none",
    )

    if len(trajectory) >= 2:
        traj = np.asarray(trajectory, dtype=float)
        labels = [phase_at(phases, t).split(":")[-1] for t in traj[:, 0]]
        names = list(dict.fromkeys(labels))
        cmap = plt.get_cmap("tab10")
        colours = {name: cmap(i % 10) for i, name in enumerate(names)}
        start = 0
        for i in range(1, len(labels) + 1):
            if i == len(labels) or labels[i] != labels[start]:
                seg = traj[start : min(i + 1, len(traj))]
                ax.plot(
                    seg[:, 1],
                    seg[:, 2],
                    color=colours[labels[start]],
                    lw=2,
                    label=labels[start] if labels[start] in names else None,
                    zorder=5,
                )
                if labels[start] in names:
                    names.remove(labels[start])
                start = i

    if len(estimate) >= 2:
        est = np.asarray(estimate, dtype=float)
        ax.plot(est[:, 1], est[:, 2], color="black", lw=1.2, ls="--", alpha=0.8,
                label="estimate", zorder=6)

    passed = [e for e in events if e.get("type") == "gate_passed"]
    hits = [e for e in events if e.get("type") == "collision"]
    crashes = [e for e in events if e.get("type") == "crash"]
    gates = {g.index: g for g in track.gates}
    for e in passed:
        g = gates.get(e.get("gate"))
        if g is None:
            continue
        p = g.from_gate_frame(0.0, e["offset_m"][0], e["offset_m"][1])
        ax.plot(
            p[0],
            p[1],
            marker="o",
            mfc="none",
            mec="tab:green",
            ms=10,
            mew=2,
            zorder=6,
            label="pass" if e is passed[0] else None,
            ls="none",
        )
    for e in hits:
        g = gates.get(e.get("gate"))
        if g is None:
            continue
        off = e.get("offset_m", [0.0, 0.0])
        p = g.from_gate_frame(0.0, off[0], off[1])
        ax.plot(
            p[0],
            p[1],
            marker="x",
            color="tab:red",
            ms=10,
            mew=2,
            zorder=7,
            label="collision" if e is hits[0] else None,
            ls="none",
        )
    for e in crashes:
        pos = e.get("position")
        if pos:
            ax.plot(
                pos[0],
                pos[1],
                marker="*",
                color="darkred",
                ms=14,
                zorder=7,
                label="crash" if e is crashes[0] else None,
                ls="none",
            )

    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (world, forward from the start)")
    ax.set_ylabel("y [m] (left)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(str(path))
    plt.close(fig)
