"""What the offline-matrix benchmarks share: their command line and their pool of races.

bench_bar_hits.py and bench_sightings.py each fly racing_line (or another strategy) over
tracks x lightings x seeds in the lock-step loop, one race per core.
"""

from __future__ import annotations

import argparse
import multiprocessing
from typing import Callable

from race_control.sweep_cli import parse_seeds

TRACKS = ("three_gates.yaml", "slalom.yaml", "yawed.yaml")


def add_matrix_arguments(p: argparse.ArgumentParser, seeds: str, out: str) -> None:
    """Add --strategy --seeds --lighting --track --jobs --out."""
    p.add_argument("--strategy", default="racing_line")
    p.add_argument("--seeds", type=parse_seeds, default=seeds,
                   help="as tello-race sweep's: 1-10, 1,3,5")
    p.add_argument("--lighting", nargs="+", default=["artificial", "daylight"])
    p.add_argument("--track", nargs="+", default=list(TRACKS))
    p.add_argument("--jobs", type=int, default=None)
    p.add_argument("--out", default=out)


def fly_all(fly: Callable, jobs: list, processes: int | None) -> list:
    """Return fly(job) for every job, one race per core (forkserver: no inherited ROS state)."""
    with multiprocessing.get_context("forkserver").Pool(processes) as pool:
        return pool.map(fly, jobs)
