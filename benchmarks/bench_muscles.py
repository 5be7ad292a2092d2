"""Benchmark of many muscles in one muscle_node (a script, not a test).

For N muscles (default 1, 10, 100, 1000) starts the installed ``muscle_node`` with
``muscles:=[m0, ..., m{N-1}]`` (wall clock, 1 kHz, one step per tick, activation 1,
length mode: one HalfSarcomereBatch) and measures, with a subscriber on ``muscle_states``
in this process:

* CPU of the node process, % of one core (utime + stime over the window);
* achieved rate: ``muscle_states`` messages per second at the subscriber;
* tick jitter p99: |arrival interval - period| at the subscriber, and the node's own
  (from its shutdown summary);
* start-up time: until the first ``muscle_states`` arrives.

Beside it, in the same run, the baseline: N single-muscle processes (for N = 1 and 10,
each a plain ``muscle_node`` in its own namespace with a subscriber on its
``muscle_states``), their summed CPU and worst achieved rate, and the ratio of the
one-node CPU to it. ``--no-per-muscle-topics`` runs the set with
``per_muscle_topics:=false`` (only the stamped set topics: far fewer DDS entities).

Usage: ``source scripts/env.sh; python benchmarks/bench_muscles.py [--counts 1,10,100,1000]
[--window 5] [--no-per-muscle-topics] [--baseline-counts 1,10]``
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (all threads), s."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def pct(data: list[float], q: float) -> float:
    s = sorted(data)
    return s[min(len(s) - 1, int(q * len(s)))] if s else float("nan")


class Probe:
    """Subscribers on the muscle_states of some namespaces, collecting arrival times."""

    def __init__(self, namespaces: list[str]) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bench_muscles_probe", context=self.ctx)
        self.lock = threading.Lock()
        self.arrivals: dict[str, list[int]] = {ns: [] for ns in namespaces}
        for ns in namespaces:
            self.node.create_subscription(JointState, f"{ns}/muscle_states", self._cb(ns),
                                          QoSProfile(depth=100))
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.stop = threading.Event()
        self.th = threading.Thread(target=lambda: [self.ex.spin_once(timeout_sec=0.05)
                                                   for _ in iter(self.stop.is_set, True)],
                                   daemon=True)
        self.th.start()

    def _cb(self, ns: str):
        def cb(msg: JointState) -> None:
            with self.lock:
                self.arrivals[ns].append(time.monotonic_ns())
        return cb

    def close(self) -> None:
        self.stop.set()
        self.th.join()
        self.ex.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def start(exe: str, ns: str, muscles: list[str], per_muscle_topics: bool) -> subprocess.Popen:
    args = [exe, "--ros-args", "-r", f"__ns:={ns}", "-p", "publish_rate_hz:=1000.0",
            "-p", "dt_s:=0.001", "-p", "initial_activation:=1.0", "-p", "qos_depth:=100"]
    if muscles:
        args += ["-p", f"muscles:=[{','.join(muscles)}]"]
        if not per_muscle_topics:
            args += ["-p", "per_muscle_topics:=false"]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def measure(procs: list[subprocess.Popen], namespaces: list[str], window: float
            ) -> dict:
    probe = Probe(namespaces)
    t_start = time.monotonic()
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end:
            with probe.lock:
                if all(len(v) > 100 for v in probe.arrivals.values()):
                    break
            if any(p.poll() is not None for p in procs):
                raise RuntimeError("a muscle_node exited: " + procs[0].communicate()[1][-2000:])
            time.sleep(0.05)
        startup = time.monotonic() - t_start
        time.sleep(1.0)
        with probe.lock:
            for v in probe.arrivals.values():
                v.clear()
        c0, w0 = sum(cpu_seconds(p.pid) for p in procs), time.monotonic()
        time.sleep(window)
        c1, w1 = sum(cpu_seconds(p.pid) for p in procs), time.monotonic()
    finally:
        errs = []
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            errs.append(p.communicate(timeout=60)[1])
        probe.close()
    rates, jit = [], []
    for v in probe.arrivals.values():
        ts = [t for t in v if w0 * 1e9 <= t <= w1 * 1e9]
        rates.append(len(ts) / (w1 - w0))
        jit += [abs((b - a) / 1e3 - 1000.0) for a, b in zip(ts, ts[1:])]
    node_jit = [float(m.group(1)) for e in errs
                for m in [re.search(r"tick_jitter_us_p99=([\d.]+)", e)] if m]
    return {"cpu": 100 * (c1 - c0) / (w1 - w0), "rate_min": min(rates),
            "jit_p99": pct(jit, 0.99), "node_jit_p99": max(node_jit) if node_jit else math_nan(),
            "startup_s": startup}


def math_nan() -> float:
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--counts", default="1,10,100,1000")
    ap.add_argument("--baseline-counts", default="1,10")
    ap.add_argument("--window", type=float, default=5.0)
    ap.add_argument("--no-per-muscle-topics", action="store_true")
    a = ap.parse_args()
    exe = shutil.which("muscle_node") or os.path.join(sys.prefix, "bin", "muscle_node")
    per = not a.no_per_muscle_topics
    print(f"muscle_node with N muscles at 1 kHz, {os.cpu_count()} CPUs, window {a.window} s, "
          f"per-muscle topics {'on' if per else 'off'}", flush=True)
    baseline = {}
    for n in (int(x) for x in a.baseline_counts.split(",") if x):
        ns = [f"/single{i}" for i in range(n)]
        r = measure([start(exe, s, [], per) for s in ns], ns, a.window)
        baseline[n] = r
        print(f"  baseline: {n:4d} single-muscle processes   CPU {r['cpu']:6.1f} %  "
              f"achieved (worst) {r['rate_min']:7.1f} Hz  jitter p99 {r['jit_p99']:7.1f} us "
              f"(node-side {r['node_jit_p99']:.0f} us)", flush=True)
    for n in (int(x) for x in a.counts.split(",") if x):
        names = [f"m{i}" for i in range(n)]
        r = measure([start(exe, "/set", names, per)], ["/set"], a.window)
        ratio = ""
        if n in baseline:
            ratio = f"  = {r['cpu'] / baseline[n]['cpu']:.2f} x the {n} processes' CPU"
        print(f"  one node, {n:4d} muscles          CPU {r['cpu']:6.1f} %  achieved "
              f"{r['rate_min']:7.1f} Hz  jitter p99 {r['jit_p99']:7.1f} us (node-side "
              f"{r['node_jit_p99']:.0f} us)  start-up {r['startup_s']:.1f} s{ratio}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
