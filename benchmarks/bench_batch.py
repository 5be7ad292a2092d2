"""Benchmark of N hoppers in one process (xbridge_ros.body.batch): aggregate real-time factors.

    python benchmarks/bench_batch.py [--quick] [--sizes 1,4,16,64]

The closed loop of docs/hopping.md (1 kHz loop, the reflex, the shipped hopper and
cross-bridge muscle with its spindle, 10 muscle steps of 0.1 ms per loop step), run as
one :class:`HopperBatch` of N hoppers without the record (``record=False``). Aggregate
real-time factor = N x simulated time / wall time. Baseline in the same process: the
single offline loop (:func:`xbridge_ros.body.loop.run_offline`, one hopper, with its
record), the 9.6x of issue 26 on an idle machine. Also per loop step and hopper: the
muscle's share (the batch's one kernel call for the fibres and their spindles) and
the rest (MuJoCo, the bodies' readings, the reflexes); the Hill muscle at N = 16; and
the Gymnasium vector environment at N = 16 (env steps of 10 loop steps) in one process
and in two worker processes (``processes=2``); and N = 16 on
both cores, as two processes of a batch of 8 each (CPython runs one batch's Python on one
core; started together, the aggregate counts the slower).
Target (issue 26): aggregate >= 100x real time with 16 hoppers on 2 cores.
The machine's load (``uptime``) is printed beside the figures: on a shared machine they
are lower than on an idle one; the ratios against the baseline are the robust part, and
the figures by CPU time (simulated time / the process's CPU time) estimate what a core
of its own would give.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from xbridge_ros.body.batch import HopperBatch  # noqa: E402
from xbridge_ros.body.loop import LoopConfig, run_offline  # noqa: E402


def load() -> str:
    """The 1-minute load average (the machine's busyness beside each figure)."""
    return f"{os.getloadavg()[0]:.2f}"


def single_baseline(duration_s: float) -> float:
    """Real-time factor of the single offline loop (with its record)."""
    cfg = LoopConfig(duration_s=duration_s)
    t, c = time.perf_counter(), time.process_time()
    run_offline(cfg)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    return duration_s / wall, duration_s / cpu


def batch_rtf(n: int, duration_s: float, muscle: str = "crossbridge") -> dict[str, float]:
    """Aggregate real-time factor of a batch of n hoppers, and the muscle's share."""
    b = HopperBatch(n, LoopConfig(duration_s=duration_s), muscle=muscle, record=False)
    b.run(20)  # warm-up: kernels loaded, first steps
    inner = b.muscle.run_held
    spent = [0.0]
    pc = time.perf_counter

    def timed(*args, **kwargs):
        t = pc()
        out = inner(*args, **kwargs)
        spent[0] += pc() - t
        return out

    b.muscle.run_held = timed
    steps = int(round(duration_s / b.loop_dt_s))
    t, c = pc(), time.process_time()
    b.run(steps)
    wall, cpu = pc() - t, time.process_time() - c
    per = wall / steps / n * 1e6
    mus = spent[0] / steps / n * 1e6
    return {"rtf": n * duration_s / wall, "rtf_cpu": n * duration_s / cpu,
            "us_per_hopper_step": per, "muscle_us": mus, "rest_us": per - mus}


def _child(n: int, duration_s: float, barrier, queue) -> None:
    """One process of :func:`processes_rtf`: a batch of n, timed after a common start."""
    b = HopperBatch(n, LoopConfig(duration_s=duration_s), record=False)
    b.run(20)
    steps = int(round(duration_s / b.loop_dt_s))
    barrier.wait()
    t, c = time.perf_counter(), time.process_time()
    b.run(steps)
    queue.put((time.perf_counter() - t, time.process_time() - c))


def processes_rtf(n: int, n_proc: int, duration_s: float) -> tuple[float, float]:
    """Aggregate real-time factor of n hoppers as n_proc processes of n / n_proc each,
    started together (each its own HopperBatch; the aggregate counts the slowest): by
    wall time and by CPU time."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(n_proc)
    queue = ctx.Queue()
    per = [n // n_proc + (1 if i < n % n_proc else 0) for i in range(n_proc)]
    procs = [ctx.Process(target=_child, args=(k, duration_s, barrier, queue)) for k in per]
    for p in procs:
        p.start()
    times = [queue.get(timeout=600) for _ in procs]
    for p in procs:
        p.join()
    return (n * duration_s / max(w for w, _ in times),
            n * duration_s / max(c for _, c in times))


def vector_env_rate(n: int, env_steps: int, processes: int = 1) -> float | None:
    """Aggregate simulated seconds per wall second of the vector env (random actions)."""
    try:
        import numpy as np

        from xbridge_ros.body.gym_env import XbridgeHopperVectorEnv
    except ImportError:
        return None
    env = XbridgeHopperVectorEnv(n, episode_s=1.0, processes=processes)
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        acts = rng.uniform(0, 1, (env_steps, n, 1)).astype(np.float32)
        env.step(acts[0])
        t = time.perf_counter()
        for a in acts:
            env.step(a)
        wall = time.perf_counter() - t
    finally:
        env.close()
    return n * env_steps * 10 * 1e-3 / wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--sizes", default="1,4,16,64", help="batch sizes N (comma-separated)")
    a = ap.parse_args()
    dur = 0.3 if a.quick else 1.0
    sizes = [int(s) for s in a.sizes.split(",") if s.strip()]
    run_offline(LoopConfig(duration_s=0.05))  # warm-up (kernel load)
    print(f"N hoppers in one process, 1 kHz closed loop, {dur:g} s simulated per run "
          f"(load average before: {load()}; 2 cores shared)")
    base, base_cpu = single_baseline(dur)
    print(f"  baseline: single offline loop (run_offline, with record)  "
          f"{base:7.2f}x real time (by CPU time {base_cpu:7.2f}x)   [load {load()}]")
    for n in sizes:
        r = batch_rtf(n, dur)
        print(f"  batch N={n:3d} cross-bridge + spindle: aggregate {r['rtf']:7.2f}x real time "
              f"= {r['rtf'] / base:5.2f} x baseline (by CPU time {r['rtf_cpu']:7.2f}x = "
              f"{r['rtf_cpu'] / base_cpu:5.2f} x); per hopper and loop step "
              f"{r['us_per_hopper_step']:6.1f} us = muscle {r['muscle_us']:5.1f} + body, "
              f"reflex, loop {r['rest_us']:5.1f} us   [load {load()}]")
    for n in (16,) if 16 in sizes else ():
        r2, r2c = processes_rtf(n, 2, dur)
        print(f"  2 processes x batch N={n // 2:3d} (2 cores):    aggregate {r2:7.2f}x real time "
              f"= {r2 / base:5.2f} x baseline (by CPU time of the slower {r2c:7.2f}x = "
              f"{r2c / base_cpu:5.2f} x)   [load {load()}]")
    r = batch_rtf(16, dur, muscle="hill")
    print(f"  batch N= 16 Hill + spindle:         aggregate {r['rtf']:7.2f}x real time "
          f"= {r['rtf'] / base:5.2f} x baseline (by CPU time {r['rtf_cpu']:7.2f}x); per "
          f"hopper and loop step {r['us_per_hopper_step']:6.1f} us = muscle "
          f"{r['muscle_us']:5.1f} + rest {r['rest_us']:5.1f} us   [load {load()}]")
    for procs in (1, 2):
        v = vector_env_rate(16, int(round(dur * 100)), procs)
        if v is not None:
            print(f"  XbridgeHopperVectorEnv N=16, {procs} process(es) (random actions): "
                  f"aggregate {v:7.2f}x real time = {v / base:5.2f} x baseline   "
                  f"[load {load()}]")
    print("  target (issue 26): aggregate >= 100x with N = 16 on 2 cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
