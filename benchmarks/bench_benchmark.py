"""Benchmark of ``xbridge benchmark`` (a script, not a test).

Times, in this process, the Kirsch 1994 experiment (36 cells: 9 amplitude/bandwidth cells
x 4 force levels, each a 0.5 s settle and the 6.15 s perturbation) for each model:

* as the benchmark runs it: the cells of the experiment as ONE HalfSarcomereBatch (rigid
  tendon) for a cross-bridge model;
* the baseline: the same cells one at a time (one batch of one cell per trial);

and prints model steps per second, wall time per simulated second and the ratio
baseline / batched (the speed-up batching gives), plus the elastic-tendon cost of one
trial (core.mtu, one MuscleTendonUnit step per model step). The machine may be shared:
compare ratios within one run and read the load average printed beside them.

Usage: ``source scripts/env.sh; nice -n 10 python benchmarks/bench_benchmark.py
[--model thesis --model skeletal_fast]``
"""

from __future__ import annotations

import argparse
import os
import time

from xbridge_ros.benchmark import kirsch
from xbridge_ros.benchmark.models import resolve_model
from xbridge_ros.benchmark.protocols import kirsch_protocol


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", default=None)
    args = ap.parse_args()
    names = args.model or ["thesis", "skeletal_fast"]
    cells = kirsch.cells(False)
    print(f"load average at start: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    for name in names:
        m = resolve_model(name)
        protos = [kirsch_protocol(A, bw, F / 21.6) for A, bw, F in cells]
        m.simulate(protos[:1])  # warm up (kernel load, sigma_iso)
        t0 = time.perf_counter()
        m.simulate(protos)
        batched = time.perf_counter() - t0
        t0 = time.perf_counter()
        for p in protos:
            m.simulate([p])
        one = time.perf_counter() - t0
        steps = sum(int(round((p.duration_s + p.settle_s) / m.dt_s)) + 1 for p in protos)
        sim = sum(p.duration_s + p.settle_s for p in protos)
        print(f"{name}: dt {m.dt_s:g} s, {len(protos)} cells, {steps} cell steps")
        print(f"  batched     {batched:7.2f} s  {steps / batched:10.0f} steps/s  "
              f"{batched / sim:.2e} wall s per simulated s")
        print(f"  one by one  {one:7.2f} s  {steps / one:10.0f} steps/s  "
              f"{one / sim:.2e} wall s per simulated s")
        print(f"  ratio one-by-one / batched: {one / batched:.2f}")
        if m.elastic_tendon_ok:
            p = kirsch_protocol(0.8, 35.0, 0.25, n_samples=512, padding=50)
            t0 = time.perf_counter()
            m.simulate([p], elastic_tendon=True)
            el = time.perf_counter() - t0
            n = int(round((p.duration_s + p.settle_s) / m.dt_s)) + 1
            print(f"  elastic tendon, one trial of {n} steps: {el:.2f} s "
                  f"({n / el:.0f} steps/s, {el / (p.duration_s + p.settle_s):.2e} wall s "
                  "per simulated s)")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
