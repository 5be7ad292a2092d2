"""Benchmark of muscle_node (a script, not a test).

Starts the installed ``muscle_node`` as a subprocess (wall clock, activation 1,
one model step per tick: dt = 1 / rate) and measures from a subscriber in this
process:

* achieved tick rate: ``force`` messages per second over the window;
* tick jitter: |arrival interval - period|, median and p99, at the subscriber (so it
  includes the DDS transport and this Python subscriber's own wake-ups), and the
  node's own tick jitter p99 (|tick interval - period| from its shutdown summary);
* CPU use of the node process (all threads; utime + stime from /proc/PID/stat), %
  of one core;
* latency from a length command (1 nm step every 100 ms) to the arrival of the
  first ``force`` that reflects it (a jump of more than 1e3 N m^-2).

The probe subscribes ``force`` only, except in the row marked "all subscribed", which
also subscribes ``bound_fraction``, ``slack`` and ``hs_length`` (each subscribed topic
costs the node a DDS delivery per tick; unsubscribed ones are skipped).

First, at 1 kHz, every ``tick_source`` x ``executor`` pair, with the CPU ratio of each to
the baseline run in the same benchmark: an rclpy timer on the SingleThreadedExecutor
(the tick source before the node's own tick thread). Then, with the chosen pair, at
increasing rates up to the highest one that is sustained (achieved >= 95 % of requested
and no skipped steps). ``--flood HZ`` adds a separate process that floods
``length_cmd`` at about HZ messages/s; the window starts 1 s after the flood does (the
flooder's start-up and discovery take seconds) and the rate it really sent in the window
is printed.

Usage: ``source scripts/env.sh; python benchmarks/bench_node.py [--window 3]
[--rates 1000,2000,...] [--tick-source auto] [--executor auto]
[--repeat 3] [--no-compare] [--flood 20000] [--record DIR] [--tick-priority 50]``
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from std_msgs.msg import Bool, Float64

CLK_TCK = os.sysconf("SC_CLK_TCK")
FLOOD = """
import signal, sys, time, rclpy
from std_msgs.msg import Float64
rclpy.init()
n = rclpy.create_node("flooder")
p = n.create_publisher(Float64, "length_cmd", 10)
period, m = 1.0 / float(sys.argv[1]), Float64(data=1160.0)
while p.get_subscription_count() == 0:
    time.sleep(0.01)
sent, mark = 0, [0, time.monotonic()]
def report(*_):  # SIGUSR1: messages and seconds since the last report
    now = time.monotonic()
    print(sent - mark[0], now - mark[1], flush=True)
    mark[:] = [sent, now]
signal.signal(signal.SIGUSR1, report)
print("flooding", flush=True)
t = time.monotonic()
while True:
    for _ in range(100):
        p.publish(m)
    sent += 100
    t += 100 * period
    d = t - time.monotonic()
    if d > 0:
        time.sleep(d)
