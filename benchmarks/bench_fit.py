"""Benchmark of ``xbridge fit`` (a script, not a test).

Times, in this process, the global stage (differential evolution, every generation's
population run as batches) of the ``skeletal_fast_2state`` fit spec
(config/fits/skeletal_fast_2state.yaml; issue 15's skeletal_fast) with a reduced iteration
count:

* in process (one core: each chunk of the population one HalfSarcomereBatch, in turn);
* on a Dask ``LocalCluster`` of 2 worker processes (the same chunks as tasks; the cluster's
  start-up is timed separately), and checks that both give the same best point;
* the cost of one parameter set (half-sarcomere steps and wall time per set).

It also prints the wall time of the full preset fit as recorded in its report
(docs/figures/skeletal_fast_fit_report.json, written by the fit command of docs/fitting.md).

Prints figures and the ratio cluster / in-process. The machine may be shared: compare
ratios within one run.

Usage: ``source scripts/env.sh; nice -n 5 python benchmarks/bench_fit.py [--generations 3]
[--workers 2]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from xbridge_ros.fitting import load_spec
from xbridge_ros.fitting.distributed import DaskEvaluator
from xbridge_ros.fitting.global_ import run_global
from xbridge_ros.fitting.objective import LocalEvaluator, Objective

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spec", default=str(ROOT / "config" / "fits" / "skeletal_fast_2state.yaml"))
    args = ap.parse_args()
    spec = load_spec(args.spec)
    spec = dataclasses.replace(spec, global_options=dataclasses.replace(
        spec.global_options, maxiter=args.generations, tol=0.0))
    obj = Objective(spec)
    n_pop = spec.global_options.popsize * len(spec.parameters)
    print(f"spec {spec.name}: {len(spec.parameters)} parameters, population {n_pop}, "
          f"{args.generations} generation(s), chunk {spec.global_options.chunk_size} sets, "
          f"{obj.cell_steps_per_set} half-sarcomere steps per set (dt {spec.dt_s:g} s"
          f"{', dt check ' + format(spec.dt_check.dt_s, 'g') + ' s' if spec.dt_check else ''})")

    local = LocalEvaluator(obj)
    Z = np.array([spec.start_internal] * 4)
    local(Z)  # warm-up: kernels loaded, caches filled
    t0 = time.perf_counter()
    local(np.array([spec.start_internal] * spec.global_options.chunk_size))
    per_set = (time.perf_counter() - t0) / spec.global_options.chunk_size
    print(f"one parameter set: {per_set * 1e3:.1f} ms "
          f"({obj.cell_steps_per_set / per_set:.3g} half-sarcomere steps/s, one core)")

    a = run_global(spec, local, seed=spec.seed)
    print(f"global stage in process:          {a.wall_s:8.2f} s "
          f"({a.evaluations} sets, {a.evaluations / a.wall_s:.1f} sets/s)")

    t0 = time.perf_counter()
    ev = DaskEvaluator(Objective(spec), n_workers=args.workers)
    start = time.perf_counter() - t0
    try:
        ev(Z)  # warm-up of the workers (imports, kernels)
        b = run_global(spec, ev, seed=spec.seed)
    finally:
        ev.close()
    print(f"global stage on LocalCluster({args.workers}): {b.wall_s:8.2f} s "
          f"({b.evaluations} sets, {b.evaluations / b.wall_s:.1f} sets/s); cluster start "
          f"{start:.2f} s")
    print(f"ratio cluster / in-process: {b.wall_s / a.wall_s:.3f} "
          f"(speed-up {a.wall_s / b.wall_s:.2f}x)")
    same = np.array_equal(a.z, b.z) and a.cost == b.cost
    print(f"same best point and cost: {same}")
    rep = ROOT / "docs" / "figures" / "skeletal_fast_fit_report.json"
    if rep.is_file():
        r = json.loads(rep.read_text())
        g, loc = r["stages"].get("global", {}), r["stages"].get("local", {})
        print(f"preset fit (report {rep.name}): total {r['wall_s']:.1f} s on "
              f"{r['evaluator']}; global {g.get('wall_s', float('nan')):.1f} s "
              f"({g.get('generations')} generations, {g.get('evaluations')} sets), local "
              f"{loc.get('wall_s', float('nan')):.1f} s ({loc.get('evaluations')} sets)")


if __name__ == "__main__":
    main()
