"""Benchmark of ``xbridge replay`` (a script, not a test).

Makes a 60 s recording at dt = 1 ms with one tick per step (60 000 ticks, the way
muscle_node records at 1 kHz under sim time; written with
:func:`xbridge_ros.recording.recorder.record_scripted_run`, no ROS), then times, in this process:

* reading and checking the recording (``load_run`` + ``applied_array``);
* the re-simulation (``resimulate``: per-step arrays, one ``HalfSarcomere.run`` call per
  block with the recorded numba backend), after one warm-up call so that JIT loading is
  not counted (the cold figure is printed too);
* ``verify`` (comparison with the recorded outputs);
* the installed ``xbridge replay --verify`` as a subprocess (cold: interpreter start-up,
  imports and loading the cached numba kernels included);
* the baseline: a per-step Python loop of ``HalfSarcomere.step`` (what the node does),
  same commands, same backend.

Prints recorded seconds per wall second for each. Target: the 60 s recording replays
(read + re-simulate) in < 1 s.

Usage: ``source scripts/env.sh; python benchmarks/bench_replay.py [--seconds 60]
[--steps-per-tick 1] [--backend numba]``
"""

from __future__ import annotations

import argparse
import math
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from xbridge_ros.core.model import HalfSarcomere
from xbridge_ros.recording.scripted import record_scripted_run
from xbridge_ros.replay import applied_array, load_run, resimulate, verify


def protocol(n_ticks: int, tick_s: float) -> np.ndarray:
    """Activation on/off every 2 s and a 5 nm sinusoid at 2 Hz plus steps: (f_act, nm)."""
    t = np.arange(n_ticks) * tick_s
    f_act = np.where((t % 4.0) < 2.0, 1.0, 0.1)
    length = 1160.0 + 5.0 * np.sin(2 * np.pi * 2.0 * t) - 20.0 * ((t % 10.0) > 7.0)
    return np.column_stack([f_act, length])


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--steps-per-tick", type=int, default=1)
    ap.add_argument("--backend", default="numba", choices=("numba", "numpy"))
    args = ap.parse_args()
    dt = 0.001
    tick_ns = int(round(args.steps_per_tick * dt * 1e9))
    n_ticks = int(round(args.seconds / (args.steps_per_tick * dt)))
    cmds = protocol(n_ticks, args.steps_per_tick * dt)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        t0 = time.perf_counter()
        record_scripted_run(path, cmds, dt_s=dt, tick_ns=tick_ns, backend=args.backend)
        t_rec = time.perf_counter() - t0
        size = path.stat().st_size

        t0 = time.perf_counter()
        rec, info = load_run(path, need_outputs=True)
        t_ns, applied = applied_array(rec, info)
        t_read = time.perf_counter() - t0

        t0 = time.perf_counter()
        resimulate(info, t_ns[:10], applied[:10])  # JIT load / compile
        t_cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = resimulate(info, t_ns, applied)
        t_sim = time.perf_counter() - t0

        t0 = time.perf_counter()
        devs, _ = verify(rec, info, result)
        t_verify = time.perf_counter() - t0
        assert all(d.mismatches == 0 for d in devs), devs

        exe = shutil.which("xbridge")
        t_cli = math.nan
        if exe:
            t0 = time.perf_counter()
            r = subprocess.run([exe, "replay", str(path), "--verify"], capture_output=True,
                               text=True, check=False)
            t_cli = time.perf_counter() - t0
            assert r.returncode == 0, r.stderr
            cli_line = r.stdout.splitlines()[0]

        hs = HalfSarcomere(info.params, info.initial_length_nm, backend=args.backend)
        step = hs.step
        reps = np.repeat(applied[:, 2:4], applied[:, 1].astype(int), axis=0)
        fa, cmd = reps[:, 0].tolist(), reps[:, 1].tolist()
        t0 = time.perf_counter()
        for a, c in zip(fa, cmd, strict=True):
            step(dt, a, c)
        t_loop = time.perf_counter() - t0

    span = result.steps * dt
    print(f"recording: {span:g} s at dt {dt * 1e3:g} ms, {result.n_ticks} ticks "
          f"({args.steps_per_tick} step(s) per tick), {rec.message_count} messages, "
          f"{size / 1e6:.1f} MB; writing it took {t_rec:.2f} s; backend {result.backend}")
    print(f"read + check      {t_read:7.3f} s")
    print(f"re-simulate       {t_sim:7.3f} s  -> {span / t_sim:9.0f} recorded s per wall s "
          f"(first call incl. JIT load {t_cold:.3f} s)")
    print(f"replay total      {t_read + t_sim:7.3f} s  -> {span / (t_read + t_sim):9.0f} "
          f"recorded s per wall s (read + re-simulate)")
    print(f"verify            {t_verify:7.3f} s")
    print(f"xbridge replay --verify, whole process (interpreter, imports, numba load): "
          f"{t_cli:.3f} s wall -> {span / t_cli:.0f} recorded s per wall s")
    if exe:
        print(f"  its own line: {cli_line}")
    print(f"baseline loop     {t_loop:7.3f} s  -> {span / t_loop:9.0f} recorded s per wall s "
          f"(per-step HalfSarcomere.step in Python); kernel run is {t_loop / t_sim:.1f}x "
          "faster")


if __name__ == "__main__":
    main()
