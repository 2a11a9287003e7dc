"""CPU per node at 30 fps: what the drone-side graph asks of a companion computer (docs/jetson.md).

    .venv/bin/python test/benchmarks/bench_node_cpu.py                 # 3 sim races + 3 emulator
    .venv/bin/python test/benchmarks/bench_node_cpu.py --quick         # 1 of each
    ... --modes sim --repeats 5 --warmup 10

sim: `tello-race sim` on three_gates (tello_sim renders 960x720 at 30 fps, gate_detector,
race_controller). tello: `tello-race tello --drone-ip 127.0.0.1` against `tello_emulator`
(the driver decodes the emulator's H.264 and publishes bgr8 images; the emulator's own CPU is
the drone's, not the companion computer's). Each node process is sampled every 0.25 s from
/proc/<pid>/stat (utime + stime, all threads) and /proc/<pid>/task/*/stat (its busiest
thread: a Python node is held to one core by the GIL, so that thread is what must keep up).
The rate is taken from `--warmup` wall seconds after the last node started (imports, DDS
discovery) until the first node exits. The load average is printed beside each run: the
machine is shared, and a loaded machine slows the sim (fewer frames per wall second), which
the achieved pace shows. Writes out/bench/node_cpu.json.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import re
import socket
import statistics
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "test"))

TICKS_PER_S = os.sysconf("SC_CLK_TCK")
TRACK = REPO / "params" / "tracks" / "three_gates.yaml"
#: python -m <module> -> the node's executable name (race_control.processes.EXECUTABLE_MODULES)
MODULE_NODE = {"tello_driver.node": "tello_driver", "gate_perception.node": "gate_detector",
               "race_control.node": "race_controller", "tello_sim.node": "tello_sim",
               "tello_sim.emulator": "tello_emulator"}
SAMPLE_PERIOD_S = 0.25


def cpu_ticks(stat_path: str) -> int | None:
    """Return utime + stime of /proc/<pid>[/task/<tid>]/stat, None when it is gone."""
    try:
        text = Path(stat_path).read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()      # after "pid (comm) "; comm may hold spaces
    return int(fields[11]) + int(fields[12])          # fields 14 and 15 of proc(5)


def thread_ticks(pid: int) -> dict[int, int]:
    """Return the CPU ticks of each thread of `pid`."""
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        t = cpu_ticks(f"/proc/{pid}/task/{tid}/stat")
        if t is not None:
            out[int(tid)] = t
    return out


def node_of(pid: int) -> str | None:
    """Return the node name of a `python -m <module>` process, else None."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    for i, arg in enumerate(argv[:-1]):
        if arg == b"-m":
            return MODULE_NODE.get(argv[i + 1].decode(errors="replace"))
    return None