"""


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (all threads), s."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def pct(data: list[float], q: float) -> float:
    s = sorted(data)
    return s[min(len(s) - 1, int(q * len(s)))] if s else float("nan")


def run(rate: float, window: float, flood: float, exe: str,
        executor: str = "auto", tick_source: str = "auto",
        subscribe_all: bool = False, record: str = "", priority: int = 0) -> dict:
    """One measurement at tick rate ``rate`` Hz; returns the figures."""
    dt = 1.0 / rate
    extra = ["-p", f"tick_thread_priority:={priority}"] if priority else []
    if record:  # a fresh recording directory per run
        import tempfile
        os.makedirs(record, exist_ok=True)
        run_dir = f"{tempfile.mkdtemp(dir=record)}/run"
        extra += ["-p", f"record_path:={run_dir}"]
    node_proc = subprocess.Popen(
        [exe, "--ros-args", "-p", f"publish_rate_hz:={rate}", "-p", f"dt_s:={dt!r}",
         "-p", "initial_activation:=1.0", "-p", "qos_depth:=100",
         "-p", f"executor:={executor}", "-p", f"tick_source:={tick_source}", *extra],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_probe", context=ctx)
    arrivals: list[tuple[int, float]] = []
    lock = threading.Lock()

    def on_force(msg: Float64) -> None:
        t = time.monotonic_ns()
        with lock:
            arrivals.append((t, msg.data))

    node.create_subscription(Float64, "force", on_force, QoSProfile(depth=100))
    if subscribe_all:  # the other outputs too (received and dropped)
        node.create_subscription(Float64, "bound_fraction", lambda m: None, QoSProfile(depth=100))
        node.create_subscription(Float64, "hs_length", lambda m: None, QoSProfile(depth=100))
        node.create_subscription(Bool, "slack", lambda m: None, QoSProfile(depth=100))
    pub = node.create_publisher(Float64, "length_cmd", QoSProfile(depth=10))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()
    th = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05)
                                          for _ in iter(stop.is_set, True)], daemon=True)
    th.start()
    flooder = None
    try:
        end = time.monotonic() + 20
        while (pub.get_subscription_count() == 0 or len(arrivals) < 100) \
                and time.monotonic() < end:
            time.sleep(0.05)
        if flood:  # measure only once the flood runs (its start-up and discovery take s)
            flooder = subprocess.Popen([sys.executable, "-c", FLOOD, str(flood)],
                                       stdout=subprocess.PIPE, text=True)
            if flooder.stdout.readline().strip() != "flooding":
                raise RuntimeError("the flooder did not start")
        time.sleep(1.0)  # settle
        if flooder:
            flooder.send_signal(signal.SIGUSR1)  # the flooder's count starts here
        with lock:
            arrivals.clear()
        c0, w0, u0 = cpu_seconds(node_proc.pid), time.monotonic(), time.time_ns()
        sends: list[int] = []
        length = 1160.0
        while time.monotonic() - w0 < window:
            time.sleep(0.1)
            length = 1161.0 if length == 1160.0 else 1160.0
            sends.append(time.monotonic_ns())
            pub.publish(Float64(data=length))
        c1, w1, u1 = cpu_seconds(node_proc.pid), time.monotonic(), time.time_ns()
        flood_sent = float("nan")
        if flooder:
            flooder.send_signal(signal.SIGUSR1)
            flooder.stdout.readline()  # the settle second
            n_sent, secs = flooder.stdout.readline().split()
            flood_sent = int(n_sent) / float(secs)
        time.sleep(0.05)
    finally:
        if flooder:
            flooder.kill()
            flooder.wait()
        node_proc.send_signal(signal.SIGINT)
        _, err = node_proc.communicate(timeout=20)
        stop.set()
        th.join()
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    with lock:
        arr = [a for a in arrivals if a[0] <= w1 * 1e9 + 5e7]
    times = [t for t, _ in arr]
    period_us = 1e6 / rate
    jitter = [abs((b - a) / 1e3 - period_us) for a, b in zip(times, times[1:])]
    lat = []
    for s in sends:
        prev = None
        for t, v in arr:
            if t < s:
                prev = v
                continue
            if prev is not None and abs(v - prev) > 1e3:
                lat.append((t - s) / 1e3)
                break
            prev = v
    node_rate = float("nan")
    if record:  # the node's own tick rate over the window: its recorded force messages
        node_rate = _recorded_rate(run_dir, u0, u1)
    m = re.search(r"skipped_steps=(\d+).*tick_interval_us_p99=([\d.]+).*"
                  r"tick_jitter_us_p99=([\d.]+)", err)
    return {
        "config": f"{tick_source}/{executor}" + (" (all subscribed)" if subscribe_all else ""),
        "rate": rate, "achieved": len([t for t in times if w0 * 1e9 <= t <= w1 * 1e9]) / (w1 - w0),
        "jit_med": pct(jitter, 0.5), "jit_p99": pct(jitter, 0.99),
        "node_int_p99": float(m.group(2)) if m else float("nan"),
        "node_jit_p99": float(m.group(3)) if m else float("nan"),
        "skipped": int(m.group(1)) if m else -1,
        "cpu": 100 * (c1 - c0) / (w1 - w0),
        "lat_med": statistics.median(lat) if lat else float("nan"),
        "lat_p99": pct(lat, 0.99), "n_lat": len(lat), "n_sent": len(sends),
        "flood_sent": flood_sent, "node_rate": node_rate,
    }


def _recorded_rate(run_dir: str, t0_ns: int, t1_ns: int) -> float:
    """Ticks per second in a recording between two wall times (ns): its ``force``
    messages, one per tick, by log time (the node's clock)."""
    from xbridge_ros.recording import read_recording
    rec = read_recording(run_dir, topics=lambda t: t.endswith("/force"))
    (times,) = [rec.times_ns(t) for t in rec.messages]
    n = int(((times >= t0_ns) & (times < t1_ns)).sum())
    return n / ((t1_ns - t0_ns) / 1e9)


def show(r: dict) -> None:
    print(f"{r['config']:>22} {r['rate']:6.0f} Hz  achieved {r['achieved']:8.1f} Hz  jitter med "
          f"{r['jit_med']:7.1f} us p99 {r['jit_p99']:8.1f} us (node-side tick jitter p99 "
          f"{r['node_jit_p99']:.0f} us)  CPU {r['cpu']:5.1f} %  cmd->force latency med "
          f"{r['lat_med']:7.1f} us max-ish(p99) {r['lat_p99']:8.1f} us "
          f"[{r['n_lat']}/{r['n_sent']}]  skipped {r['skipped']}"
          + (f"  flood sent {r['flood_sent']:.0f} msg/s" if r["flood_sent"] == r["flood_sent"]
             else "")
          + (f"  node ticks {r['node_rate']:.1f} Hz (recorded)" if r["node_rate"] == r["node_rate"]
             else ""), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--window", type=float, default=3.0, help="measurement window, s")
    ap.add_argument("--rates", default="1000,2000,3000,4000,5000,7000,10000",
                    help="tick rates to try after 1 kHz, Hz")
    ap.add_argument("--executor", default="auto",
                    help="muscle_node's executor parameter for the rate sweep: "
                         "auto | single_threaded | events")
    ap.add_argument("--tick-source", default="auto",
                    help="muscle_node's tick_source parameter for the rate sweep: "
                         "auto | thread | timer")
    ap.add_argument("--repeat", type=int, default=3,
                    help="repetitions of the 1 kHz comparison (medians are printed)")
    ap.add_argument("--no-compare", action="store_true",
                    help="skip the 1 kHz comparison of tick sources and executors")
    ap.add_argument("--flood", type=float, default=0.0,
                    help="also flood length_cmd at this many messages/s")
    ap.add_argument("--record", default="",
                    help="record every run (record_path under this directory)")
    ap.add_argument("--tick-priority", type=int, default=0,
                    help="the node's tick_thread_priority (SCHED_FIFO 1..99; 0 normal)")
    a = ap.parse_args()
    exe = shutil.which("muscle_node") or os.path.join(sys.prefix, "bin", "muscle_node")
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"muscle_node benchmark: {exe}, {os.cpu_count()} CPUs, window {a.window} s"
          + (f", flood {a.flood:.0f} msg/s" if a.flood else ""))
    if not a.no_compare:
        # 1 kHz, every tick source x executor, each repeated; the CPU ratio to the
        # rclpy-timer baseline is taken within each repetition, then the median
        print(f"1 kHz by tick_source/executor, {a.repeat} repetition(s) "
              "(baseline: timer/single_threaded):")
        configs = (("timer", "single_threaded", False), ("timer", "events", False),
                   ("thread", "single_threaded", False), ("thread", "events", False),
                   ("thread", "events", True))
        reps = []
        for _ in range(a.repeat):
            rows = [run(1000.0, a.window, a.flood, exe, ex, src, every)
                    for src, ex, every in configs]
            for r in rows:
                show(r)
                r["ratio"] = r["cpu"] / rows[0]["cpu"]
            reps.append(rows)
        print("medians over the repetitions:")
        for i in range(len(configs)):
            col = [rows[i] for rows in reps]
            med = {k: statistics.median(r[k] for r in col)
                   for k in ("achieved", "jit_p99", "node_jit_p99", "cpu", "ratio")}
            print(f"{col[0]['config']:>40}  achieved {med['achieved']:7.1f} Hz  jitter p99 "
                  f"{med['jit_p99']:7.1f} us (node-side {med['node_jit_p99']:5.0f} us)  "
                  f"CPU {med['cpu']:5.1f} % (range "
                  f"{min(r['cpu'] for r in col):.1f}-{max(r['cpu'] for r in col):.1f})  "
                  f"ratio to baseline {med['ratio']:.2f}")
        print(f"rate sweep with tick_source {a.tick_source}, executor {a.executor}:")
    best = None
    for rate in [float(x) for x in a.rates.split(",")]:
        r = run(rate, a.window, a.flood, exe, a.executor, a.tick_source, record=a.record,
                priority=a.tick_priority)
        show(r)
        if r["achieved"] >= 0.95 * rate and r["skipped"] == 0:
            best = r
        elif rate > 1000:
            break
    if best:
        print(f"highest sustained rate: {best['rate']:.0f} Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
