"""Two hosts over DDS, as on a real Wi-Fi.

The drone side (tello_sim, gate_detector, race_controller: `tello-race sim --graph only`) runs
in one network namespace, the ground station (`tello-race sim --graph remote`) in another,
joined by a virtual link, discovery not limited to localhost. What a user cares about: the race
finishes across them, and a node on a third host of the same network, with ROS's default
discovery, sees none of the race's topics (so cannot command cmd_vel). Runs as root (CI does);
skips with the reason otherwise.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

import netns

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
_UNAVAILABLE = netns.why_not_available()

#: a default ROS node on the third host: lists what it discovers while the race runs
_EAVESDROPPER = """
import sys, time, rclpy
rclpy.init()
node = rclpy.create_node("eavesdropper")
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.2)
print("TOPICS", sorted(t for t, _ in node.get_topic_names_and_types()))
print("NODES", sorted(node.get_node_names()))
"""


def _host_env(domain_id: int, profile: Path | None) -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if k
        not in (
            "FASTRTPS_DEFAULT_PROFILES_FILE",
            "FASTDDS_DEFAULT_PROFILES_FILE",
            "ROS_STATIC_PEERS",
            "ROS_LOCALHOST_ONLY",
        )
    }
    env.update(ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1")
    if profile is None:  # a stranger's node: ROS defaults (SUBNET, multicast discovery)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    else:  # our hosts: the profile's unicast peers decide, not the RMW
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env


def _race_argv(graph: str, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "race_control.runner",
        "sim",
        "--graph",
        graph,
        # the fastest lap: what is tested is the link, and the eavesdropper's 20 s cover it
        "--strategy",
        "racing_line",
        "--track",
        str(REPO / "params" / "tracks" / "three_gates.yaml"),
        "--lighting",
        "daylight",
        "--realism",
        "ideal",
        "--seed",
        "1",
        "--no-video",
        "--timeout",
        "75",
        "--out",
        str(out),
    ]


def _stop(proc: subprocess.Popen, timeout_s: float = 15.0) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)


@pytest.mark.skipif(_UNAVAILABLE is not None, reason=str(_UNAVAILABLE))
def test_race_finishes_across_two_hosts_and_a_third_sees_nothing(ros_domain, tmp_path):
    wifi = netns.VirtualWifi(("drone", "ground", "stranger"))
    started: list[subprocess.Popen] = []
    try:
        drone_ip, ground_ip = wifi.hosts["drone"], wifi.hosts["ground"]
        profiles = {}
        for host, own, peer, shm in (
            ("drone", drone_ip, ground_ip, True),
            ("ground", ground_ip, drone_ip, False),
        ):
            profiles[host] = tmp_path / f"{host}.xml"
            profiles[host].write_text(netns.fastdds_profile(own, [peer], shared_memory=shm))

        def start(host: str, argv: list[str], env: dict, log: str) -> subprocess.Popen:
            with open(tmp_path / log, "w") as f:
                p = subprocess.Popen(
                    wifi.exec_argv(host, argv),
                    env=env,
                    cwd=REPO,
                    stdout=f,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            started.append(p)
            return p

        drone = start(
            "drone",
            _race_argv("only", tmp_path / "drone"),
            _host_env(ros_domain, profiles["drone"]),
            "drone.log",
        )
        ground = start(
            "ground",
            _race_argv("remote", tmp_path / "ground"),
            _host_env(ros_domain, profiles["ground"]),
            "ground.log",
        )
        time.sleep(5.0)  # the graph is up and talking to the ground station by now
        stranger = start(
            "stranger",
            [sys.executable, "-c", _EAVESDROPPER, "20"],
            _host_env(ros_domain, None),
            "stranger.log",
        )
        try:
            rc = ground.wait(300)
        except subprocess.TimeoutExpired:
            rc = None
        stranger.wait(60)
        seen = (tmp_path / "stranger.log").read_text()
        assert drone.poll() is None, (
            "the drone-side graph stopped during the race:\n"
            + (tmp_path / "drone.log").read_text()[-3000:]
        )
        ground_log = (tmp_path / "ground.log").read_text()
        assert rc == 0, f"ground station exit {rc}:\n{ground_log[-3000:]}"
        report = json.loads((tmp_path / "ground" / "report.json").read_text())
        assert report["result"] == "finished" and report["gates_passed"] == 3
        assert report["perception"]["frames"] > 100  # the detector ran on the drone side
        assert "TOPICS" in seen, seen
        topics_line = next(line for line in seen.splitlines() if line.startswith("TOPICS"))
        assert "/tello/" not in topics_line and "cmd_vel" not in topics_line, seen
        nodes_line = next(line for line in seen.splitlines() if line.startswith("NODES"))
        assert nodes_line == "NODES ['eavesdropper']", seen
    finally:
        for p in reversed(started):
            _stop(p)
        wifi.close()