def children(ppid: int) -> list[int]:
    """Return the direct children of `ppid` (the runner starts each node in its own session)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            text = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        if int(text[text.rindex(")") + 2:].split()[1]) == ppid:
            out.append(int(entry))
    return out


class Sampler(threading.Thread):
    """Samples the CPU ticks of the node processes under the runner (and of extra pids)."""

    def __init__(self, runner_pid: int, extra: dict[str, int], expected: set[str]) -> None:
        """Watch `runner_pid`'s children; `expected`: the nodes whose start opens the window."""
        super().__init__(daemon=True)
        self.runner_pid = runner_pid
        self.extra = extra
        self.expected = expected
        self.samples: list[tuple[float, dict[str, int]]] = []
        self.pids: dict[str, int] = dict(extra)
        self.threads: list[tuple[float, dict[str, dict[int, int]]]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        """Sample until stopped."""
        while not self.stop.wait(SAMPLE_PERIOD_S):
            for pid in children(self.runner_pid):
                name = node_of(pid)
                if name and name not in self.pids:
                    self.pids[name] = pid
            now = time.monotonic()
            ticks = {n: cpu_ticks(f"/proc/{p}/stat") for n, p in self.pids.items()}
            self.samples.append((now, {n: t for n, t in ticks.items() if t is not None}))
            self.threads.append((now, {n: thread_ticks(p) for n, p in self.pids.items()}))


def window_rates(sampler: Sampler, warmup_s: float, stamps: dict[str, list[float]]) -> dict | None:
    """CPU s/s of each node and of its busiest thread over the steady window; None if none.

    `stamps`: receive times of per-frame topics, counted in the window as frames per second.
    """
    samples = sampler.samples
    first = next((i for i, (_, s) in enumerate(samples) if sampler.expected <= set(s)), None)
    if first is None:
        return None
    last = first     # the window ends at the last sample before any expected node is gone
    while last + 1 < len(samples) and sampler.expected <= set(samples[last + 1][1]):
        last += 1
    start = next((i for i in range(first, last + 1)
                  if samples[i][0] >= samples[first][0] + warmup_s), None)
    if start is None or last - start < 8:
        return None
    (t0, s0), (t1, s1) = sampler.samples[start], sampler.samples[last]
    (_, th0), (_, th1) = sampler.threads[start], sampler.threads[last]
    dt = t1 - t0
    nodes = {}
    for name in sorted(set(s0) & set(s1)):
        per_thread = [th1[name][tid] - th0[name].get(tid, 0) for tid in th1.get(name, {})]
        nodes[name] = {"cpu_s_per_s": round((s1[name] - s0[name]) / TICKS_PER_S / dt, 3),
                       "busiest_thread_s_per_s": round(max(per_thread, default=0) / TICKS_PER_S
                                                       / dt, 3)}
    rates = {topic: round(sum(1 for t in ts if t0 <= t <= t1) / dt, 1)
             for topic, ts in stamps.items()}
    return {"window_s": round(dt, 1), "per_s": rates, "nodes": nodes}


def free_udp_port() -> int:
    """Return a UDP port free on 127.0.0.1 now (random: less reuse by concurrent runs).

    Above the ephemeral ports and the DDS ports of domains 0..101, which end at 32660.
    """
    while True:
        port = random.randint(61000, 65500)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port


def loadavg() -> str:
    """Return the 1, 5 and 15 minute load averages."""
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def run_once(mode: str, out: Path, warmup_s: float, timeout_s: float) -> dict:
    """One race in `mode` (sim or tello); its per-node CPU rates, pace and load."""
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Float64

    from domains import DomainLease
    from race_control.processes import ros_env
    from rosprobe import RosProbe
    lease = DomainLease()
    emulator = None
    probe = RosProbe(lease.domain_id, "node_cpu_probe")
    stamps: dict[str, list[float]] = {"camera_info": [], "detect_ms": []}
    probe.subscribe(CameraInfo, "/tello/camera_info",
                    callback=lambda _: stamps["camera_info"].append(time.monotonic()))
    probe.subscribe(Float64, "/tello/detect_ms", QoSProfile(depth=10),
                    callback=lambda _: stamps["detect_ms"].append(time.monotonic()))
    try:
        env = ros_env(lease.domain_id)
        argv = [sys.executable, "-m", "race_control.runner", mode, "--track", str(TRACK),
                "--no-video", "--quiet", "--out", str(out), "--timeout", str(timeout_s)]
        extra: dict[str, int] = {}
        expected = {"gate_detector", "race_controller"}
        if mode == "sim":
            expected.add("tello_sim")
        else:
            expected.add("tello_driver")
            ports = {k: free_udp_port() for k in ("command", "state", "video", "local")}
            out.mkdir(parents=True, exist_ok=True)
            emulator = subprocess.Popen(
                [sys.executable, "-m", "tello_sim.emulator", "--bind", "127.0.0.1",
                 "--command-port", str(ports["command"]), "--state-port", str(ports["state"]),
                 "--video-port", str(ports["video"]), "--track", str(TRACK), "--seed", "1",
                 "--events", str(out / "emulator_events.jsonl")],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
            extra["tello_emulator"] = emulator.pid
            time.sleep(3.0)         # the emulator imports cv2/av and binds before the driver
            argv += ["--drone-ip", "127.0.0.1",
                     "--driver-param", f"command_port={ports['command']}",
                     "--driver-param", f"state_port={ports['state']}",
                     "--driver-param", f"video_port={ports['video']}",
                     "--driver-param", "local_ip=127.0.0.1",
                     "--driver-param", f"local_command_port={ports['local']}"]
        load_before = loadavg()
        runner = subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        sampler = Sampler(runner.pid, extra, expected)
        sampler.start()
        stdout, stderr = runner.communicate(timeout=timeout_s * 3 + 180)
        sampler.stop.set()
        sampler.join()
        load_after = loadavg()
    finally:
        if emulator is not None:
            emulator.terminate()
            try:
                emulator.wait(10)
            except subprocess.TimeoutExpired:
                emulator.kill()
        probe.close()
        lease.release()
    summary = stdout.strip().splitlines()[-1] if stdout.strip() else stderr.strip()[-300:]
    pace = re.search(r"\(x([0-9.]+)\)", summary)
    try:
        report = json.loads((out / "report.json").read_text())
    except (OSError, json.JSONDecodeError):
        report = {}
    race_wall = re.search(r"in ([0-9.]+) s wall", summary)
    frames = report.get("perception", {}).get("frames")
    return {"mode": mode, "exit_code": runner.returncode, "result": report.get("result"),
            "gates": f"{report.get('gates_passed')}/{report.get('gates_total')}",
            "pace": float(pace.group(1)) if pace else None,
            "detections_per_wall_s": (round(frames / float(race_wall.group(1)), 1)
                                      if frames and race_wall else None),
            "load_before": load_before, "load_after": load_after,
            "rates": window_rates(sampler, warmup_s, stamps), "summary": summary}


def print_runs(runs: list[dict]) -> None:
    """One line per run: load, pace, then each node's CPU s/s (busiest thread)."""
    for r in runs:
        rates = r["rates"] or {"window_s": 0, "per_s": {}, "nodes": {}}
        fps = "  ".join(f"{k} {v}/s" for k, v in rates["per_s"].items())
        cells = "  ".join(f"{n} {v['cpu_s_per_s']:.2f} ({v['busiest_thread_s_per_s']:.2f})"
                          for n, v in rates["nodes"].items())
        print(f"{r['mode']:<6} {r['result']} {r['gates']} pace x{r['pace']} "
              f"det/s {r['detections_per_wall_s']} load {r['load_before']} -> "
              f"{r['load_after']}  window {rates['window_s']} s, {fps}:  {cells}", flush=True)


def table(runs: list[dict]) -> list[dict]:
    """Per mode and node: median, min and max CPU s/s over the runs, and of the busiest thread.

    `at_30_fps`: each run's CPU s/s times 30 / its camera fps (median over the runs), for runs
    that a loaded machine held below 30 fps. Linear in the frame rate, so an upper bound for
    the parts that do not scale with it (the controller's 30 Hz timer, the sim's physics).
    """
    rows = []
    for mode in sorted({r["mode"] for r in runs}):
        ok = [r["rates"] for r in runs if r["mode"] == mode and r["rates"]]
        sel = [x["nodes"] for x in ok]
        fps = statistics.median(x["per_s"]["camera_info"] for x in ok) if ok else None
        for node in sorted({n for s in sel for n in s}):
            vals = [s[node]["cpu_s_per_s"] for s in sel if node in s]
            at30 = [x["nodes"][node]["cpu_s_per_s"] * 30.0 / x["per_s"]["camera_info"]
                    for x in ok if node in x["nodes"] and x["per_s"]["camera_info"] > 0]
            thr = [s[node]["busiest_thread_s_per_s"] for s in sel if node in s]
            rows.append({"mode": mode, "node": node, "runs": len(vals),
                         "cpu_s_per_s_median": round(statistics.median(vals), 3),
                         "cpu_s_per_s_min": min(vals), "cpu_s_per_s_max": max(vals),
                         "busiest_thread_median": round(statistics.median(thr), 3),
                         "camera_fps_median": fps,
                         "at_30_fps": round(statistics.median(at30), 3) if at30 else None})
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the races, print each run and the table, write out/bench/node_cpu.json."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="one race per mode")
    p.add_argument("--modes", default="sim,tello")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--warmup", type=float, default=10.0,
                   help="wall seconds after the last node starts before the window opens")
    p.add_argument("--timeout", type=float, default=90.0, help="race seconds")
    p.add_argument("--out", default=str(REPO / "out" / "bench"))
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    repeats = 1 if a.quick else a.repeats
    runs = []
    for i in range(repeats):
        for mode in a.modes.split(","):
            runs.append(run_once(mode, out / f"node_cpu_{mode}_{i}", a.warmup, a.timeout))
            print_runs(runs[-1:])
            (out / "node_cpu.json").write_text(json.dumps({"runs": runs, "table": table(runs)},
                                                          indent=2) + "\n")
    print(f"\n{'mode':<6} {'node':<16} {'runs':>4} {'cpu s/s med':>12} {'min':>6} {'max':>6} "
          f"{'busiest thread':>15} {'camera fps':>11} {'at 30 fps':>10}")
    for r in table(runs):
        print(f"{r['mode']:<6} {r['node']:<16} {r['runs']:>4} {r['cpu_s_per_s_median']:>12.2f} "
              f"{r['cpu_s_per_s_min']:>6.2f} {r['cpu_s_per_s_max']:>6.2f} "
              f"{r['busiest_thread_median']:>15.2f} {r['camera_fps_median']:>11} "
              f"{r['at_30_fps']:>10}")
    return 0 if all(r["rates"] for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
